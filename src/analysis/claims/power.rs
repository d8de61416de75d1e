//! Seeds needed (issue #38 item 8): for a row its seeds cannot decide, the seed count at which
//! its observed effect and spread would give an [`POWER`] chance of a decisive verdict under the
//! row's own rule, by simulation: normal seeds with the observed per-seed mean and SD of each
//! cell's paired difference (cells independent), judged by the same rule (the 90% t interval of
//! an ordering; Holm within a family, one-sided at 0.05 each way, with the row's margin; Fieller
//! and the precision target for a relative change). Deterministic: a fixed seed per row.

use super::verdict::{FACTOR_PRECISION, FAMILY_ALPHA, Precision, judge};
use crate::analysis::efficiency::factor_bounds;
use crate::analysis::stats::COVERAGE;
use crate::analysis::stats::{fieller_ratio, mean, std_dev, t_quantile};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The chance of a decisive verdict the seed count is sought for.
pub const POWER: f64 = 0.80;
/// The most seeds tried.
pub const MAX_SEEDS: usize = 40;
/// Simulated experiments per seed count.
const REPS: usize = 1000;

pub(super) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    // Box-Muller: two uniforms in (0, 1].
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The smallest seed count from 2 to [`MAX_SEEDS`] at which `decisive(n, rng)` holds in at least
/// [`POWER`] of [`REPS`] simulated experiments (bisected: the chance grows with the seeds);
/// `None` when even [`MAX_SEEDS`] do not reach it.
pub(super) fn smallest(
    seed: u64,
    decisive: impl Fn(usize, &mut ChaCha8Rng) -> bool,
) -> Option<usize> {
    let reaches = |n: usize| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ n as u64);
        let hits = (0..REPS).filter(|_| decisive(n, &mut rng)).count();
        hits as f64 >= POWER * REPS as f64
    };
    if !reaches(MAX_SEEDS) {
        return None;
    }
    let (mut lo, mut hi) = (1, MAX_SEEDS);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if reaches(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// The cells of a family judged by Holm on simulated t statistics: per cell `Some(true)` when
/// "above" survives, `Some(false)` when "below" does, `None` otherwise.
fn holm_verdicts(t: &[f64], df: f64) -> Vec<Option<bool>> {
    let m = t.len();
    let mut out = vec![None; m];
    for (sign, verdict) in [(1.0, true), (-1.0, false)] {
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|a, b| (sign * t[*b]).total_cmp(&(sign * t[*a])));
        for (k, i) in order.iter().enumerate() {
            let q = t_quantile(1.0 - FAMILY_ALPHA / (m - k) as f64, df);
            if sign * t[*i] > q {
                out[*i] = Some(verdict);
            } else {
                break;
            }
        }
    }
    out
}

/// Simulated t statistics of cells with per-seed differences N(mean, sd) plus `margin`.
fn simulated_t(cells: &[(f64, f64)], margin: f64, n: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    cells
        .iter()
        .map(|(m, sd)| {
            let d: Vec<f64> = (0..n).map(|_| m + margin + sd * normal(rng)).collect();
            let se = std_dev(&d) / (n as f64).sqrt();
            if se == 0.0 { 0.0 } else { mean(&d) / se }
        })
        .collect()
}

/// Each cell's observed (mean, SD) of its paired differences.
pub fn moments(diffs: &[Vec<f64>]) -> Vec<(f64, f64)> {
    diffs.iter().map(|d| (mean(d), std_dev(d))).collect()
}

/// A single ordering (the 90% t interval excluding 0): seeds for an [`POWER`] chance.
pub fn ordering_seeds(d: &[f64], seed: u64) -> Option<usize> {
    let (m, sd) = (mean(d), std_dev(d));
    smallest(seed, |n, rng| {
        let t = simulated_t(&[(m, sd)], 0.0, n, rng)[0];
        t.abs() > t_quantile(0.5 + COVERAGE / 2.0, (n - 1) as f64)
    })
}

/// A family's cells: per cell the seeds at which Holm decides it with an [`POWER`] chance, and
/// for the family row the seeds at which it is decided (every cell confirmed, or one
/// contradicted).
pub fn family_seeds(
    diffs: &[Vec<f64>],
    margin: f64,
    seed: u64,
) -> (Vec<Option<usize>>, Option<usize>) {
    let cells = moments(diffs);
    let per_cell = (0..cells.len())
        .map(|k| {
            smallest(seed + k as u64, |n, rng| {
                holm_verdicts(&simulated_t(&cells, margin, n, rng), (n - 1) as f64)[k].is_some()
            })
        })
        .collect();
    let row = smallest(seed + 1000, |n, rng| {
        let v = holm_verdicts(&simulated_t(&cells, margin, n, rng), (n - 1) as f64);
        v.contains(&Some(false)) || v.iter().all(|c| *c == Some(true))
    });
    (per_cell, row)
}

/// A relative change judged against `paper` with `precision`: seeds at which it is decisive
/// (confirmed, or excluding the paper's value) with an [`POWER`] chance; pairs drawn with the
/// observed means, SDs and correlation.
pub fn relative_seeds(
    a: &[f64],
    b: &[f64],
    paper: f64,
    precision: Precision,
    seed: u64,
) -> Option<usize> {
    let model = PairModel::of(a, b);
    smallest(seed, |n, rng| {
        let (xa, xb) = model.draw(n, rng);
        match fieller_ratio(&xa, &xb, COVERAGE) {
            Some((_, Some((lo, hi)))) => {
                let (v, _) = judge((lo - 1.0, hi - 1.0), paper, precision);
                !matches!(v, super::Verdict::Imprecise)
            }
            _ => false,
        }
    })
}

