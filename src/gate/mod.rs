//! `mirl check`: the CI regression gate of win rates, all of it: the gate's sweep into its scratch
//! directory, the rules, and the baseline (reading it, and writing a new one in place of the old
//! with a reason, [`run`]). It owns the baseline file
//! (`results/ci-baseline/baseline.json`: every gated cell's per-seed win rates and cost spreads,
//! the ordering claims, one digest per run, and who wrote it when and why) and the gate's tests:
//!
//! - **cells**: per method x demos x phase, the mean over seeds of the win rate on all of the
//!   phase's preferences. One-sided equal-variance two-sample t test of now against the baseline
//!   (seeds as samples); a regression when the mean fell by more than `t(1 - a) x SE`, with the
//!   per-test rate `a` the family-wise false-alarm rate divided by the number of tests
//!   (Bonferroni). The minimum detectable drop is `(t(1 - a) + t(power)) x SE`: a drop that
//!   large fails with probability `power`.
//! - **orderings**: the paper's claims at CI scale, per seed and paired (same seed and demos):
//!   Masked IRL (oracle) and the explicit oracle mask above LC-RL on the train preferences after
//!   pretraining. The per-seed advantage is tested like a cell: the margin it must stay above
//!   is the baseline's advantage minus that test's threshold. A positive margin is the claim
//!   "above by at least the margin"; where the baseline's seeds support none, the report says so
//!   and the check is "not more than -margin below" (it still catches a collapse).
//! - **near-constant reward**: a run whose median over preferences of the cost spread (the
//!   standard deviation of its learned test costs) is below `near_constant_fraction` of the
//!   smallest such median of the baseline's seeds of that cell; a failure of its own.
//! - **exactness** (a warning only): on one machine kind a sweep is deterministic, so every
//!   run's numbers are compared bit for bit with the baseline's digests; a change that alters
//!   numbers without rewriting the baseline is reported.

use crate::analysis::stats;
use crate::records::results::{PlannedRun, RunResult};
use crate::scenario::Scenario;
use anyhow::{Context, Result, bail};
use mirl_learn::method::Preset;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The gate's statistical settings, recorded in the baseline.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateRule {
    /// Family-wise false-alarm rate: the probability that a learner as good as the baseline's,
    /// run with fresh noise (a numerics change, another CPU kind), fails any cell or ordering
    /// test.
    pub false_alarm_rate: f64,
    /// Probability with which a drop of the minimum detectable size fails its test.
    pub power: f64,
    /// Near-constant reward: a run's median cost spread below this fraction of the smallest
    /// median cost spread of the baseline's seeds of the same cell.
    pub near_constant_fraction: f64,
}

impl Default for GateRule {
    fn default() -> Self {
        GateRule {
            false_alarm_rate: 0.05,
            power: 0.8,
            near_constant_fraction: 0.1,
        }
    }
}

impl GateRule {
    fn validate(&self) -> Result<()> {
        for (key, v, lo, hi) in [
            ("false_alarm_rate", self.false_alarm_rate, 0.0, 0.5),
            ("power", self.power, 0.5, 1.0),
            (
                "near_constant_fraction",
                self.near_constant_fraction,
                0.0,
                1.0,
            ),
        ] {
            if !(v.is_finite() && v > lo && v < hi) {
                bail!("rule.{key} must be in ({lo}, {hi}), got {v}");
            }
        }
        Ok(())
    }
}

/// One gated cell of the baseline: a method at a demonstration count in a phase.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineCell {
    /// Method (with lambda, mask noise and instructions, as in the summary).
    pub method: String,
    /// Demonstrations per preference.
    pub demos: u64,
    /// Phase: pretrain, zero_shot or finetuned.
    pub phase: String,
    /// Mean win rate over seeds (all the phase's preferences), for reading.
    pub win_rate: f64,
    /// Its standard error over seeds, for reading.
    pub win_rate_se: f64,
    /// The seeds, in the order of the per-seed values.
    pub seeds: Vec<u64>,
    /// Win rate of each seed (mean over the phase's preferences).
    pub win_rates: Vec<f64>,
    /// Median over the phase's preferences of each seed's cost spread (`None`: not recorded).
    pub cost_spreads: Vec<Option<f64>>,
}

/// A claim of the paper checked per seed: `better` above `worse`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrderingClaim {
    /// The method claimed better.
    pub better: String,
    /// The method it beats.
    pub worse: String,
    /// Demonstrations per preference.
    pub demos: u64,
    /// Phase.
    pub phase: String,
}

