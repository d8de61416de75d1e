//! The results section's statements that carry no digit of their own (issue #36): "matches or
//! outperforms", "a larger area under the win rate curve", "both outperform LC-RL", "stable
//! gains", Fig. 4's and Fig. 5's captions, Table I beyond F1 and the conclusion's "up to 4.7
//! times fewer demonstrations". Each is judged by a rule of the file's header: most are families
//! written as one row each ([`family_row`]: Holm within the row), with a non-inferiority margin
//! where the paper says "matches".

use super::long_table::{Cell, LongTable, Metric};
use super::rules::{FamilyCell, percent, scientific, signed};
use super::sources::{self, RQ3_DEMOS};
use super::sources::{GRID, PROTOCOL};
use super::table1::table1_bands;
use super::verdict::{Claim, FAMILY_ALPHA, RELATIVE_PRECISION, Verdict, judge, missing};
use crate::analysis::stats::COVERAGE;
use crate::analysis::stats::{holm, mean, t_quantile};
use crate::records::FIG3_DEMOS;
use crate::records::paper_name;
use mirl_learn::phase::EvalPhase;

/// The non-inferiority margin of "matches or outperforms" (win rate): a cell matches LC-RL
/// unless it falls below it by more than this. Fixed here, before the 10-seed runs: a third of
/// the smallest method gap the paper's Fig. 3 is read for (about 0.1 of win rate).
pub const NON_INFERIORITY_MARGIN: f64 = 0.03;

/// A family judged in one row: each cell's paired difference (it minus its baseline, plus
/// `margin`) tested one-sided at [`FAMILY_ALPHA`] both ways, each way Holm-adjusted within the
/// row. A cell is confirmed when "above -margin" survives, contradicted when "below -margin"
/// does; the row is confirmed when every cell is, contradicted when one is. `number` writes the
/// differences.
pub(super) struct FamilyRow<'a> {
    pub section: &'static str,
    pub claim: String,
    pub paper: String,
    pub source: &'a str,
    pub margin: f64,
    pub number: fn(f64) -> String,
}