/// Paired per-seed values drawn with the means, SDs and correlation observed in `a`, `b`.
pub(super) struct PairModel {
    ma: f64,
    mb: f64,
    sa: f64,
    sb: f64,
    rho: f64,
}

impl PairModel {
    /// The model of the observed pairs.
    pub(super) fn of(a: &[f64], b: &[f64]) -> PairModel {
        let (ma, mb, sa, sb) = (mean(a), mean(b), std_dev(a), std_dev(b));
        let cov = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - ma) * (y - mb))
            .sum::<f64>()
            / (a.len() - 1) as f64;
        let rho = if sa > 0.0 && sb > 0.0 {
            (cov / (sa * sb)).clamp(-1.0, 1.0)
        } else {
            0.0
        };
        PairModel {
            ma,
            mb,
            sa,
            sb,
            rho,
        }
    }

    /// `n` simulated pairs.
    pub(super) fn draw(&self, n: usize, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
        let (mut xa, mut xb) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for _ in 0..n {
            let (z1, z2) = (normal(rng), normal(rng));
            xb.push(self.mb + self.sb * z1);
            xa.push(self.ma + self.sa * (self.rho * z1 + (1.0 - self.rho * self.rho).sqrt() * z2));
        }
        (xa, xb)
    }
}

/// A data factor judged against `paper` (the monotone interval of
/// [`crate::analysis::efficiency::factor_interval`] and the factor precision target): seeds at
/// which it is decisive with an [`POWER`] chance, each count of the baseline and the goal drawn
/// independently with their observed means and SDs.
pub fn factor_seeds(
    demos: &[usize],
    base: &[(f64, f64)],
    goal: (f64, f64),
    paper: f64,
    seed: u64,
) -> Option<usize> {
    smallest(seed, |n, rng| {
        let rows: Vec<Vec<f64>> = (0..n)
            .map(|_| base.iter().map(|(m, sd)| m + sd * normal(rng)).collect())
            .collect();
        let goals: Vec<f64> = (0..n).map(|_| goal.0 + goal.1 * normal(rng)).collect();
        let rows: Vec<&[f64]> = rows.iter().map(|r| r.as_slice()).collect();
        let iv = crate::analysis::efficiency::factor_interval(demos, &rows, &goals);
        let (v, _) = judge(factor_bounds(iv), paper, FACTOR_PRECISION);
        v != super::Verdict::Imprecise
    })
}

/// The text a row gains: "; N seeds for an 80% chance of a decisive verdict (simulated)".
pub fn text(n: Option<usize>) -> String {
    text_in(n, "seeds")
}

/// [`text`] with the resampling unit named (`"seeds"`, `"worlds"`).
pub fn text_in(n: Option<usize>, unit: &str) -> String {
    match n {
        Some(n) => format!(
            "; {n} {unit} for an {:.0}% chance of a decisive verdict (simulated)",
            100.0 * POWER
        ),
        None => format!(
            "; not decisive with an {:.0}% chance within {MAX_SEEDS} {unit} (simulated)",
            100.0 * POWER
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_seeds_needed_match_the_t_tests_power() {
        // An effect of one SD: a paired t test at 90% two-sided has 80% power at 8 seeds
        // (noncentral t: 0.75 at 7, 0.82 at 8); the simulation finds 7 to 9.
        let d = [1.0, -0.2, 1.4, 0.3, 1.5];
        let (m, sd) = (mean(&d), std_dev(&d));
        let scaled: Vec<f64> = d.iter().map(|x| (x - m) / sd + 1.0).collect();
        let n = ordering_seeds(&scaled, 1).unwrap();
        assert!((7..=9).contains(&n), "{n}");
        // No effect: never decisive.
        let flat: Vec<f64> = scaled.iter().map(|x| x - 1.0).collect();
        assert_eq!(ordering_seeds(&flat, 1), None);
        // A family of 12 needs more seeds for the same cell than the cell alone.
        let mut diffs = vec![scaled.clone()];
        diffs.extend(std::iter::repeat_n(flat.clone(), 11));
        let (cells, _) = family_seeds(&diffs, 0.0, 2);
        assert!(cells[0].unwrap() > n, "{cells:?}");
        assert!(cells[1].is_none(), "{cells:?}");
    }

    #[test]
    fn holm_on_t_statistics_steps_down() {
        // df 4, m 3: thresholds t(1 - 0.05/3) = 3.34, t(1 - 0.05/2) = 2.78, t(0.95) = 2.13.
        let v = holm_verdicts(&[5.0, 2.9, 2.2], 4.0);
        assert_eq!(v, vec![Some(true), Some(true), Some(true)]);
        let v = holm_verdicts(&[5.0, 2.5, 2.2], 4.0);
        assert_eq!(v, vec![Some(true), None, None]);
        let v = holm_verdicts(&[-5.0, 0.0, 4.0], 4.0);
        assert_eq!(v, vec![Some(false), None, Some(true)]);
    }
}
