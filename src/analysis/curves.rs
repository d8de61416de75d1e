//! Learning curves of a results directory, read from the points each run file carries
//! (`RunResult::curves`, every `training.eval_every` epochs): the table
//! `tables/curves.{csv,parquet}` (a row per run x point), the seed-mean curves the figures
//! `figures/curves-demos<D>` draw ([`MeanCurve`]), and how far each pretraining curve still
//! moved after the epochs other grids stop at ([`Convergence`], a section of `summary.md`).

use crate::analysis::stats::{self, COVERAGE};
use crate::records::RunResult;
use crate::records::{DisplayNames, lambda_value, method_rank};
use anyhow::Result;
use mirl_learn::method::MethodId;
use mirl_learn::phase::TrainingPhase;
use polars::prelude::*;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Pretraining epochs that other committed grids stop at, compared with the end of a longer
/// curve (results/rq1-demos and rq1-cup: 300).
pub const EARLIER_STOPS: [usize; 1] = [300];

/// The stretch before a curve's end over which its last movement is measured (epochs).
pub const LAST_STRETCH: usize = 100;

/// One row per run x curve point: run, method, labels, seed, demonstrations, phase, epoch, the
/// preferences measured and their win rate, regret and cost spread. `None` when no run carries
/// a point.
pub fn curve_table(results: &[RunResult]) -> Result<Option<DataFrame>> {
    let mut run_id = Vec::new();
    let mut method = Vec::new();
    let mut label_col = Vec::new();
    let mut seed = Vec::new();
    let mut demos = Vec::new();
    let mut phase = Vec::new();
    let mut epoch = Vec::new();
    let mut preferences = Vec::new();
    let mut win_rate = Vec::new();
    let mut regret = Vec::new();
    let mut cost_spread = Vec::new();
    for r in results {
        let l = r.spec.label();
        for p in r.curves.iter().flatten() {
            run_id.push(r.id.clone());
            method.push(r.spec.method.to_string());
            label_col.push(l.clone());
            seed.push(r.spec.seed());
            // polars has no usize column.
            demos.push(r.spec.demos() as u64);
            phase.push(p.phase.name());
            epoch.push(p.epoch as u64);
            preferences.push(p.preferences.clone());
            win_rate.push(p.win_rate);
            regret.push(p.regret);
            cost_spread.push(p.cost_spread);
        }
    }
    if run_id.is_empty() {
        return Ok(None);
    }
    Ok(Some(df!(
        "run_id" => run_id,
        "method" => method,
        "label" => label_col,
        "seed" => seed,
        "demos" => demos,
        "phase" => phase,
        "epoch" => epoch,
        "preferences" => preferences,
        "win_rate" => win_rate,
        "regret" => regret,
        "cost_spread" => cost_spread,
    )?))
}

/// Which runs carry curves.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Coverage {
    /// Runs with at least one curve point.
    pub with_points: usize,
    /// Runs whose file records curves but holds none (`eval_every = 0`), by method.
    pub none_recorded: BTreeMap<MethodId, usize>,
    /// Run files written before curves were recorded, by method.
    pub predating: BTreeMap<MethodId, usize>,
}

/// How many runs of `results` carry curve points, and which do not, by method.
pub fn coverage(results: &[RunResult]) -> Coverage {
    let mut c = Coverage::default();
    for r in results {
        match &r.curves {
            Some(points) if !points.is_empty() => c.with_points += 1,
            Some(_) => *c.none_recorded.entry(r.spec.method).or_default() += 1,
            None => *c.predating.entry(r.spec.method).or_default() += 1,
        }
    }
    c
}

/// One epoch of a seed-mean curve.
#[derive(Clone, Debug, PartialEq)]
pub struct MeanPoint {
    /// 1-based epoch of the phase.
    pub epoch: usize,
    /// Mean win rate over the runs measured at this epoch.
    pub win_rate: f64,
    /// Its standard error over those runs (0 for one run).
    pub win_rate_se: f64,
    /// Mean regret.
    pub regret: f64,
    /// Runs (seeds) averaged.
    pub seeds: usize,
}