/// The one row of a family ([`FamilyRow`]); no cell is judged until every cell is measured.
///
/// Long: the Holm step-down, the verdict and the row's measured-value text, which quotes the
/// cells in the order the step-down took them.
pub(super) fn family_row(cells: &[FamilyCell], row: FamilyRow<'_>) -> Claim {
    let m = cells.len();
    let missing_cells: Vec<&str> = cells
        .iter()
        .filter(|(_, p)| p.is_none())
        .map(|(c, _)| c.as_str())
        .collect();
    let mut p_value = None;
    let (value, verdict) = if !missing_cells.is_empty() {
        missing(&format!(
            "{}: {} of the {m} cells on 2 matched seeds ({})",
            row.source,
            missing_cells.len(),
            missing_cells.join("; ")
        ))
    } else {
        let diffs: Vec<Vec<f64>> = cells
            .iter()
            .map(|(_, p)| {
                let (a, b) = p.as_ref().expect("measured");
                a.iter().zip(b).map(|(x, y)| x - y + row.margin).collect()
            })
            .collect();
        let (raw_above, raw_below) = super::rules::one_sided_ps(&diffs);
        let (above, below) = (holm(&raw_above), holm(&raw_below));
        let verdicts: Vec<Verdict> = (0..m)
            .map(|k| super::rules::holm_verdict(above[k], below[k]))
            .collect();
        let count = |v: Verdict| verdicts.iter().filter(|x| **x == v).count();
        let verdict = if count(Verdict::Contradicted) > 0 {
            Verdict::Contradicted
        } else if count(Verdict::Confirmed) == m {
            Verdict::Confirmed
        } else {
            Verdict::Inconclusive
        };
        let (p_all_above, p_any_below) = super::rules::family_p(&above, &below);
        p_value = super::rules::decided_p(verdict, p_all_above, p_any_below);
        let seeds: Vec<usize> = cells
            .iter()
            .map(|(_, p)| p.as_ref().expect("measured").0.len())
            .collect();
        let (lo, hi) = (
            *seeds.iter().min().expect("cells"),
            *seeds.iter().max().expect("cells"),
        );
        let seeds = if lo == hi {
            format!("{lo} seeds")
        } else {
            format!("{lo} to {hi} seeds")
        };
        let margin = if row.margin > 0.0 {
            format!(", tested against -{} (the margin)", row.margin)
        } else {
            String::new()
        };
        // Intervals at each cell's Holm step, on the shifted differences, shifted back.
        let steps = super::rules::holm_step_intervals(&diffs);
        let detail: Vec<String> = cells
            .iter()
            .enumerate()
            .map(|(k, (label, p))| {
                let (a, b) = p.as_ref().expect("measured");
                let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
                let (lo, hi) = steps[k];
                format!(
                    "{label} {} [{}, {}] (p {:.3} / {:.3}: {})",
                    (row.number)(mean(&d)),
                    (row.number)(lo - row.margin),
                    (row.number)(hi - row.margin),
                    above[k],
                    below[k],
                    verdicts[k].name()
                )
            })
            .collect();
        let needed = if verdict == Verdict::Inconclusive {
            let raw: Vec<Vec<f64>> = diffs
                .iter()
                .map(|d| d.iter().map(|x| x - row.margin).collect())
                .collect();
            let (_, n) =
                super::power::family_seeds(&raw, row.margin, super::rules::row_seed(&row.claim));
            super::power::text(n)
        } else {
            String::new()
        };
        (
            format!(
                "{} of {m} cells confirmed, {} contradicted, {} inconclusive ({seeds}; mean difference{margin}, \
                 its interval at the cell's Holm step, Holm-adjusted one-sided p above / below, {FAMILY_ALPHA} each way): {}",
                count(Verdict::Confirmed),
                count(Verdict::Contradicted),
                count(Verdict::Inconclusive),
                detail.join("; ")
            ) + &needed,
            verdict,
        )
    };
    Claim {
        section: row.section,
        claim: row.claim,
        paper: row.paper,
        value,
        verdict,
        source: row.source.into(),
        p_value,
    }
}

/// The paired per-seed values of two cells, when 2 or more seeds match.
fn pair(
    t: Option<&LongTable>,
    a: Cell<'_>,
    b: Cell<'_>,
    metric: Metric,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let (x, y) = t?.paired(a, b, metric);
    (x.len() >= 2).then_some((x, y))
}

/// Short names of the two Fig. 3 phases.
fn phase_short(phase: EvalPhase) -> &'static str {
    match phase {
        EvalPhase::Pretrain => "train",
        _ => "test fine-tuned",
    }
}

