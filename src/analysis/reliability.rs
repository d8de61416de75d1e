//! Reporting with a handful of runs, after rliable (Agarwal et al., 2021, "Deep RL at the Edge of
//! the Statistical Precipice"), with the seed as the unit: one run trains every preference, so
//! preferences are nested within a seed and the intervals are t intervals over seeds (their
//! coverage at 3 and 5 seeds is simulated in `stats`), not rliable's stratified bootstrap over
//! runs of independent tasks.
//!
//! - The *probability of improvement* of method X over Y in one phase: per matched seed, the
//!   share of preferences on which X's win rate is above Y's (ties count half); its mean over
//!   seeds with a 90% t interval.
//! - The *performance profile* of a method: per seed, the share of preferences whose win rate
//!   is at least each threshold; its mean over seeds with a 90% t interval.
//!
//! Both are read from runs with clear instructions and uncorrupted masks at one demonstration
//! count per method (the Fig. 3 count, [`crate::records::FIG3_DEMOS`], or the largest below it),
//! and written as `tables/profiles.{csv,parquet}`, `tables/improvement.{csv,parquet}`, a section
//! of `summary.md` and `figures/profiles-demos<D>.{png,svg}`.

use crate::analysis::stats::t_interval;
use crate::records::RunResult;
use crate::records::{DisplayNames, lambda_value, method_rank, phase_description};
use anyhow::Result;
use mirl_learn::instructions::InstructionKind;
use mirl_learn::method::MethodId;
use mirl_learn::phase::EvalPhase;
use polars::prelude::*;
use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::analysis::stats::COVERAGE;

/// Thresholds of the performance profiles: 0, 0.05, ..., 1.
pub fn thresholds() -> Vec<f64> {
    (0..=20).map(|k| k as f64 / 20.0).collect()
}

/// One method in one phase at one demonstration count: per seed, its per-preference win rates
/// (by preference key).
#[derive(Clone, Debug, PartialEq)]
pub struct MethodRuns {
    /// The method's identity label.
    pub label: String,
    /// The method preset.
    pub method: MethodId,
    /// Its display name.
    pub name: String,
    /// Demonstrations per preference.
    pub demos: usize,
    /// Phase (pretrain, zero_shot, finetuned).
    pub phase: EvalPhase,
    /// Per seed, win rate per preference key.
    pub seeds: BTreeMap<u64, BTreeMap<String, f64>>,
}

/// A point of a performance profile.
#[derive(Clone, Debug, PartialEq)]
pub struct ProfilePoint {
    /// The win-rate threshold.
    pub threshold: f64,
    /// Mean over seeds of the share of preferences at or above it.
    pub share: f64,
    /// Its t interval over seeds (the point itself for one seed).
    pub interval: (f64, f64),
}

/// The probability of improvement of one method over another.
#[derive(Clone, Debug, PartialEq)]
pub struct Improvement {
    /// Phase.
    pub phase: EvalPhase,
    /// Demonstrations per preference.
    pub demos: usize,
    /// The method (X).
    pub name: String,
    /// The one it is compared with (Y).
    pub other: String,
    /// Mean over matched seeds of P(X above Y) over preferences.
    pub probability: f64,
    /// Its t interval over seeds (`None` below 2 seeds).
    pub interval: Option<(f64, f64)>,
    /// Matched seeds.
    pub seeds: usize,
}

/// The runs this reporting reads, grouped by method and phase at one demonstration count each.
pub fn method_runs(results: &[RunResult]) -> Vec<MethodRuns> {
    let names = DisplayNames::new(
        results
            .iter()
            .map(|r| (r.spec.method.as_str(), r.spec.lambda().map(lambda_value))),
    );
    let clear: Vec<&RunResult> = results
        .iter()
        .filter(|r| {
            r.spec.mask_noise.is_none()
                && !r.spec.corrected_masks()
                && r.spec.instructions() == InstructionKind::Clear
        })
        .collect();
    // Per label: the Fig. 3 count if measured, else the largest below it, else the smallest.
    let mut counts: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for r in &clear {
        counts
            .entry(r.spec.label())
            .or_default()
            .push(r.spec.demos());
    }
    let chosen: BTreeMap<String, usize> = counts
        .into_iter()
        .map(|(l, mut c)| {
            c.sort_unstable();
            let pick = c
                .iter()
                .rev()
                .find(|d| **d <= crate::records::FIG3_DEMOS)
                .or(c.first())
                .copied()
                .expect("a count");
            (l, pick)
        })
        .collect();
    let phase_rank = |p: EvalPhase| {
        let all = EvalPhase::PROTOCOL;
        all.iter().position(|q| *q == p).unwrap_or(all.len())
    };
    let mut groups: BTreeMap<(usize, usize, String), MethodRuns> = BTreeMap::new();
    for r in clear {
        let s = &r.spec;
        let label = s.label();
        if chosen[&label] != s.demos() {
            continue;
        }
        for report in &r.reports {
            let g = groups
                .entry((
                    phase_rank(report.phase),
                    method_rank(&s.method),
                    label.clone(),
                ))
                .or_insert_with(|| MethodRuns {
                    label: label.clone(),
                    method: s.method,
                    name: names.method(&s.method, s.lambda().map(lambda_value)),
                    demos: s.demos(),
                    phase: report.phase,
                    seeds: BTreeMap::new(),
                });
            g.seeds.insert(
                s.seed(),
                report
                    .preferences
                    .iter()
                    .map(|p| (p.preference.clone(), p.win_rate))
                    .collect(),
            );
        }
    }
    groups.into_values().collect()
}

