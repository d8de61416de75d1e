//! The rules of the claims table: paired orderings with their t interval, relative changes
//! with Fieller's, families judged with Holm within the family (and their Holm-step
//! intervals), the "up to" row with its simultaneous interval, and the text each writes.

use super::power;
use super::sources::PROTOCOL;
use super::verdict::{Claim, FAMILY_ALPHA, RELATIVE_PRECISION, Verdict, judge, missing};
use crate::analysis::stats::COVERAGE;
use crate::analysis::stats::{fieller_ratio, holm, mean, p_above, std_err, t_interval, t_quantile};

/// The paired ordering "a above b": mean difference, its 90% t interval, seeds, verdict.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ordering {
    /// Mean over seeds of a - b.
    pub diff: f64,
    /// The 90% two-sided t interval of the mean difference.
    pub interval: (f64, f64),
    /// Matched seeds.
    pub seeds: usize,
    /// Confirmed when the interval lies above 0, contradicted when below, otherwise
    /// inconclusive.
    pub verdict: Verdict,
}

/// The paired one-sided t test at 0.05 of "a above b" (`None` for fewer than 2 matched pairs).
pub fn ordering(a: &[f64], b: &[f64]) -> Option<Ordering> {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len();
    if n < 2 {
        return None;
    }
    let m = mean(&d);
    let half = t_quantile(0.5 + COVERAGE / 2.0, (n - 1) as f64) * std_err(&d);
    let (lo, hi) = (m - half, m + half);
    let verdict = if lo > 0.0 {
        Verdict::Confirmed
    } else if hi < 0.0 {
        Verdict::Contradicted
    } else {
        Verdict::Inconclusive
    };
    Some(Ordering {
        diff: m,
        interval: (lo, hi),
        seeds: n,
        verdict,
    })
}

/// A relative change and its interval (`None`: unbounded).
pub type RelativeChange = (f64, Option<(f64, f64)>);

/// mean(a) / mean(b) - 1 over paired seeds, with Fieller's 90% interval of the ratio (shifted by
/// -1; its coverage at 3 and 5 seeds is simulated in `stats`). `None` for fewer than 2 matched
/// pairs; the interval is `None` (unbounded) when mean(b) is not separated from 0.
pub fn relative_change(a: &[f64], b: &[f64]) -> Option<RelativeChange> {
    let (r, iv) = fieller_ratio(a, b, COVERAGE)?;
    Some((r - 1.0, iv.map(|(lo, hi)| (lo - 1.0, hi - 1.0))))
}

/// A relative change's value, its interval's verdict against `paper` (`None`: no verdict) and
/// text: "+x% [lo, hi], n seeds" (an unbounded interval decides nothing).
pub(super) fn relative_value(
    change: RelativeChange,
    seeds: usize,
    paper: f64,
    extra: &str,
) -> (String, Verdict) {
    match change {
        (r, Some(iv)) => {
            let (v, side) = judge(iv, paper, RELATIVE_PRECISION);
            (
                format!(
                    "{} [{}, {}], {seeds} seeds{extra}{side}",
                    percent(r),
                    percent(iv.0),
                    percent(iv.1)
                ),
                v,
            )
        }
        (r, None) => (
            format!(
                "{}, {seeds} seeds{extra}; interval unbounded (the baseline is not separated \
                 from 0)",
                percent(r)
            ),
            Verdict::NotMeasured,
        ),
    }
}

/// The seeds an imprecise "up to" row needs: every cell drawn with its observed pairs' means,
/// SDs and correlation, judged by [`up_to`].
pub(super) fn up_to_seeds_needed(cells: &[FamilyCell], paper: f64) -> String {
    let models: Vec<(String, power::PairModel)> = cells
        .iter()
        .filter_map(|(c, p)| {
            p.as_ref()
                .map(|(a, b)| (c.clone(), power::PairModel::of(a, b)))
        })
        .collect();
    let n = power::smallest(row_seed("up to"), |n, rng| {
        let sim: Vec<FamilyCell> = models
            .iter()
            .map(|(c, m)| (c.clone(), Some(m.draw(n, rng))))
            .collect();
        up_to_at(&sim, paper, bonferroni(sim.len())).verdict != Verdict::Imprecise
    });
    power::text(n)
}