/// RQ1's statements: "matches or outperforms" on Fig. 3's cells (non-inferiority at
/// [`NON_INFERIORITY_MARGIN`]), "both outperform LC-RL when oracle masks are provided", the area
/// under the demonstration curve, and "stable gains over LC-RL" with the LLM masks.
///
/// Long: one block per statement, each building its family's cells and row in the order the
/// rows appear in CLAIMS.md.
pub(super) fn rq1(protocol: Option<&LongTable>, grid: Option<&LongTable>, out: &mut Vec<Claim>) {
    // 1. "consistently matches or outperforms ... across different reward densities, both for
    //    train and test preferences", Oracle and LLM masks: Fig. 3's 12 cells.
    let mut cells: Vec<FamilyCell> = Vec::new();
    for masked in ["masked-oracle", "masked-llm"] {
        for phase in super::FIG3_PHASES {
            for density in crate::records::DENSITIES {
                let cell = |m| Cell {
                    density: Some(density),
                    ..Cell::new(m, FIG3_DEMOS, phase)
                };
                let mask = if masked == "masked-oracle" {
                    "Oracle"
                } else {
                    "LLM"
                };
                cells.push((
                    format!("{mask}, {}, {density}", phase_short(phase)),
                    pair(protocol, cell(masked), cell("lcrl"), Metric::WinRate),
                ));
            }
        }
    }
    out.push(family_row(
        &cells,
        FamilyRow {
            section: "RQ1",
            claim: format!(
                "Masked IRL (Oracle and LLM) matches or outperforms LC-RL in every Fig. 3 cell (win rate no more than {NON_INFERIORITY_MARGIN} below), {FIG3_DEMOS} demonstrations"
            ),
            paper: "\"Masked IRL with both Oracle and LLM-generated masks consistently matches or outperforms the language-conditioned baseline (LC-RL) across different reward densities, both for train and test preferences\"".into(),
            source: PROTOCOL,
            margin: NON_INFERIORITY_MARGIN,
            number: signed,
        },
    ));
    // 3. "Both explicit masking and Masked IRL outperform LC-RL when oracle masks are provided":
    //    all preferences of each phase.
    let mut cells: Vec<FamilyCell> = Vec::new();
    for method in ["explicit-oracle", "masked-oracle"] {
        for phase in super::FIG3_PHASES {
            cells.push((
                format!("{}, {}", paper_name(method), phase_short(phase)),
                pair(
                    protocol,
                    Cell::new(method, FIG3_DEMOS, phase),
                    Cell::new("lcrl", FIG3_DEMOS, phase),
                    Metric::WinRate,
                ),
            ));
        }
    }
    out.push(family_row(
        &cells,
        FamilyRow {
            section: "RQ1",
            claim: format!(
                "Explicit Mask (Oracle) and Masked IRL (Oracle) both above LC-RL, train and test, all preferences, {FIG3_DEMOS} demonstrations"
            ),
            paper: "\"Both explicit masking and Masked IRL outperform LC-RL when oracle masks are provided\"".into(),
            source: PROTOCOL,
            margin: 0.0,
            number: signed,
        },
    ));
    // 2. "a larger area under the win rate curve as the number of demonstrations increases":
    //    per seed, the mean win rate over the log-spaced counts both methods ran at (trapezoids
    //    over ln(demonstrations), divided by the range), Masked IRL minus each baseline with the
    //    same masks.
    let mut cells: Vec<FamilyCell> = Vec::new();
    for (masked, baseline) in [
        ("masked-oracle", "lcrl"),
        ("masked-oracle", "explicit-oracle"),
        ("masked-llm", "lcrl"),
        ("masked-llm", "explicit-llm"),
    ] {
        for phase in super::FIG3_PHASES {
            let label = format!(
                "{} vs {}, {}",
                paper_name(masked),
                paper_name(baseline),
                phase_short(phase)
            );
            cells.push((
                label,
                grid.and_then(|g| area_pair(g, masked, baseline, phase)),
            ));
        }
    }
    out.push(family_row(
        &cells,
        FamilyRow {
            section: "RQ1",
            claim: "Masked IRL has a larger area under the win-rate-against-demonstrations curve than LC-RL and than Explicit Mask with the same masks (mean win rate over ln(demonstrations), 1 to 50)".into(),
            paper: "\"Masked IRL has a larger area under the win rate curve as the number of demonstrations increases\"".into(),
            source: GRID,
            margin: 0.0,
            number: signed,
        },
    ));
    // 4. "Masked IRL remains robust with LLM masks ... yielding stable gains over LC-RL": above
    //    LC-RL at every demonstration count the LLM masks ran at.
    let mut cells: Vec<FamilyCell> = Vec::new();
    for demos in [1, 5, 10, 50] {
        for phase in super::FIG3_PHASES {
            cells.push((
                format!("{demos} demonstrations, {}", phase_short(phase)),
                pair(
                    grid,
                    Cell::new("masked-llm", demos, phase),
                    Cell::new("lcrl", demos, phase),
                    Metric::WinRate,
                ),
            ));
        }
    }
    out.push(family_row(
        &cells,
        FamilyRow {
            section: "RQ1",
            claim: "Masked IRL (LLM) above LC-RL at every demonstration count from 1 to 50, train and test".into(),
            paper: "\"Masked IRL remains robust with LLM masks ... yielding stable gains over LC-RL\"".into(),
            source: GRID,
            margin: 0.0,
            number: signed,
        },
    ));
}

