//! Sample efficiency of a demonstration sweep, the paper's way: the data factor of a baseline
//! (the demonstrations per preference at which its win-rate curve reaches Masked IRL's win rate
//! at 5 demonstrations, divided by 5) and the area under each method's win rate against
//! log-demonstrations curve, each with a 90% interval over seeds whose coverage at 3 and 5
//! seeds is simulated in the tests.
//!
//! A curve is one method (label) in one phase on all preferences: per seed, the win rate at
//! each demonstration count. Between measured counts a curve is linear in log demonstrations.
//! Only seeds measured at every count of a curve enter it; a comparison of two curves uses the
//! seeds both have, paired. The factor is read from the baseline's seed-mean curve made
//! non-decreasing (isotonic), its interval by inverting a paired t test: the counts at which the
//! baseline's win rate is not separated from the target's. Areas are means of per-seed areas,
//! with t intervals.

use crate::analysis::stats::{mean, std_err, t_interval, t_quantile};
use crate::records::RunResult;
use crate::records::{DisplayNames, label, lambda_value, method_rank, phase_description};
use mirl_learn::method::{MaskOrigin, MethodId, MethodInfo};
use mirl_learn::phase::EvalPhase;
use std::collections::BTreeMap;
use std::fmt;

/// The demonstration count the target method is read at (the paper: 5).
pub const TARGET_DEMOS: usize = 5;
use crate::analysis::stats::COVERAGE;
/// Fewest demonstration counts a curve needs for sample efficiency to be computed.
pub const MIN_COUNTS: usize = 3;

/// One method's win rate against demonstrations in one phase, a demonstration curve (the
/// learning curves, win rate against epochs, are `analysis::curves`): `win[s][k]` is seed
/// `seeds[s]` at `demos[k]` (ascending).
#[derive(Clone, Debug, PartialEq)]
pub struct DemoCurve {
    /// The method's identity label (as the CI gate names it).
    pub label: String,
    /// Its name in figures and tables (the paper's).
    pub name: String,
    /// The method preset.
    pub method: MethodId,
    /// Instructions of its demonstrations (clear, ambiguous, disambiguated).
    pub instructions: String,
    /// Phase: pretrain, zero_shot or finetuned.
    pub phase: EvalPhase,
    /// Demonstration counts, ascending.
    pub demos: Vec<usize>,
    /// Seeds measured at every count.
    pub seeds: Vec<u64>,
    /// Win rate on all preferences per seed and count.
    pub win: Vec<Vec<f64>>,
}

impl DemoCurve {
    fn seed_row(&self, seed: u64) -> Option<&[f64]> {
        self.seeds
            .iter()
            .position(|s| *s == seed)
            .map(|i| self.win[i].as_slice())
    }
}

/// The curves of `results` (runs without mask noise), one per label and phase, measured on a
/// common set of seeds at [`MIN_COUNTS`] or more demonstration counts, or at [`TARGET_DEMOS`]
/// (a target is read there only; baselines and areas need [`MIN_COUNTS`]).
pub fn demo_curves(results: &[RunResult]) -> Vec<DemoCurve> {
    // (phase, label) -> (method, instructions, demos -> seed -> win rate)
    // Per demonstration count, per seed.
    type Points = BTreeMap<usize, BTreeMap<u64, f64>>;
    let mut points: BTreeMap<(EvalPhase, String), (String, MethodId, String, Points)> =
        BTreeMap::new();
    let names = DisplayNames::new(
        results
            .iter()
            .map(|r| (r.spec.method.as_str(), r.spec.lambda().map(lambda_value))),
    );
    for r in results {
        if r.spec.mask_noise.is_some() {
            continue;
        }
        let instructions = r.spec.instructions().name().to_string();
        let lambda = r.spec.lambda().map(lambda_value);
        let corrected = r.spec.corrected_masks();
        let label = label(&r.spec.method, lambda, None, corrected, &instructions);
        let name = names.full(&r.spec.method, lambda, None, corrected, &instructions);
        for report in &r.reports {
            let entry = points
                .entry((report.phase, label.clone()))
                .or_insert_with(|| {
                    (
                        name.clone(),
                        r.spec.method,
                        instructions.clone(),
                        BTreeMap::new(),
                    )
                });
            entry
                .3
                .entry(r.spec.demos())
                .or_default()
                .insert(r.spec.seed(), report.overall.win_rate);
        }
    }
    let mut out = Vec::new();
    for ((phase, label), (name, method, instructions, by_demos)) in points {
        let demos: Vec<usize> = by_demos.keys().copied().collect();
        let seeds: Vec<u64> = by_demos
            .values()
            .next()
            .map(|s| s.keys().copied().collect::<Vec<_>>())
            .unwrap_or_default()
            .into_iter()
            .filter(|s| by_demos.values().all(|m| m.contains_key(s)))
            .collect();
        if seeds.is_empty() || (demos.len() < MIN_COUNTS && !demos.contains(&TARGET_DEMOS)) {
            continue;
        }
        let win = seeds
            .iter()
            .map(|s| demos.iter().map(|d| by_demos[d][s]).collect())
            .collect();
        out.push(DemoCurve {
            label,
            name,
            method,
            instructions,
            phase,
            demos,
            seeds,
            win,
        });
    }
    out.sort_by_key(|c| {
        (
            EvalPhase::PROTOCOL.iter().position(|p| *p == c.phase),
            method_rank(&c.method),
            c.label.clone(),
        )
    });
    out
}