/// A relative change's value, with the seeds it needs for a decisive verdict when it is
/// imprecise ([`power::relative_seeds`]).
pub(super) fn with_seeds_needed(
    (value, verdict): (String, Verdict),
    a: &[f64],
    b: &[f64],
    paper: f64,
) -> (String, Verdict) {
    if verdict != Verdict::Imprecise {
        return (value, verdict);
    }
    let n = power::relative_seeds(a, b, paper, RELATIVE_PRECISION, row_seed(&value));
    (format!("{value}{}", power::text(n)), verdict)
}

pub(super) fn signed(x: f64) -> String {
    format!("{x:+.3}")
}

pub(super) fn percent(x: f64) -> String {
    format!("{:+.1}%", 100.0 * x)
}

pub(super) fn ordering_text(o: &Ordering) -> String {
    ordering_text_with(o, signed)
}

/// "d [lo, hi], n seeds"; when the seeds do not separate the two, the equivalence bound too:
/// the largest difference either way that the interval rules out.
pub(super) fn ordering_text_with(o: &Ordering, number: fn(f64) -> String) -> String {
    let bound = if o.verdict == Verdict::Inconclusive {
        let b = o.interval.0.abs().max(o.interval.1.abs());
        format!("; rules out a difference beyond ±{}", &number(b)[1..])
    } else {
        String::new()
    };
    format!(
        "{} [{}, {}], {} seeds{bound}",
        number(o.diff),
        number(o.interval.0),
        number(o.interval.1),
        o.seeds
    )
}

/// Reward variances are small (1e-3 and below): three significant digits.
pub(super) fn scientific(x: f64) -> String {
    format!("{x:+.2e}")
}

/// An ordering's value and verdict, or what is missing when the pairs are too few.
pub(super) fn ordering_value(a: &[f64], b: &[f64], what: &str) -> (String, Verdict, Option<f64>) {
    match ordering(a, b) {
        Some(o) => {
            let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
            let neg: Vec<f64> = d.iter().map(|x| -x).collect();
            let (above, below) = (
                p_above(&d).expect("2 or more seeds"),
                p_above(&neg).expect("2 or more seeds"),
            );
            let needed = if o.verdict == Verdict::Inconclusive {
                power::text(power::ordering_seeds(&d, row_seed(what)))
            } else {
                String::new()
            };
            (
                format!("{}{needed}", ordering_text(&o)),
                o.verdict,
                decided_p(o.verdict, above, below),
            )
        }
        None => {
            let (v, verdict) = missing(what);
            (v, verdict, None)
        }
    }
}

/// The two-sided p-value of a decided ordering-type verdict from its one-sided p-values "above"
/// and "below" (adjusted or not): twice the one of the decided direction, and for an undecided
/// one twice the smaller (capped at 1).
pub fn decided_p(verdict: Verdict, above: f64, below: f64) -> Option<f64> {
    let p = match verdict {
        Verdict::Confirmed => above,
        Verdict::Contradicted => below,
        Verdict::Inconclusive => above.min(below),
        _ => return None,
    };
    Some((2.0 * p).min(1.0))
}

/// The family row's one-sided p-values from its cells' adjusted ones: "above" holds only when
/// every cell's does (the largest), "below" when any cell's does (the smallest).
pub(super) fn family_p(above: &[f64], below: &[f64]) -> (f64, f64) {
    (
        above.iter().copied().fold(0.0, f64::max),
        below.iter().copied().fold(1.0, f64::min),
    )
}