/// The digest of one run's numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunDigest {
    /// Method label.
    pub method: String,
    /// Training seed.
    pub seed: u64,
    /// Demonstrations per preference.
    pub demos: u64,
    /// SHA-256 of the run's evaluation reports (every number it produced).
    pub sha256: String,
}

/// `results/ci-baseline/baseline.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Baseline {
    /// Scenario name the baseline was measured with.
    pub scenario: String,
    /// SHA-256 of the scenario file.
    pub scenario_sha256: String,
    /// Commit of the code that measured it (`-dirty` with uncommitted changes).
    pub commit: String,
    /// Why it was written (`--reason`).
    pub reason: String,
    /// Architecture, OS and CPU model it was measured on.
    pub platform: String,
    /// The gate's settings.
    pub rule: GateRule,
    /// The gated cells.
    pub cells: Vec<BaselineCell>,
    /// The ordering claims.
    pub orderings: Vec<OrderingClaim>,
    /// One digest per run.
    pub runs: Vec<RunDigest>,
}

/// Where and by what a baseline is written.
#[derive(Clone, Debug, PartialEq)]
pub struct Provenance {
    /// Scenario name.
    pub scenario: String,
    /// SHA-256 of the scenario file.
    pub scenario_sha256: String,
    /// Commit of the code.
    pub commit: String,
    /// Why.
    pub reason: String,
    /// Machine kind.
    pub platform: String,
}

/// SHA-256 of a run's evaluation reports: equal digests mean bit-for-bit equal numbers.
pub fn run_digest(r: &RunResult) -> String {
    crate::records::results::sha256_hex(&serde_json::to_vec(&r.reports).expect("reports serialise"))
}

/// This machine kind: architecture, OS and CPU model.
pub fn platform() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{}-{} {cpu}", std::env::consts::ARCH, std::env::consts::OS)
}

type CellKey = (String, u64, String);

/// Per cell, per seed: (win rate, median cost spread).
fn per_seed(results: &[RunResult]) -> BTreeMap<CellKey, BTreeMap<u64, (f64, Option<f64>)>> {
    let mut out: BTreeMap<CellKey, BTreeMap<u64, (f64, Option<f64>)>> = BTreeMap::new();
    for r in results {
        let label = r.spec.label();
        for rep in &r.reports {
            let spreads: Option<Vec<f64>> = rep.preferences.iter().map(|p| p.cost_spread).collect();
            let median = spreads.filter(|v| !v.is_empty()).map(|mut v| {
                v.sort_by(f64::total_cmp);
                let n = v.len();
                if n % 2 == 1 {
                    v[n / 2]
                } else {
                    0.5 * (v[n / 2 - 1] + v[n / 2])
                }
            });
            out.entry((label.clone(), r.spec.demos() as u64, rep.phase.clone()))
                .or_default()
                .insert(r.spec.seed(), (rep.overall.win_rate, median));
        }
    }
    out
}

