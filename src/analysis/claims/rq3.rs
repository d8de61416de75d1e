//! RQ3's rows (the real robot): Masked IRL against every baseline on win rate, reward variance
//! and regret, as families, and the paper's sentence as one family.

use super::long_table::{Cell, LongTable, Metric, paired};
use super::rules::{
    FamilyCell, relative_change, relative_value, scientific, signed, with_seeds_needed,
};
use super::sources::{self, RQ3_DEMOS};
use super::statements;
use super::verdict::{Claim, missing};
use crate::records::paper_name;
use mirl_learn::phase::EvalPhase;

/// RQ3's "higher average win rates and lower reward variance than all baselines": per Masked
/// IRL method and metric one row, a family of its three baselines (Holm within the row, as
/// [`statements::family_row`] judges), then the paper's sentence as one family of all twelve.
///
/// Long: the two metrics' cells of both Masked IRL methods built in one loop, so that the
/// twelve-cell family is the union of the four rows' cells by construction.
pub(super) fn rq3(t: Option<&LongTable>, out: &mut Vec<Claim>) -> Claim {
    let phase = EvalPhase::ZeroShot;
    let baselines = ["lcrl", "explicit-oracle", "explicit-llm"];
    let paper = "\"Masked IRL achieves higher average win rates and lower reward variance than all baselines\"";
    let mut sentence: Vec<FamilyCell> = Vec::new();
    for masked in ["masked-oracle", "masked-llm"] {
        for (metric, what, higher) in [
            (Metric::WinRate, "highest win rate", true),
            (Metric::RewardVariance, "lowest reward variance", false),
        ] {
            // Per baseline the pair whose difference is the claimed direction: (it, baseline)
            // for the win rate, (baseline, it) for the variance.
            let cells: Vec<FamilyCell> = baselines
                .iter()
                .map(|b| {
                    let pair = t.and_then(|t| {
                        let mine = t.per_seed(Cell::new(masked, RQ3_DEMOS, phase), metric);
                        let theirs = t.per_seed(Cell::new(b, RQ3_DEMOS, phase), metric);
                        let (a, c) = if higher {
                            paired(&mine, &theirs)
                        } else {
                            paired(&theirs, &mine)
                        };
                        (a.len() >= 2).then_some((a, c))
                    });
                    (format!("vs {}", paper_name(b)), pair)
                })
                .collect();
            sentence.extend(cells.iter().map(|(label, pair)| {
                (
                    format!(
                        "{} {label} ({})",
                        paper_name(masked),
                        if higher { "win rate" } else { "variance" }
                    ),
                    pair.clone(),
                )
            }));
            let claim = format!(
                "{} has the {what} of all methods, real robot, zero-shot on the test preferences{}",
                paper_name(masked),
                if higher { "" } else { " (baseline minus it)" }
            );
            let row = statements::family_row(
                &cells,
                statements::FamilyRow {
                    section: "RQ3",
                    claim,
                    paper: format!("{paper} ({what})"),
                    source: sources::RQ3,
                    margin: 0.0,
                    number: if higher { signed } else { scientific },
                },
            );
            out.push(row);
        }
    }
    let family = statements::family_row(
        &sentence,
        statements::FamilyRow {
            section: "RQ3",
            claim: "The family: both Masked IRL methods above every baseline on win rate and below on reward variance (the four rows above as one family of 12)".into(),
            paper: paper.into(),
            source: sources::RQ3,
            margin: 0.0,
            number: scientific,
        },
    );
    for (masked, paper_value) in [("masked-oracle", -0.594), ("masked-llm", -0.448)] {
        let (value, verdict) = match t {
            None => missing(sources::RQ3),
            Some(t) => {
                let (a, b) = t.paired(
                    Cell::new(masked, RQ3_DEMOS, phase),
                    Cell::new("lcrl", RQ3_DEMOS, phase),
                    Metric::Regret,
                );
                match relative_change(&a, &b) {
                    Some(change) => with_seeds_needed(
                        relative_value(change, a.len(), paper_value, ""),
                        &a,
                        &b,
                        paper_value,
                    ),
                    None => missing(&format!("{masked} and lcrl on 2 matched seeds")),
                }
            }
        };
        out.push(Claim {
            section: "RQ3",
            claim: format!(
                "Regret of {} relative to LC-RL, real robot, zero-shot on the test preferences",
                paper_name(masked)
            ),
            paper: format!(
                "{:.1}% (\"59.4% and 44.8% lower average reward regret\")",
                100.0 * paper_value
            ),
            value,
            verdict,
            source: sources::RQ3.into(),
            p_value: None,
        });
    }
    family
}