/// A stable seed for a row's simulations: the FNV-1a hash of its claim.
pub fn row_seed(claim: &str) -> u64 {
    claim.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// A cell of a family claim: its claim and, when measured on 2 or more matched seeds, the paired
/// per-seed values (the method, its baseline).
pub(super) type FamilyCell = (String, Option<(Vec<f64>, Vec<f64>)>);

/// A claim the paper states of several cells at once ("for all methods", "at every density").
pub(super) struct Family {
    /// The paper's section.
    pub(super) section: &'static str,
    /// The paper's words, shown on every row.
    pub(super) paper: &'static str,
    /// The results directory its cells are read from.
    pub(super) source: &'static str,
    /// The family row's claim.
    pub(super) claim: &'static str,
}

/// Per cell of a family the one-sided p-values of "above 0" and "below 0" of its paired
/// differences (2 or more each), before any adjustment.
pub(super) fn one_sided_ps(diffs: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let p = |sign: f64| -> Vec<f64> {
        diffs
            .iter()
            .map(|d| {
                let d: Vec<f64> = d.iter().map(|x| sign * x).collect();
                p_above(&d).expect("2 or more seeds")
            })
            .collect()
    };
    (p(1.0), p(-1.0))
}

/// A family cell's verdict from its Holm-adjusted one-sided p-values.
pub(super) fn holm_verdict(above: f64, below: f64) -> Verdict {
    if above <= FAMILY_ALPHA {
        Verdict::Confirmed
    } else if below <= FAMILY_ALPHA {
        Verdict::Contradicted
    } else {
        Verdict::Inconclusive
    }
}

/// Per cell of a family, an interval at the level its Holm verdict used: the lower end one-sided
/// at FAMILY_ALPHA / r, where r is the number of hypotheses left at the cell's step of the
/// "above" family (the step where Holm stopped, for every cell after it), the upper end likewise
/// from the "below" family. So a cell is confirmed exactly when its lower end is above 0 and
/// contradicted exactly when its upper end is below 0. `diffs` are the cells' paired
/// differences (2 or more each).
pub fn holm_step_intervals(diffs: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let m = diffs.len();
    // For one direction: per cell the hypotheses left at its (or the stopping) step.
    let (p_up, p_down) = one_sided_ps(diffs);
    let left_at_step = |p: &[f64]| -> Vec<usize> {
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|a, b| p[*a].total_cmp(&p[*b]));
        let stop = order
            .iter()
            .enumerate()
            .find(|(k, i)| p[**i] > FAMILY_ALPHA / (m - k) as f64)
            .map_or(m, |(k, _)| k);
        let mut left = vec![0; m];
        for (k, i) in order.iter().enumerate() {
            left[*i] = m - k.min(stop);
        }
        left
    };
    let (up, down) = (left_at_step(&p_up), left_at_step(&p_down));
    diffs
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let df = (d.len() - 1) as f64;
            let (mu, se) = (mean(d), std_err(d));
            let q = |r: usize| t_quantile(1.0 - FAMILY_ALPHA / r as f64, df);
            (mu - q(up[i]) * se, mu + q(down[i]) * se)
        })
        .collect()
}

/// One cell of a family judged by the "which cells" rule of the claims table: Holm within the
/// family, one-sided at 0.05 each way, its interval at its Holm step
/// ([`holm_step_intervals`]), and, when undecided, the seeds that would decide it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HolmCell {
    /// The paired ordering with its Holm-step interval and Holm verdict.
    pub ordering: Ordering,
    /// Holm-adjusted one-sided p of "above 0".
    pub above: f64,
    /// Holm-adjusted one-sided p of "below 0".
    pub below: f64,
    /// When inconclusive: the seeds at which the observed effects would decide it with a
    /// [`power::POWER`] chance, simulated (`None` within [`power::MAX_SEEDS`] seeds: not
    /// found); absent when decided.
    pub seeds_needed: Option<Option<usize>>,
}

/// Every cell of a family (paired differences, 2 or more each) judged as the claims table's
/// family rows judge theirs, the family being all of `diffs`; `seed` fixes the simulations.
pub fn holm_cells(diffs: &[Vec<f64>], seed: u64) -> Vec<HolmCell> {
    let (raw_above, raw_below) = one_sided_ps(diffs);
    let (above, below) = (holm(&raw_above), holm(&raw_below));
    let steps = holm_step_intervals(diffs);
    let (needed, _) = power::family_seeds(diffs, 0.0, seed);
    diffs
        .iter()
        .enumerate()
        .map(|(k, d)| {
            let zeros = vec![0.0; d.len()];
            let verdict = holm_verdict(above[k], below[k]);
            HolmCell {
                ordering: Ordering {
                    interval: steps[k],
                    verdict,
                    ..ordering(d, &zeros).expect("2 or more seeds")
                },
                above: above[k],
                below: below[k],
                seeds_needed: (verdict == Verdict::Inconclusive).then_some(needed[k]),
            }
        })
        .collect()
}

