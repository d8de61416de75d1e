//! What the gate found ([`GateReport`]): per cell, ordering, near-constant run and exactness,
//! the runs missing, and the report as text.

use super::baseline::OrderingClaim;
use super::rules::GateRule;
use crate::records::{PlannedRun, RunResult};
use mirl_learn::phase::EvalPhase;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The ordering claims `report` does not support as "above": those whose margin is not above 0
/// (checked as "not more than -margin below" instead).
pub fn unsupported_claims(report: &GateReport) -> Vec<String> {
    report
        .orderings
        .iter()
        .filter(|o| o.margin.is_nan() || o.margin <= 0.0)
        .map(|o| {
            format!(
                "{} above {} at {} demos ({}): advantage {:+.4} with threshold {:.4} leaves no \
                 positive margin; checked as not more than {:.4} below",
                o.claim.better,
                o.claim.worse,
                o.claim.demos,
                o.claim.phase,
                o.baseline_advantage,
                o.threshold,
                -o.margin
            )
        })
        .collect()
}

/// The verdict of one cell.
#[derive(Clone, Debug, PartialEq)]
pub struct CellVerdict {
    /// The baseline's cell.
    pub method: String,
    /// Demonstrations per preference.
    pub demos: usize,
    /// Phase.
    pub phase: EvalPhase,
    /// Baseline mean.
    pub baseline: f64,
    /// Mean now (NaN when missing).
    pub now: f64,
    /// Seeds now.
    pub seeds: usize,
    /// now - baseline.
    pub difference: f64,
    /// Standard error of the difference.
    pub se: f64,
    /// A fall larger than this fails.
    pub threshold: f64,
    /// Minimum detectable drop.
    pub detectable_drop: f64,
    /// Fewer than two seeds now.
    pub missing: bool,
    /// The test failed.
    pub regression: bool,
}

/// The verdict of one ordering claim.
#[derive(Clone, Debug, PartialEq)]
pub struct OrderingVerdict {
    /// The claim.
    pub claim: OrderingClaim,
    /// Mean per-seed advantage of the baseline.
    pub baseline_advantage: f64,
    /// Mean per-seed advantage now.
    pub now_advantage: f64,
    /// Standard error of the change of the advantage.
    pub se: f64,
    /// The test's threshold.
    pub threshold: f64,
    /// The advantage now must be above this: the baseline's advantage minus the threshold. The
    /// baseline supports the claim "better above worse" when it is positive; otherwise the
    /// check is the weaker "better not more than -margin below worse".
    pub margin: f64,
    /// Seeds where the claim holds now.
    pub seeds_holding: usize,
    /// Paired seeds now.
    pub seeds: usize,
    /// The claim failed (or its seeds are missing).
    pub failed: bool,
}

/// A run whose reward is near-constant.
#[derive(Clone, Debug, PartialEq)]
pub struct NearConstant {
    /// Method label.
    pub method: String,
    /// Demonstrations per preference.
    pub demos: usize,
    /// Phase.
    pub phase: EvalPhase,
    /// Seed.
    pub seed: u64,
    /// Its median cost spread.
    pub spread: f64,
    /// The floor.
    pub floor: f64,
}

/// How the numbers compare bit for bit with the baseline's.
#[derive(Clone, Debug, PartialEq)]
pub struct Exactness {
    /// Runs compared.
    pub compared: usize,
    /// Runs whose numbers differ (label, demos, seed).
    pub differing: Vec<String>,
    /// Baseline runs absent now.
    pub absent: usize,
    /// The scenario file changed since the baseline.
    pub scenario_changed: bool,
    /// The machine kind differs from the baseline's.
    pub other_platform: bool,
}

impl Exactness {
    /// Every run equals the baseline's, from the same scenario file.
    pub fn exact(&self) -> bool {
        self.differing.is_empty() && self.absent == 0 && !self.scenario_changed
    }
}

/// Planned runs of the scenario that have no result: the gate fails on any.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MissingRuns {
    /// Runs the scenario plans (skipped ones excluded).
    pub planned: usize,
    /// Per method label and demonstration count, the seeds without a result.
    pub cells: BTreeMap<(String, usize), Vec<u64>>,
}

impl MissingRuns {
    /// The planned runs absent from `results` (matched by run id).
    pub fn find(planned: &[PlannedRun], results: &[RunResult]) -> Self {
        let have: std::collections::HashSet<&str> = results.iter().map(|r| r.id.as_str()).collect();
        let mut missing = MissingRuns::default();
        for run in planned.iter().filter(|r| r.skipped.is_none()) {
            missing.planned += 1;
            if !have.contains(run.id.as_str()) {
                missing
                    .cells
                    .entry((run.spec.label(), run.spec.demos()))
                    .or_default()
                    .push(run.spec.seed());
            }
        }
        missing
    }

    /// How many planned runs are absent.
    pub fn count(&self) -> usize {
        self.cells.values().map(Vec::len).sum()
    }
}

/// Everything `mirl check` reports.
#[derive(Clone, Debug, PartialEq)]
pub struct GateReport {
    /// The baseline's rule.
    pub rule: GateRule,
    /// Number of tests sharing the false-alarm rate.
    pub tests: usize,
    /// Per-test false-alarm rate.
    pub per_test_rate: f64,
    /// Cell verdicts.
    pub cells: Vec<CellVerdict>,
    /// Ordering verdicts.
    pub orderings: Vec<OrderingVerdict>,
    /// Near-constant runs.
    pub near_constant: Vec<NearConstant>,
    /// Run x phase pairs without recorded cost spreads (not checked).
    pub spreads_unrecorded: usize,
    /// Planned runs without a result.
    pub missing_runs: MissingRuns,
    /// Bit-for-bit comparison.
    pub exactness: Exactness,
    /// The baseline's provenance, for the report.
    pub baseline_commit: String,
    /// Why the baseline was written.
    pub baseline_reason: String,
}