/// The performance profile of `m` at [`thresholds`].
pub fn profile(m: &MethodRuns) -> Vec<ProfilePoint> {
    thresholds()
        .into_iter()
        .map(|threshold| {
            let shares: Vec<f64> = m
                .seeds
                .values()
                .map(|w| w.values().filter(|v| **v >= threshold).count() as f64 / w.len() as f64)
                .collect();
            let (share, interval) =
                t_interval(&shares, COVERAGE).unwrap_or((shares[0], (shares[0], shares[0])));
            ProfilePoint {
                threshold,
                share,
                interval,
            }
        })
        .collect()
}

/// P(X above Y) on one seed: the share of the preferences both have on which `x` is above `y`,
/// ties counting half (`None` without a common preference).
pub fn improvement_on_seed(x: &BTreeMap<String, f64>, y: &BTreeMap<String, f64>) -> Option<f64> {
    let both: Vec<(f64, f64)> = x
        .iter()
        .filter_map(|(k, a)| y.get(k).map(|b| (*a, *b)))
        .collect();
    if both.is_empty() {
        return None;
    }
    let score: f64 = both
        .iter()
        .map(|(a, b)| {
            if a > b {
                1.0
            } else if a == b {
                0.5
            } else {
                0.0
            }
        })
        .sum();
    Some(score / both.len() as f64)
}

/// The probability of improvement of every Masked IRL method over every other method of the
/// same phase, paired over the seeds both have.
pub fn improvements(groups: &[MethodRuns]) -> Vec<Improvement> {
    let mut out = Vec::new();
    for x in groups.iter().filter(|g| g.method.info().has_lambda()) {
        for y in groups
            .iter()
            .filter(|g| g.phase == x.phase && g.label != x.label)
        {
            let per_seed: Vec<f64> = x
                .seeds
                .iter()
                .filter_map(|(s, a)| improvement_on_seed(a, y.seeds.get(s)?))
                .collect();
            if per_seed.is_empty() {
                continue;
            }
            let (probability, interval) = match t_interval(&per_seed, COVERAGE) {
                Some((m, iv)) => (m, Some(iv)),
                None => (per_seed[0], None),
            };
            out.push(Improvement {
                phase: x.phase,
                demos: x.demos,
                name: x.name.clone(),
                other: y.name.clone(),
                probability,
                interval,
                seeds: per_seed.len(),
            });
        }
    }
    out
}

/// `tables/profiles` (a row per method x phase x threshold) and `tables/improvement` (a row per
/// comparison of `imp`, the [`improvements`] of `groups`); `None` when no run qualifies.
pub fn tables(
    groups: &[MethodRuns],
    imp: &[Improvement],
) -> Result<Option<(DataFrame, DataFrame)>> {
    if groups.is_empty() {
        return Ok(None);
    }
    let (mut method, mut name, mut demos, mut phase, mut threshold) =
        (vec![], vec![], vec![], vec![], vec![]);
    let (mut share, mut lo, mut hi, mut seeds) = (vec![], vec![], vec![], vec![]);
    for g in groups {
        for p in profile(g) {
            method.push(g.method.to_string());
            name.push(g.name.clone());
            // polars has no usize column.
            demos.push(g.demos as u64);
            phase.push(g.phase.name());
            threshold.push(p.threshold);
            share.push(p.share);
            lo.push(p.interval.0);
            hi.push(p.interval.1);
            seeds.push(g.seeds.len() as u64);
        }
    }
    let profiles = df!(
        "method" => method,
        "name" => name,
        "demos" => demos,
        "phase" => phase,
        "threshold" => threshold,
        "share_mean" => share,
        "share_lo" => lo,
        "share_hi" => hi,
        "seeds" => seeds,
    )?;
    let improvement = df!(
        "phase" => imp.iter().map(|i| i.phase.name()).collect::<Vec<_>>(),
        "demos" => imp.iter().map(|i| i.demos as u64).collect::<Vec<_>>(),
        "method" => imp.iter().map(|i| i.name.clone()).collect::<Vec<_>>(),
        "other" => imp.iter().map(|i| i.other.clone()).collect::<Vec<_>>(),
        "probability" => imp.iter().map(|i| i.probability).collect::<Vec<_>>(),
        "lo" => imp.iter().map(|i| i.interval.map(|v| v.0)).collect::<Vec<_>>(),
        "hi" => imp.iter().map(|i| i.interval.map(|v| v.1)).collect::<Vec<_>>(),
        "seeds" => imp.iter().map(|i| i.seeds as u64).collect::<Vec<_>>(),
    )?;
    Ok(Some((profiles, improvement)))
}