/// The paper's claims at CI scale, for the methods and demo counts the results have: each
/// oracle-mask method (clear instructions, uncorrupted masks) above the unmasked baseline
/// (LC-RL) on the train preferences after pretraining. Cells are told apart by their runs'
/// methods, never by their labels' spelling.
fn ordering_claims(cells: &[BaselineCell], results: &[RunResult]) -> Vec<OrderingClaim> {
    // What each cell label stands for: (method, plain = clear instructions and no mask noise).
    let kinds: BTreeMap<String, (&'static Preset, bool)> = results
        .iter()
        .map(|r| {
            let plain = r.spec.mask_noise.is_none()
                && r.spec.instructions() == mirl_learn::instructions::InstructionKind::Clear;
            (r.spec.label(), (r.spec.preset(), plain))
        })
        .collect();
    let plain_with = |c: &BaselineCell, test: fn(&Preset) -> bool| {
        c.phase == "pretrain"
            && kinds
                .get(&c.method)
                .is_some_and(|(p, plain)| *plain && test(p))
    };
    let mut out = Vec::new();
    for worse in cells.iter().filter(|c| plain_with(c, Preset::is_unmasked)) {
        for better in cells
            .iter()
            .filter(|c| c.demos == worse.demos && plain_with(c, Preset::uses_oracle_masks))
        {
            out.push(OrderingClaim {
                better: better.method.clone(),
                worse: worse.method.clone(),
                demos: worse.demos,
                phase: worse.phase.clone(),
            });
        }
    }
    out
}

/// Builds a baseline from a sweep's results (errors when fewer than two seeds make a cell).
pub fn build_baseline(
    provenance: Provenance,
    rule: GateRule,
    results: &[RunResult],
) -> Result<Baseline> {
    rule.validate()?;
    let mut cells = Vec::new();
    for ((method, demos, phase), seeds) in per_seed(results) {
        if seeds.len() < 2 {
            bail!(
                "{method} at {demos} demos ({phase}) has {} seed(s): the gate needs at least 2",
                seeds.len()
            );
        }
        let win_rates: Vec<f64> = seeds.values().map(|v| v.0).collect();
        cells.push(BaselineCell {
            method,
            demos,
            phase,
            win_rate: stats::mean(&win_rates),
            win_rate_se: stats::std_err(&win_rates),
            seeds: seeds.keys().copied().collect(),
            win_rates,
            cost_spreads: seeds.values().map(|v| v.1).collect(),
        });
    }
    let mut runs: Vec<RunDigest> = results
        .iter()
        .map(|r| RunDigest {
            method: r.spec.label(),
            seed: r.spec.seed(),
            demos: r.spec.demos() as u64,
            sha256: run_digest(r),
        })
        .collect();
    runs.sort_by(|a, b| (&a.method, a.demos, a.seed).cmp(&(&b.method, b.demos, b.seed)));
    let b = Baseline {
        scenario: provenance.scenario,
        scenario_sha256: provenance.scenario_sha256,
        commit: provenance.commit,
        reason: provenance.reason,
        platform: provenance.platform,
        rule,
        orderings: ordering_claims(&cells, results),
        cells,
        runs,
    };
    Ok(b)
}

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

/// Reads and validates `dir/baseline.json`.
pub fn load_baseline(dir: &Path) -> Result<Baseline> {
    let path = dir.join("baseline.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("reading the baseline {}", path.display()))?;
    let b: Baseline =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    b.rule
        .validate()
        .with_context(|| path.display().to_string())?;
    for (i, c) in b.cells.iter().enumerate() {
        if c.seeds.len() < 2
            || c.win_rates.len() != c.seeds.len()
            || c.cost_spreads.len() != c.seeds.len()
        {
            bail!(
                "{}: cells[{i}] needs at least 2 seeds and one win rate and cost spread per seed",
                path.display()
            );
        }
        if c.win_rates.iter().any(|w| !(0.0..=1.0).contains(w)) {
            bail!("{}: cells[{i}].win_rates must be in [0, 1]", path.display());
        }
    }
    for (i, o) in b.orderings.iter().enumerate() {
        for m in [&o.better, &o.worse] {
            if !b
                .cells
                .iter()
                .any(|c| &c.method == m && c.demos == o.demos && c.phase == o.phase)
            {
                bail!(
                    "{}: orderings[{i}] names {m} at {} demos ({}), which no cell has",
                    path.display(),
                    o.demos,
                    o.phase
                );
            }
        }
    }
    Ok(b)
}

/// The verdict of one cell.
#[derive(Clone, Debug, PartialEq)]
pub struct CellVerdict {
    /// The baseline's cell.
    pub method: String,
    /// Demonstrations per preference.
    pub demos: u64,
    /// Phase.
    pub phase: String,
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
    pub demos: u64,
    /// Phase.
    pub phase: String,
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
    pub cells: BTreeMap<(String, u64), Vec<u64>>,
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
                    .entry((run.spec.label(), run.spec.demos() as u64))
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

/// The critical values of the gate's one-sided tests at a per-test false-alarm rate and a
/// power, computed once per degrees of freedom.
pub struct CriticalValues {
    per_test: f64,
    power: f64,
    by_df: BTreeMap<u64, (f64, f64)>,
}

impl CriticalValues {
    /// Critical values at `per_test` and `power`.
    pub fn new(per_test: f64, power: f64) -> Self {
        CriticalValues {
            per_test,
            power,
            by_df: BTreeMap::new(),
        }
    }

    /// (t(1 - per_test), t(power)) with `df` (a whole number) degrees of freedom.
    pub fn get(&mut self, df: f64) -> (f64, f64) {
        let (per_test, power) = (self.per_test, self.power);
        *self.by_df.entry(df as u64).or_insert_with(|| {
            (
                stats::t_quantile(1.0 - per_test, df),
                stats::t_quantile(power, df),
            )
        })
    }
}

/// One-sided test of `now` against `base` (seeds as samples): (difference of means, its SE,
/// the threshold a fall must exceed to fail, the minimum detectable drop).
pub fn drop_test(base: &[f64], now: &[f64], critical: &mut CriticalValues) -> (f64, f64, f64, f64) {
    let diff = stats::mean(now) - stats::mean(base);
    let (se, df) = stats::pooled_diff_se(base, now);
    if df < 1.0 {
        return (diff, se, f64::NAN, f64::NAN);
    }
    let (t_alarm, t_power) = critical.get(df);
    (diff, se, t_alarm * se, (t_alarm + t_power) * se)
}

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
    let key = |c: &BaselineCell| (c.method.clone(), c.demos, c.phase.clone());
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
            phase: c.phase.clone(),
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
                    phase: c.phase.clone(),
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
            now.get(&(m.to_string(), o.demos, o.phase.clone()))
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
    let digests: BTreeMap<(String, u64, u64), String> = results
        .iter()
        .map(|r| {
            (
                (r.spec.label(), r.spec.demos() as u64, r.spec.seed()),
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

/// The commit of the working directory's checkout (`-dirty` with uncommitted changes to tracked
/// files), or why it is unknown.
fn git_commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "HEAD"]) {
        Some(head) => match git(&["status", "--porcelain", "--untracked-files=no"]) {
            Some(changes) if changes.is_empty() => head,
            _ => format!("{head}-dirty"),
        },
        None => "unknown (not a git checkout)".into(),
    }
}

/// Copies a results directory's record (plan, run files, summary) into a new baseline
/// directory and swaps it in for `baseline`, so that a failure leaves the old one whole.
fn write_baseline(
    baseline_dir: &Path,
    results: &Path,
    baseline: &crate::gate::Baseline,
) -> Result<()> {
    let parent = baseline_dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let name = baseline_dir
        .file_name()
        .context("the baseline directory needs a name")?
        .to_string_lossy()
        .to_string();
    let staged = parent.join(format!(".{name}.new-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staged);
    std::fs::create_dir_all(staged.join("runs"))
        .with_context(|| format!("creating {}", staged.display()))?;
    let copy = |from: &Path, to: &Path| -> Result<()> {
        std::fs::copy(from, to)
            .map(|_| ())
            .with_context(|| format!("copying {} to {}", from.display(), to.display()))
    };
    copy(&results.join("plan.json"), &staged.join("plan.json"))?;
    copy(&results.join("summary.md"), &staged.join("summary.md"))?;
    std::fs::create_dir_all(staged.join("tables"))?;
    copy(
        &results.join("tables/summary.csv"),
        &staged.join("tables/summary.csv"),
    )?;
    let runs = results.join("runs");
    for e in std::fs::read_dir(&runs).with_context(|| format!("listing {}", runs.display()))? {
        let p = e?.path();
        if p.extension().is_some_and(|x| x == "json") {
            copy(
                &p,
                &staged
                    .join("runs")
                    .join(p.file_name().context("a file name")?),
            )?;
        }
    }
    crate::records::results::write_json(&staged.join("baseline.json"), baseline)?;
    let old = parent.join(format!(".{name}.old-{}", std::process::id()));
    if baseline_dir.exists() {
        std::fs::rename(baseline_dir, &old)
            .with_context(|| format!("moving the old baseline {} aside", baseline_dir.display()))?;
    }
    std::fs::rename(&staged, baseline_dir)
        .with_context(|| format!("moving the new baseline to {}", baseline_dir.display()))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// `mirl check`: the gate's sweep (or `results`' files) against the baseline, or, with a
/// `reason`, a new baseline written from it.
pub fn run(
    scenario: &Path,
    baseline: &Path,
    out: Option<PathBuf>,
    results: Option<PathBuf>,
    reason: Option<String>,
) -> Result<()> {
    let parsed = Scenario::from_file(scenario)?;
    let name = parsed.name.clone();
    let scenario_sha256 = crate::records::results::file_sha256(scenario)?;
    let dir = match results {
        Some(dir) => dir,
        None => {
            // The default directory is the check's own scratch: emptied first, so that a rerun
            // after a code change does not reuse the runs of the code before it.
            let out = match out {
                Some(out) => out,
                None => {
                    let out = PathBuf::from(format!("target/mirl-check-{name}"));
                    if out.exists() {
                        std::fs::remove_dir_all(&out)
                            .with_context(|| format!("emptying {}", out.display()))?;
                    }
                    out
                }
            };
            let started = Instant::now();
            let swept = crate::run::sweep::sweep(Some(scenario), &out)?;
            crate::analysis::report::report(&out)?;
            swept.check_failures()?;
            eprintln!(
                "sweep of {name} finished in {:.0} s",
                started.elapsed().as_secs_f64()
            );
            out
        }
    };
    let planned = crate::run::sweep::plan(&parsed, Some(scenario))?;
    let (runs, unreadable) = crate::records::results::load_results(&dir)?;
    if let Some((path, why)) = unreadable.first() {
        bail!(
            "{} result files in {} are unreadable, e.g. {}: {why}",
            unreadable.len(),
            dir.display(),
            path.display()
        );
    }
    if runs.is_empty() {
        bail!("no result files in {}", dir.join("runs").display());
    }
    if let Some(r) = runs.iter().find(|r| r.spec.scenario != name) {
        bail!(
            "{} holds runs of scenario {:?} (run {}), not {name:?}",
            dir.display(),
            r.spec.scenario,
            r.id
        );
    }
    if let Some(reason) = reason {
        if reason.trim().is_empty() {
            bail!("--reason must say why the baseline is rewritten");
        }
        crate::analysis::report::report(&dir)?;
        let provenance = Provenance {
            scenario: name,
            scenario_sha256,
            commit: git_commit(),
            reason,
            platform: platform(),
        };
        let b = build_baseline(provenance, GateRule::default(), &runs)?;
        let report = evaluate(&b, &planned, &runs, &b.scenario_sha256, &b.platform);
        print!("{}", report.render());
        write_baseline(baseline, &dir, &b)?;
        println!(
            "baseline of {} cells, {} ordering{} and {} runs written to {} (commit {})",
            b.cells.len(),
            b.orderings.len(),
            if b.orderings.len() == 1 { "" } else { "s" },
            b.runs.len(),
            baseline.display(),
            b.commit
        );
        return Ok(());
    }
    let b = load_baseline(baseline)?;
    if b.scenario != name {
        bail!(
            "the baseline was measured with scenario {:?}, not {name:?}",
            b.scenario
        );
    }
    let report = evaluate(&b, &planned, &runs, &scenario_sha256, &platform());
    print!("{}", report.render());
    if !report.passed() {
        bail!("win-rate regression against {}", baseline.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// The stated rates hold for normally distributed seeds: with both samples from one
    /// distribution a cell fails at the per-test rate; a drop of the minimum detectable size
    /// fails with the stated power.
    #[test]
    fn false_alarm_rate_and_power_are_what_the_rule_states() {
        let rule = GateRule::default();
        let per_test = 0.02; // large enough to estimate in 20,000 trials
        let n = 12;
        let mut critical = CriticalValues::new(per_test, rule.power);
        let crit = critical.get((2 * n - 2) as f64);
        let noise = Normal::new(0.0, 0.02).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let trials = 20_000;
        let (mut alarms, mut caught) = (0, 0);
        for _ in 0..trials {
            let base: Vec<f64> = (0..n).map(|_| 0.7 + noise.sample(&mut rng)).collect();
            let now: Vec<f64> = (0..n).map(|_| 0.7 + noise.sample(&mut rng)).collect();
            let (d, _, thr, _) = drop_test(&base, &now, &mut critical);
            alarms += usize::from(d < -thr);
            // The true minimum detectable drop: (t + t_power) x the true SE of the difference.
            let mdd = (crit.0 + crit.1) * 0.02 * (2.0 / n as f64).sqrt();
            let low: Vec<f64> = now.iter().map(|v| v - mdd).collect();
            let (d, _, thr, _) = drop_test(&base, &low, &mut critical);
            caught += usize::from(d < -thr);
        }
        let alarm_rate = alarms as f64 / trials as f64;
        let power = caught as f64 / trials as f64;
        // Binomial SE at 20,000 trials: 0.001 for 0.02, 0.003 for 0.8.
        assert!(
            (alarm_rate - per_test).abs() < 0.004,
            "false alarms {alarm_rate}"
        );
        assert!((power - rule.power).abs() < 0.015, "power {power}");
    }

    #[test]
    fn a_drop_of_the_detectable_size_fails_and_half_of_it_passes() {
        let mut critical = CriticalValues::new(0.001, GateRule::default().power);
        let base: Vec<f64> = (0..10).map(|i| 0.7 + 0.003 * i as f64).collect();
        let (_, _, thr, mdd) = drop_test(&base, &base, &mut critical);
        assert!(mdd > thr && thr > 0.0);
        for (shift, fails) in [(mdd, true), (mdd / 2.0, false)] {
            let now: Vec<f64> = base.iter().map(|v| v - shift).collect();
            let (d, _, t, _) = drop_test(&base, &now, &mut critical);
            assert_eq!(d < -t, fails, "shift {shift}");
        }
    }

    #[test]
    fn bad_rules_are_named() {
        let mut rule = GateRule {
            false_alarm_rate: f64::NAN,
            ..GateRule::default()
        };
        let e = rule.validate().unwrap_err().to_string();
        assert!(e.contains("rule.false_alarm_rate"), "{e}");
        rule = GateRule {
            power: 1.5,
            ..GateRule::default()
        };
        assert!(
            rule.validate()
                .unwrap_err()
                .to_string()
                .contains("rule.power")
        );
    }
}
