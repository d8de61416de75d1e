//! Table I's rows: the recorded round of LLM masks against the paper's mean of five rounds,
//! judged within one round's spread ([`table1_bands`]).

use super::rules::signed;
use super::verdict::{Claim, Verdict, missing};
use crate::analysis::stats::t_quantile;
use anyhow::{Context, Result};
use std::path::Path;

/// `table1.json`, parsed; `None` when it is not committed.
pub(super) fn read_table1(path: &Path) -> Result<Option<serde_json::Value>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(Some(
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?,
    ))
}

/// The rounds the paper's Table I averages ("standard errors across five runs").
pub(super) const TABLE1_ROUNDS: usize = 5;

/// The 90% band of one round about the mean of [`TABLE1_ROUNDS`] rounds whose reported ± is `pm`:
/// a prediction interval, t(0.95, n - 1) s sqrt(1 + 1/n) with s the rounds' SD. Reading ± as
/// the SE (the paper's words), s = pm sqrt(n), so the band is t pm sqrt(n + 1); reading it as
/// the SD, t pm sqrt(1 + 1/n). Returns (SE reading, SD reading).
pub fn table1_bands(pm: f64) -> (f64, f64) {
    let n = TABLE1_ROUNDS as f64;
    let t = t_quantile(0.95, n - 1.0);
    (t * pm * (n + 1.0).sqrt(), t * pm * (1.0 + 1.0 / n).sqrt())
}

/// One recorded round's value against the paper's mean of [`TABLE1_ROUNDS`] rounds with ± `pm`,
/// under both readings of ± ([`table1_bands`]): *confirmed* inside both bands, *consistent but
/// imprecise* inside the SE reading's band only (the verdict depends on the reading, and says
/// so), otherwise *larger* or *smaller than the paper*.
pub fn table1_verdict(ours: f64, paper: f64, pm: f64) -> (Verdict, &'static str) {
    let (band_se, band_sd) = table1_bands(pm);
    let off = (ours - paper).abs();
    if off <= band_sd {
        (Verdict::Confirmed, "")
    } else if off <= band_se {
        (
            Verdict::Imprecise,
            "; inside the band reading ± as the SE, outside reading it as the SD: the verdict depends on the reading",
        )
    } else if ours > paper {
        (Verdict::Larger, "; outside both bands")
    } else {
        (Verdict::Smaller, "; outside both bands")
    }
}

pub(super) fn table1(rows: Option<&serde_json::Value>, out: &mut Vec<Claim>) {
    for (instructions, source, f1, se) in [
        ("clear", "recorded GPT-4o (release)", 0.882, 0.010),
        (
            "disambiguated",
            "recorded GPT-5 + GPT-4o (release)",
            0.783,
            0.009,
        ),
        ("ambiguous", "recorded GPT-4o (release)", 0.670, 0.005),
    ] {
        let want = format!("{instructions}, RQ2 preferences");
        let found = rows.and_then(|v| {
            v["masks"].as_array()?.iter().find(|r| {
                r["source"].as_str() == Some(source) && r["instructions"].as_str() == Some(&want)
            })
        });
        let (value, verdict) = match found.and_then(|r| {
            Some((
                r["f1"].as_f64()?,
                r["precision"].as_f64()?,
                r["recall"].as_f64()?,
                r["masks"].as_u64()?,
            ))
        }) {
            None => missing(&format!("table1 row {source:?}, {want:?}")),
            Some((ours, precision, recall, masks)) => {
                // The same source's masks of every preference, where the table has them (the
                // paper's set is RQ2's preferences; clear instructions exist for all 242).
                let all = rows.and_then(|v| {
                    v["masks"].as_array()?.iter().find_map(|r| {
                        (r["source"].as_str() == Some(source)
                            && r["instructions"].as_str()
                                == Some(&format!("{instructions}, all 242 preferences")))
                        .then(|| r["f1"].as_f64())
                        .flatten()
                    })
                });
                let all = all.map_or(String::new(), |a| format!("; all 242 preferences {a:.3}"));
                let (band_se, band_sd) = table1_bands(se);
                let (verdict, why) = table1_verdict(ours, f1, se);
                (
                    format!(
                        "{ours:.3} (precision {precision:.3}, recall {recall:.3}; {masks} masks, one recorded round; {} from the paper's; \
                         one round's 90% band ±{band_se:.3} reading ± as the SE of {TABLE1_ROUNDS} rounds, ±{band_sd:.3} reading it as their SD{all}){why}",
                        signed(ours - f1)
                    ),
                    verdict,
                )
            }
        };
        out.push(Claim {
            section: "Table I",
            claim: format!(
                "F1 of the LLM's state masks from {instructions} instructions ({source})"
            ),
            paper: format!("{f1:.3} ± {se:.3} ({instructions} row, RQ2's preferences)"),
            value,
            verdict,
            source: "table1".into(),
            p_value: None,
        });
    }
}
