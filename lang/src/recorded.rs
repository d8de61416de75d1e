//! The release's recorded LLM outputs, read as data: GPT-4o masks of ambiguous instructions and
//! GPT disambiguations (candidate commands and the masks GPT-4o predicted from them), keyed by
//! the release's own trajectory indices (usable for statistics, not as demonstrations here).

use crate::error::{LangError, Result};
use mirl_sim::preferences::{InstructionStyle, Preference, StateMask};
use mirl_sim::state::StateLayout;
use serde_json::Value;
use std::path::Path;

/// The release's file of GPT-4o masks predicted from ambiguous instructions.
pub const GPT4O_AMBIGUOUS_MASKS: &str = "llm/gpt4o_masks_ambiguous.json";
/// The release's per-demonstration GPT-5 disambiguations.
pub const GPT5_PER_DEMO: &str = "llm/gpt5_disambiguation_per_demo.json";
/// The release's per-preference disambiguations.
pub const LLM_PER_PREFERENCE: &str = "llm/llm_disambiguation_per_pref.json";

/// A mask predicted from one ambiguous instruction.
#[derive(Clone, Debug, PartialEq)]
pub struct AmbiguousMask {
    /// The preference whose instruction was made ambiguous.
    pub preference: Preference,
    /// How.
    pub style: InstructionStyle,
    /// The predicted mask.
    pub mask: StateMask,
}

/// One recorded disambiguation query and its answer.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedQuery {
    /// The preference whose instruction was made ambiguous.
    pub preference: Preference,
    /// How.
    pub style: InstructionStyle,
    /// The release's trajectory index of the demonstration (per-demonstration file only).
    pub demo: Option<String>,
    /// The candidate commands.
    pub candidates: Vec<String>,
    /// The mask predicted from each candidate.
    pub masks: Vec<StateMask>,
}

fn read_json(path: &Path) -> Result<serde_json::Map<String, Value>> {
    let text = std::fs::read_to_string(path).map_err(|e| LangError::io(path, e))?;
    let v: Value = serde_json::from_str(&text).map_err(|e| LangError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    match v {
        Value::Object(m) => Ok(m),
        _ => Err(LangError::File {
            path: path.to_path_buf(),
            message: "expected a JSON object keyed by preference".into(),
        }),
    }
}

struct Reader<'a> {
    path: &'a Path,
}

impl Reader<'_> {
    fn bad(&self, at: &str, message: impl std::fmt::Display) -> LangError {
        LangError::File {
            path: self.path.to_path_buf(),
            message: format!("{at}: {message}"),
        }
    }

    fn preference(&self, key: &str) -> Result<Preference> {
        Preference::from_key(key).ok_or_else(|| self.bad(key, "not a preference key"))
    }

    fn get<'v>(&self, v: &'v Value, field: &str, at: &str) -> Result<&'v Value> {
        v.get(field)
            .ok_or_else(|| self.bad(at, format!("missing field {field:?}")))
    }

    fn mask(&self, v: &Value, at: &str) -> Result<StateMask> {
        let list = v
            .as_array()
            .ok_or_else(|| self.bad(at, "expected an array of 19 values"))?;
        if list.len() != StateLayout::DIM {
            return Err(self.bad(at, format!("{} values, expected 19", list.len())));
        }
        let mut m = [0u8; StateLayout::DIM];
        for (i, x) in list.iter().enumerate() {
            m[i] = match x.as_u64() {
                Some(b @ (0 | 1)) => b as u8,
                _ => return Err(self.bad(&format!("{at}[{i}]"), format!("{x} is not 0 or 1"))),
            };
        }
        Ok(m)
    }

    fn strings(&self, v: &Value, at: &str) -> Result<Vec<String>> {
        v.as_array()
            .ok_or_else(|| self.bad(at, "expected an array of strings"))?
            .iter()
            .enumerate()
            .map(|(i, s)| {
                s.as_str()
                    .map(str::to_string)
                    .ok_or_else(|| self.bad(&format!("{at}[{i}]"), "not a string"))
            })
            .collect()
    }

    fn masks(&self, v: &Value, at: &str) -> Result<Vec<StateMask>> {
        v.as_array()
            .ok_or_else(|| self.bad(at, "expected an array of masks"))?
            .iter()
            .enumerate()
            .map(|(i, m)| self.mask(m, &format!("{at}[{i}]")))
            .collect()
    }
}