/// A method's learning curve at one demonstration count, in one phase on one preference set,
/// averaged over seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct MeanCurve {
    /// The runs' label (`masked-oracle (lambda 10)`).
    pub label: String,
    /// Method preset (colour and order).
    pub method: MethodId,
    /// The name figures show (`Masked IRL (Oracle)`).
    pub name: String,
    /// Demonstrations per preference.
    pub demos: usize,
    /// `pretrain` or `finetune`.
    pub phase: TrainingPhase,
    /// `train` or `test` preferences.
    pub preferences: String,
    /// The epochs measured, ascending.
    pub points: Vec<MeanPoint>,
}

/// Per curve (method rank, label, demonstrations, phase, preferences), each run's points by
/// epoch.
type PerRun =
    BTreeMap<(usize, String, usize, TrainingPhase, String), Vec<BTreeMap<usize, (f64, f64)>>>;

/// The points of the runs of `results` that carry any, grouped by curve, and per label its
/// method preset and the name tables and figures show.
fn per_run(results: &[RunResult]) -> (PerRun, BTreeMap<String, (MethodId, String)>) {
    let names = DisplayNames::new(
        results
            .iter()
            .map(|r| (r.spec.method.as_str(), r.spec.lambda().map(lambda_value))),
    );
    let mut out: PerRun = BTreeMap::new();
    let mut labels = BTreeMap::new();
    for r in results {
        let Some(points) = r.curves.as_ref().filter(|p| !p.is_empty()) else {
            continue;
        };
        let s = &r.spec;
        let l = s.label();
        labels.entry(l.clone()).or_insert_with(|| {
            let name = names.full(
                &s.method,
                s.lambda().map(lambda_value),
                s.mask_noise.map(|n| (n.false_positive, n.false_negative)),
                s.corrected_masks(),
                s.instructions().name(),
            );
            (s.method, name)
        });
        let mut mine: BTreeMap<(TrainingPhase, String), BTreeMap<usize, (f64, f64)>> =
            BTreeMap::new();
        for p in points {
            mine.entry((p.phase, p.preferences.clone()))
                .or_default()
                .insert(p.epoch, (p.win_rate, p.regret));
        }
        for ((phase, prefs), by_epoch) in mine {
            out.entry((method_rank(&s.method), l.clone(), s.demos(), phase, prefs))
                .or_default()
                .push(by_epoch);
        }
    }
    (out, labels)
}

/// The seed-mean curves of `results` (runs without points left out), in the paper's method
/// order, then by demonstrations, phase (pretraining first) and preferences.
pub fn mean_curves(results: &[RunResult]) -> Vec<MeanCurve> {
    let (groups, labels) = per_run(results);
    let mut out: Vec<MeanCurve> = groups
        .into_iter()
        .map(|((_, label, demos, phase, preferences), runs)| {
            let mut epochs: Vec<usize> = runs.iter().flat_map(|r| r.keys().copied()).collect();
            epochs.sort_unstable();
            epochs.dedup();
            let points = epochs
                .into_iter()
                .map(|epoch| {
                    let (win, regret): (Vec<f64>, Vec<f64>) =
                        runs.iter().filter_map(|r| r.get(&epoch).copied()).unzip();
                    MeanPoint {
                        epoch,
                        win_rate: stats::mean(&win),
                        win_rate_se: stats::std_err(&win),
                        regret: stats::mean(&regret),
                        seeds: win.len(),
                    }
                })
                .collect();
            let (method, name) = labels[&label].clone();
            MeanCurve {
                label,
                method,
                name,
                demos,
                phase,
                preferences,
                points,
            }
        })
        .collect();
    // Pretraining before fine-tuning within a method and count (the map sorts by name).
    out.sort_by_key(|c| {
        (
            method_rank(&c.method),
            c.label.clone(),
            c.demos,
            c.phase != TrainingPhase::Pretrain,
            c.preferences.clone(),
        )
    });
    out
}

/// A curve's value at an earlier epoch against its value at the end, paired over seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct Change {
    /// The earlier epoch.
    pub from: usize,
    /// Mean win rate there, over the paired seeds.
    pub at_from: f64,
    /// Mean of end minus earlier, over the paired seeds.
    pub mean: f64,
    /// Standard deviation of that difference over seeds.
    pub sd: f64,
    /// [`COVERAGE`] t interval of the mean difference (n - 1 degrees of freedom); `None` for
    /// fewer than two seeds.
    pub interval: Option<(f64, f64)>,
    /// Seeds measured at both epochs.
    pub seeds: usize,
}

