//! The LLM commands, `mirl llm masks` and `mirl llm disambiguate`: state masks and clarified
//! instructions from an LLM (live, or offline from the cache), and the RQ2 queries they and
//! Table I ask; Table I itself is `table1.rs`.

use crate::records::write_json;
use crate::run::Progress;
use crate::run::load_dataset;
use crate::run::{LlmOptions, LlmSetup};
use anyhow::{Context, Result, bail};
use mirl_lang::disambiguate::{AMBIGUOUS_STYLES, rq2_preferences};
use mirl_sim::dataset::Dataset;
use mirl_sim::preferences::{InstructionStyle, Preference};
use mirl_sim::robot::{NUM_JOINTS, PandaModel};
use mirl_sim::state::WAYPOINTS;
use mirl_sim::trajectory::reference_states;
use std::collections::BTreeMap;
use std::path::Path;

mod table1;

pub use table1::{DisambiguationRow, MaskErrorsRow, MaskRow, Table1, markdown, table1};

fn bar(len: usize, what: &str) -> Progress {
    Progress::new(what, len as u64, "questions")
}

fn style_name(style: InstructionStyle) -> &'static str {
    match style {
        InstructionStyle::Clear => "clear",
        InstructionStyle::OmitReferent => "omit_referent",
        InstructionStyle::OmitExpression => "omit_expression",
    }
}

fn parse_style(name: &str) -> Result<InstructionStyle> {
    Ok(match name {
        "clear" => InstructionStyle::Clear,
        "omit-referent" | "omit_referent" => InstructionStyle::OmitReferent,
        "omit-expression" | "omit_expression" => InstructionStyle::OmitExpression,
        other => bail!("--style must be clear, omit-referent or omit-expression, not {other:?}"),
    })
}

/// `mirl llm masks`: the masks of every preference's instruction in `style` (clear: all 242;
/// ambiguous: the six RQ2 preferences), one file per round in the release's format
/// (`OUT/masks-<style>-round<r>.json`, usable as `training.llm_masks`), and `OUT/failures.json`.
pub fn llm_masks(o: &LlmOptions, style: &str, out: &Path) -> Result<()> {
    let setup = LlmSetup::new(o)?;
    let style = parse_style(style)?;
    let prefs = if style == InstructionStyle::Clear {
        Preference::all()
    } else {
        rq2_preferences()
    };
    let rounds = setup.section.rounds;
    let b = bar(prefs.len() * rounds as usize, "masks");
    let mut failures = Vec::new();
    for round in 0..rounds {
        let mut masks: BTreeMap<String, Vec<u8>> = BTreeMap::new();
        for p in &prefs {
            let text = p.instruction(style);
            match setup.mask(&text, round)? {
                Ok(m) => {
                    masks.insert(p.key(), m.to_vec());
                }
                Err(why) => failures.push(serde_json::json!({
                    "round": round, "preference": p.key(), "instruction": text, "reason": why
                })),
            }
            b.inc(1);
        }
        write_json(
            &out.join(format!("masks-{}-round{round}.json", style_name(style))),
            &masks,
        )?;
    }
    b.finish();
    write_json(&out.join("failures.json"), &failures)?;
    println!(
        "{} masks in {} round(s) written to {}; {} invalid replies recorded in failures.json",
        prefs.len() * rounds as usize - failures.len(),
        rounds,
        out.display(),
        failures.len()
    );
    Ok(())
}

/// One disambiguation query of the RQ2 protocol: a preference, an ambiguous form of its
/// instruction, and one of its demonstrations with the reference path.
pub struct Query {
    /// The preference.
    pub preference: Preference,
    /// How its instruction is made ambiguous.
    pub style: InstructionStyle,
    /// The ambiguous instruction.
    pub instruction: String,
    /// Training-set index of the demonstration.
    pub demo_index: usize,
    /// Its 21 x 19 states.
    pub demo: Vec<f32>,
    /// The shortest-path reference, 21 x 19.
    pub reference: Vec<f32>,
}

/// The RQ2 queries of a dataset: the six single-feature preferences x both ambiguous forms x
/// the first `demos` demonstrations of each preference.
pub fn queries(dataset: &Dataset, demos: usize) -> Result<Vec<Query>> {
    let model = PandaModel::new()?;
    let per = dataset.demos.indices.shape[1];
    if demos > per {
        bail!("the dataset has {per} demonstrations per preference, {demos} asked");
    }
    let mut out = Vec::new();
    for p in rq2_preferences() {
        let row = dataset
            .demos
            .preferences
            .iter()
            .position(|q| *q == p)
            .context("the dataset's demonstrations miss a preference")?;
        for style in AMBIGUOUS_STYLES {
            for k in 0..demos {
                let i = dataset.demos.indices.data[row * per + k] as usize;
                let states = dataset.train.trajectory_states(i).to_vec();
                let n = WAYPOINTS * NUM_JOINTS;
                let joints = &dataset.train.joints.data[i * n..(i + 1) * n];
                let reference = reference_states(&model, joints, &states)?;
                out.push(Query {
                    preference: p,
                    style,
                    instruction: p.instruction(style),
                    demo_index: i,
                    demo: states,
                    reference,
                });
            }
        }
    }
    Ok(out)
}

/// `mirl llm disambiguate`: clarifies the RQ2 queries of `data` with the LLM, one file per round
/// (`OUT/disambiguation-round<r>.json`: per preference and style, a list of
/// `{"demo": training-set index, "instructions": [...]}` or `{"demo": .., "failure": why}`).
pub fn llm_disambiguate(o: &LlmOptions, data: &Path, out: &Path) -> Result<()> {
    let setup = LlmSetup::new(o)?;
    let dataset = load_dataset(data)?;
    let qs = queries(&dataset, setup.section.demos)?;
    let rounds = setup.section.rounds;
    let b = bar(qs.len() * rounds as usize, "disambiguation");
    let mut failed = 0;
    for round in 0..rounds {
        let mut file: BTreeMap<String, BTreeMap<&str, Vec<serde_json::Value>>> = BTreeMap::new();
        for q in &qs {
            let what = format!(
                "disambiguation of {:?} (preference {}, demo {}), round {round}",
                q.instruction,
                q.preference.key(),
                q.demo_index
            );
            let entry =
                match setup.disambiguate(&q.instruction, &q.demo, &q.reference, round, &what)? {
                    Ok(c) => serde_json::json!({
                        "demo": q.demo_index,
                        "instructions": c.iter().map(|c| c.text.clone()).collect::<Vec<_>>(),
                    }),
                    Err(why) => {
                        failed += 1;
                        serde_json::json!({"demo": q.demo_index, "failure": why})
                    }
                };
            file.entry(q.preference.key())
                .or_default()
                .entry(style_name(q.style))
                .or_default()
                .push(entry);
            b.inc(1);
        }
        write_json(
            &out.join(format!("disambiguation-round{round}.json")),
            &file,
        )?;
    }
    b.finish();
    println!(
        "{} queries x {rounds} round(s) written to {}; {failed} failed (recorded in the files)",
        qs.len(),
        out.display()
    );
    Ok(())
}