/// Where a curve reaches a win rate, as a multiple of [`TARGET_DEMOS`] demonstrations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DataFactor {
    /// Reached between two measured counts (or at one), at this multiple.
    Reached(f64),
    /// Already reached at the smallest measured count: the factor is at most this.
    AtMost(f64),
    /// Never reached up to the largest measured count: the factor is more than this.
    MoreThan(f64),
}

impl fmt::Display for DataFactor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DataFactor::Reached(x) => write!(f, "{x:.2}x"),
            DataFactor::AtMost(x) => write!(f, "<= {x:.2}x"),
            DataFactor::MoreThan(x) => write!(f, "> {x:.2}x"),
        }
    }
}

/// The demonstration count at which the curve `win` (over `demos`, linear in log demonstrations)
/// first reaches `target`, divided by [`TARGET_DEMOS`].
pub fn data_factor(demos: &[usize], win: &[f64], target: f64) -> DataFactor {
    let scale = TARGET_DEMOS as f64;
    if win[0] >= target {
        return DataFactor::AtMost(demos[0] as f64 / scale);
    }
    for k in 1..demos.len() {
        if win[k] >= target {
            let (l0, l1) = ((demos[k - 1] as f64).ln(), (demos[k] as f64).ln());
            if win[k] == target {
                return DataFactor::Reached(demos[k] as f64 / scale);
            }
            let t = (target - win[k - 1]) / (win[k] - win[k - 1]);
            return DataFactor::Reached((l0 + t * (l1 - l0)).exp() / scale);
        }
    }
    DataFactor::MoreThan(demos[demos.len() - 1] as f64 / scale)
}

/// The area under `win` against log10 demonstrations (trapezoids between measured counts),
/// divided by the log10 range: the curve's mean win rate over log demonstrations.
pub fn log_area(demos: &[usize], win: &[f64]) -> f64 {
    let x: Vec<f64> = demos.iter().map(|d| (*d as f64).log10()).collect();
    let area: f64 = (1..x.len())
        .map(|k| 0.5 * (win[k] + win[k - 1]) * (x[k] - x[k - 1]))
        .sum();
    area / (x[x.len() - 1] - x[0])
}

/// The win rate of `curve` at `demos`, mean over the seeds in `rows`.
fn mean_curve(rows: &[&[f64]]) -> Vec<f64> {
    let n = rows.len() as f64;
    (0..rows[0].len())
        .map(|k| rows.iter().map(|r| r[k]).sum::<f64>() / n)
        .collect()
}

/// The non-decreasing curve closest to `win` in least squares (pool adjacent violators, equal
/// weights): a win rate that falls with more demonstrations is read as noise about a level.
pub fn isotonic(win: &[f64]) -> Vec<f64> {
    // Blocks of (sum, count), merged while a block's mean is below its predecessor's.
    let mut blocks: Vec<(f64, usize)> = Vec::new();
    for w in win {
        blocks.push((*w, 1));
        while blocks.len() > 1 {
            let (s1, n1) = blocks[blocks.len() - 1];
            let (s0, n0) = blocks[blocks.len() - 2];
            if s0 / n0 as f64 <= s1 / n1 as f64 {
                break;
            }
            blocks.pop();
            *blocks.last_mut().expect("two blocks") = (s0 + s1, n0 + n1);
        }
    }
    blocks
        .iter()
        .flat_map(|(s, n)| std::iter::repeat_n(s / *n as f64, *n))
        .collect()
}

