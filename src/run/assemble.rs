//! A run's parts from a scenario: the language encoder, the method, the preference split, the
//! recorded files a scenario reads (LLM masks, embedding tables, instruction files) and the
//! dataset directory, and the one run assembler, [`RunParts`], that `mirl train`, `mirl sweep`
//! and `mirl run-task` build their learners with.

use crate::records::results::{RunSpec, file_sha256};
use crate::scenario::reference::reference_file;
use crate::scenario::{DisambiguatorChoice, EncoderChoice, Scenario, SplitChoice};
use anyhow::{Context, Result, bail};
use mirl_lang::disambiguate::GeometricSettings;
use mirl_lang::encoder::{EmbeddingTable, HashEncoder, LanguageEncoder};
use mirl_lang::recorded::{GPT4O_AMBIGUOUS_MASKS, LLM_PER_PREFERENCE};
use mirl_learn::instructions::{
    GeometricDisambiguator, InstructionKind, Labelling, RecordedDisambiguations,
};
use mirl_learn::masks::MaskSource;
use mirl_learn::method::{GPT4O_CLEAR_MASKS, MaskUse, Method, Preset};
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

/// The embedding table stem of a scenario (relative to its file, or to the built-in scenarios).
pub fn table_path(scenario: &Scenario, file: Option<&Path>) -> PathBuf {
    let base = file
        .and_then(|f| f.parent())
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios"));
    base.join(&scenario.training.embedding_table)
}