const STYLES: [(&str, InstructionStyle); 2] = [
    ("omit_referent", InstructionStyle::OmitReferent),
    ("omit_expression", InstructionStyle::OmitExpression),
];

/// Calls `f(reader, preference, style, entry, at)` for every preference key and ambiguity style
/// of a recorded file (`{key: {omit_referent: entry, omit_expression: entry}}`).
fn for_each_entry(
    path: &Path,
    mut f: impl FnMut(&Reader, Preference, InstructionStyle, &Value, &str) -> Result<()>,
) -> Result<()> {
    let r = Reader { path };
    for (key, v) in read_json(path)? {
        let preference = r.preference(&key)?;
        for (name, style) in STYLES {
            let entry = r.get(&v, name, &key)?;
            f(&r, preference, style, entry, &format!("{key}.{name}"))?;
        }
    }
    Ok(())
}

impl Reader<'_> {
    /// A query from its candidates and their masks, which must be as many.
    fn query(
        &self,
        at: &str,
        (preference, style, demo): (Preference, InstructionStyle, Option<String>),
        candidates: &Value,
        masks: &Value,
    ) -> Result<RecordedQuery> {
        let candidates = self.strings(candidates, at)?;
        let masks = self.masks(masks, &format!("{at}.pred_state_masks"))?;
        if masks.len() != candidates.len() {
            return Err(self.bad(
                at,
                format!("{} candidates but {} masks", candidates.len(), masks.len()),
            ));
        }
        Ok(RecordedQuery {
            preference,
            style,
            demo,
            candidates,
            masks,
        })
    }
}

/// Reads `gpt4o_masks_ambiguous.json`: `{key: {omit_referent|omit_expression: {pred_state_mask}}}`.
pub fn read_ambiguous_masks(path: &Path) -> Result<Vec<AmbiguousMask>> {
    let mut out = Vec::new();
    for_each_entry(path, |r, preference, style, entry, at| {
        let mask = r.mask(
            r.get(entry, "pred_state_mask", at)?,
            &format!("{at}.pred_state_mask"),
        )?;
        out.push(AmbiguousMask {
            preference,
            style,
            mask,
        });
        Ok(())
    })?;
    out.sort_by_key(|m| (m.preference, m.style as u8));
    Ok(out)
}

/// Reads `gpt5_disambiguation_per_demo.json`: per preference and style,
/// `disambiguated_instructions` and `pred_state_masks` keyed by demonstration.
pub fn read_per_demo(path: &Path) -> Result<Vec<RecordedQuery>> {
    let mut out = Vec::new();
    for_each_entry(path, |r, preference, style, entry, at| {
        let commands = r.get(entry, "disambiguated_instructions", at)?;
        let masks = r.get(entry, "pred_state_masks", at)?;
        let commands = commands
            .as_object()
            .ok_or_else(|| r.bad(at, "disambiguated_instructions: expected an object"))?;
        for (demo, c) in commands {
            let at = format!("{at}.{demo}");
            let m = masks
                .get(demo)
                .ok_or_else(|| r.bad(&at, "no pred_state_masks for this demonstration"))?;
            out.push(r.query(&at, (preference, style, Some(demo.clone())), c, m)?);
        }
        Ok(())
    })?;
    Ok(out)
}

/// Reads `llm_disambiguation_per_pref.json`: per preference and style, `disambiguated_instruction`
/// (a list of candidates) and `pred_state_masks`.
pub fn read_per_preference(path: &Path) -> Result<Vec<RecordedQuery>> {
    let mut out = Vec::new();
    for_each_entry(path, |r, preference, style, entry, at| {
        let c = r.get(entry, "disambiguated_instruction", at)?;
        let m = r.get(entry, "pred_state_masks", at)?;
        out.push(r.query(at, (preference, style, None), c, m)?);
        Ok(())
    })?;
    Ok(out)
}