/// How far a pretraining curve moved after [`EARLIER_STOPS`] and over its last
/// [`LAST_STRETCH`] epochs.
#[derive(Clone, Debug, PartialEq)]
pub struct Convergence {
    /// The runs' label.
    pub label: String,
    /// Method preset (order).
    pub method: MethodId,
    /// The name tables show.
    pub name: String,
    /// Demonstrations per preference.
    pub demos: usize,
    /// `train` or `test` preferences.
    pub preferences: String,
    /// The curves' last epoch (every seed measured there).
    pub end: usize,
    /// Mean win rate at the end, over the seeds measured there.
    pub at_end: f64,
    /// Seeds measured at the end.
    pub seeds: usize,
    /// The change after each earlier stop before the end.
    pub after_stops: Vec<Change>,
    /// The change over the last stretch.
    pub last_stretch: Option<Change>,
}

/// The paired change of `runs` from epoch `from` to `end` (runs measured at both).
fn change(runs: &[BTreeMap<usize, (f64, f64)>], from: usize, end: usize) -> Option<Change> {
    let pairs: Vec<(f64, f64)> = runs
        .iter()
        .filter_map(|r| Some((r.get(&from)?.0, r.get(&end)?.0)))
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let diffs: Vec<f64> = pairs.iter().map(|(a, b)| b - a).collect();
    let n = diffs.len();
    let (mean, sd) = (stats::mean(&diffs), stats::std_dev(&diffs));
    let interval = (n >= 2).then(|| {
        let half = stats::t_quantile(0.5 + COVERAGE / 2.0, (n - 1) as f64) * sd / (n as f64).sqrt();
        (mean - half, mean + half)
    });
    Some(Change {
        from,
        at_from: stats::mean(&pairs.iter().map(|p| p.0).collect::<Vec<_>>()),
        mean,
        sd,
        interval,
        seeds: n,
    })
}

/// The convergence readout of every pretraining curve of `results` that is measured past an
/// earlier stop or over a last stretch.
pub fn convergence(results: &[RunResult]) -> Vec<Convergence> {
    let (groups, labels) = per_run(results);
    let mut out = Vec::new();
    for ((_, label, demos, phase, preferences), runs) in &groups {
        if *phase != TrainingPhase::Pretrain {
            continue;
        }
        // The end: the last epoch every run of the curve reached.
        let Some(end) = runs.iter().map(|r| r.keys().max().copied()).min().flatten() else {
            continue;
        };
        let after_stops: Vec<Change> = EARLIER_STOPS
            .iter()
            .filter(|&&e| e < end)
            .filter_map(|&e| change(runs, e, end))
            .collect();
        let last_stretch = end
            .checked_sub(LAST_STRETCH)
            .filter(|&e| e > 0)
            .and_then(|e| change(runs, e, end));
        if after_stops.is_empty() && last_stretch.is_none() {
            continue;
        }
        let ends: Vec<f64> = runs
            .iter()
            .filter_map(|r| r.get(&end).map(|p| p.0))
            .collect();
        let (method, name) = labels[label].clone();
        out.push(Convergence {
            label: label.clone(),
            method,
            name,
            demos: *demos,
            preferences: preferences.clone(),
            end,
            at_end: stats::mean(&ends),
            seeds: ends.len(),
            after_stops,
            last_stretch,
        });
    }
    // Train preferences before test within a method and count.
    out.sort_by_key(|c| {
        (
            method_rank(&c.method),
            c.label.clone(),
            c.demos,
            c.preferences != "train",
        )
    });
    out
}

/// `+0.012 [-0.004, +0.028]`, or the mean alone without an interval.
fn change_cell(c: &Change) -> String {
    match c.interval {
        Some((lo, hi)) => format!("{:+.3} [{lo:+.3}, {hi:+.3}]", c.mean),
        None => format!("{:+.3}", c.mean),
    }
}

