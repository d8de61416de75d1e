//! Which instruction each demonstration carries: its preference's clear sentence (RQ1), the two
//! ambiguous forms of it (RQ2's "AI"), or the clarified commands a disambiguator reads off the
//! demonstration and its ambiguous instruction (RQ2's "DI"; several candidates become several
//! demonstration-instruction pairs). Also the mask a method reads from each such instruction.

use crate::error::{LearnError, Result};
use crate::masks::MaskSource;
use mirl_lang::disambiguate::{
    AMBIGUOUS_STYLES, GeometricSettings, ambiguous_template_mask, evidence, geometric,
};
use mirl_lang::recorded::read_per_preference;
use mirl_lang::replies::Command;
use mirl_sim::dataset::Dataset;
use mirl_sim::preferences::{InstructionStyle, Preference, StateMask};
use mirl_sim::robot::{NUM_JOINTS, PandaModel};
use mirl_sim::state::{StateLayout, WAYPOINTS};
use mirl_sim::trajectory::reference_states;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Which instructions demonstrations are paired with, as configured.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InstructionKind {
    /// The preference's clear instruction.
    Clear,
    /// Both ambiguous forms (referent omitted, expression omitted): two pairs per demonstration.
    Ambiguous,
    /// The candidates of a disambiguator for both ambiguous forms: one pair per candidate.
    Disambiguated,
}

impl InstructionKind {
    /// The name used in tables and figures (`clear`, `ambiguous`, `disambiguated`).
    pub fn name(&self) -> &'static str {
        match self {
            InstructionKind::Clear => "clear",
            InstructionKind::Ambiguous => "ambiguous",
            InstructionKind::Disambiguated => "disambiguated",
        }
    }
}

/// The instruction one demonstration-instruction pair carries.
#[derive(Clone, Debug, PartialEq)]
pub struct Label {
    /// The sentence the encoder embeds.
    pub text: String,
    /// The ambiguity style it came from (`Clear` for clear instructions).
    pub style: InstructionStyle,
    /// The preference the sentence states, when it states one (clear and disambiguated
    /// instructions); `None` for an ambiguous sentence.
    pub meaning: Option<Preference>,
}

/// Clarifies ambiguous instructions in the context of a demonstration.
pub trait Disambiguator {
    /// The candidate preferences meant by `preference`'s `style` instruction, given the
    /// demonstration `trajectory` (an index into the dataset's training set).
    fn candidates(
        &self,
        preference: &Preference,
        style: InstructionStyle,
        trajectory: usize,
    ) -> Result<Vec<Preference>>;
}

/// Recorded per-preference disambiguations (the release's `llm_disambiguation_per_pref.json`):
/// every demonstration of a preference and style gets the same candidates.
pub struct RecordedDisambiguations {
    path: PathBuf,
    answers: HashMap<(Preference, InstructionStyle), Vec<Preference>>,
}

impl RecordedDisambiguations {
    /// Reads the file; a candidate that names no single object and relation is an error naming
    /// the file, the preference and the text.
    pub fn load(path: &Path) -> Result<Self> {
        let mut answers = HashMap::new();
        for q in read_per_preference(path)? {
            let mut prefs = Vec::new();
            for text in &q.candidates {
                let c = Command::understand(text).ok_or_else(|| LearnError::File {
                    path: path.to_path_buf(),
                    message: format!(
                        "{} {:?}: candidate {text:?} names no single object and relation",
                        q.preference.key(),
                        q.style
                    ),
                })?;
                if !prefs.contains(&c.preference()) {
                    prefs.push(c.preference());
                }
            }
            answers.insert((q.preference, q.style), prefs);
        }
        Ok(RecordedDisambiguations {
            path: path.to_path_buf(),
            answers,
        })
    }
}

impl Disambiguator for RecordedDisambiguations {
    fn candidates(
        &self,
        preference: &Preference,
        style: InstructionStyle,
        _trajectory: usize,
    ) -> Result<Vec<Preference>> {
        self.answers
            .get(&(*preference, style))
            .filter(|c| !c.is_empty())
            .cloned()
            .ok_or_else(|| LearnError::File {
                path: self.path.clone(),
                message: format!(
                    "no {style:?} disambiguation for preference {}",
                    preference.key()
                ),
            })
    }
}

