//! Table I (`mirl table1`): mask precision, recall and F1 for clear, ambiguous and
//! disambiguated instructions and the disambiguation's instruction accuracy, from the release's
//! recorded outputs, the geometric disambiguator and the LLM, with the masks' errors per feature
//! and state dimension.

use super::{Query, bar, queries, style_name};
use crate::records::write_json;
use crate::run::load_dataset;
use crate::run::{LlmOptions, LlmSetup};
use crate::scenario::reference::{self, reference_dir};
use anyhow::{Context, Result};
use mirl_lang::disambiguate::{
    AMBIGUOUS_STYLES, GeometricSettings, ambiguous_template_mask, evidence, geometric, is_correct,
    rq2_preferences, template_mask,
};
use mirl_lang::recorded;
use mirl_lang::replies::Command;
use mirl_learn::masks::{MaskErrors, MaskScores};
use mirl_sim::preferences::{InstructionStyle, Preference, StateMask};
use mirl_sim::state::StateLayout;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// One row of Table I: mask scores of one source on one kind of instruction.
#[derive(Clone, Debug, Serialize)]
pub struct MaskRow {
    /// Where the masks come from.
    pub source: String,
    /// Clear, ambiguous or disambiguated (and over which preferences).
    pub instructions: String,
    /// Mean over rounds of the mean precision.
    pub precision: f64,
    /// Its standard error over rounds (`None` for one round).
    pub precision_se: Option<f64>,
    /// Mean recall.
    pub recall: f64,
    /// Its standard error.
    pub recall_se: Option<f64>,
    /// F1 (harmonic mean of the mean precision and recall).
    pub f1: f64,
    /// Its standard error.
    pub f1_se: Option<f64>,
    /// Masks per round.
    pub masks: usize,
    /// Rounds.
    pub rounds: usize,
    /// Queries whose replies were all invalid (no mask).
    pub failures: usize,
}

/// Instruction accuracy of one disambiguator.
#[derive(Clone, Debug, Serialize)]
pub struct DisambiguationRow {
    /// The disambiguator.
    pub source: String,
    /// Ambiguity style (or `all`).
    pub style: String,
    /// Queries per round.
    pub queries: usize,
    /// Share of queries whose candidates include the intended command (mean over rounds).
    pub accuracy: f64,
    /// Its standard error over rounds.
    pub accuracy_se: Option<f64>,
    /// Mean candidates per answered query.
    pub candidates_per_query: f64,
    /// Standard deviation of the candidates per answered query, over the answered queries of
    /// every round (none from fewer than two).
    pub candidates_sd: Option<f64>,
    /// Rounds.
    pub rounds: usize,
    /// Queries without a valid answer.
    pub failures: usize,
}

/// Mean of `values` and its standard error (none from a single value).
fn mean_se(values: &[f64]) -> (f64, Option<f64>) {
    let mean = crate::analysis::stats::mean(values);
    (
        mean,
        (values.len() >= 2).then(|| crate::analysis::stats::std_err(values)),
    )
}

fn mask_row(
    source: &str,
    instructions: &str,
    rounds: &[Vec<(StateMask, StateMask)>],
    failures: usize,
) -> Option<MaskRow> {
    let scores: Vec<MaskScores> = rounds.iter().filter_map(|r| MaskScores::of(r)).collect();
    if scores.is_empty() {
        return None;
    }
    let (precision, precision_se) =
        mean_se(&scores.iter().map(|s| s.precision).collect::<Vec<_>>());
    let (recall, recall_se) = mean_se(&scores.iter().map(|s| s.recall).collect::<Vec<_>>());
    let (f1, f1_se) = mean_se(&scores.iter().map(|s| s.f1).collect::<Vec<_>>());
    Some(MaskRow {
        source: source.into(),
        instructions: instructions.into(),
        precision,
        precision_se,
        recall,
        recall_se,
        f1,
        f1_se,
        masks: scores[0].masks,
        rounds: scores.len(),
        failures,
    })
}

/// Per-round answers of a disambiguator: per query, its preference, style, and candidates (or
/// none when it failed).
type Answers = Vec<Vec<(Preference, InstructionStyle, Option<Vec<Command>>)>>;

