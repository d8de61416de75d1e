//! [`evaluate`]: a sweep's runs judged against the baseline by the gate's rules, into a
//! [`GateReport`].

use super::baseline::{Baseline, BaselineCell, per_seed, run_digest};
use super::report::{
    CellVerdict, Exactness, GateReport, MissingRuns, NearConstant, OrderingVerdict,
};
use super::rules::{CriticalValues, drop_test};
use crate::analysis::stats;
use crate::records::{PlannedRun, RunResult};
use std::collections::BTreeMap;

/// Runs the gate's tests on `results` against `baseline`; `planned` is the scenario's plan, whose
/// runs must all have a result.
///
/// Long: the gate's checks in order (completeness, cells, orderings, near-constant rewards,
/// exactness), each a short block over the same values.
pub fn evaluate(
    baseline: &Baseline,
    planned: &[PlannedRun],
    results: &[RunResult],
    scenario_sha256: &str,
    platform: &str,
) -> GateReport {
    let rule = baseline.rule;
    let now = per_seed(results);
    let tests = baseline.cells.len() + baseline.orderings.len();
    let per_test = rule.false_alarm_rate / tests.max(1) as f64;
    let mut critical = CriticalValues::new(per_test, rule.power);
    let key = |c: &BaselineCell| (c.method.clone(), c.demos, c.phase);
    let mut cells = Vec::new();
    let mut near_constant = Vec::new();
    let mut spreads_unrecorded = 0;
    for c in &baseline.cells {
        let seeds = now.get(&key(c)).cloned().unwrap_or_default();
        let values: Vec<f64> = seeds.values().map(|v| v.0).collect();
        let missing = values.len() < 2;
        let (difference, se, threshold, detectable_drop) = if missing {
            (f64::NAN, f64::NAN, f64::NAN, f64::NAN)
        } else {
            drop_test(&c.win_rates, &values, &mut critical)
        };
        cells.push(CellVerdict {
            method: c.method.clone(),
            demos: c.demos,
            phase: c.phase,
            baseline: stats::mean(&c.win_rates),
            now: if missing {
                f64::NAN
            } else {
                stats::mean(&values)
            },
            seeds: values.len(),
            difference,
            se,
            threshold,
            detectable_drop,
            missing,
            // A NaN win rate (a phase without preferences) is a failure, not a pass.
            regression: !missing && (difference.is_nan() || difference < -threshold),
        });
        let floor = c
            .cost_spreads
            .iter()
            .copied()
            .collect::<Option<Vec<f64>>>()
            .map(|v| rule.near_constant_fraction * v.into_iter().fold(f64::INFINITY, f64::min));
        for (seed, (_, spread)) in &seeds {
            match (spread, floor) {
                (Some(s), Some(f)) if *s < f => near_constant.push(NearConstant {
                    method: c.method.clone(),
                    demos: c.demos,
                    phase: c.phase,
                    seed: *seed,
                    spread: *s,
                    floor: f,
                }),
                (Some(_), Some(_)) => {}
                _ => spreads_unrecorded += 1,
            }
        }
    }
    let mut orderings = Vec::new();
    for o in &baseline.orderings {
        let cell = |m: &str| {
            baseline
                .cells
                .iter()
                .find(|c| c.method == m && c.demos == o.demos && c.phase == o.phase)
        };
        let advantage = |better: &BTreeMap<u64, f64>, worse: &BTreeMap<u64, f64>| -> Vec<f64> {
            better
                .iter()
                .filter_map(|(s, b)| worse.get(s).map(|w| b - w))
                .collect()
        };
        let base_map = |m: &str| -> BTreeMap<u64, f64> {
            cell(m)
                .map(|c| {
                    c.seeds
                        .iter()
                        .copied()
                        .zip(c.win_rates.iter().copied())
                        .collect()
                })
                .unwrap_or_default()
        };
        let now_map = |m: &str| -> BTreeMap<u64, f64> {
            now.get(&(m.to_string(), o.demos, o.phase))
                .map(|s| s.iter().map(|(k, v)| (*k, v.0)).collect())
                .unwrap_or_default()
        };
        let base_adv = advantage(&base_map(&o.better), &base_map(&o.worse));
        let now_adv = advantage(&now_map(&o.better), &now_map(&o.worse));
        let (_, se, threshold, _) = drop_test(&base_adv, &now_adv, &mut critical);
        let baseline_advantage = stats::mean(&base_adv);
        let now_advantage = if now_adv.is_empty() {
            f64::NAN
        } else {
            stats::mean(&now_adv)
        };
        let margin = if base_adv.len() < 2 {
            f64::NAN
        } else {
            baseline_advantage - threshold
        };
        let failed = now_adv.len() < 2
            || now_advantage.is_nan()
            || margin.is_nan()
            || now_advantage <= margin;
        orderings.push(OrderingVerdict {
            claim: o.clone(),
            baseline_advantage,
            now_advantage,
            se,
            threshold,
            margin,
            seeds_holding: now_adv.iter().filter(|a| **a > 0.0).count(),
            seeds: now_adv.len(),
            failed,
        });
    }
    // Bit-for-bit: the baseline's digests against this run's.
    let digests: BTreeMap<(String, usize, u64), String> = results
        .iter()
        .map(|r| {
            (
                (r.spec.label(), r.spec.demos(), r.spec.seed()),
                run_digest(r),
            )
        })
        .collect();
    let mut differing = Vec::new();
    let mut absent = 0;
    let mut compared = 0;
    for d in &baseline.runs {
        match digests.get(&(d.method.clone(), d.demos, d.seed)) {
            Some(h) => {
                compared += 1;
                if *h != d.sha256 {
                    differing.push(format!(
                        "{} at {} demos, seed {}",
                        d.method, d.demos, d.seed
                    ));
                }
            }
            None => absent += 1,
        }
    }
    GateReport {
        rule,
        tests,
        per_test_rate: per_test,
        cells,
        orderings,
        near_constant,
        spreads_unrecorded,
        missing_runs: MissingRuns::find(planned, results),
        exactness: Exactness {
            compared,
            differing,
            absent,
            scenario_changed: scenario_sha256 != baseline.scenario_sha256,
            other_platform: platform != baseline.platform,
        },
        baseline_commit: baseline.commit.clone(),
        baseline_reason: baseline.reason.clone(),
    }
}