/// The states of training trajectory `trajectory` of `dataset` and of its shortest-path reference
/// (the straight joint-space line between its end points, through `model`'s kinematics).
pub fn demo_and_reference(
    dataset: &Dataset,
    model: &PandaModel,
    trajectory: usize,
) -> Result<(Vec<f32>, Vec<f32>)> {
    let train = &dataset.train;
    let n = WAYPOINTS * NUM_JOINTS;
    let joints = train
        .joints
        .data
        .get(trajectory * n..(trajectory + 1) * n)
        .ok_or_else(|| {
            LearnError::invalid(
                "dataset",
                format!("trajectory {trajectory} has no joint angles"),
            )
        })?;
    let states = train.trajectory_states(trajectory).to_vec();
    let reference = reference_states(model, joints, &states)
        .map_err(|e| LearnError::invalid("reference path", e.to_string()))?;
    Ok((states, reference))
}

/// The geometric disambiguator run on each demonstration against its shortest-path reference.
pub struct GeometricDisambiguator<'a> {
    dataset: &'a Dataset,
    model: PandaModel,
    settings: GeometricSettings,
}

impl<'a> GeometricDisambiguator<'a> {
    /// Reads demonstrations from `dataset`'s training set.
    pub fn new(dataset: &'a Dataset, settings: GeometricSettings) -> Result<Self> {
        let model =
            PandaModel::new().map_err(|e| LearnError::invalid("robot model", e.to_string()))?;
        Ok(GeometricDisambiguator {
            dataset,
            model,
            settings,
        })
    }
}

impl Disambiguator for GeometricDisambiguator<'_> {
    fn candidates(
        &self,
        preference: &Preference,
        style: InstructionStyle,
        trajectory: usize,
    ) -> Result<Vec<Preference>> {
        let (states, reference) = demo_and_reference(self.dataset, &self.model, trajectory)?;
        let table_height = self.dataset.feature_params.table_height;
        let e = evidence(&states, &reference, table_height);
        let text = preference.instruction(style);
        let commands = geometric(&text, &e, self.settings).ok_or_else(|| {
            LearnError::invalid(
                "instructions",
                format!("the geometric disambiguator does not understand {text:?}"),
            )
        })?;
        Ok(commands.iter().map(Command::preference).collect())
    }
}

/// How a learner pairs demonstrations with instructions.
pub enum Labelling<'a> {
    /// Clear instructions (one pair per demonstration).
    Clear,
    /// Both ambiguous forms. `llm_masks` is the file of masks predicted from ambiguous
    /// instructions (the release's `gpt4o_masks_ambiguous.json` format), needed by methods whose
    /// masks come from an LLM.
    Ambiguous {
        /// Masks predicted from the ambiguous instructions.
        llm_masks: Option<PathBuf>,
    },
    /// The candidates of `disambiguator` for both ambiguous forms.
    Disambiguated(Box<dyn Disambiguator + 'a>),
}

impl Labelling<'_> {
    /// The kind of instructions.
    pub fn kind(&self) -> InstructionKind {
        match self {
            Labelling::Clear => InstructionKind::Clear,
            Labelling::Ambiguous { .. } => InstructionKind::Ambiguous,
            Labelling::Disambiguated(_) => InstructionKind::Disambiguated,
        }
    }

    /// The instructions the demonstration `trajectory` of `preference` is paired with.
    pub fn labels(&self, preference: &Preference, trajectory: usize) -> Result<Vec<Label>> {
        match self {
            Labelling::Clear => Ok(vec![Label {
                text: preference.instruction(InstructionStyle::Clear),
                style: InstructionStyle::Clear,
                meaning: Some(*preference),
            }]),
            Labelling::Ambiguous { .. } => Ok(AMBIGUOUS_STYLES
                .iter()
                .map(|style| Label {
                    text: preference.instruction(*style),
                    style: *style,
                    meaning: None,
                })
                .collect()),
            Labelling::Disambiguated(d) => {
                let mut out = Vec::new();
                for style in AMBIGUOUS_STYLES {
                    for c in d.candidates(preference, style, trajectory)? {
                        out.push(Label {
                            text: c.instruction(InstructionStyle::Clear),
                            style,
                            meaning: Some(c),
                        });
                    }
                }
                Ok(out)
            }
        }
    }
}

/// Resolves the masks methods read from labels: the mask source of the method for instructions
/// that state a preference; for ambiguous sentences the union of every meaning (oracle) or the
/// LLM's prediction from the ambiguous sentence.
pub struct LabelMasks {
    source: Option<MaskSource>,
    ambiguous: Option<PathBuf>,
    /// Masks of stated meanings, and of ambiguous sentences by (preference, style).
    cache: HashMap<std::result::Result<Preference, (Preference, InstructionStyle)>, StateMask>,
}

