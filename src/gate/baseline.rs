//! The gate's baseline (`results/ci-baseline/baseline.json`): its cells, ordering claims and
//! run digests, who wrote it and why; built from a sweep, read, and written in place of the old.

use super::rules::GateRule;
use crate::analysis::stats;
use crate::records::RunResult;
use anyhow::{Context, Result, bail};
use mirl_learn::method::MethodInfo;
use mirl_learn::phase::EvalPhase;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// One gated cell of the baseline: a method at a demonstration count in a phase.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineCell {
    /// Method (with lambda, mask noise and instructions, as in the summary).
    pub method: String,
    /// Demonstrations per preference.
    pub demos: usize,
    /// Phase: pretrain, zero_shot or finetuned.
    pub phase: EvalPhase,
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
    pub demos: usize,
    /// Phase.
    pub phase: EvalPhase,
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
    pub demos: usize,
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
    mirl_sim::dataset::sha256_hex(&serde_json::to_vec(&r.reports).expect("reports serialise"))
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

pub(super) type CellKey = (String, usize, EvalPhase);

/// Per cell, per seed: (win rate, median cost spread).
pub(super) fn per_seed(
    results: &[RunResult],
) -> BTreeMap<CellKey, BTreeMap<u64, (f64, Option<f64>)>> {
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
            out.entry((label.clone(), r.spec.demos(), rep.phase))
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
pub(super) fn ordering_claims(cells: &[BaselineCell], results: &[RunResult]) -> Vec<OrderingClaim> {
    // What each cell label stands for: (method, plain = clear instructions and no mask noise).
    let kinds: BTreeMap<String, (&'static MethodInfo, bool)> = results
        .iter()
        .map(|r| {
            let plain = r.spec.mask_noise.is_none()
                && r.spec.instructions() == mirl_learn::instructions::InstructionKind::Clear;
            (r.spec.label(), (r.spec.method.info(), plain))
        })
        .collect();
    let plain_with = |c: &BaselineCell, test: fn(&MethodInfo) -> bool| {
        c.phase == EvalPhase::Pretrain
            && kinds
                .get(&c.method)
                .is_some_and(|(p, plain)| *plain && test(p))
    };
    let mut out = Vec::new();
    for worse in cells
        .iter()
        .filter(|c| plain_with(c, MethodInfo::is_unmasked_baseline))
    {
        for better in cells
            .iter()
            .filter(|c| c.demos == worse.demos && plain_with(c, MethodInfo::uses_oracle_masks))
        {
            out.push(OrderingClaim {
                better: better.method.clone(),
                worse: worse.method.clone(),
                demos: worse.demos,
                phase: worse.phase,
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
            demos: r.spec.demos(),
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

/// The commit of the working directory's checkout (`-dirty` with uncommitted changes to tracked
/// files), or why it is unknown.
pub(super) fn git_commit() -> String {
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
pub(super) fn write_baseline(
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
    crate::records::write_json(&staged.join("baseline.json"), baseline)?;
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