/// The "Learning curves" section of `summary.md`: which runs carry curves, and the
/// convergence table of the pretraining curves.
pub fn markdown(results: &[RunResult]) -> String {
    let mut md = String::new();
    let c = coverage(results);
    let by_method = |m: &BTreeMap<MethodId, usize>| {
        m.iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if results.is_empty() {
        return md;
    }
    let _ = writeln!(md, "## Learning curves\n");
    let _ = write!(
        md,
        "{} of {} runs carry learning-curve points",
        c.with_points,
        results.len()
    );
    if c.with_points > 0 {
        let _ = write!(md, " (`tables/curves.csv`, `figures/curves-demos<D>`)");
    }
    md.push('.');
    if !c.predating.is_empty() {
        let _ = write!(
            md,
            " {} run files were written before curves were recorded and have none ({}).",
            c.predating.values().sum::<usize>(),
            by_method(&c.predating)
        );
    }
    if !c.none_recorded.is_empty() {
        let _ = write!(
            md,
            " {} runs recorded none (`eval_every = 0`: {}).",
            c.none_recorded.values().sum::<usize>(),
            by_method(&c.none_recorded)
        );
    }
    let _ = writeln!(md, "\n");
    let rows = convergence(results);
    if rows.is_empty() {
        return md;
    }
    let stops: Vec<String> = EARLIER_STOPS.iter().map(|e| e.to_string()).collect();
    let _ = writeln!(
        md,
        "Pretraining win rate at {} epochs and at the curve's end, and the change between them: \
         mean over seeds, {:.0}% t interval over the paired seeds (n - 1 degrees of freedom). \
         The change over the last {LAST_STRETCH} epochs says whether the end itself still moves.\n",
        stops.join(" and "),
        100.0 * COVERAGE
    );
    let mut header = "| method | demos | preferences | end |".to_string();
    let mut rule = "|---|---|---|---|".to_string();
    for e in EARLIER_STOPS {
        let _ = write!(header, " at {e} | end − {e} |");
        rule.push_str("---|---|");
    }
    let _ = write!(
        header,
        " at end | last {LAST_STRETCH} epochs | seeds (sd of end − {}) |",
        EARLIER_STOPS[0]
    );
    rule.push_str("---|---|---|");
    let _ = writeln!(md, "{header}\n{rule}");
    for r in &rows {
        let _ = write!(
            md,
            "| {} | {} | {} | {} |",
            r.name, r.demos, r.preferences, r.end
        );
        for e in EARLIER_STOPS {
            match r.after_stops.iter().find(|c| c.from == e) {
                Some(c) => {
                    let _ = write!(md, " {:.3} | {} |", c.at_from, change_cell(c));
                }
                None => md.push_str(" - | - |"),
            }
        }
        let spread = r
            .after_stops
            .first()
            .filter(|c| c.seeds >= 2)
            .map_or(String::new(), |c| format!(" ({:.3})", c.sd));
        let _ = writeln!(
            md,
            " {:.3} | {} | {}{spread} |",
            r.at_end,
            r.last_stretch.as_ref().map_or("-".into(), change_cell),
            r.seeds
        );
    }
    md.push('\n');
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn runs(values: &[(usize, f64)]) -> BTreeMap<usize, (f64, f64)> {
        values.iter().map(|&(e, w)| (e, (w, 0.0))).collect()
    }

    #[test]
    fn a_change_is_paired_over_the_seeds_measured_at_both_epochs() {
        let seeds = vec![
            runs(&[(300, 0.60), (1000, 0.70)]),
            runs(&[(300, 0.62), (1000, 0.68)]),
            runs(&[(300, 0.58), (1000, 0.70)]),
            // Not measured at 300: left out of the pair.
            runs(&[(1000, 0.9)]),
        ];
        let c = change(&seeds, 300, 1000).unwrap();
        assert_eq!(c.seeds, 3);
        assert!((c.at_from - 0.60).abs() < 1e-12);
        // Differences 0.10, 0.06, 0.12: mean 0.09333, sd 0.030551.
        assert!((c.mean - 0.093_333_333).abs() < 1e-8);
        assert!((c.sd - 0.030_550_505).abs() < 1e-8);
        // t(0.95, 2) = 2.919986.
        let half = 2.919_986 * 0.030_550_505 / 3f64.sqrt();
        let (lo, hi) = c.interval.unwrap();
        assert!((lo - (c.mean - half)).abs() < 1e-5 && (hi - (c.mean + half)).abs() < 1e-5);
        // One seed: a mean without an interval.
        let one = change(&seeds[..1], 300, 1000).unwrap();
        assert_eq!(one.interval, None);
        assert!(change(&seeds, 25, 1000).is_none());
    }
}
