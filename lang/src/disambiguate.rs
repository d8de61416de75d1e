//! Ambiguous instructions and their clarification: the referent-omitted and expression-omitted
//! forms, the geometric (non-LLM) disambiguator, which reads per-object evidence off a
//! demonstration against its shortest-path reference, and the template masks of commands.

use crate::replies::{Command, Relation, SceneObject, command_of, named_objects};
use mirl_sim::preferences::{InstructionStyle, Preference, StateMask};
use mirl_sim::state::StateLayout;
use serde::{Deserialize, Serialize};

/// How far a demonstration keeps from one object, against the reference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evidence {
    /// The object.
    pub object: SceneObject,
    /// Mean distance of the demonstration (m): xy-plane for the laptop and the human, height
    /// above the table surface for the table.
    pub demo: f64,
    /// The same for the reference trajectory.
    pub reference: f64,
}

impl Evidence {
    /// Relative change of the mean distance: > 0 when the demonstration keeps farther away.
    pub fn change(&self) -> f64 {
        (self.demo - self.reference) / self.reference.abs().max(0.05)
    }
}

fn mean_distance(states: &[f32], object: SceneObject, table_height: f64) -> f64 {
    let rows = states.chunks_exact(StateLayout::DIM);
    let n = rows.len().max(1) as f64;
    rows.map(|s| {
        let (x, y, z) = (f64::from(s[0]), f64::from(s[1]), f64::from(s[2]));
        match object {
            SceneObject::Table => z - table_height,
            SceneObject::Laptop => (x - f64::from(s[StateLayout::LAPTOP_X]))
                .hypot(y - f64::from(s[StateLayout::LAPTOP_Y])),
            SceneObject::Human => (x - f64::from(s[StateLayout::HUMAN_X]))
                .hypot(y - f64::from(s[StateLayout::HUMAN_Y])),
        }
    })
    .sum::<f64>()
        / n
}

/// Evidence for every object from a demonstration and its reference (both 21 x 19 states);
/// `table_height` is the tabletop's z (0.65 in simulation, 0 on the real robot; the state's
/// table slot does not hold it).
pub fn evidence(demo: &[f32], reference: &[f32], table_height: f64) -> [Evidence; 3] {
    SceneObject::ALL.map(|object| Evidence {
        object,
        demo: mean_distance(demo, object, table_height),
        reference: mean_distance(reference, object, table_height),
    })
}

/// What an instruction leaves out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ambiguity {
    /// "Stay away." : the object is missing.
    OmitReferent(Relation),
    /// "table." : the relation is missing.
    OmitExpression(SceneObject),
    /// Nothing: the instruction is a command already.
    Clear(SceneObject, Relation),
}

impl Ambiguity {
    /// Reads an instruction that names at most one of table, laptop, human and at most one
    /// relation; `None` when it names neither, several objects, or the human face.
    pub fn of(instruction: &str) -> Option<Ambiguity> {
        let named = named_objects(instruction)?;
        match (&named[..], Relation::of(instruction)) {
            ([], Some(r)) => Some(Ambiguity::OmitReferent(r)),
            ([o], None) => Some(Ambiguity::OmitExpression(*o)),
            ([o], Some(r)) => Some(Ambiguity::Clear(*o, r)),
            _ => None,
        }
    }
}

/// Settings of the geometric disambiguator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeometricSettings {
    /// A second candidate is returned when its evidence is at least this fraction of the
    /// strongest's (referent-omitted instructions).
    pub second_candidate_ratio: f64,
}

impl Default for GeometricSettings {
    fn default() -> Self {
        GeometricSettings {
            second_candidate_ratio: 0.6,
        }
    }
}

fn command(object: SceneObject, relation: Relation) -> Command {
    let c = Command {
        text: String::new(),
        object,
        relation,
    };
    Command {
        text: c.canonical(),
        ..c
    }
}

/// Clarifies `instruction` from the evidence: a missing object is the one (or two) whose
/// distance changed most in the stated direction; a missing relation is the sign of the named
/// object's change. Commands are phrased as the release's clear sentences. `None` when the
/// instruction is not of a form this understands.
pub fn geometric(
    instruction: &str,
    evidence: &[Evidence; 3],
    settings: GeometricSettings,
) -> Option<Vec<Command>> {
    match Ambiguity::of(instruction)? {
        Ambiguity::Clear(o, r) => Some(vec![command(o, r)]),
        Ambiguity::OmitExpression(o) => {
            let e = evidence.iter().find(|e| e.object == o)?;
            let r = if e.change() > 0.0 {
                Relation::Away
            } else {
                Relation::Close
            };
            Some(vec![command(o, r)])
        }
        Ambiguity::OmitReferent(r) => {
            // Evidence in the stated direction: farther for "away", nearer for "close".
            let signed = |e: &Evidence| match r {
                Relation::Away => e.change(),
                Relation::Close => -e.change(),
            };
            let mut ranked: Vec<&Evidence> = evidence.iter().collect();
            ranked.sort_by(|a, b| signed(b).total_cmp(&signed(a)));
            let mut out = vec![command(ranked[0].object, r)];
            let best = signed(ranked[0]);
            if best > 0.0 && signed(ranked[1]) >= settings.second_candidate_ratio * best {
                out.push(command(ranked[1].object, r));
            }
            Some(out)
        }
    }
}

