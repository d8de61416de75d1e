//! Findings beyond the paper's claims, read from the committed results, for the end of
//! `CLAIMS.md`: the corrected cup mask and what it changes, and what the language conditioning
//! adds (the release's no-language ablations).

use super::long_table::{Cell, LongTable, Metric};
use super::rules::{ordering, ordering_text};
use super::sources;
use crate::analysis::stats::COVERAGE;
use crate::analysis::stats::{fieller_ratio, mean};
use crate::records::FIG3_DEMOS;
use crate::records::FIG3_PHASES;
use crate::records::{paper_name, phase_description};
use anyhow::{Context, Result, bail};
use mirl_learn::method::{MethodId, registered};
use mirl_learn::model::Conditioning;
use mirl_learn::phase::EvalPhase;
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
pub(super) const CUP_DEMOS: [usize; 4] = [1, 5, 10, 50];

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

/// A method's no-language ablation in the registry and the method it ablates: the paper's
/// method of the same mask role and origin with language conditioning.
fn ablations() -> Vec<(MethodId, MethodId)> {
    let all = registered();
    all.iter()
        .filter(|p| p.info().conditioning == Conditioning::None)
        .filter_map(|ablation| {
            let a = ablation.info();
            all.iter()
                .find(|p| {
                    let p = p.info();
                    p.is_paper()
                        && p.conditioning == Conditioning::Language
                        && p.role == a.role
                        && p.origin == a.origin
                })
                .map(|with| (*with, *ablation))
        })
        .collect()
}

/// Where the ablations were run: the setting's name, the results directories of the
/// language-conditioned runs and of the ablations, the demonstration count and the phases.
type AblationSetting = (
    &'static str,
    &'static str,
    &'static str,
    usize,
    &'static [EvalPhase],
);

/// The ablations' settings: simulation at the paper's protocol (Fig. 3's count and phases,
/// paired with `results/rq1-protocol`) and the real robot (RQ3's recorded demonstrations, the
/// train preferences after pretraining and the test preferences zero-shot, paired with
/// `results/rq3`).
pub(super) const ABLATION_SETTINGS: [AblationSetting; 2] = [
    (
        "simulation",
        sources::PROTOCOL,
        sources::NO_LANGUAGE,
        FIG3_DEMOS,
        &FIG3_PHASES,
    ),
    (
        "real robot",
        sources::RQ3,
        sources::RQ3_NO_LANGUAGE,
        sources::RQ3_DEMOS,
        &[EvalPhase::Pretrain, EvalPhase::ZeroShot],
    ),
];

/// What the language conditioning adds: per method with a no-language ablation in the registry
/// (`MethodInfo::conditioning`), per setting and phase, the language-conditioned method's win rate
/// minus its ablation's, paired over the seeds both ran, with the ordering's interval and
/// verdict.
pub fn language_findings(root: &Path) -> Result<Vec<Finding>> {
    let mut out = Vec::new();
    for (setting, with_dir, without_dir, demos, phases) in ABLATION_SETTINGS {
        let with_table = LongTable::read(&root.join(with_dir))?;
        let without_table = LongTable::read(&root.join(without_dir))?;
        for (with, without) in ablations() {
            for &phase in phases {
                let finding = format!(
                    "{setting}, {}: {} minus {}",
                    phase_description(phase),
                    paper_name(with.as_str()),
                    paper_name(without.as_str())
                );
                let value = match (&with_table, &without_table) {
                    (Some(w), Some(wo)) => {
                        let a = w.per_seed(Cell::new(with.as_str(), demos, phase), Metric::WinRate);
                        let b =
                            wo.per_seed(Cell::new(without.as_str(), demos, phase), Metric::WinRate);
                        let seeds: Vec<u64> =
                            a.keys().filter(|s| b.contains_key(s)).copied().collect();
                        let pick = |m: &BTreeMap<u64, f64>| -> Vec<f64> {
                            seeds.iter().map(|s| m[s]).collect()
                        };
                        let (a, b) = (pick(&a), pick(&b));
                        match ordering(&a, &b) {
                            None => format!(
                                "not committed: runs of both on 2 matched seeds ({} now)",
                                seeds.len()
                            ),
                            Some(o) => format!(
                                "{} ({}); with language {:.3}, without {:.3}",
                                ordering_text(&o),
                                o.verdict.name(),
                                mean(&a),
                                mean(&b)
                            ),
                        }
                    }
                    (None, _) => format!("not committed: {with_dir}"),
                    (_, None) => format!("not committed: {without_dir}"),
                };
                out.push(Finding {
                    finding,
                    value,
                    source: format!("{with_dir}, {without_dir}"),
                });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_ablation_pairs_with_the_method_of_its_mask_role_and_origin() {
        let pairs: Vec<(&str, &str)> = ablations()
            .iter()
            .map(|(w, wo)| (w.as_str(), wo.as_str()))
            .collect();
        assert_eq!(
            pairs,
            [
                ("lcrl", "meirl_no_lang"),
                ("explicit-oracle", "explicitmask_no_lang"),
                ("masked-oracle", "maskedrl_no_lang"),
            ]
        );
    }

    #[test]
    fn language_findings_pair_by_seed_and_name_what_is_missing() {
        let root = tempfile::tempdir().unwrap();
        let head = "method,instructions,mask_source,lambda,seed,demos,phase,preference,density,win_rate,reward_variance,regret\n";
        let write = |dir: &str, rows: &[(&str, u64, f64)]| {
            let tables = root.path().join(dir).join("tables");
            std::fs::create_dir_all(&tables).unwrap();
            let mut text = head.to_string();
            for (m, seed, w) in rows {
                for phase in ["pretrain", "finetuned"] {
                    text.push_str(&format!(
                        "{m},clear,oracle,,{seed},10,{phase},1_0_0_0_0,sparse,{w},0.0,0.0\n"
                    ));
                }
            }
            std::fs::write(tables.join("runs_long.csv"), text).unwrap();
        };
        // With language 0.05 above on every seed but for noise; seed 4 has no ablation.
        write(
            sources::PROTOCOL,
            &[
                ("lcrl", 1, 0.60),
                ("lcrl", 2, 0.62),
                ("lcrl", 3, 0.61),
                ("lcrl", 4, 0.90),
            ],
        );
        write(
            sources::NO_LANGUAGE,
            &[
                ("meirl_no_lang", 1, 0.55),
                ("meirl_no_lang", 2, 0.56),
                ("meirl_no_lang", 3, 0.57),
            ],
        );
        let f = language_findings(root.path()).unwrap();
        assert_eq!(f.len(), 12);
        assert!(
            f[0].finding.starts_with("simulation, train"),
            "{}",
            f[0].finding
        );
        assert!(
            f[0].value.contains("3 seeds") && f[0].value.contains("confirmed"),
            "{}",
            f[0].value
        );
        assert!(
            f[0].value.contains("with language 0.610, without 0.560"),
            "{}",
            f[0].value
        );
        // The explicit mask has no runs in either table.
        assert!(f[2].value.starts_with("not committed"), "{}", f[2].value);
        assert_eq!(f[6].value, "not committed: rq3");
    }
}