/// The preference split a scenario asks for.
pub fn preference_split(scenario: &Scenario, seed: u64) -> Result<PreferenceSplit> {
    let t = &scenario.training;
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

/// The recorded LLM masks the `-llm` presets read: `explicit` if given, else the scenario's
/// `training.llm_masks` (relative to the scenario file), else the release's GPT-4o masks under
/// the reference data (checked against its checksum); `None` when none of these is available.
pub fn llm_mask_file(
    scenario: &Scenario,
    scenario_file: Option<&Path>,
    explicit: Option<&Path>,
) -> Result<Option<PathBuf>> {
    if let Some(p) = explicit {
        return Ok(Some(p.to_path_buf()));
    }
    if let Some(rel) = &scenario.training.llm_masks {
        let base = scenario_file
            .and_then(|f| f.parent())
            .map(Path::to_path_buf)
            .unwrap_or_default();
        return Ok(Some(base.join(rel)));
    }
    reference_file(GPT4O_CLEAR_MASKS)
}

/// A file of the scenario's `[training]` table: `configured` relative to the scenario file's
/// directory, else `default` in the reference data (checked against its checksum); `None` when
/// neither is available.
pub fn training_file(
    configured: Option<&str>,
    scenario_file: Option<&Path>,
    default: &str,
) -> Result<Option<PathBuf>> {
    match configured {
        Some(rel) => Ok(Some(
            scenario_file
                .and_then(|f| f.parent())
                .map(Path::to_path_buf)
                .unwrap_or_default()
                .join(rel),
        )),
        None => reference_file(default),
    }
}

/// A method by preset name, with the scenario's masking-loss settings; `llm_masks` is the file
/// the `-llm` presets read (see [`llm_mask_file`]).
pub fn make_method(name: &str, scenario: &Scenario, llm_masks: Option<&Path>) -> Result<Method> {
    let masks = llm_masks.map(Path::to_path_buf);
    let t = &scenario.training;
    let mut method = Method::preset(name, masks.as_deref(), t.lambda)?;
    method.irl = t.irl;
    method.irl_form = t.irl_form;
    if let MaskUse::Implicit { form, repeats, .. } = &mut method.masks {
        *form = t.mask_loss;
        *repeats = t.mask_repeats;
    }
    // The scenario's corrections of LLM masks (the oracle needs none).
    let llm = Preset::named(name).is_some_and(|p| p.reads_llm_masks());
    if let MaskUse::Explicit { source } | MaskUse::Implicit { source, .. } = &mut method.masks
        && llm
        && !t.llm_mask_corrections.is_empty()
    {
        *source = MaskSource::Corrected {
            base: Box::new(source.clone()),
            corrections: t.llm_mask_corrections.clone(),
        };
    }
    Ok(method)
}

/// The recorded files a run with `kind` instructions reads (for a method reading LLM masks if
/// `llm`): their combined SHA-256, or why they are missing.
pub(crate) fn instruction_files(
    scenario: &Scenario,
    scenario_file: Option<&Path>,
    kind: InstructionKind,
    llm: bool,
) -> Result<(Option<String>, Option<String>)> {
    let t = &scenario.training;
    let files: Vec<(&str, Option<PathBuf>)> = match kind {
        InstructionKind::Clear => vec![],
        InstructionKind::Ambiguous if llm => vec![(
            "LLM masks of ambiguous instructions",
            training_file(
                t.ambiguous_llm_masks.as_deref(),
                scenario_file,
                GPT4O_AMBIGUOUS_MASKS,
            )?,
        )],
        InstructionKind::Ambiguous => vec![],
        InstructionKind::Disambiguated => match t.disambiguator.unwrap_or_default() {
            DisambiguatorChoice::Recorded => vec![(
                "recorded disambiguations",
                training_file(
                    t.disambiguations.as_deref(),
                    scenario_file,
                    LLM_PER_PREFERENCE,
                )?,
            )],
            DisambiguatorChoice::Geometric => vec![],
            DisambiguatorChoice::Llm => {
                let section = scenario.llm.clone().unwrap_or_default();
                let base = scenario_file
                    .and_then(Path::parent)
                    .map(Path::to_path_buf)
                    .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios"));
                vec![(
                    "disambiguation prompt",
                    Some(base.join(&section.disambiguation_prompt)),
                )]
            }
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
    scenario_file: Option<&Path>,
    dataset: &'a Dataset,
) -> Result<Labelling<'a>> {
    let t = &spec.training;
    let (sha, missing) = instruction_files(
        scenario,
        scenario_file,
        t.instructions,
        spec.preset().reads_llm_masks(),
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
            llm_masks: training_file(
                t.ambiguous_llm_masks.as_deref(),
                scenario_file,
                GPT4O_AMBIGUOUS_MASKS,
            )?,
        },
        InstructionKind::Disambiguated => match t.disambiguator.unwrap_or_default() {
            DisambiguatorChoice::Recorded => {
                let path = training_file(
                    t.disambiguations.as_deref(),
                    scenario_file,
                    LLM_PER_PREFERENCE,
                )?
                .context("no recorded disambiguations")?;
                Labelling::Disambiguated(Box::new(RecordedDisambiguations::load(&path)?))
            }
            DisambiguatorChoice::Geometric => Labelling::Disambiguated(Box::new(
                GeometricDisambiguator::new(dataset, GeometricSettings::default())?,
            )),
            DisambiguatorChoice::Llm => Labelling::Disambiguated(Box::new(
                crate::run::llm::LlmDisambiguator::new(scenario_file, dataset)?,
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
    pub fn new(
        spec: &RunSpec,
        scenario: &Scenario,
        scenario_file: Option<&Path>,
        dataset: &'a Dataset,
    ) -> Result<Self> {
        let mut run_scenario = scenario.clone();
        run_scenario.training = spec.training.clone();
        // Only a method that reads the recorded masks looks them up (and checks them).
        let reads_llm = spec.preset().reads_llm_masks();
        let masks = if reads_llm {
            llm_mask_file(scenario, scenario_file, None)?
        } else {
            None
        };
        if reads_llm {
            let path = masks.as_deref().context("no recorded LLM masks")?;
            if Some(file_sha256(path)?) != spec.llm_masks_sha256 {
                bail!(
                    "the LLM mask file {} changed since the run was planned",
                    path.display()
                );
            }
        }
        let mut method = make_method(&spec.method, &run_scenario, masks.as_deref())?;
        if let Some(noise) = spec.mask_noise {
            match &mut method.masks {
                MaskUse::Explicit { source } | MaskUse::Implicit { source, .. }
                    if *source == MaskSource::Oracle =>
                {
                    *source = MaskSource::NoisyOracle {
                        false_positive: noise.false_positive,
                        false_negative: noise.false_negative,
                        seed: spec.seed(),
                    };
                }
                _ => bail!(
                    "mask noise applies to oracle-mask methods, not {}",
                    spec.method
                ),
            }
        }
        let table = (spec.training.encoder == EncoderChoice::Minilm)
            .then(|| table_path(scenario, scenario_file));
        let encoder = make_encoder(spec.training.encoder, table.as_deref())?;
        let split = preference_split(&run_scenario, spec.seed())?;
        let keys: Vec<String> = split.train.iter().map(|p| p.key()).collect();
        if keys != spec.train_preferences {
            bail!("the preference split changed since the run was planned (MIRL_REFERENCE_DATA?)");
        }
        let labelling = labelling(spec, scenario, scenario_file, dataset)?;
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
