//! A run's parts from a scenario: the language encoder, the method, the preference split, the
//! recorded files a scenario reads (LLM masks, embedding tables) and the dataset directory; what
//! `mirl train`, a sweep's runs and the LLM commands build their runs from.

use crate::scenario::{EncoderChoice, Scenario, SplitChoice};
use anyhow::{Context, Result};
use mirl_lang::encoder::{EmbeddingTable, HashEncoder, LanguageEncoder};
use mirl_learn::masks::MaskSource;
use mirl_learn::method::{GPT4O_CLEAR_MASKS, MaskUse, Method, Preset};
use mirl_learn::protocol::PreferenceSplit;
use mirl_sim::dataset::Dataset;
use mirl_sim::preferences::Preference;
use std::path::{Path, PathBuf};

/// Reference data directory from `$MIRL_REFERENCE_DATA`, if set.
pub fn reference_data() -> Option<PathBuf> {
    std::env::var_os("MIRL_REFERENCE_DATA").map(PathBuf::from)
}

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
    Ok(match (t.preference_split, reference_data()) {
        (SplitChoice::Listed, _) => PreferenceSplit {
            train: keys(&t.train_preference_keys)?,
            test: keys(&t.test_preference_keys)?,
        },
        (SplitChoice::Release, Some(dir)) => {
            let mut split =
                PreferenceSplit::from_release_file(&dir.join(SIM_SPLIT), t.train_preferences)?;
            split.test.truncate(t.test_preferences);
            split
        }
        _ => seeded()?,
    })
}

/// The recorded LLM masks the `-llm` presets read: `explicit` if given, else the scenario's
/// `training.llm_masks` (relative to the scenario file), else the release's GPT-4o masks under
/// `$MIRL_REFERENCE_DATA`; `None` when none of these is available.
pub fn llm_mask_file(
    scenario: &Scenario,
    scenario_file: Option<&Path>,
    explicit: Option<&Path>,
) -> Option<PathBuf> {
    if let Some(p) = explicit {
        return Some(p.to_path_buf());
    }
    if let Some(rel) = &scenario.training.llm_masks {
        let base = scenario_file
            .and_then(|f| f.parent())
            .map(Path::to_path_buf)
            .unwrap_or_default();
        return Some(base.join(rel));
    }
    reference_data().map(|d| d.join(GPT4O_CLEAR_MASKS))
}

/// A file of the scenario's `[training]` table: `configured` relative to the scenario file's
/// directory, else `default` under `$MIRL_REFERENCE_DATA`; `None` when neither is available.
pub fn training_file(
    configured: Option<&str>,
    scenario_file: Option<&Path>,
    default: &str,
) -> Option<PathBuf> {
    match configured {
        Some(rel) => Some(
            scenario_file
                .and_then(|f| f.parent())
                .map(Path::to_path_buf)
                .unwrap_or_default()
                .join(rel),
        ),
        None => reference_data().map(|d| d.join(default)),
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
