//! `mirl check`: the CI regression of win rates. A sweep's summary (all preferences, every
//! method x demos x phase) is compared with a committed baseline; a mean win rate more than the
//! baseline's tolerance below its baseline, or Masked IRL (oracle) more than the tolerance below
//! LC-RL, fails the check.

use crate::report::SummaryRow;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// One compared cell of the baseline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineCell {
    /// Method (with lambda, as in the summary).
    pub method: String,
    /// Demonstrations per preference.
    pub demos: u64,
    /// Phase.
    pub phase: String,
    /// Mean win rate over seeds, all preferences.
    pub win_rate: f64,
    /// Its standard error over seeds.
    pub win_rate_se: f64,
    /// Seeds.
    pub seeds: u64,
}

/// `results/ci-baseline/baseline.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Baseline {
    /// Scenario the baseline was measured with.
    pub scenario: String,
    /// Allowed drop of a mean win rate, and allowed deficit of Masked IRL below LC-RL.
    pub tolerance: f64,
    /// How the tolerance was derived.
    pub tolerance_rule: String,
    /// The cells.
    pub cells: Vec<BaselineCell>,
}

/// The cells a check compares: every method x demos x phase on all preferences.
pub fn cells(rows: &[SummaryRow]) -> Vec<BaselineCell> {
    let mut out: Vec<BaselineCell> = rows
        .iter()
        .filter(|r| r.density == "all")
        .map(|r| BaselineCell {
            method: r.label(),
            demos: r.demos,
            phase: r.phase.clone(),
            win_rate: r.win_rate,
            win_rate_se: r.win_rate_se,
            seeds: r.seeds,
        })
        .collect();
    out.sort_by(|a, b| (&a.phase, &a.method, a.demos).cmp(&(&b.phase, &b.method, b.demos)));
    out
}

/// The tolerance rule: three times the largest standard error over seeds of any compared cell
/// (the seed-to-seed spread), at least 0.01.
pub fn tolerance(cells: &[BaselineCell]) -> f64 {
    let max_se = cells.iter().map(|c| c.win_rate_se).fold(0.0, f64::max);
    (3.0 * max_se).max(0.01)
}

/// Builds a baseline from a sweep's summary rows.
pub fn baseline(scenario: &str, rows: &[SummaryRow]) -> Baseline {
    let cells = cells(rows);
    Baseline {
        scenario: scenario.to_string(),
        tolerance: tolerance(&cells),
        tolerance_rule: "3 x the largest standard error over seeds of any cell (min 0.01)".into(),
        cells,
    }
}

/// Reads `dir/baseline.json`.
pub fn load_baseline(dir: &Path) -> Result<Baseline> {
    let path = dir.join("baseline.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("reading the baseline {}", path.display()))?;
    let b: Baseline =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    if !(b.tolerance.is_finite() && b.tolerance >= 0.0) {
        bail!("{}: tolerance must be finite and >= 0", path.display());
    }
    Ok(b)
}

/// Compares `rows` with `baseline`; returns the report and whether the check passed.
pub fn compare(baseline: &Baseline, rows: &[SummaryRow]) -> (String, bool) {
    let now = cells(rows);
    let tol = baseline.tolerance;
    let mut text = String::new();
    let mut ok = true;
    let _ = writeln!(
        text,
        "{:<36} {:>5} {:<10} {:>9} {:>9} {:>8}",
        "method", "demos", "phase", "baseline", "now", "change"
    );
    for b in &baseline.cells {
        let found = now
            .iter()
            .find(|c| c.method == b.method && c.demos == b.demos && c.phase == b.phase);
        match found {
            Some(c) => {
                let change = c.win_rate - b.win_rate;
                let bad = change < -tol;
                ok &= !bad;
                let _ = writeln!(
                    text,
                    "{:<36} {:>5} {:<10} {:>9.3} {:>9.3} {:>+8.3}{}",
                    b.method,
                    b.demos,
                    b.phase,
                    b.win_rate,
                    c.win_rate,
                    change,
                    if bad { "  REGRESSION" } else { "" }
                );
            }
            None => {
                ok = false;
                let _ = writeln!(
                    text,
                    "{:<36} {:>5} {:<10} {:>9.3} {:>9} MISSING",
                    b.method, b.demos, b.phase, b.win_rate, "-"
                );
            }
        }
    }
    // Corrupted oracle masks (a mask-noise sweep) are not the oracle this rule is about.
    let noisy: std::collections::HashSet<String> = rows
        .iter()
        .filter(|r| r.mask_noise.is_some())
        .map(|r| r.label())
        .collect();
    for c in now
        .iter()
        .filter(|c| c.method.starts_with("masked-oracle") && !noisy.contains(&c.method))
    {
        if let Some(l) = now
            .iter()
            .find(|l| l.method == "lcrl" && l.demos == c.demos && l.phase == c.phase)
            && c.win_rate < l.win_rate - tol
        {
            ok = false;
            let _ = writeln!(
                text,
                "{} at {} demos ({}): {:.3}, more than {tol:.3} below LC-RL's {:.3}",
                c.method, c.demos, c.phase, c.win_rate, l.win_rate
            );
        }
    }
    let _ = writeln!(
        text,
        "tolerance {tol:.3} ({}): {}",
        baseline.tolerance_rule,
        if ok { "passed" } else { "FAILED" }
    );
    (text, ok)
}