/// Per seed, the area under the win rate against ln(demonstrations) (normalised by the range,
/// so a mean win rate) of `masked` and `baseline`, on the counts both ran at; seeds that lack a
/// count are left out. `None` with fewer than 2 counts or 2 seeds.
fn area_pair(
    t: &LongTable,
    masked: &str,
    baseline: &str,
    phase: EvalPhase,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let counts: Vec<usize> = t
        .demo_counts(masked)
        .into_iter()
        .filter(|d| t.demo_counts(baseline).contains(d))
        .collect();
    if counts.len() < 2 {
        return None;
    }
    let area = |method: &str| -> std::collections::BTreeMap<u64, f64> {
        let per_count: Vec<_> = counts
            .iter()
            .map(|&d| t.per_seed(Cell::new(method, d, phase), Metric::WinRate))
            .collect();
        let seeds: Vec<u64> = per_count[0].keys().copied().collect();
        seeds
            .into_iter()
            .filter_map(|s| {
                let ys: Vec<f64> = per_count
                    .iter()
                    .map(|m| m.get(&s).copied())
                    .collect::<Option<_>>()?;
                Some((s, crate::analysis::efficiency::log_area(&counts, &ys)))
            })
            .collect()
    };
    let (a, b) = super::long_table::paired(&area(masked), &area(baseline));
    (a.len() >= 2).then_some((a, b))
}

/// RQ2's Fig. 4 caption: both mask methods significantly above LC-RL on the train preferences
/// (with the same instructions, ambiguous and disambiguated), and Masked IRL (LLM) with
/// disambiguated instructions the highest of all six configurations on the test preferences.
pub(super) fn rq2(t: Option<&LongTable>, source: &str, out: &mut Vec<Claim>) {
    let cell = |method, instructions, phase| Cell {
        instructions,
        ..Cell::new(method, FIG3_DEMOS, phase)
    };
    let short = |i: &str| if i == "ambiguous" { "AI" } else { "DI" };
    let mut cells: Vec<FamilyCell> = Vec::new();
    for method in ["explicit-llm", "masked-llm"] {
        for instructions in ["ambiguous", "disambiguated"] {
            cells.push((
                format!("{} {}", paper_name(method), short(instructions)),
                pair(
                    t,
                    cell(method, instructions, EvalPhase::Pretrain),
                    cell("lcrl", instructions, EvalPhase::Pretrain),
                    Metric::WinRate,
                ),
            ));
        }
    }
    out.push(family_row(
        &cells,
        FamilyRow {
            section: "RQ2",
            claim: "Explicit Mask (LLM) and Masked IRL (LLM) above LC-RL on the train preferences after pretraining, with ambiguous and with disambiguated instructions".into(),
            paper: "Fig. 4: \"both Explicit Mask and Masked IRL significantly outperform LC-RL on train preferences\"".into(),
            source,
            margin: 0.0,
            number: signed,
        },
    ));
    let mut cells: Vec<FamilyCell> = Vec::new();
    for method in ["lcrl", "explicit-llm", "masked-llm"] {
        for instructions in ["ambiguous", "disambiguated"] {
            if method == "masked-llm" && instructions == "disambiguated" {
                continue;
            }
            cells.push((
                format!("vs {} {}", paper_name(method), short(instructions)),
                pair(
                    t,
                    cell("masked-llm", "disambiguated", EvalPhase::Finetuned),
                    cell(method, instructions, EvalPhase::Finetuned),
                    Metric::WinRate,
                ),
            ));
        }
    }
    out.push(family_row(
        &cells,
        FamilyRow {
            section: "RQ2",
            claim: "Masked IRL (LLM) with disambiguated instructions above each of the other five configurations, test after fine-tuning".into(),
            paper: "Fig. 4: \"Masked IRL using disambiguated instructions show the highest performance\" (on unseen test preferences)".into(),
            source,
            margin: 0.0,
            number: signed,
        },
    ));
}