impl LabelMasks {
    /// For a method's `source` (None: the method reads no mask).
    pub fn new(source: Option<&MaskSource>, labelling: &Labelling<'_>) -> Self {
        let ambiguous = match labelling {
            Labelling::Ambiguous { llm_masks } => llm_masks.clone(),
            _ => None,
        };
        LabelMasks {
            source: source.cloned(),
            ambiguous,
            cache: HashMap::new(),
        }
    }

    /// The mask of `label`, carried by a demonstration of `preference`.
    pub fn mask(&mut self, preference: &Preference, label: &Label) -> Result<StateMask> {
        let Some(source) = &self.source else {
            return Ok([1; StateLayout::DIM]);
        };
        let key = label.meaning.ok_or((*preference, label.style));
        if let Some(m) = self.cache.get(&key) {
            return Ok(*m);
        }
        // Corrections apply to whatever the corrected source gives, for the preference meant.
        let (source, corrections) = match source {
            MaskSource::Corrected { base, corrections } => (&**base, corrections.as_slice()),
            other => (other, &[][..]),
        };
        let mut mask = match (label.meaning, source) {
            (Some(meaning), source) => source.resolve(&[meaning])?.get(&meaning),
            (None, MaskSource::Oracle) => {
                ambiguous_template_mask(&label.text).ok_or_else(|| {
                    LearnError::invalid(
                        "instructions",
                        format!("no template mask for {:?}", label.text),
                    )
                })?
            }
            (None, MaskSource::File { .. } | MaskSource::AmbiguousFile { .. }) => {
                let path = self.ambiguous.clone().ok_or_else(|| {
                    LearnError::invalid(
                        "instructions",
                        "LLM masks of ambiguous instructions are needed (gpt4o_masks_ambiguous.json): set MIRL_REFERENCE_DATA or training.ambiguous_llm_masks",
                    )
                })?;
                MaskSource::AmbiguousFile {
                    path,
                    style: label.style,
                }
                .resolve(&[*preference])?
                .get(preference)
            }
            (None, MaskSource::NoisyOracle { .. }) => {
                return Err(LearnError::invalid(
                    "instructions",
                    "noisy oracle masks are defined for clear instructions only",
                ));
            }
            (None, MaskSource::Corrected { .. }) => {
                return Err(LearnError::invalid(
                    "instructions",
                    "a corrected mask source cannot correct another corrected source",
                ));
            }
        };
        let meant = label.meaning.unwrap_or(*preference);
        for c in corrections {
            c.apply(&meant, &mut mask);
        }
        self.cache.insert(key, mask);
        Ok(mask)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Fixed(Vec<Preference>);
    impl Disambiguator for Fixed {
        fn candidates(
            &self,
            _: &Preference,
            _: InstructionStyle,
            _: usize,
        ) -> Result<Vec<Preference>> {
            Ok(self.0.clone())
        }
    }

    #[test]
    fn labels_and_masks_follow_the_instruction_kind() {
        let table_away = Preference::from_key("-1_0_0_0_0").unwrap();
        let laptop_away = Preference::from_key("0_0_1_0_0").unwrap_or(table_away);
        let clear = Labelling::Clear.labels(&table_away, 0).unwrap();
        assert_eq!(clear.len(), 1);
        assert_eq!(clear[0].meaning, Some(table_away));

        let amb = Labelling::Ambiguous { llm_masks: None };
        let labels = amb.labels(&table_away, 0).unwrap();
        assert_eq!(
            labels.iter().map(|l| l.text.as_str()).collect::<Vec<_>>(),
            ["Stay away.", "table."]
        );
        let mut oracle = LabelMasks::new(Some(&MaskSource::Oracle), &amb);
        let m = oracle.mask(&table_away, &labels[0]).unwrap();
        assert_eq!(m, ambiguous_template_mask("Stay away.").unwrap());
        // LLM masks of ambiguous sentences need their file.
        let mut llm = LabelMasks::new(
            Some(&MaskSource::File {
                path: "clear.json".into(),
            }),
            &amb,
        );
        let e = llm.mask(&table_away, &labels[0]).unwrap_err().to_string();
        assert!(e.contains("gpt4o_masks_ambiguous"), "{e}");

        let dis = Labelling::Disambiguated(Box::new(Fixed(vec![table_away, laptop_away])));
        let labels = dis.labels(&table_away, 3).unwrap();
        assert_eq!(labels.len(), 4, "two candidates for each of two forms");
        let mut oracle = LabelMasks::new(Some(&MaskSource::Oracle), &dis);
        assert_eq!(
            oracle.mask(&table_away, &labels[1]).unwrap(),
            laptop_away.oracle_mask()
        );
        let mut none = LabelMasks::new(None, &dis);
        assert_eq!(none.mask(&table_away, &labels[1]).unwrap(), [1; 19]);
    }
}