/// A family claim judged as the paper states it: each cell is a paired ordering whose verdict
/// is Holm-adjusted within the family (one-sided at 0.05 each way: confirmed when "above"
/// survives, contradicted when "below" does), then one family row, confirmed when every cell
/// is and contradicted when one is. No cell is judged until every cell is measured.
///
/// Long: the Holm step-down over both directions and the rows it writes (each cell's, then the
/// family's) read in one pass; splitting them would hand the adjusted p-values between two.
pub(super) fn family_claims(cells: &[FamilyCell], family: Family) -> Vec<Claim> {
    let mut out = Vec::new();
    let measured = cells.iter().all(|(_, p)| p.is_some());
    let diffs: Vec<Vec<f64>> = cells
        .iter()
        .map(|(_, p)| {
            p.as_ref()
                .map(|(a, b)| a.iter().zip(b).map(|(x, y)| x - y).collect())
                .unwrap_or_default()
        })
        .collect();
    // One-sided p-values per cell, raw (the table-wide line's) and Holm-adjusted (the verdict's).
    let (raw_above, raw_below) = if measured {
        one_sided_ps(&diffs)
    } else {
        (Vec::new(), Vec::new())
    };
    let (above, below) = (holm(&raw_above), holm(&raw_below));
    let steps = if measured {
        holm_step_intervals(&diffs)
    } else {
        Vec::new()
    };
    let (cell_seeds, row_seeds) = if measured {
        power::family_seeds(&diffs, 0.0, row_seed(family.claim))
    } else {
        (Vec::new(), None)
    };
    let m = cells.len();
    let mut verdicts = Vec::new();
    for (k, (claim, pair)) in cells.iter().enumerate() {
        let (value, verdict) = match pair {
            None => missing(&format!("{}: this cell on 2 matched seeds", family.source)),
            Some(_) if !measured => (
                "not judged until every cell of the family is measured".into(),
                Verdict::NotMeasured,
            ),
            Some((a, b)) => {
                let (lo, hi) = steps[k];
                let o = Ordering {
                    interval: (lo, hi),
                    ..ordering(a, b).expect("2 or more seeds")
                };
                let verdict = holm_verdict(above[k], below[k]);
                let o = Ordering { verdict, ..o };
                let needed = if verdict == Verdict::Inconclusive {
                    power::text(cell_seeds[k])
                } else {
                    String::new()
                };
                (
                    format!(
                        "{} (interval at its Holm step, one-sided {FAMILY_ALPHA} / hypotheses left, each end); Holm-adjusted one-sided p {:.3} above, {:.3} below (family of {m}){needed}",
                        ordering_text(&o),
                        above[k],
                        below[k]
                    ),
                    verdict,
                )
            }
        };
        verdicts.push(verdict);
        let p_value = if measured && pair.is_some() {
            decided_p(verdict, raw_above[k], raw_below[k])
        } else {
            None
        };
        out.push(Claim {
            section: family.section,
            claim: claim.clone(),
            paper: family.paper.into(),
            value,
            verdict,
            source: family.source.into(),
            p_value,
        });
    }
    let count = |v: Verdict| verdicts.iter().filter(|x| **x == v).count();
    let (value, verdict) = if !measured {
        missing(&format!(
            "{}: {} of the {m} cells",
            family.source,
            cells.iter().filter(|(_, p)| p.is_none()).count()
        ))
    } else {
        let verdict = if count(Verdict::Contradicted) > 0 {
            Verdict::Contradicted
        } else if count(Verdict::Confirmed) == m {
            Verdict::Confirmed
        } else {
            Verdict::Inconclusive
        };
        let needed = if verdict == Verdict::Inconclusive {
            power::text(row_seeds)
        } else {
            String::new()
        };
        (
            format!(
                "{} of {m} cells confirmed, {} contradicted, {} inconclusive (Holm within the family, one-sided {FAMILY_ALPHA} each way){needed}",
                count(Verdict::Confirmed),
                count(Verdict::Contradicted),
                count(Verdict::Inconclusive)
            ),
            verdict,
        )
    };
    let p_value = measured
        .then(|| {
            let (a, b) = family_p(&above, &below);
            decided_p(verdict, a, b)
        })
        .flatten();
    out.push(Claim {
        section: family.section,
        claim: family.claim.into(),
        paper: family.paper.into(),
        value,
        verdict,
        source: family.source.into(),
        p_value,
    });
    out
}