fn disambiguation_rows(source: &str, answers: &Answers) -> Vec<DisambiguationRow> {
    let mut rows = Vec::new();
    for style in [
        None,
        Some(InstructionStyle::OmitReferent),
        Some(InstructionStyle::OmitExpression),
    ] {
        let mut accuracies = Vec::new();
        let (mut failures, mut queries) = (0, 0);
        let mut counts: Vec<f64> = Vec::new();
        for round in answers {
            let of_style: Vec<_> = round
                .iter()
                .filter(|(_, s, _)| style.is_none_or(|x| x == *s))
                .collect();
            if of_style.is_empty() {
                continue;
            }
            queries = of_style.len();
            let correct = of_style
                .iter()
                .filter(|(p, _, c)| c.as_ref().is_some_and(|c| is_correct(c, p)))
                .count();
            accuracies.push(correct as f64 / of_style.len() as f64);
            for (_, _, c) in &of_style {
                match c {
                    Some(c) => counts.push(c.len() as f64),
                    None => failures += 1,
                }
            }
        }
        if accuracies.is_empty() {
            continue;
        }
        let (accuracy, accuracy_se) = mean_se(&accuracies);
        rows.push(DisambiguationRow {
            source: source.into(),
            style: style.map_or("all", style_name).into(),
            queries,
            accuracy,
            accuracy_se,
            candidates_per_query: if counts.is_empty() {
                0.0
            } else {
                crate::analysis::stats::mean(&counts)
            },
            candidates_sd: (counts.len() >= 2).then(|| crate::analysis::stats::std_dev(&counts)),
            rounds: accuracies.len(),
            failures,
        });
    }
    rows
}

/// Where one source's masks differ from the oracle's, on one set of preferences.
#[derive(Clone, Debug, Serialize)]
pub struct MaskErrorsRow {
    /// Where the masks come from.
    pub source: String,
    /// Which instructions and preferences.
    pub instructions: String,
    /// The errors per feature and per state dimension.
    pub errors: MaskErrors,
}

/// Table I and the disambiguation statistics.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Table1 {
    /// Mask scores.
    pub masks: Vec<MaskRow>,
    /// Mask errors against the oracle, per feature and state dimension.
    pub mask_errors: Vec<MaskErrorsRow>,
    /// Instruction accuracy.
    pub disambiguation: Vec<DisambiguationRow>,
    /// Sources that could not be computed, with why.
    pub skipped: Vec<String>,
}