impl GateReport {
    /// Every planned run has a result, no cell regressed or is missing, every claim holds, no
    /// reward is near-constant.
    pub fn passed(&self) -> bool {
        self.missing_runs.count() == 0
            && !self.cells.iter().any(|c| c.regression || c.missing)
            && !self.orderings.iter().any(|o| o.failed)
            && self.near_constant.is_empty()
    }

    /// The report as `mirl check` prints it.
    ///
    /// Long: the report's sections in print order.
    pub fn render(&self) -> String {
        let mut t = String::new();
        let _ = writeln!(
            t,
            "Regression gate: {} tests, family-wise false-alarm rate {} (Bonferroni: {:.5} per \
             test, one-sided t); minimum detectable drop at power {}.",
            self.tests, self.rule.false_alarm_rate, self.per_test_rate, self.rule.power
        );
        let _ = writeln!(
            t,
            "\nWin rate, all preferences of the phase (mean over seeds):\n{:<28} {:>5} {:<9} {:>8} \
             {:>8} {:>8} {:>7} {:>9} {:>7}  verdict",
            "method", "demos", "phase", "baseline", "now", "diff", "SE", "threshold", "MDD"
        );
        for c in &self.cells {
            let verdict = if c.missing {
                "MISSING (fewer than 2 seeds)"
            } else if c.regression {
                "REGRESSION"
            } else {
                "ok"
            };
            let _ = writeln!(
                t,
                "{:<28} {:>5} {:<9} {:>8.4} {:>8.4} {:>+8.4} {:>7.4} {:>9.4} {:>7.4}  {verdict}",
                c.method,
                c.demos,
                c.phase,
                c.baseline,
                c.now,
                c.difference,
                c.se,
                -c.threshold,
                c.detectable_drop
            );
        }
        let _ = writeln!(
            t,
            "\nOrderings (per seed, paired; advantage = better - worse):\n{:<46} {:>5} {:>9} \
             {:>9} {:>7} {:>8} {:>7}  verdict",
            "claim", "demos", "baseline", "now", "SE", "margin", "seeds"
        );
        for o in &self.orderings {
            let _ = writeln!(
                t,
                "{:<46} {:>5} {:>+9.4} {:>+9.4} {:>7.4} {:>+8.4} {:>3}/{:<3}  {}",
                format!("{} > {} ({})", o.claim.better, o.claim.worse, o.claim.phase),
                o.claim.demos,
                o.baseline_advantage,
                o.now_advantage,
                o.se,
                o.margin,
                o.seeds_holding,
                o.seeds,
                if o.failed { "ORDERING FAILED" } else { "ok" }
            );
        }
        for u in unsupported_claims(self) {
            let _ = writeln!(t, "  not supported by the baseline: {u}");
        }
        let _ = writeln!(t);
        if self.near_constant.is_empty() {
            let _ = writeln!(t, "Near-constant reward: none.");
        }
        for n in &self.near_constant {
            let _ = writeln!(
                t,
                "NEAR-CONSTANT REWARD: {} at {} demos, seed {} ({}): median cost spread {:.4} \
                 below the floor {:.4}",
                n.method, n.demos, n.seed, n.phase, n.spread, n.floor
            );
        }
        if self.spreads_unrecorded > 0 {
            let _ = writeln!(
                t,
                "({} run phases have no recorded cost spreads: not checked for a near-constant \
                 reward)",
                self.spreads_unrecorded
            );
        }
        let m = &self.missing_runs;
        if m.count() > 0 {
            let _ = writeln!(
                t,
                "MISSING RUNS: {} of {} planned runs have no result, in {} cell{}:",
                m.count(),
                m.planned,
                m.cells.len(),
                if m.cells.len() == 1 { "" } else { "s" }
            );
            for ((method, demos), seeds) in &m.cells {
                let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
                let _ = writeln!(
                    t,
                    "  {method} at {demos} demos: seed{} {}",
                    if seeds.len() == 1 { "" } else { "s" },
                    seeds.join(", ")
                );
            }
        }
        let e = &self.exactness;
        if e.exact() {
            let _ = writeln!(
                t,
                "Exactness: all {} runs equal the baseline's bit for bit (baseline {}).",
                e.compared, self.baseline_commit
            );
        } else {
            let _ = writeln!(
                t,
                "WARNING (exactness): {} of {} runs differ from the baseline's numbers{}{}{}: \
                 the baseline was written at {} ({:?}). If the change is meant to alter numbers, \
                 rewrite it with `mirl check --write-baseline --reason \"...\"`.",
                e.differing.len(),
                e.compared,
                if e.absent > 0 {
                    format!(", {} baseline runs are absent", e.absent)
                } else {
                    String::new()
                },
                if e.scenario_changed {
                    ", the scenario file changed"
                } else {
                    ""
                },
                if e.other_platform {
                    " (another machine kind than the baseline's: differences are expected)"
                } else {
                    ""
                },
                self.baseline_commit,
                self.baseline_reason
            );
            for d in e.differing.iter().take(10) {
                let _ = writeln!(t, "  differs: {d}");
            }
        }
        let _ = writeln!(
            t,
            "\nGate: {}",
            if self.passed() { "passed" } else { "FAILED" }
        );
        t
    }
}