/// "Outperforms ... by up to 15%": the largest of the cells' relative changes (Masked IRL over
/// LC-RL), with an interval for the largest true change that selection does not bias: every
/// cell's Fieller interval at the simultaneous level 1 - 0.10 / cells (Bonferroni), so that all
/// cover together with at least 90%; the maximum then lies between the largest lower end and
/// the largest upper end. "%" read both ways: relative (judged) and in win-rate points.
pub(super) fn up_to(cells: &[FamilyCell], paper: f64) -> Claim {
    let mut c = up_to_at(cells, paper, bonferroni(cells.len()));
    if c.verdict == Verdict::Imprecise {
        c.value.push_str(&up_to_seeds_needed(cells, paper));
    }
    c
}

/// The simultaneous level of `m` intervals that cover together with at least [`COVERAGE`].
pub(super) fn bonferroni(m: usize) -> f64 {
    1.0 - (1.0 - COVERAGE) / m as f64
}

/// [`up_to`] with every cell's interval at `level` (the rule is Bonferroni's level; tests show
/// a lower one failing).
pub(super) fn up_to_at(cells: &[FamilyCell], paper: f64, level: f64) -> Claim {
    let claim = "Largest win-rate advantage of Masked IRL over LC-RL among the Fig. 3 cells above"
        .to_string();
    let paper_text =
        "\"outperforms prior language-conditioned IRL methods by up to 15%\"".to_string();
    let m = cells.len();
    let measured: Vec<(&String, &Vec<f64>, &Vec<f64>)> = cells
        .iter()
        .filter_map(|(c, p)| p.as_ref().map(|(a, b)| (c, a, b)))
        .collect();
    let (value, verdict) = if measured.len() < m {
        missing(&format!(
            "{PROTOCOL}: {} of the {m} cells",
            m - measured.len()
        ))
    } else {
        let rel: Vec<(f64, Option<(f64, f64)>)> = measured
            .iter()
            .map(|(_, a, b)| fieller_ratio(a, b, level).expect("2 or more seeds"))
            .collect();
        let points: Vec<(f64, (f64, f64))> = measured
            .iter()
            .map(|(_, a, b)| {
                let d: Vec<f64> = a.iter().zip(b.iter()).map(|(x, y)| x - y).collect();
                t_interval(&d, level).expect("2 or more seeds")
            })
            .collect();
        let best = (0..m)
            .max_by(|i, j| rel[*i].0.total_cmp(&rel[*j].0))
            .expect("cells");
        let best_points = (0..m)
            .max_by(|i, j| points[*i].0.total_cmp(&points[*j].0))
            .expect("cells");
        let max_of = |f: &dyn Fn(usize) -> f64| (0..m).map(f).fold(f64::NEG_INFINITY, f64::max);
        let lo = max_of(&|i| rel[i].1.map_or(f64::NEG_INFINITY, |iv| iv.0));
        let hi = max_of(&|i| rel[i].1.map_or(f64::INFINITY, |iv| iv.1));
        let (p_lo, p_hi) = (max_of(&|i| points[i].1.0), max_of(&|i| points[i].1.1));
        let (lo, hi) = (lo - 1.0, hi - 1.0);
        let (v, side) = judge((lo, hi), paper, RELATIVE_PRECISION);
        (
            format!(
                "relative (judged): largest {} ({}; that cell's own simultaneous interval {}), interval for the largest true change [{}, {}]; \
                 in win-rate points: largest {:+.1} [{:+.1}, {:+.1}] ({}); \
                 {:.1}% simultaneous intervals over the {m} cells, {} seeds{side}",
                percent(rel[best].0 - 1.0),
                measured[best].0,
                rel[best]
                    .1
                    .map_or("unbounded".to_string(), |(a, b)| format!(
                        "[{}, {}]",
                        percent(a - 1.0),
                        percent(b - 1.0)
                    )),
                percent(lo),
                percent(hi),
                100.0 * points[best_points].0,
                100.0 * p_lo,
                100.0 * p_hi,
                measured[best_points].0,
                100.0 * level,
                measured[best].1.len(),
            ),
            v,
        )
    };
    Claim {
        section: "RQ1",
        claim,
        paper: paper_text,
        value,
        verdict,
        source: PROTOCOL.into(),
        p_value: None,
    }
}