/// Table I's rows from the release's recorded files in `dir` (each checked against its
/// checksum): the masks' scores against the oracle per instruction set, their errors per feature
/// and dimension, and the recorded disambiguations' accuracy.
///
/// Long: each recorded file read once and its sets built once, shared by the scores, the error
/// attribution and the disambiguation rows.
fn recorded_rows(dir: &Path, t: &mut Table1) -> Result<()> {
    // Each of the release's files, checked against its checksum.
    let file = |relative: &str| -> Result<std::path::PathBuf> {
        let path = dir.join(relative);
        reference::verify(&path, relative)?;
        Ok(path)
    };
    let clear = file(mirl_learn::method::GPT4O_CLEAR_MASKS)?;
    let all = Preference::all();
    let table = mirl_learn::masks::MaskSource::File {
        path: clear.clone(),
    }
    .resolve(&all)?;
    // Each set of (preference, predicted mask) is built once: Table I's scores compare it with
    // the oracle, the error attribution reads it per feature and dimension.
    let vs_oracle = |set: &[(Preference, StateMask)]| -> Vec<(StateMask, StateMask)> {
        set.iter().map(|(p, m)| (*m, p.oracle_mask())).collect()
    };
    let errors =
        |source: &str, instructions: &str, set: &[(Preference, StateMask)]| MaskErrorsRow {
            source: source.into(),
            instructions: instructions.into(),
            errors: MaskErrors::of(set),
        };
    let of = |prefs: &[Preference]| -> Vec<(Preference, StateMask)> {
        prefs.iter().map(|p| (*p, table.get(p))).collect()
    };
    let src = "recorded GPT-4o (release)";
    let clear_all = of(&all);
    t.mask_errors
        .push(errors(src, "clear, all 242 preferences", &clear_all));
    let split = file(crate::run::SIM_SPLIT)?;
    let release = mirl_learn::protocol::PreferenceSplit::from_release_file(&split, 40)
        .with_context(|| format!("reading the release's split {}", split.display()))?;
    t.mask_errors.push(errors(
        src,
        "clear, the release's 40 train preferences",
        &of(&release.train),
    ));
    t.mask_errors.push(errors(
        src,
        &format!(
            "clear, the release's {} test preferences",
            release.test.len()
        ),
        &of(&release.test),
    ));
    let rq2 = rq2_preferences();
    t.masks.extend(mask_row(
        src,
        "clear, RQ2 preferences",
        &[vs_oracle(&of(&rq2))],
        0,
    ));
    let ambiguous: Vec<(Preference, StateMask)> =
        recorded::read_ambiguous_masks(&file(recorded::GPT4O_AMBIGUOUS_MASKS)?)?
            .iter()
            .filter(|m| rq2.contains(&m.preference))
            .map(|m| (m.preference, m.mask))
            .collect();
    let label = "ambiguous, RQ2 preferences";
    t.masks
        .extend(mask_row(src, label, &[vs_oracle(&ambiguous)], 0));
    t.mask_errors.push(errors(src, label, &ambiguous));
    let per_demo = recorded::read_per_demo(&file(recorded::GPT5_PER_DEMO)?)?;
    let disambiguated: Vec<(Preference, StateMask)> = per_demo
        .iter()
        .flat_map(|q| q.masks.iter().map(|m| (q.preference, *m)))
        .collect();
    let (gpt5, label) = (
        "recorded GPT-5 + GPT-4o (release)",
        "disambiguated, RQ2 preferences",
    );
    t.masks
        .extend(mask_row(gpt5, label, &[vs_oracle(&disambiguated)], 0));
    t.mask_errors.push(errors(gpt5, label, &disambiguated));
    t.masks.extend(mask_row(
        src,
        "clear, all 242 preferences",
        &[vs_oracle(&clear_all)],
        0,
    ));
    let answers: Answers = vec![
        per_demo
            .iter()
            .map(|q| {
                let c: Vec<Command> = q
                    .candidates
                    .iter()
                    .filter_map(|s| Command::understand(s))
                    .collect();
                (q.preference, q.style, Some(c))
            })
            .collect(),
    ];
    t.disambiguation.extend(disambiguation_rows(
        "recorded GPT-5 (release; the release's demonstrations)",
        &answers,
    ));
    Ok(())
}

fn geometric_rows(qs: &[Query], table_height: f64, t: &mut Table1) {
    let src = "geometric + template masks";
    let rq2 = rq2_preferences();
    let clear: Vec<_> = rq2
        .iter()
        .filter_map(|p| {
            Command::understand(&p.instruction(InstructionStyle::Clear))
                .map(|c| (template_mask(&c), p.oracle_mask()))
        })
        .collect();
    t.masks
        .extend(mask_row(src, "clear, RQ2 preferences", &[clear], 0));
    let amb: Vec<_> = rq2
        .iter()
        .flat_map(|p| AMBIGUOUS_STYLES.map(|s| (p, s)))
        .filter_map(|(p, s)| {
            ambiguous_template_mask(&p.instruction(s)).map(|m| (m, p.oracle_mask()))
        })
        .collect();
    t.masks
        .extend(mask_row(src, "ambiguous, RQ2 preferences", &[amb], 0));
    let settings = GeometricSettings::default();
    let answers: Vec<_> = qs
        .iter()
        .map(|q| {
            let e = evidence(&q.demo, &q.reference, table_height);
            (
                q.preference,
                q.style,
                geometric(&q.instruction, &e, settings),
            )
        })
        .collect();
    let dis: Vec<_> = answers
        .iter()
        .flat_map(|(p, _, c)| {
            c.iter()
                .flatten()
                .map(|c| (template_mask(c), p.oracle_mask()))
        })
        .collect();
    t.masks
        .extend(mask_row(src, "disambiguated, RQ2 preferences", &[dis], 0));
    t.disambiguation.extend(disambiguation_rows(
        "geometric (this dataset's demonstrations)",
        &vec![answers],
    ));
}

