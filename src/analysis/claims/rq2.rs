//! RQ2's rows: disambiguated above ambiguous instructions for all methods (one family), and
//! Masked IRL (LLM) with them over LC-RL with ambiguous ones.

use super::long_table::{Cell, LongTable, Metric};
use super::rules::{
    Family, FamilyCell, family_claims, relative_change, relative_value, signed, with_seeds_needed,
};
use super::sources::RQ2;
use super::verdict::{Claim, missing};
use crate::analysis::stats::mean;
use crate::records::FIG3_DEMOS;
use crate::records::paper_name;
use mirl_learn::phase::EvalPhase;

/// RQ2 as the paper states it: "using disambiguated language improves performance for all
/// methods", one family of the three methods' paired DI-minus-AI cells ([`family_claims`]),
/// then the 21.4% of Masked IRL (LLM) with DI over LC-RL with AI.
pub(super) fn rq2(t: Option<&LongTable>, out: &mut Vec<Claim>) {
    let test = EvalPhase::Finetuned;
    let cell = |method, instructions| Cell {
        instructions,
        ..Cell::new(method, FIG3_DEMOS, test)
    };
    let cells: Vec<FamilyCell> = ["lcrl", "explicit-llm", "masked-llm"]
        .into_iter()
        .map(|method| {
            let claim = format!(
                "{}: disambiguated above ambiguous instructions, test after fine-tuning",
                paper_name(method)
            );
            let pair = t.and_then(|t| {
                let (a, b) = t.paired(
                    cell(method, "disambiguated"),
                    cell(method, "ambiguous"),
                    Metric::WinRate,
                );
                (a.len() >= 2).then_some((a, b))
            });
            (claim, pair)
        })
        .collect();
    out.extend(family_claims(
        &cells,
        Family {
            section: "RQ2",
            paper: "\"On test preferences, using disambiguated language improves performance for all methods\"",
            source: RQ2,
            claim: "The family: disambiguated above ambiguous instructions for every method above",
        },
    ));
    let (value, verdict) = match t {
        None => missing(RQ2),
        Some(t) => {
            let (a, b) = t.paired(
                cell("masked-llm", "disambiguated"),
                cell("lcrl", "ambiguous"),
                Metric::WinRate,
            );
            match relative_change(&a, &b) {
                Some(change) => with_seeds_needed(
                    relative_value(
                        change,
                        a.len(),
                        0.214,
                        &format!(" (absolute {})", signed(mean(&a) - mean(&b))),
                    ),
                    &a,
                    &b,
                    0.214,
                ),
                None => missing("masked-llm DI and lcrl AI on 2 matched seeds"),
            }
        }
    };
    out.push(Claim {
        section: "RQ2",
        claim: "Masked IRL (LLM) with disambiguated instructions against LC-RL with ambiguous ones: relative win rate, test after fine-tuning".into(),
        paper: "\"21.4% higher average win rate than LC-RL trained with ambiguous instructions\"".into(),
        value,
        verdict,
        source: RQ2.into(),
        p_value: None,
    });
}
