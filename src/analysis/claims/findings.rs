//! Findings beyond the paper's claims, read from the committed results (the corrected cup
//! mask and what it changes), for the end of `CLAIMS.md`.

use super::long_table::{Cell, LongTable, Metric};
use super::rules::{ordering, ordering_text};
use crate::analysis::stats::COVERAGE;
use crate::analysis::stats::{fieller_ratio, mean};
use crate::records::labels::FIG3_PHASES;
use crate::records::labels::{paper_name, phase_description};
use anyhow::{Context, Result, bail};
use std::collections::BTreeMap;
use std::path::Path;

/// A measurement beyond the paper's claims, read from the committed results.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    /// What is measured.
    pub finding: String,
    /// The value with its uncertainty (or what is missing).
    pub value: String,
    /// The results directories.
    pub source: String,
}

/// The demonstration counts the corrected-mask runs are compared at.
pub(super) const CUP_DEMOS: [u64; 4] = [1, 5, 10, 50];

/// How much restoring the cup's R20 in the GPT-4o masks (`results/rq1-cup`) moves the two LLM-mask
/// methods against their uncorrected runs and their oracle-mask counterparts
/// (`results/rq1-demos`), per demonstration count and phase, paired over seeds.
pub fn findings(root: &Path) -> Result<Vec<Finding>> {
    let cup = LongTable::read(&root.join("rq1-cup"))?;
    let grid = LongTable::read(&root.join("rq1-demos"))?;
    let mut out = Vec::new();
    for (llm, oracle) in [
        ("masked-llm", "masked-oracle"),
        ("explicit-llm", "explicit-oracle"),
    ] {
        for demos in CUP_DEMOS {
            for phase in FIG3_PHASES {
                let finding = format!(
                    "{} with R20 restored, {demos} demonstration{}, {}: gain over the uncorrected masks; share of the gap to {} closed",
                    paper_name(llm),
                    if demos == 1 { "" } else { "s" },
                    phase_description(phase),
                    paper_name(oracle)
                );
                let value = match (&cup, &grid) {
                    (Some(cup), Some(grid)) => {
                        let fixed = cup.per_seed(
                            Cell {
                                corrected: true,
                                ..Cell::new(llm, demos, phase)
                            },
                            Metric::WinRate,
                        );
                        let plain = grid.per_seed(Cell::new(llm, demos, phase), Metric::WinRate);
                        let best = grid.per_seed(Cell::new(oracle, demos, phase), Metric::WinRate);
                        let seeds: Vec<u64> = fixed
                            .keys()
                            .filter(|s| plain.contains_key(s) && best.contains_key(s))
                            .copied()
                            .collect();
                        let pick = |m: &BTreeMap<u64, f64>| -> Vec<f64> {
                            seeds.iter().map(|s| m[s]).collect()
                        };
                        let (f, p, o) = (pick(&fixed), pick(&plain), pick(&best));
                        match ordering(&f, &p) {
                            None => format!(
                                "not committed: corrected, uncorrected and oracle runs on 2 matched seeds ({} now)",
                                seeds.len()
                            ),
                            Some(gain) if mean(&o) - mean(&p) < 0.01 => format!(
                                "gain {} ({}); no gap to close (oracle {:.3}, uncorrected {:.3})",
                                ordering_text(&gain),
                                gain.verdict.name(),
                                mean(&o),
                                mean(&p)
                            ),
                            Some(gain) => {
                                // The share closed, (corrected - uncorrected) / (oracle -
                                // uncorrected): a ratio of paired means, Fieller's interval.
                                let gained: Vec<f64> =
                                    f.iter().zip(&p).map(|(x, y)| x - y).collect();
                                let gap: Vec<f64> = o.iter().zip(&p).map(|(x, y)| x - y).collect();
                                let (share, iv) = fieller_ratio(&gained, &gap, COVERAGE)
                                    .expect("2 or more seeds");
                                let interval = match iv {
                                    Some((lo, hi)) => {
                                        format!("[{}, {}]", percent_plain(lo), percent_plain(hi))
                                    }
                                    None => "(interval unbounded)".into(),
                                };
                                format!(
                                    "gain {} ({}); gap closed {} {interval} (uncorrected {:.3}, corrected {:.3}, oracle {:.3})",
                                    ordering_text(&gain),
                                    gain.verdict.name(),
                                    percent_plain(share),
                                    mean(&p),
                                    mean(&f),
                                    mean(&o)
                                )
                            }
                        }
                    }
                    (None, _) => "not committed: rq1-cup".into(),
                    (_, None) => "not committed: rq1-demos".into(),
                };
                out.push(Finding {
                    finding,
                    value,
                    source: "rq1-cup, rq1-demos".into(),
                });
            }
        }
    }
    Ok(out)
}

pub(super) fn percent_plain(x: f64) -> String {
    format!("{:.0}%", 100.0 * x)
}

/// From Table I's mask errors (`table1.json`): in how many of the preferences that weight the
/// cup feature the release's clear-instruction GPT-4o masks leave out its dimension, of how
/// many; `None` without the file.
pub fn cup_misses(path: &Path) -> Result<Option<(u64, u64)>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let row = v["mask_errors"]
        .as_array()
        .and_then(|rows| {
            rows.iter().find(|r| {
                r["source"].as_str() == Some("recorded GPT-4o (release)")
                    && r["instructions"].as_str() == Some("clear, all 242 preferences")
            })
        })
        .and_then(|r| {
            r["errors"]["features"]
                .as_array()?
                .iter()
                .find(|f| f["feature"].as_str() == Some("coffee"))
        });
    let Some(f) = row else {
        bail!(
            "{}: no mask_errors row for the release's clear GPT-4o masks' coffee feature",
            path.display()
        );
    };
    match (f["absent"].as_u64(), f["weighted"].as_u64()) {
        (Some(a), Some(w)) => Ok(Some((a, w))),
        _ => bail!(
            "{}: the coffee row has no absent / weighted counts",
            path.display()
        ),
    }
}