/// The [`COVERAGE`] interval of the data factor of the baseline curves `base` (per seed, over
/// `demos`) against the per-seed goals `goal` (the target's win rate at [`TARGET_DEMOS`]), from
/// the measured counts alone and assuming only that the baseline's true curve rises with
/// demonstrations (no interpolation, so a curved learning curve cannot bias it). At each count
/// a paired one-sided t test at (1 - [`COVERAGE`]) / 2 asks whether the baseline lies below the
/// goal, and one whether it lies above: the crossing lies beyond the largest count shown below
/// (the lower end) and before the smallest count shown above (the upper end). A count shown
/// below above one shown above contradicts a rising curve; the ends are then the two counts,
/// swapped, so that the interval still spans every count the data cannot place. No count shown
/// below: the lower end is censored "<=" the smallest count; none shown above: the upper end
/// "> " the largest. Each end errs only when a test errs at the count next to the crossing, so
/// the interval covers the true crossing with at least [`COVERAGE`] less the chance of both
/// tests erring at once (simulated: `the_factor_interval_covers_on_curved_learning_curves`).
pub fn factor_interval(demos: &[usize], base: &[&[f64]], goal: &[f64]) -> (DataFactor, DataFactor) {
    let scale = TARGET_DEMOS as f64;
    let n = goal.len();
    let side = |k: usize| -> (bool, bool) {
        let d: Vec<f64> = base.iter().zip(goal).map(|(b, g)| b[k] - g).collect();
        let m = mean(&d);
        if n < 2 {
            return (false, false);
        }
        let se = std_err(&d);
        if se == 0.0 {
            return (m < 0.0, m > 0.0);
        }
        let q = t_quantile(0.5 + COVERAGE / 2.0, (n - 1) as f64);
        (m < -q * se, m > q * se)
    };
    let sides: Vec<(bool, bool)> = (0..demos.len()).map(side).collect();
    let below = sides.iter().rposition(|s| s.0);
    let above = sides.iter().position(|s| s.1);
    let count = |k: usize| demos[k] as f64 / scale;
    let (first, last) = (0, demos.len() - 1);
    let lower = |k: Option<usize>| match k {
        Some(k) => DataFactor::Reached(count(k)),
        None => DataFactor::AtMost(count(first)),
    };
    let upper = |k: Option<usize>| match k {
        Some(k) => DataFactor::Reached(count(k)),
        None => DataFactor::MoreThan(count(last)),
    };
    let (below, above) = match (below, above) {
        (Some(b), Some(a)) if b > a => (Some(a), Some(b)),
        other => other,
    };
    // The point estimate (the pooled mean curve's crossing) lies inside: where pooling moves
    // it past an end, that end moves out to the count beyond the estimate.
    let estimate = data_factor(demos, &isotonic(&mean_curve(base)), mean(goal));
    let (below, above) = match estimate {
        DataFactor::Reached(e) => (
            below.and_then(|b| {
                if count(b) > e {
                    demos.iter().rposition(|d| *d as f64 / scale <= e)
                } else {
                    Some(b)
                }
            }),
            above.and_then(|a| {
                if count(a) < e {
                    demos.iter().position(|d| *d as f64 / scale >= e)
                } else {
                    Some(a)
                }
            }),
        ),
        DataFactor::AtMost(_) => (None, above),
        DataFactor::MoreThan(_) => (below, None),
    };
    match (below, above) {
        // Below at every count: more than the largest, both ends.
        (Some(b), None) if b == last => (
            DataFactor::MoreThan(count(last)),
            DataFactor::MoreThan(count(last)),
        ),
        // Above at every count: at most the smallest, both ends.
        (None, Some(0)) => (
            DataFactor::AtMost(count(first)),
            DataFactor::AtMost(count(first)),
        ),
        (b, a) => (lower(b), upper(a)),
    }
}

/// A baseline's data factor against a target method in one phase.
#[derive(Clone, Debug, PartialEq)]
pub struct FactorRow {
    /// Phase.
    pub phase: EvalPhase,
    /// The target (implicit-mask) method's name.
    pub target: String,
    /// The baseline's name.
    pub baseline: String,
    /// Seeds both curves have.
    pub seeds: usize,
    /// The target's mean win rate at [`TARGET_DEMOS`].
    pub target_win_rate: f64,
    /// The factor of the baseline's seed-mean curve made non-decreasing ([`isotonic`]).
    pub factor: DataFactor,
    /// Its interval's ends ([`factor_interval`]).
    pub interval: (DataFactor, DataFactor),
}

/// A method's area under the win rate against log-demonstrations curve in one phase.
#[derive(Clone, Debug, PartialEq)]
pub struct AreaRow {
    /// Phase.
    pub phase: EvalPhase,
    /// The method's name.
    pub name: String,
    /// Demonstration range of the curve.
    pub demos: (usize, usize),
    /// Seeds.
    pub seeds: usize,
    /// The area of the seed-mean curve, over the log10 range (a mean win rate).
    pub area: f64,
    /// Its t interval over the per-seed areas (the area is linear in the curve).
    pub interval: (f64, f64),
    /// The target (Masked IRL, same instructions and mask source family) this area is compared
    /// with, and the paired difference target - this with its paired t interval, when both
    /// curves span the same demonstration range.
    pub against: Option<(String, f64, (f64, f64))>,
}

/// Sample efficiency of a results set: data factors and areas.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SampleEfficiency {
    /// Every baseline against every target with a measurement at [`TARGET_DEMOS`].
    pub factors: Vec<FactorRow>,
    /// Every curve's area.
    pub areas: Vec<AreaRow>,
}

/// The registered method of a curve.
fn preset(c: &DemoCurve) -> Option<&'static MethodInfo> {
    Some(c.method.info())
}

/// Targets are the implicit-mask methods (Masked IRL) with a measurement at [`TARGET_DEMOS`].
fn is_target(c: &DemoCurve) -> bool {
    preset(c).is_some_and(|p| p.has_lambda()) && c.demos.contains(&TARGET_DEMOS)
}

