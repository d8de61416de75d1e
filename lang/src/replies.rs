//! What LLM replies mean: JSON found tolerantly (bare, in code fences, inside prose) and
//! validated strictly into a state mask (19 values in {0, 1}) or 1-2 clarified commands, each
//! naming one scene object (table, laptop, human) with a relation (stay away from / close to).

use mirl_sim::features::Feature;
use mirl_sim::preferences::{InstructionStyle, Preference, StateMask};
use mirl_sim::state::StateLayout;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Why a reply is not a valid answer (the reply is then retried or recorded as a failure).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ReplyError {
    /// No JSON value could be found in the reply.
    #[error("no JSON in the reply")]
    NoJson,
    /// JSON was found but has the wrong shape or values.
    #[error("{0}")]
    Invalid(String),
}

fn invalid(message: impl Into<String>) -> ReplyError {
    ReplyError::Invalid(message.into())
}

/// Spans of `text` that may hold JSON, in the order they are tried: the whole text, the bodies of
/// code fences, then every balanced `{...}` or `[...]` span (strings respected).
fn candidates(text: &str) -> Vec<&str> {
    let mut out = vec![text.trim()];
    let mut rest = text;
    while let Some(start) = rest.find("```") {
        let after = &rest[start + 3..];
        let body_start = after.find('\n').map_or(0, |i| i + 1);
        let Some(end) = after[body_start..].find("```") else {
            break;
        };
        out.push(after[body_start..body_start + end].trim());
        rest = &after[body_start + end + 3..];
    }
    let bytes = text.as_bytes();
    for (i, &b) in bytes.iter().enumerate() {
        if b != b'{' && b != b'[' {
            continue;
        }
        let mut depth = 0usize;
        let mut in_string = false;
        let mut escaped = false;
        for (j, &c) in bytes.iter().enumerate().skip(i) {
            if in_string {
                match c {
                    _ if escaped => escaped = false,
                    b'\\' => escaped = true,
                    b'"' => in_string = false,
                    _ => {}
                }
                continue;
            }
            match c {
                b'"' => in_string = true,
                b'{' | b'[' => depth += 1,
                b'}' | b']' => {
                    depth -= 1;
                    if depth == 0 {
                        out.push(&text[i..=j]);
                        break;
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// The first JSON value of `text` for which `accept` holds, or why the first one found (the
/// outermost) was refused.
fn find_json<T>(
    text: &str,
    accept: impl Fn(&Value) -> Result<T, ReplyError>,
) -> Result<T, ReplyError> {
    let mut first = None;
    for c in candidates(text) {
        if let Ok(v) = serde_json::from_str::<Value>(c) {
            match accept(&v) {
                Ok(t) => return Ok(t),
                Err(e) => {
                    first.get_or_insert(e);
                }
            }
        }
    }
    Err(first.unwrap_or(ReplyError::NoJson))
}

/// Groups of the mask reply, in state order, with their lengths.
pub const MASK_GROUPS: [(&str, usize); 5] = [
    ("eef_pos", 3),
    ("eef_rot", 9),
    ("human", 3),
    ("laptop", 3),
    ("table", 1),
];

fn bits(v: &Value, what: &str, n: usize) -> Result<Vec<u8>, ReplyError> {
    let list = v
        .as_array()
        .ok_or_else(|| invalid(format!("{what}: expected an array of {n} values")))?;
    if list.len() != n {
        return Err(invalid(format!(
            "{what}: {} values, expected {n}",
            list.len()
        )));
    }
    list.iter()
        .enumerate()
        .map(|(i, x)| match x.as_u64() {
            Some(b @ (0 | 1)) => Ok(b as u8),
            _ => Err(invalid(format!("{what}[{i}]: {x} is not 0 or 1"))),
        })
        .collect()
}

fn mask_from_value(v: &Value) -> Result<StateMask, ReplyError> {
    let mut mask = [0u8; StateLayout::DIM];
    if v.is_array() {
        mask.copy_from_slice(&bits(v, "mask", StateLayout::DIM)?);
        return Ok(mask);
    }
    let obj = v.as_object().ok_or_else(|| {
        invalid("expected a JSON object with eef_pos, eef_rot, human, laptop, table")
    })?;
    if let Some(k) = obj
        .keys()
        .find(|k| !MASK_GROUPS.iter().any(|(g, _)| g == k))
    {
        return Err(invalid(format!("unknown key {k:?} in the mask")));
    }
    let mut at = 0;
    for (group, n) in MASK_GROUPS {
        let value = obj
            .get(group)
            .ok_or_else(|| invalid(format!("missing key {group:?}")))?;
        mask[at..at + n].copy_from_slice(&bits(value, group, n)?);
        at += n;
    }
    Ok(mask)
}

/// A state mask from a mask-prediction reply: `{"eef_pos": [3], "eef_rot": [9], "human": [3],
/// "laptop": [3], "table": [1]}` (or a flat list of 19), values 0 or 1 only.
pub fn parse_mask_reply(text: &str) -> Result<StateMask, ReplyError> {
    find_json(text, mask_from_value)
}

/// An object of the scene a clarified command can refer to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneObject {
    /// The tabletop (distance along z).
    Table,
    /// The laptop (distance in the xy-plane).
    Laptop,
    /// The standing human (distance in the xy-plane).
    Human,
}

impl SceneObject {
    /// All three, in feature order of their preferences.
    pub const ALL: [SceneObject; 3] = [SceneObject::Table, SceneObject::Human, SceneObject::Laptop];

    /// Lower-case name, as in the instructions.
    pub fn name(self) -> &'static str {
        match self {
            SceneObject::Table => "table",
            SceneObject::Laptop => "laptop",
            SceneObject::Human => "human",
        }
    }

    /// The feature that measures the distance to this object.
    pub fn feature(self) -> Feature {
        match self {
            SceneObject::Table => Feature::Table,
            SceneObject::Laptop => Feature::Laptop,
            SceneObject::Human => Feature::Human,
        }
    }
}

/// What a command asks with respect to its object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Relation {
    /// "Stay away from ..."
    Away,
    /// "Stay close to ..."
    Close,
}

impl Relation {
    /// The relation a sentence states, if it states exactly one.
    pub fn of(text: &str) -> Option<Relation> {
        let t = text.to_lowercase();
        let away = ["away", "far", "avoid"].iter().any(|w| t.contains(w));
        let close = ["close", "near", "toward"].iter().any(|w| t.contains(w));
        match (away, close) {
            (true, false) => Some(Relation::Away),
            (false, true) => Some(Relation::Close),
            _ => None,
        }
    }
}

/// A clarified command, understood: its text, the object and the relation it names.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Command {
    /// The command as the LLM wrote it.
    pub text: String,
    /// The object it refers to.
    pub object: SceneObject,
    /// What it asks.
    pub relation: Relation,
}

/// The scene objects `text` names, as words (`None` when it names the human face, which is not
/// the human of these commands).
pub fn named_objects(text: &str) -> Option<Vec<SceneObject>> {
    let t = text.to_lowercase();
    let words: Vec<&str> = t
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    if words.contains(&"face") {
        return None;
    }
    Some(
        SceneObject::ALL
            .into_iter()
            .filter(|o| words.contains(&o.name()))
            .collect(),
    )
}

impl Command {
    /// Understands `text`: exactly one of table, laptop, human (a "human face" is not the human of
    /// these commands) and one relation; `None` otherwise.
    pub fn understand(text: &str) -> Option<Command> {
        let t = text.to_lowercase();
        let [object] = named_objects(&t)?[..] else {
            return None;
        };
        Some(Command {
            text: text.to_string(),
            object,
            relation: Relation::of(&t)?,
        })
    }

    /// The single-feature preference this command states (the sign as in the release's
    /// sentences: "Stay away from the table surface." is table -1, "... the human." human +1).
    pub fn preference(&self) -> Preference {
        let f = self.object.feature() as usize;
        [-1i8, 1]
            .into_iter()
            .map(|t| {
                let mut theta = [0i8; 5];
                theta[f] = t;
                Preference { theta }
            })
            .find(|p| Relation::of(&p.instruction(InstructionStyle::Clear)) == Some(self.relation))
            .expect("every object has an away and a close sentence")
    }

    /// The command as the release phrases it for its preference ("Stay away from the table
    /// surface."), so that equivalent wordings share one embedding.
    pub fn canonical(&self) -> String {
        self.preference().instruction(InstructionStyle::Clear)
    }
}

/// The object and relation of a single-feature preference over table, laptop or human.
pub fn command_of(preference: &Preference) -> Option<(SceneObject, Relation)> {
    let mut active = preference.active_features();
    let (feature, _) = active.next()?;
    if active.next().is_some() {
        return None;
    }
    let object = SceneObject::ALL
        .into_iter()
        .find(|o| o.feature() == feature)?;
    let relation = Relation::of(&preference.instruction(InstructionStyle::Clear))?;
    Some((object, relation))
}

fn commands_from_value(v: &Value) -> Result<Vec<Command>, ReplyError> {
    // A bare list, or an object holding exactly one list (e.g. {"commands": [...]}).
    let list = match v {
        Value::Array(list) => list,
        Value::Object(obj) => {
            let lists: Vec<&Vec<Value>> = obj.values().filter_map(Value::as_array).collect();
            match lists[..] {
                [list] => list,
                _ => return Err(invalid("expected a JSON list of 1-2 commands")),
            }
        }
        _ => return Err(invalid("expected a JSON list of 1-2 commands")),
    };
    if list.is_empty() || list.len() > 2 {
        return Err(invalid(format!("{} commands, expected 1 or 2", list.len())));
    }
    let mut out: Vec<Command> = Vec::new();
    for (i, c) in list.iter().enumerate() {
        let text = c
            .as_str()
            .ok_or_else(|| invalid(format!("command {i}: {c} is not a string")))?;
        let command = Command::understand(text).ok_or_else(|| {
            invalid(format!(
                "command {i}: {text:?} does not name exactly one of table, laptop, human with \
                 stay away from / stay close to"
            ))
        })?;
        if out.iter().any(|o| o.object == command.object) {
            return Err(invalid(format!(
                "command {i}: {} is named twice",
                command.object.name()
            )));
        }
        out.push(command);
    }
    Ok(out)
}

/// 1-2 clarified commands from a disambiguation reply: a JSON list of strings, each naming a
/// different object with a relation.
pub fn parse_commands_reply(text: &str) -> Result<Vec<Command>, ReplyError> {
    find_json(text, commands_from_value)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"eef_pos": [1, 1, 0], "eef_rot": [0,0,0,0,0,0,0,0,0], "human": [1, 1, 0], "laptop": [0, 0, 0], "table": [0]}"#;

    #[test]
    fn masks_are_found_in_prose_and_fences_and_checked_strictly() {
        let want = Preference::from_key("0_1_0_0_0").unwrap().oracle_mask();
        assert_eq!(parse_mask_reply(GOOD).unwrap(), want);
        let prose = format!("Step 1: the human matters {{x}}.\n```json\n{GOOD}\n```\nDone.");
        assert_eq!(parse_mask_reply(&prose).unwrap(), want);
        let inline = format!("Reasoning [1] ... so the answer is {GOOD} as required.");
        assert_eq!(parse_mask_reply(&inline).unwrap(), want);
        let flat = format!("{:?}", want.to_vec());
        assert_eq!(parse_mask_reply(&flat).unwrap(), want);
        assert_eq!(parse_mask_reply("I cannot help."), Err(ReplyError::NoJson));
        let short = GOOD.replace("[1, 1, 0], \"eef_rot\"", "[1, 1], \"eef_rot\"");
        let e = parse_mask_reply(&short).unwrap_err().to_string();
        assert!(e.contains("eef_pos") && e.contains("2 values"), "{e}");
        let two = GOOD.replace("\"table\": [0]", "\"table\": [2]");
        assert!(
            parse_mask_reply(&two)
                .unwrap_err()
                .to_string()
                .contains("table[0]")
        );
        let half = GOOD.replace("\"table\": [0]", "\"table\": [0.5]");
        assert!(parse_mask_reply(&half).is_err());
        let truncated = &GOOD[..GOOD.len() - 10];
        assert!(parse_mask_reply(truncated).is_err());
        let extra = GOOD.replace("\"table\"", "\"cup\": [1], \"table\"");
        assert!(
            parse_mask_reply(&extra)
                .unwrap_err()
                .to_string()
                .contains("cup")
        );
    }

    #[test]
    fn commands_are_understood_and_validated() {
        let c =
            parse_commands_reply(r#"["Stay away from the table", "Stay away from the laptop"]"#)
                .unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(
            c[0].preference(),
            Preference::from_key("-1_0_0_0_0").unwrap()
        );
        assert_eq!(
            c[1].preference(),
            Preference::from_key("0_0_1_0_0").unwrap()
        );
        assert_eq!(c[1].canonical(), "Stay away from the laptop.");
        let c = parse_commands_reply("Answer:\n```\n[\"Stay close to the human.\"]\n```").unwrap();
        assert_eq!(
            c[0].preference(),
            Preference::from_key("0_-1_0_0_0").unwrap()
        );
        let c =
            parse_commands_reply(r#"{"commands": ["Stay close to the table surface"]}"#).unwrap();
        assert_eq!(
            c[0].preference(),
            Preference::from_key("1_0_0_0_0").unwrap()
        );
        for bad in [
            "[]",
            r#"["a", "b", "c"]"#,
            r#"["Stay away from the sofa"]"#,
            r#"["Stay away from the table", "Stay close to the table"]"#,
            r#"["Stay away from the human face"]"#,
            r#"[1]"#,
            "nothing here",
        ] {
            assert!(parse_commands_reply(bad).is_err(), "{bad} accepted");
        }
    }

    #[test]
    fn single_feature_preferences_round_trip_through_commands() {
        for key in [
            "-1_0_0_0_0",
            "1_0_0_0_0",
            "0_-1_0_0_0",
            "0_1_0_0_0",
            "0_0_-1_0_0",
            "0_0_1_0_0",
        ] {
            let p = Preference::from_key(key).unwrap();
            let (object, relation) = command_of(&p).unwrap();
            let c = Command::understand(&p.instruction(InstructionStyle::Clear)).unwrap();
            assert_eq!((c.object, c.relation), (object, relation));
            assert_eq!(c.preference(), p);
        }
        assert!(command_of(&Preference::from_key("1_1_0_0_0").unwrap()).is_none());
        assert!(command_of(&Preference::from_key("0_0_0_0_1").unwrap()).is_none());
    }
}
