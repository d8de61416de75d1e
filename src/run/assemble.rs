//! A run's parts from its spec and the resolved scenario: the language encoder, the method, the
//! preference split, the checksums of the recorded files a run reads (LLM masks, instruction
//! files; their paths are `Scenario::files`) and the dataset directory, and the one run
//! assembler, [`RunParts`], that `mirl train`, `mirl eval`, `mirl sweep` and `mirl run-task`
//! build their learners with.

use crate::records::RunSpec;
use crate::scenario::reference::{file_sha256, reference_file};
use crate::scenario::{DisambiguatorChoice, EncoderChoice, Scenario, SplitChoice, TrainingSection};
use anyhow::{Context, Result, bail};
use mirl_lang::disambiguate::GeometricSettings;
use mirl_lang::encoder::{EmbeddingTable, HashEncoder, LanguageEncoder};
use mirl_learn::instructions::{
    GeometricDisambiguator, InstructionKind, Labelling, RecordedDisambiguations,
};
use mirl_learn::method::{Method, MethodId, MethodSettings, OracleNoise};
use mirl_learn::protocol::Learner;
use mirl_learn::protocol::PreferenceSplit;
use mirl_sim::dataset::Dataset;
use mirl_sim::preferences::Preference;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The release's simulation preference split, relative to the reference data.
pub const SIM_SPLIT: &str = "splits/sim_preference_split.json";

/// The scenario of a `--scenario` option: the file, or the built-in paper scenario.
pub fn load_scenario(path: &Option<PathBuf>) -> Result<Scenario> {
    Ok(Scenario::from_file_or_builtin(path.as_deref())?)
}

/// Loads a dataset directory, with a hint on how to make one.
pub fn load_dataset(dir: &Path) -> Result<Dataset> {
    Ok(Dataset::load(dir)
        .with_context(|| {
            format!(
                "loading the dataset {} (make one with `mirl generate`)",
                dir.display()
            )
        })?
        .0)
}

/// The scenario's encoder.
pub fn make_encoder(
    choice: EncoderChoice,
    table: Option<&Path>,
) -> Result<Box<dyn LanguageEncoder>> {
    Ok(match choice {
        EncoderChoice::Hash => Box::new(HashEncoder),
        EncoderChoice::Minilm => {
            let stem = table.context("the minilm encoder needs an embedding table")?;
            Box::new(
                EmbeddingTable::load(stem)
                    .with_context(|| format!("loading the embedding table {}", stem.display()))?,
            )
        }
    })
}

/// The preference split `training` asks for, for training seed `seed`.
pub fn preference_split(training: &TrainingSection, seed: u64) -> Result<PreferenceSplit> {
    let t = training;
    let seeded = || PreferenceSplit::seeded(t.train_preferences, t.test_preferences, seed);
    let keys = |keys: &[String]| -> Result<Vec<Preference>> {
        keys.iter()
            .map(|k| {
                Preference::from_key(k).with_context(|| format!("{k:?} is not a preference key"))
            })
            .collect()
    };
    // The release's file is read (and checked) only when the scenario asks for its split.
    let release = match t.preference_split {
        SplitChoice::Release => reference_file(SIM_SPLIT)?,
        _ => None,
    };
    Ok(match (t.preference_split, release) {
        (SplitChoice::Listed, _) => PreferenceSplit {
            train: keys(&t.train_preference_keys)?,
            test: keys(&t.test_preference_keys)?,
        },
        (SplitChoice::Release, Some(path)) => {
            let mut split = PreferenceSplit::from_release_file(&path, t.train_preferences)?;
            split.test.truncate(t.test_preferences);
            split
        }
        _ => seeded()?,
    })
}

/// The method `id` trains with under `training` (its masking loss, L_IRL, LLM-mask
/// corrections) and its own settings table `table`, reading the LLM masks `llm_masks` and
/// corrupting the oracle's by `noise`.
pub fn make_method(
    id: MethodId,
    training: &TrainingSection,
    table: Option<&serde_json::Value>,
    llm_masks: Option<&Path>,
    noise: Option<OracleNoise>,
) -> Result<Method> {
    let reads_llm = id.info().reads_llm_masks();
    Ok(Method::build(
        id,
        &MethodSettings {
            llm_masks: llm_masks.map(Path::to_path_buf),
            lambda: training.lambda,
            mask_loss: training.mask_loss,
            mask_repeats: training.mask_repeats,
            irl: training.irl,
            irl_form: training.irl_form,
            // The oracle needs no corrections.
            llm_mask_corrections: if reads_llm {
                training.llm_mask_corrections.clone()
            } else {
                Vec::new()
            },
            oracle_noise: noise,
        },
        table,
    )?)
}