/// The template mask of a command: the oracle mask of the single-feature preference it states.
pub fn template_mask(command: &Command) -> StateMask {
    command.preference().oracle_mask()
}

/// The template mask of an ambiguous instruction: the union of the masks of every command it
/// could mean (all three objects when the object is missing).
pub fn ambiguous_template_mask(instruction: &str) -> Option<StateMask> {
    let objects: Vec<(SceneObject, Relation)> = match Ambiguity::of(instruction)? {
        Ambiguity::Clear(o, r) => vec![(o, r)],
        Ambiguity::OmitExpression(o) => vec![(o, Relation::Away)],
        Ambiguity::OmitReferent(r) => SceneObject::ALL.iter().map(|o| (*o, r)).collect(),
    };
    let mut mask = [0u8; StateLayout::DIM];
    for (o, r) in objects {
        for (m, v) in mask.iter_mut().zip(template_mask(&command(o, r))) {
            *m |= v;
        }
    }
    Some(mask)
}

/// The preferences of the RQ2 experiment: the six single-feature preferences over table,
/// laptop and human.
pub fn rq2_preferences() -> Vec<Preference> {
    Preference::all()
        .into_iter()
        .filter(|p| command_of(p).is_some())
        .collect()
}

/// The two ambiguous forms of a preference's instruction.
pub const AMBIGUOUS_STYLES: [InstructionStyle; 2] = [
    InstructionStyle::OmitReferent,
    InstructionStyle::OmitExpression,
];

/// Whether `candidates` include a command equivalent to `preference`'s clear instruction.
pub fn is_correct(candidates: &[Command], preference: &Preference) -> bool {
    candidates.iter().any(|c| c.preference() == *preference)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(table: f64, human: f64, laptop: f64) -> [Evidence; 3] {
        [
            Evidence {
                object: SceneObject::Table,
                demo: 0.3 * (1.0 + table),
                reference: 0.3,
            },
            Evidence {
                object: SceneObject::Human,
                demo: 0.6 * (1.0 + human),
                reference: 0.6,
            },
            Evidence {
                object: SceneObject::Laptop,
                demo: 0.5 * (1.0 + laptop),
                reference: 0.5,
            },
        ]
    }

    #[test]
    fn missing_objects_and_relations_come_from_the_evidence() {
        let s = GeometricSettings::default();
        let c = geometric("Stay away.", &ev(0.5, 0.05, -0.1), s).unwrap();
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].text, "Stay away from the table surface.");
        let c = geometric("Stay away.", &ev(0.5, 0.4, -0.1), s).unwrap();
        assert_eq!(
            c.iter().map(|c| c.object).collect::<Vec<_>>(),
            [SceneObject::Table, SceneObject::Human]
        );
        let c = geometric("Stay close.", &ev(0.5, 0.4, -0.3), s).unwrap();
        assert_eq!(c[0].object, SceneObject::Laptop);
        assert_eq!(
            c[0].preference(),
            Preference::from_key("0_0_-1_0_0").unwrap()
        );
        let c = geometric("laptop.", &ev(0.0, 0.0, 0.2), s).unwrap();
        assert_eq!(c[0].text, "Stay away from the laptop.");
        let c = geometric("human.", &ev(0.0, -0.2, 0.2), s).unwrap();
        assert_eq!(
            c[0].preference(),
            Preference::from_key("0_-1_0_0_0").unwrap()
        );
        assert!(geometric("Keep it upright.", &ev(0.0, 0.0, 0.0), s).is_none());
    }

    #[test]
    fn rq2_has_six_preferences_with_two_ambiguous_forms_each() {
        let prefs = rq2_preferences();
        assert_eq!(prefs.len(), 6);
        for p in &prefs {
            for style in AMBIGUOUS_STYLES {
                let text = p.instruction(style);
                assert!(
                    !matches!(Ambiguity::of(&text), None | Some(Ambiguity::Clear(..))),
                    "{text}"
                );
                let m = ambiguous_template_mask(&text).unwrap();
                // The ambiguous template covers the truth.
                for (a, b) in m.iter().zip(p.oracle_mask()) {
                    assert!(*a >= b, "{text}");
                }
            }
        }
        let all = ambiguous_template_mask("Stay away.").unwrap();
        assert_eq!(all.iter().map(|v| *v as usize).sum::<usize>(), 2 + 4 + 2);
    }
}