fn llm_rows(setup: &LlmSetup, qs: &[Query], t: &mut Table1) -> Result<()> {
    let src = format!("LLM {}", setup.section.endpoint.model);
    let rounds = setup.section.rounds;
    let rq2 = rq2_preferences();
    let total = (rq2.len() * 3 + qs.len()) * rounds as usize;
    let b = bar(total, "table1 (LLM)");
    let mut clear = Vec::new();
    let mut amb = Vec::new();
    let mut dis = Vec::new();
    let mut answers: Answers = Vec::new();
    let (mut clear_failed, mut amb_failed, mut dis_failed) = (0, 0, 0);
    for round in 0..rounds {
        let (mut c, mut a, mut d, mut ans) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for p in &rq2 {
            match setup.mask(&p.instruction(InstructionStyle::Clear), round)? {
                Ok(m) => c.push((m, p.oracle_mask())),
                Err(_) => clear_failed += 1,
            }
            b.inc(1);
            for s in AMBIGUOUS_STYLES {
                match setup.mask(&p.instruction(s), round)? {
                    Ok(m) => a.push((m, p.oracle_mask())),
                    Err(_) => amb_failed += 1,
                }
                b.inc(1);
            }
        }
        for q in qs {
            let what = format!(
                "disambiguation of {:?} (preference {}, demo {}), round {round}",
                q.instruction,
                q.preference.key(),
                q.demo_index
            );
            let answer = setup
                .disambiguate(&q.instruction, &q.demo, &q.reference, round, &what)?
                .ok();
            for cmd in answer.iter().flatten() {
                match setup.mask(&cmd.text, round)? {
                    Ok(m) => d.push((m, q.preference.oracle_mask())),
                    Err(_) => dis_failed += 1,
                }
            }
            ans.push((q.preference, q.style, answer));
            b.inc(1);
        }
        clear.push(c);
        amb.push(a);
        dis.push(d);
        answers.push(ans);
    }
    b.finish();
    t.masks.extend(mask_row(
        &src,
        "clear, RQ2 preferences",
        &clear,
        clear_failed,
    ));
    t.masks.extend(mask_row(
        &src,
        "ambiguous, RQ2 preferences",
        &amb,
        amb_failed,
    ));
    t.masks.extend(mask_row(
        &src,
        "disambiguated, RQ2 preferences",
        &dis,
        dis_failed,
    ));
    let dsrc = format!(
        "LLM {}",
        setup
            .section
            .disambiguation_model
            .as_deref()
            .unwrap_or(&setup.section.endpoint.model)
    );
    t.disambiguation
        .extend(disambiguation_rows(&dsrc, &answers));
    Ok(())
}

fn cell(v: f64, se: Option<f64>) -> String {
    match se {
        Some(se) => format!("{v:.3} ± {se:.3}"),
        None => format!("{v:.3}"),
    }
}

/// Table I as Markdown.
pub fn markdown(t: &Table1) -> String {
    let mut md = String::from("# Table I: state masks from instructions\n\n");
    md.push_str("Precision and recall are means over masks, F1 their harmonic mean (as the release computes them); ± is the standard error over rounds.\n\n");
    md.push_str("| source | instructions | precision | recall | F1 | masks | rounds | failed |\n|---|---|---|---|---|---|---|---|\n");
    for r in &t.masks {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            r.source,
            r.instructions,
            cell(r.precision, r.precision_se),
            cell(r.recall, r.recall_se),
            cell(r.f1, r.f1_se),
            r.masks,
            r.rounds,
            r.failures
        );
    }
    md.push_str("\n## Disambiguation\n\nInstruction accuracy: a query is correct when its candidates include the intended command (paper: 76.4%, 1.12 candidates per query).\n\n");
    md.push_str("| disambiguator | style | queries | accuracy | candidates per query | rounds | failed |\n|---|---|---|---|---|---|---|\n");
    for r in &t.disambiguation {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.3} | {} | {} |",
            r.source,
            r.style,
            r.queries,
            cell(r.accuracy, r.accuracy_se),
            r.candidates_per_query,
            r.rounds,
            r.failures
        );
    }
    mask_errors_markdown(t, &mut md);
    if !t.skipped.is_empty() {
        md.push_str("\n## Skipped\n\n");
        for s in &t.skipped {
            let _ = writeln!(md, "- {s}");
        }
    }
    md
}

/// `R20: 149, eef_x: 3`: counts by state dimension, the non-zero ones.
fn dim_counts(dims: &[usize], counts: &[usize]) -> String {
    let listed: Vec<String> = dims
        .iter()
        .zip(counts)
        .filter(|(_, c)| **c > 0)
        .map(|(d, c)| format!("{}: {c}", StateLayout::NAMES[*d]))
        .collect();
    if listed.is_empty() {
        "none".into()
    } else {
        listed.join(", ")
    }
}

