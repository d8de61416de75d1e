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

mod baseline;
mod evaluate;
mod report;
mod rules;

pub use baseline::{
    Baseline, BaselineCell, OrderingClaim, Provenance, RunDigest, build_baseline, load_baseline,
    platform, run_digest,
};
use baseline::{git_commit, write_baseline};
pub use evaluate::evaluate;
pub use report::{
    CellVerdict, Exactness, GateReport, MissingRuns, NearConstant, OrderingVerdict,
    unsupported_claims,
};
pub use rules::{CriticalValues, GateRule, drop_test};

use crate::scenario::Scenario;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    let scenario_sha256 = crate::scenario::reference::file_sha256(scenario)?;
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
            let swept = crate::run::sweep(&parsed, &out)?;
            crate::analysis::report::report(&out)?;
            swept.check_failures()?;
            eprintln!(
                "sweep of {name} finished in {:.0} s",
                started.elapsed().as_secs_f64()
            );
            out
        }
    };
    let planned = crate::run::plan(&parsed)?;
    let (runs, unreadable) = crate::records::load_results(&dir)?;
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
mod tests;