/// Seeds two curves share.
fn common_seeds(a: &DemoCurve, b: &DemoCurve) -> Vec<u64> {
    a.seeds
        .iter()
        .copied()
        .filter(|s| b.seeds.contains(s))
        .collect()
}

/// Data factors of every other curve against each Masked IRL curve of the same phase and
/// instructions, and areas of every curve (compared with the Masked IRL curve of the same mask
/// source, oracle or LLM; LC-RL with the oracle one).
pub fn sample_efficiency(curves: &[DemoCurve]) -> SampleEfficiency {
    let mut out = SampleEfficiency::default();
    for target in curves.iter().filter(|c| is_target(c)) {
        let k5 = target
            .demos
            .iter()
            .position(|d| *d == TARGET_DEMOS)
            .expect("targets have 5");
        for base in curves.iter().filter(|c| {
            c.demos.len() >= MIN_COUNTS
                && c.label != target.label
                && c.phase == target.phase
                && c.instructions == target.instructions
        }) {
            let seeds = common_seeds(target, base);
            if seeds.is_empty() {
                continue;
            }
            let t_rows: Vec<&[f64]> = seeds.iter().filter_map(|s| target.seed_row(*s)).collect();
            let b_rows: Vec<&[f64]> = seeds.iter().filter_map(|s| base.seed_row(*s)).collect();
            let goals: Vec<f64> = t_rows.iter().map(|r| r[k5]).collect();
            let goal = mean(&goals);
            out.factors.push(FactorRow {
                phase: target.phase,
                target: target.name.clone(),
                baseline: base.name.clone(),
                seeds: seeds.len(),
                target_win_rate: goal,
                factor: data_factor(&base.demos, &isotonic(&mean_curve(&b_rows)), goal),
                interval: factor_interval(&base.demos, &b_rows, &goals),
            });
        }
    }
    let spanning = || curves.iter().filter(|c| c.demos.len() >= MIN_COUNTS);
    for c in spanning() {
        let areas: Vec<f64> = c.win.iter().map(|r| log_area(&c.demos, r)).collect();
        let origin = preset(c).map(|p| p.origin);
        let against = spanning()
            .find(|t| {
                t.label != c.label
                    && preset(t).is_some_and(|p| {
                        p.has_lambda() && (p.reads_llm_masks() == (origin == Some(MaskOrigin::Llm)))
                    })
                    && t.phase == c.phase
                    && t.instructions == c.instructions
                    && t.demos.first() == c.demos.first()
                    && t.demos.last() == c.demos.last()
            })
            .and_then(|t| {
                let d: Vec<f64> = common_seeds(t, c)
                    .iter()
                    .filter_map(|s| {
                        Some(
                            log_area(&t.demos, t.seed_row(*s)?)
                                - log_area(&c.demos, c.seed_row(*s)?),
                        )
                    })
                    .collect();
                let (m, iv) = match t_interval(&d, COVERAGE) {
                    Some(x) => x,
                    None if d.len() == 1 => (d[0], (f64::NEG_INFINITY, f64::INFINITY)),
                    None => return None,
                };
                Some((t.name.clone(), m, iv))
            });
        let (area, interval) =
            t_interval(&areas, COVERAGE).unwrap_or((areas[0], (f64::NEG_INFINITY, f64::INFINITY)));
        out.areas.push(AreaRow {
            phase: c.phase,
            name: c.name.clone(),
            demos: (c.demos[0], c.demos[c.demos.len() - 1]),
            seeds: areas.len(),
            area,
            interval,
            against,
        });
    }
    out
}