/// The section of `summary.md` from the [`improvements`] `imp` (empty when there is none).
pub fn markdown(imp: &[Improvement]) -> String {
    if imp.is_empty() {
        return String::new();
    }
    let mut md = String::from("## Probability of improvement and performance profiles\n\n");
    let _ = writeln!(
        md,
        "After rliable (Agarwal et al., 2021), with the seed as the unit (every run trains all \
         preferences): P(X above Y) is, per matched seed, the share of preferences on which X's \
         win rate is above Y's (ties half), then its mean over seeds with a {:.0}% t interval. \
         0.5 is no difference. Performance profiles (the share of preferences at or above each \
         win rate, mean over seeds with its t interval): `tables/profiles.csv`, \
         `figures/profiles-demos<D>.png`. Clear instructions, uncorrupted masks, each method at \
         10 demonstrations (or the largest count below).\n",
        100.0 * COVERAGE
    );
    let _ = writeln!(
        md,
        "| phase | demos | method | over | P(method above) | {:.0}% interval | seeds |\n|---|---|---|---|---|---|---|",
        100.0 * COVERAGE
    );
    for i in imp {
        let iv = i
            .interval
            .map_or("-".to_string(), |(lo, hi)| format!("[{lo:.3}, {hi:.3}]"));
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.3} | {iv} | {} |",
            phase_description(i.phase),
            i.demos,
            i.name,
            i.other,
            i.probability,
            i.seeds
        );
    }
    md.push('\n');
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prefs(v: &[(&str, f64)]) -> BTreeMap<String, f64> {
        v.iter().map(|(k, w)| (k.to_string(), *w)).collect()
    }

    #[test]
    fn improvement_counts_preferences_and_ties_half() {
        let x = prefs(&[("a", 0.8), ("b", 0.6), ("c", 0.5), ("d", 0.9)]);
        let y = prefs(&[("a", 0.7), ("b", 0.6), ("c", 0.55), ("e", 0.1)]);
        // a above, b tied, c below; d and e not shared: (1 + 0.5 + 0) / 3.
        assert_eq!(improvement_on_seed(&x, &y), Some(0.5));
        let x = prefs(&[("a", 0.8), ("b", 0.7)]);
        let y = prefs(&[("a", 0.7), ("b", 0.6)]);
        assert_eq!(improvement_on_seed(&x, &y), Some(1.0));
        assert_eq!(improvement_on_seed(&x, &prefs(&[("z", 0.1)])), None);
    }

    #[test]
    fn profiles_are_shares_at_or_above_each_threshold_averaged_over_seeds() {
        let m = MethodRuns {
            label: "lcrl".into(),
            method: MethodId::parse("lcrl").unwrap(),
            name: "LC-RL".into(),
            demos: 10,
            phase: EvalPhase::Pretrain,
            seeds: BTreeMap::from([
                (1, prefs(&[("a", 0.5), ("b", 0.75)])),
                (2, prefs(&[("a", 0.75), ("b", 1.0)])),
            ]),
        };
        let p = profile(&m);
        assert_eq!(p.len(), 21);
        let at = |t: f64| p.iter().find(|x| (x.threshold - t).abs() < 1e-12).unwrap();
        // At 0.75: seed 1 has 1 of 2, seed 2 has 2 of 2: mean 0.75.
        assert!((at(0.75).share - 0.75).abs() < 1e-12);
        // t(0.95, 1) = 6.3138 times SE 0.25: [0.75 - 1.578, 0.75 + 1.578].
        assert!((at(0.75).interval.1 - (0.75 + 6.313_751_5 * 0.25)).abs() < 1e-5);
        assert_eq!(at(0.0).share, 1.0);
        assert_eq!(at(1.0).share, 0.25);
    }
}