/// The mask-error sections of Table I's Markdown.
fn mask_errors_markdown(t: &Table1, md: &mut String) {
    if t.mask_errors.is_empty() {
        return;
    }
    md.push_str("\n## Mask errors against the oracle\n\nPer feature: of the masks of preferences that weight the feature, how many mark all of its state dimensions, how many mark none, the mean share marked (recall), and how often each dimension is left out. Per state dimension: masks whose oracle marks it, masks that mark it, misses (needed, not marked), additions (marked, not needed), precision and recall; dimensions where every mask agrees with the oracle are not listed.\n");
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    for r in &t.mask_errors {
        let e = &r.errors;
        let _ = writeln!(
            md,
            "\n### {}, {} ({} masks)\n\n| feature | its dimensions | masks weighting it | all marked | none marked | recall | left out (dimension: masks) |\n|---|---|---|---|---|---|---|",
            r.source, r.instructions, e.masks
        );
        for f in &e.features {
            let dims: Vec<&str> = f.dims.iter().map(|d| StateLayout::NAMES[*d]).collect();
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} |",
                f.feature.name(),
                dims.join(", "),
                f.weighted,
                f.complete,
                f.absent,
                opt(f.recall()),
                dim_counts(&f.dims, &f.missed)
            );
        }
        md.push_str("\n| dimension | features | oracle marks | marked | missed | added | precision | recall |\n|---|---|---|---|---|---|---|---|\n");
        for d in &e.dimensions {
            let (missed, added) = (d.relevant - d.hits, d.marked - d.hits);
            if missed == 0 && added == 0 {
                continue;
            }
            let features: Vec<&str> = d.features.iter().map(|f| f.name()).collect();
            let _ = writeln!(
                md,
                "| {} ({}) | {} | {} | {} | {} | {} | {} | {} |",
                d.name,
                d.dim,
                if features.is_empty() {
                    "none".to_string()
                } else {
                    features.join(", ")
                },
                d.relevant,
                d.marked,
                missed,
                added,
                opt(d.precision()),
                opt(d.recall())
            );
        }
    }
}

fn csv(t: &Table1) -> String {
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    let mut out = String::from(
        "source,instructions,precision,precision_se,recall,recall_se,f1,f1_se,masks,rounds,failures\n",
    );
    for r in &t.masks {
        let _ = writeln!(
            out,
            "\"{}\",\"{}\",{},{},{},{},{},{},{},{},{}",
            r.source,
            r.instructions,
            r.precision,
            opt(r.precision_se),
            r.recall,
            opt(r.recall_se),
            r.f1,
            opt(r.f1_se),
            r.masks,
            r.rounds,
            r.failures
        );
    }
    out
}

/// `mirl table1`: Table I and the disambiguation statistics from every source available: the
/// release's recorded outputs ($MIRL_REFERENCE_DATA), the geometric disambiguator on `data`'s
/// demonstrations, and the LLM when `llm.llm` is given (`live` or `offline`). Writes
/// `OUT/table1.{md,csv,json}`.
pub fn table1(data: &Path, llm: &LlmOptions, demos: usize, out: &Path) -> Result<Table1> {
    let llm = llm.llm.is_some().then_some(llm);
    let dataset = load_dataset(data)?;
    let qs = queries(&dataset, demos)?;
    let mut t = Table1::default();
    match reference_dir() {
        Some(dir) => recorded_rows(&dir, &mut t)
            .with_context(|| format!("reading the recorded LLM outputs in {}", dir.display()))?,
        None => t.skipped.push(
            "recorded GPT-4o/GPT-5 outputs: no reference data (reference/ or MIRL_REFERENCE_DATA)"
                .into(),
        ),
    }
    geometric_rows(&qs, dataset.feature_params.table_height, &mut t);
    match llm {
        Some(o) => {
            let setup = LlmSetup::new(o)?;
            llm_rows(&setup, &qs, &mut t)?;
        }
        None => t
            .skipped
            .push("live LLM: not asked (give --llm live or --llm offline)".into()),
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    mirl_learn::write_atomically(&out.join("table1.md"), markdown(&t).as_bytes())?;
    mirl_learn::write_atomically(&out.join("table1.csv"), csv(&t).as_bytes())?;
    write_json(&out.join("table1.json"), &t)?;
    Ok(t)
}