/// RQ3's "significantly lower reward variance compared to LC-RL and Explicit Mask" and Fig.
/// 5's regret ordering, each a family of both Masked IRL methods against the three baselines
/// (baseline minus Masked IRL: positive is lower for Masked IRL).
pub(super) fn rq3(t: Option<&LongTable>, out: &mut Vec<Claim>) {
    let phase = EvalPhase::ZeroShot;
    for (metric, what, paper) in [
        (
            Metric::RewardVariance,
            "reward variance",
            "\"Masked IRL additionally shows significantly lower reward variance compared to LC-RL and Explicit Mask\"",
        ),
        (
            Metric::Regret,
            "regret",
            "Fig. 5's caption: \"lower win rates on optimized trajectories than baselines\" (its plot is the regret of the optimised trajectory: read as lower regret)",
        ),
    ] {
        let mut cells: Vec<FamilyCell> = Vec::new();
        for masked in ["masked-oracle", "masked-llm"] {
            for baseline in ["lcrl", "explicit-oracle", "explicit-llm"] {
                cells.push((
                    format!("{} vs {}", paper_name(masked), paper_name(baseline)),
                    pair(
                        t,
                        Cell::new(baseline, RQ3_DEMOS, phase),
                        Cell::new(masked, RQ3_DEMOS, phase),
                        metric,
                    ),
                ));
            }
        }
        let number: fn(f64) -> String = if metric == Metric::RewardVariance {
            scientific
        } else {
            signed
        };
        out.push(family_row(
            &cells,
            FamilyRow {
                section: "RQ3",
                claim: format!(
                    "Masked IRL (Oracle and LLM) has lower {what} than LC-RL, Explicit Mask (Oracle) and Explicit Mask (LLM), real robot, zero-shot on the test preferences (baseline minus it)"
                ),
                paper: paper.into(),
                source: sources::RQ3,
                margin: 0.0,
                number,
            },
        ));
    }
}