/// The recorded files a run with `kind` instructions reads (for a method reading LLM masks if
/// `llm`): their combined SHA-256, or why they are missing.
pub(crate) fn instruction_files(
    scenario: &Scenario,
    kind: InstructionKind,
    llm: bool,
) -> Result<(Option<String>, Option<String>)> {
    let t = &scenario.training;
    let f = &scenario.files;
    let files: Vec<(&str, Option<PathBuf>)> = match kind {
        InstructionKind::Clear => vec![],
        InstructionKind::Ambiguous if llm => vec![(
            "LLM masks of ambiguous instructions",
            f.ambiguous_llm_masks.path()?,
        )],
        InstructionKind::Ambiguous => vec![],
        InstructionKind::Disambiguated => match t.disambiguator.unwrap_or_default() {
            DisambiguatorChoice::Recorded => {
                vec![("recorded disambiguations", f.disambiguations.path()?)]
            }
            DisambiguatorChoice::Geometric => vec![],
            DisambiguatorChoice::Llm => vec![(
                "disambiguation prompt",
                Some(f.disambiguation_prompt.clone()),
            )],
        },
    };
    let mut hasher = Sha256::new();
    // The LLM's answers depend on the model and the round too.
    let llm_disambiguation =
        kind == InstructionKind::Disambiguated && t.disambiguator == Some(DisambiguatorChoice::Llm);
    if llm_disambiguation {
        let l = scenario.llm.clone().unwrap_or_default();
        let model = l.disambiguation_model.unwrap_or(l.endpoint.model);
        hasher.update(format!("model {model} round {}\n", l.disambiguation_round).as_bytes());
    }
    for (what, path) in &files {
        match path {
            Some(p) if p.is_file() => hasher.update(file_sha256(p)?.as_bytes()),
            Some(p) => return Ok((None, Some(format!("{what} {} not found", p.display())))),
            None => {
                return Ok((
                    None,
                    Some(format!(
                        "no {what}: set MIRL_REFERENCE_DATA or the training key"
                    )),
                ));
            }
        }
    }
    Ok((
        (!files.is_empty()).then(|| {
            hasher
                .finalize()
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect()
        }),
        None,
    ))
}

/// How a run's demonstrations are paired with instructions.
fn labelling<'a>(
    spec: &RunSpec,
    scenario: &Scenario,
    dataset: &'a Dataset,
) -> Result<Labelling<'a>> {
    let t = &spec.training;
    let f = &scenario.files;
    let (sha, missing) = instruction_files(
        scenario,
        t.instructions,
        spec.method.info().reads_llm_masks(),
    )?;
    if let Some(why) = missing {
        bail!("{why}");
    }
    if sha != spec.instructions_sha256 {
        bail!("the recorded instruction files changed since the run was planned");
    }
    Ok(match t.instructions {
        InstructionKind::Clear => Labelling::Clear,
        InstructionKind::Ambiguous => Labelling::Ambiguous {
            llm_masks: f.ambiguous_llm_masks.path()?,
        },
        InstructionKind::Disambiguated => match t.disambiguator.unwrap_or_default() {
            DisambiguatorChoice::Recorded => {
                let path = f
                    .disambiguations
                    .path()?
                    .context("no recorded disambiguations")?;
                Labelling::Disambiguated(Box::new(RecordedDisambiguations::load(&path)?))
            }
            DisambiguatorChoice::Geometric => Labelling::Disambiguated(Box::new(
                GeometricDisambiguator::new(dataset, GeometricSettings::default())?,
            )),
            DisambiguatorChoice::Llm => Labelling::Disambiguated(Box::new(
                crate::run::LlmDisambiguator::new(scenario, dataset)?,
            )),
        },
    })
}

/// What a planned run trains with, built from its spec and scenario: the method (with its mask
/// noise), the language encoder, the preference split and the instruction labelling. The one
/// place a run's learner is assembled; `sweep::execute` trains it.
pub struct RunParts<'a> {
    /// The method, its masks as the spec says (mask noise applied).
    pub method: mirl_learn::method::Method,
    /// The instruction encoder.
    pub encoder: Box<dyn mirl_lang::encoder::LanguageEncoder>,
    /// The train and test preferences.
    pub split: mirl_learn::protocol::PreferenceSplit,
    /// How demonstrations are paired with instructions.
    pub labelling: Labelling<'a>,
    /// The training settings.
    pub settings: mirl_learn::protocol::TrainSettings,
}

impl<'a> RunParts<'a> {
    /// Assembles the parts of `spec` on `dataset`, checking that the recorded files and the
    /// preference split are still the ones the run was planned with.
    pub fn new(spec: &RunSpec, scenario: &Scenario, dataset: &'a Dataset) -> Result<Self> {
        // Only a method that reads the recorded masks looks them up (and checks them).
        let masks = if spec.method.info().reads_llm_masks() {
            let path = scenario
                .files
                .llm_masks
                .path()?
                .context("no recorded LLM masks")?;
            if Some(file_sha256(&path)?) != spec.llm_masks_sha256 {
                bail!(
                    "the LLM mask file {} changed since the run was planned",
                    path.display()
                );
            }
            Some(path)
        } else {
            None
        };
        let noise = spec.mask_noise.map(|n| OracleNoise {
            false_positive: n.false_positive,
            false_negative: n.false_negative,
            seed: spec.seed(),
        });
        let method = make_method(
            spec.method,
            &spec.training,
            spec.method_settings.as_ref(),
            masks.as_deref(),
            noise,
        )?;
        let table = (spec.training.encoder == EncoderChoice::Minilm)
            .then_some(scenario.files.embedding_table.as_path());
        let encoder = make_encoder(spec.training.encoder, table)?;
        let split = preference_split(&spec.training, spec.seed())?;
        let keys: Vec<String> = split.train.iter().map(|p| p.key()).collect();
        if keys != spec.train_preferences {
            bail!("the preference split changed since the run was planned (MIRL_REFERENCE_DATA?)");
        }
        let labelling = labelling(spec, scenario, dataset)?;
        Ok(RunParts {
            method,
            encoder,
            split,
            labelling,
            settings: spec.training.settings,
        })
    }

    /// The learner of these parts on `dataset` (the dataset the parts were assembled on).
    pub fn learner(&self, dataset: &'a Dataset) -> Result<Learner<'_>> {
        Ok(Learner::with_labelling(
            dataset,
            &self.method,
            self.encoder.as_ref(),
            &self.split,
            self.settings,
            &self.labelling,
        )?)
    }
}