/// The sample-efficiency section of `summary.md` (empty without a curve of 3 or more counts).
pub fn markdown(e: &SampleEfficiency) -> String {
    use std::fmt::Write as _;
    let mut md = String::new();
    if e.factors.is_empty() && e.areas.is_empty() {
        return md;
    }
    let _ = writeln!(md, "## Sample efficiency\n");
    if !e.factors.is_empty() {
        let _ = writeln!(
            md,
            "Data factor of a method: the demonstrations per preference at which its win rate \
             (all preferences of the phase; linear in log demonstrations between measured \
             counts) reaches Masked IRL's win rate at {TARGET_DEMOS} demonstrations, divided by \
             {TARGET_DEMOS} (the paper, train: LC-RL 4.7x, Explicit Mask 1.33x), read from its \
             seed-mean curve made non-decreasing. \"> x\": not reached at the largest count \
             measured; \"<= x\": reached already at the smallest. Interval ({:.0}%): the counts \
             at which a paired t test over seeds does not separate the method's win rate from \
             Masked IRL's at {TARGET_DEMOS}; an end at the smallest or largest count measured is \
             censored there.\n",
            100.0 * COVERAGE
        );
        let _ = writeln!(
            md,
            "| phase | method | against | its win rate at {TARGET_DEMOS} | data factor | {:.0}% interval | seeds |\n|---|---|---|---|---|---|---|",
            100.0 * COVERAGE
        );
        for r in &e.factors {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {:.3} | {} | [{}, {}] | {} |",
                phase_description(r.phase),
                r.baseline,
                r.target,
                r.target_win_rate,
                r.factor,
                r.interval.0,
                r.interval.1,
                r.seeds
            );
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(
        md,
        "Area: the area under the win rate against log10 demonstrations (trapezoids between \
         measured counts) divided by the log10 range, i.e. the mean win rate over log \
         demonstrations; the difference is Masked IRL (same mask source) minus the method, \
         paired over seeds, where both curves span the same range (LC-RL against the oracle one). \
         Intervals: t over the per-seed areas and their paired differences.\n"
    );
    let _ = writeln!(
        md,
        "| phase | method | demos | area | {c:.0}% interval | Masked IRL minus it | {c:.0}% interval | seeds |\n|---|---|---|---|---|---|---|---|",
        c = 100.0 * COVERAGE
    );
    for a in &e.areas {
        let (diff, diff_ci) = match &a.against {
            Some((_, d, (lo, hi))) => (format!("{d:+.3}"), format!("[{lo:+.3}, {hi:+.3}]")),
            None => ("-".into(), "-".into()),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {}-{} | {:.3} | [{:.3}, {:.3}] | {diff} | {diff_ci} | {} |",
            phase_description(a.phase),
            a.name,
            a.demos.0,
            a.demos.1,
            a.area,
            a.interval.0,
            a.interval.1,
            a.seeds
        );
    }
    let _ = writeln!(md);
    md
}

/// A data factor interval's ends as numbers. Censored ends stay censored: "<= x" as a lower end
/// is 0 and "> x" as an upper end unbounded; "> x" as a lower end is x and "<= x" as an upper
/// end x (so "[> 10x, > 10x]" is [10, inf), never everything).
pub fn factor_bounds((lo, hi): (DataFactor, DataFactor)) -> (f64, f64) {
    let lo = match lo {
        DataFactor::AtMost(_) => 0.0,
        DataFactor::Reached(x) | DataFactor::MoreThan(x) => x,
    };
    let hi = match hi {
        DataFactor::MoreThan(_) => f64::INFINITY,
        DataFactor::Reached(x) | DataFactor::AtMost(x) => x,
    };
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_factor_interpolates_in_log_demonstrations() {
        let demos = [1, 5, 10, 50];
        // 0.6 at 5, 0.7 at 10: 0.65 is reached at sqrt(50) demonstrations.
        let f = data_factor(&demos, &[0.5, 0.6, 0.7, 0.8], 0.65);
        let DataFactor::Reached(x) = f else {
            panic!("{f:?}")
        };
        assert!((x - 50f64.sqrt() / 5.0).abs() < 1e-12, "{x}");
        assert_eq!(
            data_factor(&demos, &[0.5, 0.6, 0.7, 0.8], 0.6),
            DataFactor::Reached(1.0)
        );
        assert_eq!(
            data_factor(&demos, &[0.5, 0.6, 0.7, 0.8], 0.9),
            DataFactor::MoreThan(10.0)
        );
        assert_eq!(
            data_factor(&demos, &[0.7, 0.6, 0.7, 0.8], 0.65),
            DataFactor::AtMost(0.2)
        );
        assert_eq!(DataFactor::MoreThan(10.0).to_string(), "> 10.00x");
    }

    #[test]
    fn the_area_is_a_mean_win_rate_over_log_demonstrations() {
        assert!((log_area(&[1, 10, 100], &[0.6, 0.6, 0.6]) - 0.6).abs() < 1e-12);
        // Linear in log10: 0.5 at 1, 0.7 at 100 -> mean 0.6; the middle point's spacing counts.
        assert!((log_area(&[1, 10, 100], &[0.5, 0.6, 0.7]) - 0.6).abs() < 1e-12);
        assert!((log_area(&[1, 10, 100], &[0.5, 0.7, 0.7]) - 0.65).abs() < 1e-12);
    }

    #[test]
    fn a_falling_curve_is_pooled_before_it_is_inverted() {
        assert_eq!(
            isotonic(&[0.25, 0.75, 0.5, 1.0]),
            vec![0.25, 0.625, 0.625, 1.0]
        );
        assert_eq!(isotonic(&[0.75, 0.5, 0.25]), vec![0.5, 0.5, 0.5]);
        assert_eq!(isotonic(&[0.5, 0.625]), vec![0.5, 0.625]);
        // A near-tie: 0.7432 at 10 and 0.7429 at 20 against a target of 0.7431. The raw curve
        // first reaches it just below 10 (1.997x); pooled, 10 and 20 read 0.74305, below the
        // target, and the crossing lies between 20 and 50: 20 * 2.5^(0.00005 / 0.01695) =
        // 20.054 demonstrations, 4.011x.
        let demos = [5, 10, 20, 50];
        let raw = [0.70, 0.7432, 0.7429, 0.76];
        let DataFactor::Reached(x) = data_factor(&demos, &raw, 0.7431) else {
            panic!()
        };
        assert!((x - 1.9968).abs() < 1e-3, "{x}");
        let DataFactor::Reached(x) = data_factor(&demos, &isotonic(&raw), 0.7431) else {
            panic!()
        };
        assert!((x - 4.0108).abs() < 1e-3, "{x}");
    }

    /// Whether the interval `(lo, hi)` holds the factor `truth`.
    fn holds((lo, hi): (DataFactor, DataFactor), truth: f64) -> bool {
        let lo_ok = match lo {
            DataFactor::Reached(x) => x <= truth,
            DataFactor::AtMost(x) => {
                truth <= x || matches!(hi, DataFactor::Reached(_) | DataFactor::MoreThan(_))
            }
            DataFactor::MoreThan(x) => truth > x,
        };
        let hi_ok = match hi {
            DataFactor::Reached(x) => x >= truth,
            DataFactor::MoreThan(x) => {
                truth > x || matches!(lo, DataFactor::Reached(_) | DataFactor::AtMost(_))
            }
            DataFactor::AtMost(x) => truth <= x,
        };
        lo_ok && hi_ok
    }

    /// The rule before issue #38 (a wrong rule here): the counts x at which a paired two-sided
    /// t test does not separate the log-interpolated baseline from the goal, on a fine grid.
    fn interpolated_interval(demos: &[usize], base: &[&[f64]], goal: &[f64]) -> (f64, f64) {
        let q = t_quantile(0.5 + COVERAGE / 2.0, (goal.len() - 1) as f64);
        let (first, last) = ((demos[0] as f64).ln(), (demos[demos.len() - 1] as f64).ln());
        let at = |win: &[f64], x: f64| {
            let k = demos
                .windows(2)
                .position(|w| x <= (w[1] as f64).ln())
                .unwrap_or(demos.len() - 2);
            let (l0, l1) = ((demos[k] as f64).ln(), (demos[k + 1] as f64).ln());
            let t = ((x - l0) / (l1 - l0)).clamp(0.0, 1.0);
            win[k] + t * (win[k + 1] - win[k])
        };
        let kept: Vec<f64> = (0..=600)
            .map(|i| first + (last - first) * i as f64 / 600.0)
            .filter(|&x| {
                let d: Vec<f64> = base.iter().zip(goal).map(|(b, g)| at(b, x) - g).collect();
                mean(&d).abs() <= q * std_err(&d)
            })
            .map(|x| x.exp() / TARGET_DEMOS as f64)
            .collect();
        match (kept.first(), kept.last()) {
            (Some(a), Some(b)) => (*a, *b),
            _ => (f64::NAN, f64::NAN),
        }
    }

    #[test]
    fn the_factor_interval_covers_on_curved_learning_curves() {
        use rand::SeedableRng;
        use rand_chacha::ChaCha8Rng;
        use rand_distr::{Distribution, StandardNormal};
        // Baselines rising in demonstrations, linear in log demonstrations or saturating
        // (a power law like rq1-protocol's LC-RL, 0.66 to 0.72 from 5 to 50; an exponential
        // approach, 0.59 to 0.75), on the protocol's grid (5, 10, 20, 50) and the 300-epoch
        // grid (1 to 50), per-seed SD 0.02, 0.01 and 0.005 (rq1-demos' and rq1-protocol's
        // spreads), correlation 0.5 between a seed's counts, a target 1.4 to 7.4 times away.
        // Required: at least 88% of 4,000 simulated experiments at 3 and at 5 seeds for every
        // shape, and the point estimate inside its interval; the interpolated rule before it
        // must fail on the exponential approach at SD 0.005.
        let grids: [&[usize]; 2] = [&[5, 10, 20, 50], &[1, 3, 5, 10, 20, 50]];
        type Shape = (&'static str, fn(f64) -> f64);
        let shapes: [Shape; 3] = [
            ("log-linear", |d| 0.60 + 0.05 * (d / 5.0).ln()),
            ("power law", |d| 0.74 - 0.2 * d.powf(-0.6)),
            ("exponential", |d| 0.75 - 0.3 * (-d / 8.0).exp()),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(38);
        let mut worst_interpolated: f64 = 1.0;
        for demos in grids {
            for (shape, curve) in shapes {
                for crossing in [7.0, 14.0, 37.0] {
                    for sd in [0.02, 0.01, 0.005] {
                        for n in [3, 5] {
                            let (mut covered, mut interpolated, mut inside) = (0, 0, 0);
                            let reps = 4000;
                            for _ in 0..reps {
                                let mut z = || -> f64 { StandardNormal.sample(&mut rng) };
                                let mut base: Vec<Vec<f64>> = Vec::new();
                                let mut goal: Vec<f64> = Vec::new();
                                for _ in 0..n {
                                    let common = z();
                                    base.push(
                                        demos
                                            .iter()
                                            .map(|d| {
                                                curve(*d as f64)
                                                    + sd * (0.5f64.sqrt() * common
                                                        + 0.5f64.sqrt() * z())
                                            })
                                            .collect(),
                                    );
                                    goal.push(curve(crossing) + sd * z());
                                }
                                let rows: Vec<&[f64]> = base.iter().map(|r| r.as_slice()).collect();
                                let truth = crossing / TARGET_DEMOS as f64;
                                let iv = factor_interval(demos, &rows, &goal);
                                covered += usize::from(holds(iv, truth));
                                let estimate =
                                    data_factor(demos, &isotonic(&mean_curve(&rows)), mean(&goal));
                                let (lo, hi) = factor_bounds(iv);
                                let e = match estimate {
                                    DataFactor::Reached(x) => x,
                                    // A censored estimate lies at its interval's censored end.
                                    DataFactor::AtMost(_) => lo,
                                    DataFactor::MoreThan(_) => hi.min(f64::MAX),
                                };
                                inside += usize::from(lo <= e && e <= hi);
                                if shape == "exponential" && sd == 0.005 {
                                    let (a, b) = interpolated_interval(demos, &rows, &goal);
                                    interpolated += usize::from(a <= truth && truth <= b);
                                }
                            }
                            let c = covered as f64 / reps as f64;
                            let i = interpolated as f64 / reps as f64;
                            if shape == "exponential" && sd == 0.005 {
                                worst_interpolated = worst_interpolated.min(i);
                                println!(
                                    "{shape}, grid {demos:?}, crossing at {crossing}, SD {sd}, {n} seeds: the interpolated rule covers {:.1}%",
                                    100.0 * i
                                );
                            }
                            let what = format!(
                                "{shape}, grid {demos:?}, crossing at {crossing}, SD {sd}, {n} seeds"
                            );
                            assert!(c >= 0.88, "{what}: covers {c}");
                            assert_eq!(inside, reps, "{what}: estimate outside its interval");
                            if c < 0.92 {
                                println!("{what}: covers {:.1}%", 100.0 * c);
                            }
                        }
                    }
                }
            }
        }
        println!(
            "the interpolated rule's worst coverage: {:.1}%",
            100.0 * worst_interpolated
        );
        assert!(
            worst_interpolated < 0.88,
            "the interpolated rule passes: {worst_interpolated}"
        );
    }

    #[test]
    fn the_factor_interval_ends_match_hand_values() {
        // Three seeds on the protocol's grid; per count the differences from the goals and their
        // one-sided 95% t test (t(0.95, 2) = 2.919986):
        //   5:  -0.05, -0.06, -0.04 (mean -0.05, SE 0.005774, t -8.66): below;
        //   10: -0.02, -0.03, -0.02 (mean -0.02333, SE 0.003333, t -7.0): below;
        //   20: +0.01, -0.01, +0.02 (mean +0.00667, SE 0.008819, t 0.76): neither;
        //   50: +0.03, +0.02, +0.04 (mean +0.03, SE 0.005774, t 5.20): above.
        // So the crossing lies beyond 10 and before 50: [2x, 10x] (never rounded inward).
        let demos = [5, 10, 20, 50];
        let goal = [0.70, 0.71, 0.72];
        let diffs = [
            [-0.05, -0.02, 0.01, 0.03],
            [-0.06, -0.03, -0.01, 0.02],
            [-0.04, -0.02, 0.02, 0.04],
        ];
        let base: Vec<Vec<f64>> = diffs
            .iter()
            .zip(goal)
            .map(|(d, g)| d.iter().map(|x| g + x).collect())
            .collect();
        let rows: Vec<&[f64]> = base.iter().map(|r| r.as_slice()).collect();
        assert_eq!(
            factor_interval(&demos, &rows, &goal),
            (DataFactor::Reached(2.0), DataFactor::Reached(10.0))
        );
        // The 20-count difference made significant (+0.01, +0.012, +0.011): the upper end moves
        // to 20 (4x).
        let mut tight = base.clone();
        for (row, d) in tight.iter_mut().zip([0.01, 0.012, 0.011]) {
            row[2] = row[2] - (row[2] - 0.0) + d;
        }
        for (row, g) in tight.iter_mut().zip(goal) {
            row[2] += g;
        }
        let rows: Vec<&[f64]> = tight.iter().map(|r| r.as_slice()).collect();
        assert_eq!(
            factor_interval(&demos, &rows, &goal),
            (DataFactor::Reached(2.0), DataFactor::Reached(4.0))
        );
    }

    #[test]
    fn the_factor_interval_is_censored_where_the_curve_runs_out() {
        let demos = [1, 5, 10];
        // Far below the goal at every count, tightly: more than 2x, both ends.
        let base: Vec<&[f64]> = vec![&[0.5, 0.55, 0.6], &[0.51, 0.56, 0.61], &[0.5, 0.56, 0.6]];
        let goal = [0.8, 0.81, 0.8];
        assert_eq!(
            factor_interval(&demos, &base, &goal),
            (DataFactor::MoreThan(2.0), DataFactor::MoreThan(2.0))
        );
        // Level with the goal at 10 but never above: the lower end is a count, the upper end
        // censored (the crossing may lie beyond 10), never "everything".
        let goal = [0.58, 0.63, 0.59];
        let (lo, hi) = factor_interval(&demos, &base, &goal);
        // 5 is shown below (t -3.2 against 2.92), 10 is not: the crossing lies beyond 5.
        assert_eq!(lo, DataFactor::Reached(1.0));
        assert_eq!(hi, DataFactor::MoreThan(2.0));
        // Above at every count: at most 0.2x, both ends.
        let goal = [0.3, 0.31, 0.3];
        assert_eq!(
            factor_interval(&demos, &base, &goal),
            (DataFactor::AtMost(0.2), DataFactor::AtMost(0.2))
        );
    }

    fn curve(method: &str, phase: EvalPhase, demos: &[usize], win: Vec<Vec<f64>>) -> DemoCurve {
        DemoCurve {
            label: method.into(),
            name: method.into(),
            method: MethodId::parse(method).unwrap(),
            instructions: "clear".into(),
            phase,
            demos: demos.to_vec(),
            seeds: (0..win.len() as u64).collect(),
            win,
        }
    }

    #[test]
    fn factors_are_paired_over_seeds_and_bounded_when_never_reached() {
        let demos = [1, 5, 10];
        let masked = curve(
            "masked-oracle",
            EvalPhase::Pretrain,
            &demos,
            vec![
                vec![0.6, 0.70, 0.72],
                vec![0.6, 0.74, 0.75],
                vec![0.6, 0.72, 0.73],
            ],
        );
        // Reaches 0.72 only at 10 in two seeds; never in the third.
        let lcrl = curve(
            "lcrl",
            EvalPhase::Pretrain,
            &demos,
            vec![
                vec![0.5, 0.6, 0.75],
                vec![0.5, 0.6, 0.7],
                vec![0.5, 0.6, 0.73],
            ],
        );
        let e = sample_efficiency(&[masked, lcrl]);
        let row = e
            .factors
            .iter()
            .find(|r| r.baseline == "lcrl")
            .expect("lcrl against masked");
        assert_eq!(row.seeds, 3);
        assert!((row.target_win_rate - 0.72).abs() < 1e-12);
        // Mean LC-RL curve: 0.5, 0.6, 0.7267: 0.72 reached between 5 and 10.
        assert!(matches!(row.factor, DataFactor::Reached(x) if x > 1.0 && x < 2.0));
        // At 10 LC-RL (0.75, 0.70, 0.73) is not separated from the goals (0.72, 0.75, 0.73), so
        // the crossing may lie beyond 10: the upper end is censored.
        assert!(matches!(row.interval.1, DataFactor::MoreThan(x) if x == 2.0));
        // At 5 it is (0.6 against 0.70, 0.74, 0.72): shown below, so the crossing lies beyond 5.
        assert_eq!(row.interval.0, DataFactor::Reached(1.0));
        let area = e.areas.iter().find(|a| a.name == "lcrl").expect("an area");
        let (t, d, (lo, hi)) = area.against.clone().expect("against masked");
        assert_eq!(t, "masked-oracle");
        assert!(d > 0.0 && lo <= d && d <= hi, "{d} in [{lo}, {hi}]");
    }

    #[test]
    fn a_target_needs_only_its_count_of_5_and_a_baseline_three_counts() {
        // Masked IRL at 5 and 10 only (the protocol grid); LC-RL at 5, 10, 20; Explicit Mask at
        // 5 and 10: no factor from a two-count baseline, no area of a two-count curve.
        let masked = curve(
            "masked-oracle",
            EvalPhase::Pretrain,
            &[5, 10],
            vec![vec![0.7, 0.75]],
        );
        let lcrl = curve(
            "lcrl",
            EvalPhase::Pretrain,
            &[5, 10, 20],
            vec![vec![0.6, 0.65, 0.72]],
        );
        let explicit = curve(
            "explicit-oracle",
            EvalPhase::Pretrain,
            &[5, 10],
            vec![vec![0.6, 0.7]],
        );
        let e = sample_efficiency(&[masked, lcrl, explicit]);
        assert_eq!(e.factors.len(), 1, "{:?}", e.factors);
        let f = &e.factors[0];
        assert_eq!(
            (f.baseline.as_str(), f.target.as_str()),
            ("lcrl", "masked-oracle")
        );
        // 0.70 lies between 0.65 at 10 and 0.72 at 20: 10 * 2^(5/7) demonstrations.
        let DataFactor::Reached(x) = f.factor else {
            panic!("{:?}", f.factor)
        };
        assert!((x - 2.0 * 2f64.powf(5.0 / 7.0)).abs() < 1e-12, "{x}");
        assert_eq!(e.areas.len(), 1);
        assert_eq!(e.areas[0].name, "lcrl");
        assert_eq!(e.areas[0].against, None);
    }
}