/// One recorded round's precision or recall as Table I's F1 rows are judged: inside one
/// round's 90% band about the paper's mean of five rounds ([`table1_bands`], reading ± as the
/// SE).
pub(super) fn table1_scores(rows: Option<&serde_json::Value>, out: &mut Vec<Claim>) {
    // The paper's Table I: (precision, its ±), (recall, its ±).
    for (instructions, source, precision, recall) in [
        (
            "clear",
            "recorded GPT-4o (release)",
            (0.789, 0.017),
            (1.000, 0.000),
        ),
        (
            "disambiguated",
            "recorded GPT-5 + GPT-4o (release)",
            (0.705, 0.001),
            (0.882, 0.024),
        ),
        (
            "ambiguous",
            "recorded GPT-4o (release)",
            (0.531, 0.003),
            (0.910, 0.009),
        ),
    ] {
        let row = table1_row(rows, source, instructions);
        for (metric, (paper, pm)) in [("precision", precision), ("recall", recall)] {
            let (value, verdict) = match row.and_then(|r| r[metric].as_f64()) {
                None => missing(&format!("table1 row {source:?}, {instructions}")),
                Some(ours) => {
                    let (band_se, band_sd) = table1_bands(pm);
                    let (verdict, why) = super::table1::table1_verdict(ours, paper, pm);
                    (
                        format!(
                            "{ours:.3} (one recorded round; {} from the paper's; one round's 90% band ±{band_se:.3} reading ± as the SE, ±{band_sd:.3} as the SD){why}",
                            signed(ours - paper)
                        ),
                        verdict,
                    )
                }
            };
            out.push(Claim {
                section: "Table I",
                claim: format!(
                    "{} of the LLM's state masks from {instructions} instructions ({source})",
                    capitalised(metric)
                ),
                paper: format!("{paper:.3} ± {pm:.3} ({instructions} row, RQ2's preferences)"),
                value,
                verdict,
                source: "table1".into(),
                p_value: None,
            });
        }
    }
    // "16.9% higher F1" (disambiguated over ambiguous): the recorded round's ratio, with a 90%
    // band from the two F1 bands (SE reading) combined on the log scale.
    let f1 = |source, instructions| {
        table1_row(rows, source, instructions).and_then(|r| r["f1"].as_f64())
    };
    let (value, verdict) = match (
        f1("recorded GPT-5 + GPT-4o (release)", "disambiguated"),
        f1("recorded GPT-4o (release)", "ambiguous"),
    ) {
        (Some(di), Some(ai)) => {
            let (band_di, _) = table1_bands(0.009);
            let (band_ai, _) = table1_bands(0.005);
            let r = di / ai;
            let half = ((band_di / di).powi(2) + (band_ai / ai).powi(2)).sqrt();
            let interval = (r * (-half).exp() - 1.0, r * half.exp() - 1.0);
            let (v, side) = judge(interval, 0.169, RELATIVE_PRECISION);
            (
                format!(
                    "{} [{}, {}] (F1 {di:.3} against {ai:.3}, one recorded round each; the band combines the two F1 bands){side}",
                    percent(r - 1.0),
                    percent(interval.0),
                    percent(interval.1)
                ),
                v,
            )
        }
        _ => missing("table1 rows of the disambiguated and ambiguous recorded masks"),
    };
    out.push(Claim {
        section: "Table I",
        claim:
            "F1 of the disambiguated instructions' masks relative to the ambiguous ones' (recorded)"
                .into(),
        paper:
            "\"disambiguated instructions show 16.9% higher F1 score than ambiguous instructions\""
                .into(),
        value,
        verdict,
        source: "table1".into(),
        p_value: None,
    });
    disambiguation(rows, out);
}

/// The disambiguation step's instruction accuracy (76.4%) and candidates per query (1.12),
/// from the recorded GPT-5 round: the accuracy with its 90% Wilson interval over the queries,
// Z_95 is the normal quantile of a 90% interval: checked when the crate compiles.
const _: () = assert!(
    COVERAGE == 0.90,
    "Z_95 is the normal quantile of a 90% interval"
);

/// the candidates with the 90% t interval over the answered queries (judged as numbers).
fn disambiguation(rows: Option<&serde_json::Value>, out: &mut Vec<Claim>) {
    let source = "recorded GPT-5 (release; the release's demonstrations)";
    let row = rows.and_then(|v| {
        v["disambiguation"]
            .as_array()?
            .iter()
            .find(|r| r["source"].as_str() == Some(source) && r["style"].as_str() == Some("all"))
    });
    let z = Z_95;
    let (value, verdict) = match row
        .and_then(|r| Some((r["accuracy"].as_f64()?, r["queries"].as_u64()?)))
    {
        None => missing("table1's disambiguation row of the recorded GPT-5 round"),
        Some((acc, n)) => {
            let interval = wilson(acc, n as f64, z);
            let (v, side) = judge(interval, 0.764, super::Precision::HalfWidth(0.05));
            (
                format!(
                    "{:.1}% [{:.1}%, {:.1}%] ({n} queries, one recorded round; a query is correct when its candidates hold the intended command exactly, the paper's \"semantically equivalent\" is a judgement){side}",
                    100.0 * acc,
                    100.0 * interval.0,
                    100.0 * interval.1
                ),
                v,
            )
        }
    };
    out.push(Claim {
        section: "Table I",
        claim: "Instruction accuracy of the disambiguation step (recorded GPT-5)".into(),
        paper: "76.4% (\"average instruction accuracy ... over the five rounds\")".into(),
        value,
        verdict,
        source: "table1".into(),
        p_value: None,
    });
    let (value, verdict) = match row.and_then(|r| {
        Some((
            r["candidates_per_query"].as_f64()?,
            r["candidates_sd"].as_f64(),
            r["queries"].as_u64()? - r["failures"].as_u64()?,
        ))
    }) {
        None => missing("table1's disambiguation row of the recorded GPT-5 round"),
        Some((_, None, _)) => missing("table1.json's candidates_sd (rewrite it with mirl table1)"),
        Some((c, Some(sd), n)) => {
            let half = t_quantile(0.5 + COVERAGE / 2.0, n as f64 - 1.0) * sd / (n as f64).sqrt();
            let interval = (c - half, c + half);
            // Relative to the paper's 1.12: the precision target of a relative change.
            let rel = (interval.0 / 1.12 - 1.0, interval.1 / 1.12 - 1.0);
            let (v, side) = judge(rel, 0.0, RELATIVE_PRECISION);
            (
                format!(
                    "{c:.3} [{:.3}, {:.3}] ({n} answered queries, one recorded round){side}",
                    interval.0, interval.1
                ),
                v,
            )
        }
    };
    out.push(Claim {
        section: "Table I",
        claim: "Candidates per ambiguous command-demonstration query (recorded GPT-5)".into(),
        paper: "1.12 (\"the average number of disambiguated instruction candidates per ambiguous command-demo pair\")".into(),
        value,
        verdict,
        source: "table1".into(),
        p_value: None,
    });
}

/// The standard normal's 0.95 quantile: the two-sided 90% ([`COVERAGE`]) normal interval.
pub const Z_95: f64 = 1.644_853_626_951_472_2;

/// The Wilson score interval of a proportion `p` of `n` at the normal quantile `z`.
pub fn wilson(p: f64, n: f64, z: f64) -> (f64, f64) {
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    (centre - half, centre + half)
}

fn table1_row<'a>(
    rows: Option<&'a serde_json::Value>,
    source: &str,
    instructions: &str,
) -> Option<&'a serde_json::Value> {
    let want = format!("{instructions}, RQ2 preferences");
    rows?["masks"]
        .as_array()?
        .iter()
        .find(|r| r["source"].as_str() == Some(source) && r["instructions"].as_str() == Some(&want))
}

fn capitalised(s: &str) -> String {
    let mut c = s.chars();
    c.next().map_or(String::new(), |f| {
        f.to_uppercase().collect::<String>() + c.as_str()
    })
}

/// The conclusion's "up to 4.7 times fewer demonstrations" in both simulation and on the real
/// robot: the simulation's factor is row `factor_row`'s; the real robot trains at one
/// demonstration count, so no factor can be read there.
pub(super) fn conclusion(factor: Option<&Claim>, factor_row: usize) -> Claim {
    let sim = match factor {
        Some(c) => format!(
            "not measured on the real robot; simulation: row {factor_row}, {} ({})",
            c.value,
            c.verdict.name()
        ),
        None => "not measured on the real robot; simulation: no data-factor row".into(),
    };
    Claim {
        section: "Conclusion",
        claim: "Fewer demonstrations than LC-RL for the same win rate, in simulation and on the real robot".into(),
        paper: "\"outperforming prior language-conditioned IRL methods in both simulation and real-robot experiments with up to 4.7 times fewer demonstrations\"".into(),
        value: format!(
            "{sim}; real robot: results/rq3 trains at one demonstration count (24 per preference, the recorded set), so no data factor exists there (needs RQ3 at 2 or more counts, e.g. subsets of the recorded demonstrations)"
        ),
        verdict: Verdict::NotMeasured,
        source: sources::RQ3.into(),
        p_value: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(margin: f64) -> FamilyRow<'static> {
        FamilyRow {
            section: "RQ1",
            claim: "c".into(),
            paper: "p".into(),
            source: "rq1-protocol",
            margin,
            number: signed,
        }
    }

    /// Five seeds: `base` plus `shift` plus a small spread.
    fn cell(name: &str, shift: f64) -> FamilyCell {
        let base = vec![0.60, 0.62, 0.64, 0.61, 0.63];
        let noise = [0.004, -0.003, 0.002, -0.004, 0.001];
        let a = base.iter().zip(noise).map(|(b, n)| b + shift + n).collect();
        (name.into(), Some((a, base)))
    }

    #[test]
    fn non_inferiority_confirms_a_small_shortfall_and_contradicts_a_large_one() {
        // -0.01 is within the 0.03 margin: confirmed as "matches", not as "outperforms".
        let small = [cell("a", -0.01), cell("b", 0.05)];
        let c = family_row(&small, row(NON_INFERIORITY_MARGIN));
        assert_eq!(c.verdict, Verdict::Confirmed, "{}", c.value);
        assert!(c.value.contains("tested against -0.03"), "{}", c.value);
        let c = family_row(&small, row(0.0));
        assert_eq!(c.verdict, Verdict::Contradicted, "{}", c.value);
        // -0.08 falls below the margin: contradicted; -0.03 exactly is undecided.
        let c = family_row(
            &[cell("a", -0.08), cell("b", 0.05)],
            row(NON_INFERIORITY_MARGIN),
        );
        assert_eq!(c.verdict, Verdict::Contradicted, "{}", c.value);
        let c = family_row(
            &[cell("a", -0.03), cell("b", 0.05)],
            row(NON_INFERIORITY_MARGIN),
        );
        assert_eq!(c.verdict, Verdict::Inconclusive, "{}", c.value);
        // A missing cell leaves the row unjudged and names the cell.
        let c = family_row(&[cell("a", 0.05), ("gone".into(), None)], row(0.0));
        assert_eq!(c.verdict, Verdict::NotMeasured);
        assert!(c.value.contains("gone"), "{}", c.value);
    }

    #[test]
    fn holm_within_the_row_is_applied() {
        // Raw one-sided p about 0.03 each (t = 2.6 on 4 df): alone confirmed, Holm x3 not.
        let weak = |name: &str| -> FamilyCell {
            let base = vec![0.5; 5];
            let a = [0.52, 0.50, 0.535, 0.505, 0.53].to_vec();
            (name.into(), Some((a, base)))
        };
        let raw = crate::analysis::stats::p_above(&[0.02, 0.0, 0.035, 0.005, 0.03]).unwrap();
        assert!(raw < 0.05 && 3.0 * raw > 0.05, "raw p {raw}");
        let alone = family_row(&[weak("a")], row(0.0));
        assert_eq!(alone.verdict, Verdict::Confirmed, "{}", alone.value);
        let three = family_row(&[weak("a"), weak("b"), weak("c")], row(0.0));
        assert_eq!(three.verdict, Verdict::Inconclusive, "{}", three.value);
    }

    #[test]
    fn the_log_area_and_the_wilson_interval_match_hand_values() {
        // ln-spaced 1, 10, 100 with 0, 1, 1: (0.5 + 1) ln 10 / (2 ln 10) = 0.75.
        let log_area = crate::analysis::efficiency::log_area;
        assert!((log_area(&[1, 10, 100], &[0.0, 1.0, 1.0]) - 0.75).abs() < 1e-12);
        // A flat curve's area is its level, whatever the counts.
        assert!((log_area(&[1, 3, 5, 10, 20, 50], &[0.6; 6]) - 0.6).abs() < 1e-12);
        // 66 of 88 at z(0.95): [0.66739, 0.81770] (computed by hand from the formula).
        let (lo, hi) = wilson(0.75, 88.0, Z_95);
        // Z_95 is the t quantile's limit.
        assert!((t_quantile(0.95, 1e5) - Z_95).abs() < 1e-4);
        assert!(
            (lo - 0.667_387_8).abs() < 1e-6 && (hi - 0.817_698_3).abs() < 1e-6,
            "{lo} {hi}"
        );
    }
}
