//! Scenario files: one TOML document describes a whole experiment. Unknown keys are errors, and
//! every value is range-checked before anything runs.

mod files;
pub mod reference;

pub use files::{ImportDir, RecordedFile, ScenarioFiles};

use mirl_learn::instructions::InstructionKind;
use mirl_learn::masks::MaskCorrection;
use mirl_learn::method::{IrlEstimator, IrlForm, MaskLossForm, MethodId};
use mirl_learn::protocol::TrainSettings;
use mirl_sim::dataset::DatasetSpec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The built-in default scenario (the paper's sizes), used when no `--scenario` is given.
pub const DEFAULT_SCENARIO: &str = include_str!("../../scenarios/paper.toml");

/// Errors reading a scenario.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The scenario file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed, has an unknown key or a value of the wrong type.
    #[error("{path}: {message}")]
    Parse {
        /// The scenario file.
        path: PathBuf,
        /// The parser's message, naming the key and line.
        message: String,
    },
    /// A value is out of range.
    #[error("{path}: {source}")]
    Invalid {
        /// The scenario file.
        path: PathBuf,
        /// The offending key and why.
        source: mirl_sim::SimError,
    },
}

/// One experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used in output paths and reports.
    pub name: String,
    /// What the scenario is for.
    #[serde(default)]
    pub description: String,
    /// Seed of every random draw of the experiment.
    pub seed: u64,
    /// The dataset to generate.
    #[serde(default)]
    pub dataset: DatasetSpec,
    /// A dataset to import instead of generating one (`[import]`: layout, dir).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub import: Option<ImportSection>,
    /// How reward models are trained and evaluated.
    #[serde(default)]
    pub training: TrainingSection,
    /// The runs `mirl sweep` expands the scenario into.
    #[serde(default)]
    pub sweep: SweepSection,
    /// The LLM endpoint and prompts of `mirl llm` and `mirl table1` (defaults when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub llm: Option<LlmSection>,
    /// A method's own settings, `[methods.<id>]`: a table the method deserialises itself
    /// (unknown keys an error naming the key), carried into the run spec of its runs only when
    /// present. The paper's methods have none (their settings are `[training]`'s).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub methods: std::collections::BTreeMap<MethodId, serde_json::Value>,
    /// The files its keys name, resolved when it was loaded (not a key).
    #[serde(skip)]
    pub files: ScenarioFiles,
}

/// The `[import]` table: trajectories recorded elsewhere, imported into the results directory's
/// `data/` instead of a generated dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportSection {
    /// `real-robot` or `states19` (see `mirl import`).
    pub layout: mirl_sim::import::Layout,
    /// The directory: relative to the scenario file's directory, or under the reference data
    /// when it starts with `$MIRL_REFERENCE_DATA/` (resolved in [`ScenarioFiles::import`]).
    pub dir: String,
}

/// The prefix of `[import] dir` that stands for the reference data: `MIRL_REFERENCE_DATA` when
/// set, else the repository's `reference/` ([`reference::reference_dir`]).
pub const REFERENCE_PREFIX: &str = "$MIRL_REFERENCE_DATA/";

/// The `[llm]` table: where masks and disambiguations are asked, with which prompts, how often.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LlmSection {
    /// The chat-completions endpoint (`[llm.endpoint]`: base_url, model, api_key_env,
    /// temperature, max_tokens, timeout_seconds, max_retries, backoff_seconds,
    /// invalid_reply_retries).
    pub endpoint: mirl_lang::llm::LlmConfig,
    /// Model for disambiguation, if not the endpoint's (the paper: GPT-5, masks by GPT-4o).
    pub disambiguation_model: Option<String>,
    /// Independent query rounds (the paper: 5).
    pub rounds: u32,
    /// Demonstrations per preference and ambiguity style to disambiguate (the paper: 10).
    pub demos: usize,
    /// Mask-prediction prompt template, relative to the scenario file's directory.
    pub mask_prompt: String,
    /// Disambiguation prompt template, relative to the scenario file's directory.
    pub disambiguation_prompt: String,
    /// How sweeps ask (`disambiguator = "llm"`): `live` (cache first, then the endpoint) or
    /// `offline` (cache only).
    pub mode: String,
    /// Cache directory of sweeps' requests and replies (relative to the working directory).
    pub cache: String,
    /// The round whose answers a sweep's disambiguated instructions take (the paper: the most
    /// accurate of its five).
    pub disambiguation_round: u32,
}

impl Default for LlmSection {
    fn default() -> Self {
        LlmSection {
            endpoint: mirl_lang::llm::LlmConfig {
                temperature: 1.0,
                ..Default::default()
            },
            disambiguation_model: None,
            rounds: 5,
            demos: 10,
            mask_prompt: "prompts/mask-v1.txt".into(),
            disambiguation_prompt: "prompts/disambiguate-v1.txt".into(),
            mode: "live".into(),
            cache: ".mirl-cache/llm".into(),
            disambiguation_round: 0,
        }
    }
}

/// The `[sweep]` table: the cartesian product of its lists is the set of runs. An empty list
/// means the single value of `[training]` (`settings.seed`, `settings.demos_per_preference`,
/// `lambda`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepSection {
    /// Registered methods (default: the paper's five).
    #[serde(deserialize_with = "method_list")]
    pub methods: Vec<MethodId>,
    /// Training seeds (paper: 12345, 23451, 34512, 45123, 51234).
    pub seeds: Vec<u64>,
    /// Demonstrations per preference (paper: 1, 3, 5, 10, 20, 50).
    pub demos: Vec<usize>,
    /// Per-method demonstration counts that replace `demos` for the methods named (e.g.
    /// `{ "masked-llm" = [1, 5, 10, 50] }`); every method named must be in `methods`.
    pub demos_by_method: std::collections::BTreeMap<MethodId, Vec<usize>>,
    /// Per-count training seeds that replace `seeds` for the runs at the counts named (e.g.
    /// `{ "10" = [12345, 23451, 34512, 45123, 51234, 56789] }`: more seeds at 10 demonstrations
    /// only); every count named must be one some method runs at.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub seeds_by_demos: std::collections::BTreeMap<String, Vec<u64>>,
    /// Dataset seeds: one world (dataset, test set and demonstrations) per seed, each swept
    /// into its own results subdirectory `dataset-<seed>/` with the scenario's `seed` replaced by
    /// it. Empty: the one world of `seed`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub dataset_seeds: Vec<u64>,
    /// Per-world training seeds that replace `seeds` in the worlds named (e.g.
    /// `{ "20001" = [30011, 30012] }`): seeds nested in worlds, so that no training seed is
    /// shared between two worlds and the world is the unit of inference; every dataset seed
    /// named must be one of `dataset_seeds`.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub seeds_by_dataset: std::collections::BTreeMap<String, Vec<u64>>,
    /// Weights of the masking loss; only methods with the implicit mask vary with it.
    pub lambdas: Vec<f32>,
    /// Corruptions of the oracle masks; only the oracle-mask methods (`explicit-oracle`,
    /// `masked-oracle`) vary with it. Empty: the plain oracle. A level of 0 and 0 is the oracle.
    pub mask_noise: Vec<MaskNoise>,
    /// Instructions the demonstrations carry (`clear`, `ambiguous`, `disambiguated`); empty:
    /// `training.instructions`.
    pub instructions: Vec<InstructionKind>,
}

/// A corruption of the oracle masks: each irrelevant dimension is marked relevant with
/// probability `false_positive`, each relevant one irrelevant with probability `false_negative`,
/// drawn per preference from the run's seed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaskNoise {
    /// Probability that an irrelevant dimension is marked relevant.
    pub false_positive: f64,
    /// Probability that a relevant dimension is marked irrelevant.
    pub false_negative: f64,
}

impl MaskNoise {
    /// True for the uncorrupted oracle (both rates 0).
    pub fn is_none(&self) -> bool {
        self.false_positive == 0.0 && self.false_negative == 0.0
    }
}

/// `sweep.methods`: each id parsed through the registry, an unknown one named by its index.
fn method_list<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<MethodId>, D::Error> {
    let ids = Vec::<String>::deserialize(d)?;
    ids.iter()
        .enumerate()
        .map(|(i, id)| {
            MethodId::parse(id)
                .map_err(|e| serde::de::Error::custom(format!("sweep.methods[{i}]: {e}")))
        })
        .collect()
}

impl SweepSection {
    /// The demonstration counts `method` runs at: its `demos_by_method` entry, else `demos`,
    /// else `default` (the training section's count).
    pub fn demos_for(&self, method: MethodId, default: usize) -> Vec<usize> {
        match self.demos_by_method.get(&method) {
            Some(counts) => counts.clone(),
            None if self.demos.is_empty() => vec![default],
            None => self.demos.clone(),
        }
    }

    /// Every demonstration count some method runs at.
    pub fn all_demos(&self, default: usize) -> Vec<usize> {
        let mut all: Vec<usize> = Vec::new();
        for m in &self.methods {
            for d in self.demos_for(*m, default) {
                if !all.contains(&d) {
                    all.push(d);
                }
            }
        }
        all
    }

    /// The seeds the runs at `demos` demonstrations train with: its `seeds_by_demos` entry,
    /// else `seeds`, else `default` (the training section's seed).
    pub fn seeds_for(&self, demos: usize, default: u64) -> Vec<u64> {
        match self.seeds_by_demos.get(&demos.to_string()) {
            Some(seeds) => seeds.clone(),
            None if self.seeds.is_empty() => vec![default],
            None => self.seeds.clone(),
        }
    }

    /// Every seed of the sweep, in the order the plan visits them: `seeds` (or `default`), then
    /// the further seeds of `seeds_by_demos` in the order they are listed.
    pub fn all_seeds(&self, default: u64) -> Vec<u64> {
        let mut all = if self.seeds.is_empty() {
            vec![default]
        } else {
            self.seeds.clone()
        };
        for seeds in self.seeds_by_demos.values() {
            for s in seeds {
                if !all.contains(s) {
                    all.push(*s);
                }
            }
        }
        all
    }
}

impl Scenario {
    /// The worlds the scenario sweeps: with `sweep.dataset_seeds`, per seed the scenario with
    /// that `seed` (and no `dataset_seeds`) and its results subdirectory `dataset-<seed>`;
    /// otherwise the scenario itself and no subdirectory.
    pub fn worlds(&self) -> Vec<(Scenario, Option<String>)> {
        if self.sweep.dataset_seeds.is_empty() {
            return vec![(self.clone(), None)];
        }
        self.sweep
            .dataset_seeds
            .iter()
            .map(|&seed| {
                let mut world = self.clone();
                world.seed = seed;
                world.sweep.dataset_seeds.clear();
                if let Some(seeds) = world.sweep.seeds_by_dataset.get(&seed.to_string()) {
                    world.sweep.seeds = seeds.clone();
                }
                world.sweep.seeds_by_dataset.clear();
                (world, Some(world_dir(seed)))
            })
            .collect()
    }
}

/// The results subdirectory of the world of dataset seed `seed`.
pub fn world_dir(seed: u64) -> String {
    format!("dataset-{seed}")
}

impl Default for SweepSection {
    fn default() -> Self {
        SweepSection {
            methods: mirl_learn::method::registered()
                .into_iter()
                .filter(|m| m.info().is_paper())
                .collect(),
            seeds: Vec::new(),
            demos: Vec::new(),
            demos_by_method: std::collections::BTreeMap::new(),
            seeds_by_demos: std::collections::BTreeMap::new(),
            dataset_seeds: Vec::new(),
            seeds_by_dataset: std::collections::BTreeMap::new(),
            lambdas: Vec::new(),
            mask_noise: Vec::new(),
            instructions: Vec::new(),
        }
    }
}

/// Which language encoder turns instructions into embeddings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EncoderChoice {
    /// Bag-of-words hashing (no model needed).
    Hash,
    /// all-MiniLM-L6-v2 through the committed embedding table.
    Minilm,
}

/// Where the train/test preferences come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitChoice {
    /// The release's `splits/sim_preference_split.json` under `$MIRL_REFERENCE_DATA` when set,
    /// otherwise a seeded draw.
    Release,
    /// A seeded draw of `train_preferences` + `test_preferences`.
    Seeded,
    /// The preferences listed in `train_preference_keys` and `test_preference_keys`.
    Listed,
}

/// Which disambiguator clarifies ambiguous instructions (`instructions = "disambiguated"`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DisambiguatorChoice {
    /// The release's recorded per-preference GPT-5 disambiguations
    /// (`llm/llm_disambiguation_per_pref.json`, or `training.disambiguations`).
    #[default]
    Recorded,
    /// The geometric disambiguator, on each demonstration against its reference path.
    Geometric,
    /// The scenario's `[llm]` endpoint, asked per demonstration with the disambiguation prompt
    /// (round `llm.disambiguation_round`; cached, `llm.mode = "offline"` replays the cache).
    Llm,
}

/// The `[training]` table of a scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingSection {
    /// Language encoder.
    pub encoder: EncoderChoice,
    /// Embedding table stem for `minilm`, relative to the scenario file's directory.
    pub embedding_table: String,
    /// Weight of the implicit masking loss (paper: 10 in simulation).
    pub lambda: f32,
    /// Form of the implicit masking loss.
    pub mask_loss: MaskLossForm,
    /// Perturbations per demonstration in the masking loss.
    pub mask_repeats: usize,
    /// Estimator of L_IRL.
    pub irl: IrlEstimator,
    /// Reading of L_IRL: `executed` (what the reference trainer computes, default) or
    /// `elementwise` (labelled alternative).
    #[serde(skip_serializing_if = "is_executed")]
    pub irl_form: IrlForm,
    /// Learning-curve points (win rate, regret, cost spread) every this many epochs into each
    /// run's `log.jsonl` (0: none). The scenario key's one spelling; `settings.eval_every` is the
    /// learner's copy, filled from it (a scenario that writes it there gets an error).
    #[serde(skip_serializing_if = "is_zero")]
    pub eval_every: usize,
    /// Source of the preference split.
    pub preference_split: SplitChoice,
    /// Train preferences (paper: 40).
    pub train_preferences: usize,
    /// Test preferences (paper: 30).
    pub test_preferences: usize,
    /// Recorded LLM masks for the `-llm` presets, relative to the scenario file's directory
    /// (default: `$MIRL_REFERENCE_DATA/llm/gpt4o_masks_clear.json`).
    pub llm_masks: Option<String>,
    /// Instructions the demonstrations carry (default `clear`; RQ2: `ambiguous` or
    /// `disambiguated`, usually set per run by `sweep.instructions`).
    #[serde(skip_serializing_if = "is_clear")]
    pub instructions: InstructionKind,
    /// Disambiguator of `disambiguated` instructions (default `recorded`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disambiguator: Option<DisambiguatorChoice>,
    /// Recorded per-preference disambiguations, relative to the scenario file's directory
    /// (default: `$MIRL_REFERENCE_DATA/llm/llm_disambiguation_per_pref.json`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disambiguations: Option<String>,
    /// LLM masks of ambiguous instructions for the `-llm` presets, relative to the scenario
    /// file's directory (default: `$MIRL_REFERENCE_DATA/llm/gpt4o_masks_ambiguous.json`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ambiguous_llm_masks: Option<String>,
    /// Corrections of the `-llm` presets' masks, applied in order after reading them
    /// (`[[training.llm_mask_corrections]]`, each a `feature` and the state dimensions, indices
    /// or names, it marks `relevant` wherever that feature is weighted); none by default. Runs of
    /// methods without LLM masks do not carry them.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub llm_mask_corrections: Vec<MaskCorrection>,
    /// Train preference keys (`t1_t2_t3_t4_t5`) of `preference_split = "listed"`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub train_preference_keys: Vec<String>,
    /// Test preference keys of `preference_split = "listed"`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub test_preference_keys: Vec<String>,
    /// Optimisation and protocol settings.
    pub settings: TrainSettings,
}

fn is_executed(form: &IrlForm) -> bool {
    *form == IrlForm::Executed
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

fn is_clear(kind: &InstructionKind) -> bool {
    *kind == InstructionKind::Clear
}

impl Default for TrainingSection {
    fn default() -> Self {
        TrainingSection {
            encoder: EncoderChoice::Hash,
            embedding_table: "embeddings/minilm-l6-v2".into(),
            lambda: 10.0,
            mask_loss: MaskLossForm::default(),
            mask_repeats: 10,
            irl: IrlEstimator::default(),
            irl_form: IrlForm::default(),
            eval_every: 0,
            preference_split: SplitChoice::Release,
            train_preferences: 40,
            test_preferences: 30,
            llm_masks: None,
            instructions: InstructionKind::Clear,
            disambiguator: None,
            disambiguations: None,
            ambiguous_llm_masks: None,
            llm_mask_corrections: Vec::new(),
            train_preference_keys: Vec::new(),
            test_preference_keys: Vec::new(),
            settings: TrainSettings::default(),
        }
    }
}

impl Scenario {
    /// Parses scenario text; `path` names it in errors.
    ///
    /// Long: one validation per key, in the file's order, each naming its key.
    pub fn parse(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        Self::parse_from(text, path, Some(path))
    }

    /// Parses scenario text named `path` in errors, its file keys resolved against `source`
    /// (`None`: the built-in scenario's folder).
    fn parse_from(
        text: &str,
        path: &Path,
        source: Option<&Path>,
    ) -> Result<Scenario, ScenarioError> {
        let mut scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        // `eval_every` is a key of [training]; the learner reads its copy in the settings.
        let settings_eval_every = text.parse::<toml::Table>().ok().and_then(|v| {
            v.get("training")?
                .get("settings")?
                .get("eval_every")
                .cloned()
        });
        if settings_eval_every.is_some() {
            return Err(ScenarioError::Invalid {
                path: path.to_path_buf(),
                source: mirl_sim::SimError::InvalidConfig {
                    key: "training.settings.eval_every".into(),
                    message: "is spelled `eval_every` in [training] (training.eval_every)".into(),
                },
            });
        }
        let t = &mut scenario.training;
        t.settings.eval_every = t.eval_every;
        if scenario.name.trim().is_empty() {
            return Err(ScenarioError::Invalid {
                path: path.to_path_buf(),
                source: mirl_sim::SimError::InvalidConfig {
                    key: "name".into(),
                    message: "must not be empty".into(),
                },
            });
        }
        scenario
            .dataset
            .validate("dataset")
            .map_err(|source| ScenarioError::Invalid {
                path: path.to_path_buf(),
                source,
            })?;
        let t = &scenario.training;
        let bad = |key: &str, message: String| ScenarioError::Invalid {
            path: path.to_path_buf(),
            source: mirl_sim::SimError::InvalidConfig {
                key: key.into(),
                message,
            },
        };
        if !(t.lambda.is_finite() && t.lambda >= 0.0) {
            return Err(bad(
                "training.lambda",
                format!("must be finite and >= 0, got {}", t.lambda),
            ));
        }
        if let Err(e) =
            MaskCorrection::validate_all(&t.llm_mask_corrections, "training.llm_mask_corrections")
        {
            return Err(match e {
                mirl_learn::LearnError::InvalidConfig { key, message } => bad(&key, message),
                other => bad("training.llm_mask_corrections", other.to_string()),
            });
        }
        if t.mask_repeats == 0 {
            return Err(bad("training.mask_repeats", "must be at least 1".into()));
        }
        if t.train_preferences == 0 || t.train_preferences + t.test_preferences > 242 {
            return Err(bad(
                "training.train_preferences",
                format!(
                    "{} train + {} test preferences: need at least 1 to train on and at most 242 in total",
                    t.train_preferences, t.test_preferences
                ),
            ));
        }
        for (key, keys) in [
            ("training.train_preference_keys", &t.train_preference_keys),
            ("training.test_preference_keys", &t.test_preference_keys),
        ] {
            for (i, k) in keys.iter().enumerate() {
                if mirl_sim::preferences::Preference::from_key(k).is_none() {
                    return Err(bad(
                        &format!("{key}[{i}]"),
                        format!(
                            "{k:?} is not a preference key (t1_t2_t3_t4_t5 in {{-1,0,1}}, not all 0)"
                        ),
                    ));
                }
                if keys[..i].contains(k) {
                    return Err(bad(&format!("{key}[{i}]"), format!("{k} is listed twice")));
                }
            }
        }
        let listed = t.preference_split == SplitChoice::Listed;
        if listed && t.train_preference_keys.is_empty() {
            return Err(bad(
                "training.train_preference_keys",
                "preference_split = \"listed\" needs at least one train preference key".into(),
            ));
        }
        let any_keys = !t.train_preference_keys.is_empty() || !t.test_preference_keys.is_empty();
        if !listed && any_keys {
            return Err(bad(
                "training.train_preference_keys",
                "preference keys are read only with preference_split = \"listed\"".into(),
            ));
        }
        if let Some(k) = t
            .test_preference_keys
            .iter()
            .find(|k| t.train_preference_keys.contains(k))
        {
            return Err(bad(
                "training.test_preference_keys",
                format!("{k} is also a train preference"),
            ));
        }
        t.settings
            .validate("training.settings")
            .map_err(|e| bad("training.settings", e.to_string()))?;
        let w = &scenario.sweep;
        if w.methods.is_empty() {
            return Err(bad("sweep.methods", "must name at least one method".into()));
        }
        // Each settings table read by its method's constructor (the masks are resolved when a
        // run is assembled).
        for (id, table) in &scenario.methods {
            let settings = mirl_learn::method::MethodSettings::default();
            if let Err(e) = (id.info().build)(&settings, Some(table)) {
                return Err(bad(&format!("methods.{id}"), e.to_string()));
            }
        }
        if let Some(i) = w.demos.iter().position(|d| *d == 0) {
            return Err(bad(
                &format!("sweep.demos[{i}]"),
                "must be at least 1".into(),
            ));
        }
        for (m, counts) in &w.demos_by_method {
            if !w.methods.contains(m) {
                return Err(bad(
                    &format!("sweep.demos_by_method.{m}"),
                    format!("{m:?} is not one of sweep.methods"),
                ));
            }
            if counts.is_empty() {
                return Err(bad(
                    &format!("sweep.demos_by_method.{m}"),
                    "must list at least one count".into(),
                ));
            }
            if let Some(i) = counts.iter().position(|d| *d == 0) {
                return Err(bad(
                    &format!("sweep.demos_by_method.{m}[{i}]"),
                    "must be at least 1".into(),
                ));
            }
        }
        // A per-count or per-world list of training seeds: not empty, no seed twice.
        let seed_list = |key: &str, seeds: &[u64]| -> Result<(), ScenarioError> {
            if seeds.is_empty() {
                return Err(bad(key, "must list at least one seed".into()));
            }
            match (1..seeds.len()).find(|&i| seeds[..i].contains(&seeds[i])) {
                Some(i) => Err(bad(
                    &format!("{key}[{i}]"),
                    format!("seed {} is listed twice", seeds[i]),
                )),
                None => Ok(()),
            }
        };
        for (count, seeds) in &w.seeds_by_demos {
            let key = format!("sweep.seeds_by_demos.{count}");
            let d = match count.parse::<usize>() {
                Ok(d) if d > 0 => d,
                _ => {
                    return Err(bad(
                        &key,
                        format!("{count:?} is not a demonstration count (an integer >= 1)"),
                    ));
                }
            };
            if !w
                .all_demos(scenario.training.settings.demos_per_preference)
                .contains(&d)
            {
                return Err(bad(
                    &key,
                    format!("no method runs at {d} demonstrations (sweep.demos, demos_by_method)"),
                ));
            }
            seed_list(&key, seeds)?;
        }
        if let Some(i) =
            (1..w.dataset_seeds.len()).find(|&i| w.dataset_seeds[..i].contains(&w.dataset_seeds[i]))
        {
            return Err(bad(
                &format!("sweep.dataset_seeds[{i}]"),
                format!("seed {} is listed twice", w.dataset_seeds[i]),
            ));
        }
        for (world, seeds) in &w.seeds_by_dataset {
            let key = format!("sweep.seeds_by_dataset.{world}");
            if !world
                .parse::<u64>()
                .is_ok_and(|d| w.dataset_seeds.contains(&d))
            {
                return Err(bad(
                    &key,
                    format!("{world:?} is not one of sweep.dataset_seeds"),
                ));
            }
            seed_list(&key, seeds)?;
        }
        if !w.dataset_seeds.is_empty() && scenario.import.is_some() {
            return Err(bad(
                "sweep.dataset_seeds",
                "an imported dataset has no seed to vary: remove [import] or dataset_seeds".into(),
            ));
        }
        if let Some(i) = w.lambdas.iter().position(|l| !(l.is_finite() && *l >= 0.0)) {
            return Err(bad(
                &format!("sweep.lambdas[{i}]"),
                format!("must be finite and >= 0, got {}", w.lambdas[i]),
            ));
        }
        if let Some(l) = &scenario.llm {
            l.endpoint
                .validate()
                .map_err(|e| bad("llm.endpoint", e.to_string()))?;
            if l.rounds == 0 {
                return Err(bad("llm.rounds", "must be at least 1".into()));
            }
            if l.demos == 0 {
                return Err(bad("llm.demos", "must be at least 1".into()));
            }
            if !matches!(l.mode.as_str(), "live" | "offline") {
                return Err(bad(
                    "llm.mode",
                    format!("must be \"live\" or \"offline\", not {:?}", l.mode),
                ));
            }
        }
        for (i, n) in w.mask_noise.iter().enumerate() {
            for (key, v) in [
                ("false_positive", n.false_positive),
                ("false_negative", n.false_negative),
            ] {
                if !(0.0..=1.0).contains(&v) {
                    return Err(bad(
                        &format!("sweep.mask_noise[{i}].{key}"),
                        format!("must be a probability in [0, 1], got {v}"),
                    ));
                }
            }
        }
        scenario.files = ScenarioFiles::from_keys(
            &scenario.training,
            scenario.llm.as_ref(),
            scenario.import.as_ref(),
            source,
        );
        Ok(scenario)
    }

    /// Reads and checks a scenario file.
    pub fn from_file(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// The scenario file at `path`, or the built-in default scenario when there is none.
    pub fn from_file_or_builtin(path: Option<&Path>) -> Result<Scenario, ScenarioError> {
        match path {
            Some(p) => Self::from_file(p),
            None => Ok(Self::builtin()),
        }
    }

    /// The built-in default scenario.
    pub fn builtin() -> Scenario {
        Self::parse_from(
            DEFAULT_SCENARIO,
            Path::new("built-in scenarios/paper.toml"),
            None,
        )
        .expect("the built-in scenario is valid (checked by a test)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_and_committed_scenarios_parse() {
        let s = Scenario::builtin();
        assert_eq!(
            s.dataset.configs * s.dataset.pairs_per_config * s.dataset.trajectories_per_pair,
            1000
        );
        for name in [
            "paper",
            "paper-rq1-demos",
            "paper-rq1-protocol",
            "paper-rq1-cup",
            "paper-rq2",
            "smoke",
            "ci",
            "mask-noise",
            "paper-rq3-real",
        ] {
            let path =
                PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/{name}.toml"));
            Scenario::from_file(&path).unwrap();
        }
    }

    #[test]
    fn learner_keys_reach_the_settings_and_conflicts_are_named() {
        use mirl_learn::protocol::ContrastSet;
        let p = Path::new("s.toml");
        let s = Scenario::parse(
            "name = 'x'\nseed = 1\n[training]\neval_every = 25\nirl_form = 'elementwise'\n\
             [training.settings]\ncontrast = 'demo_instructions'\n",
            p,
        )
        .unwrap();
        assert_eq!(s.training.settings.eval_every, 25);
        assert_eq!(s.training.irl_form, IrlForm::Elementwise);
        assert_eq!(s.training.settings.contrast, ContrastSet::DemoInstructions);
        let d = Scenario::parse("name = 'x'\nseed = 1\n", p).unwrap();
        assert_eq!(d.training.irl_form, IrlForm::Executed);
        assert_eq!(d.training.settings.contrast, ContrastSet::Release);
        assert_eq!(d.training.settings.eval_every, 0);
        // One spelling: in [training]. Written in [training.settings], even alone or agreeing,
        // it is an error naming the key's home.
        for text in [
            "name = 'x'\nseed = 1\n[training]\neval_every = 5\n[training.settings]\neval_every = 7\n",
            "name = 'x'\nseed = 1\n[training.settings]\neval_every = 5\n",
        ] {
            let e = Scenario::parse(text, p).unwrap_err().to_string();
            assert!(
                e.contains("training.settings.eval_every")
                    && e.contains("training.eval_every")
                    && e.contains("s.toml"),
                "{e}"
            );
        }
        let e = Scenario::parse(
            "name = 'x'\nseed = 1\n[training]\nirl_form = 'broadcast'\n",
            p,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("irl_form") || e.contains("broadcast"), "{e}");
        // The committed RQ1 scenario is at the paper's lambda with the reference's learner.
        let rq1 = Scenario::from_file(
            &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper-rq1-demos.toml"),
        )
        .unwrap();
        assert_eq!(rq1.training.lambda, 10.0);
        assert_eq!(rq1.training.irl_form, IrlForm::Executed);
        assert_eq!(rq1.training.settings.contrast, ContrastSet::Release);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let p = Path::new("s.toml");
        let e = Scenario::parse("name = 'x'\nseed = 1\n[dataset]\nconfigz = 3\n", p).unwrap_err();
        assert!(e.to_string().contains("configz"), "{e}");
        let e = Scenario::parse(
            "name = 'x'\nseed = 1\n[dataset.generator]\ncolision_check = true\n",
            p,
        )
        .unwrap_err();
        assert!(e.to_string().contains("colision_check"), "{e}");
        let e = Scenario::parse("name = 'x'\nseed = 1\n[dataset]\nconfigs = 0\n", p).unwrap_err();
        assert!(e.to_string().contains("dataset.configs"), "{e}");
        let e = Scenario::parse(
            "name = 'x'\nseed = 1\n[dataset]\nvalidation_fraction = 1.5\n",
            p,
        )
        .unwrap_err();
        assert!(e.to_string().contains("dataset.validation_fraction"), "{e}");
        let e = Scenario::parse(
            "name = 'x'\nseed = 1\n[dataset.objects]\nhuman_x = [0.0, -1.0]\n",
            p,
        )
        .unwrap_err();
        assert!(e.to_string().contains("dataset.objects.human_x"), "{e}");
        let e = Scenario::parse(
            "name = 'x'\nseed = 1\n[dataset]\nhuman_feature = 'fixed'\n",
            p,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("human_feature") || e.to_string().contains("fixed"),
            "{e}"
        );
        let e = Scenario::parse("name = 'x'\nseed = 'one'\n", p).unwrap_err();
        assert!(e.to_string().contains("seed"), "{e}");
        let e = Scenario::parse(
            "name = 'x'\nseed = 1\n[dataset.generator.ik]\ndamping = nan\n",
            p,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("dataset.generator.ik.damping"),
            "{e}"
        );
    }

    #[test]
    fn per_method_demonstration_counts_are_checked_and_named() {
        let p = Path::new("s.toml");
        let head =
            "name = 'x'\nseed = 1\n[sweep]\nmethods = ['lcrl', 'masked-llm']\ndemos = [1, 5]\n";
        let good = Scenario::parse(
            &format!("{head}[sweep.demos_by_method]\nmasked-llm = [1, 5, 50]\n"),
            p,
        )
        .unwrap();
        assert_eq!(
            good.sweep.demos_by_method[&MethodId::parse("masked-llm").unwrap()],
            vec![1, 5, 50]
        );
        for (table, key) in [
            ("masked-oracle = [1]", "sweep.demos_by_method.masked-oracle"),
            ("masked-llm = []", "sweep.demos_by_method.masked-llm"),
            ("masked-llm = [1, 0]", "sweep.demos_by_method.masked-llm[1]"),
        ] {
            let e = Scenario::parse(&format!("{head}[sweep.demos_by_method]\n{table}\n"), p)
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains("s.toml"), "{table}: {e}");
        }
        let e = Scenario::parse(
            &format!("{head}[sweep.demos_by_method]\nmasked-llm = [1.5]\n"),
            p,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("masked-llm = [1.5]") && e.contains("s.toml"),
            "{e}"
        );
        // The committed demonstration grid: the paper's counts, fewer for the GPT-4o masks.
        let grid = Scenario::from_file(
            &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper-rq1-demos.toml"),
        )
        .unwrap();
        assert_eq!(grid.sweep.demos, vec![1, 3, 5, 10, 20, 50]);
        assert_eq!(
            grid.sweep.demos_by_method[&MethodId::parse("masked-llm").unwrap()],
            vec![1, 5, 10, 50]
        );
        assert_eq!(grid.training.lambda, 10.0);
    }

    #[test]
    fn a_methods_settings_table_is_read_by_the_method_and_its_keys_named() {
        let p = Path::new("s.toml");
        let head = "name = 'x'\nseed = 1\n[sweep]\nmethods = ['bradley-terry']\n";
        let good = Scenario::parse(
            &format!("{head}[methods.bradley-terry]\nalternatives = 4\n"),
            p,
        )
        .unwrap();
        let id = MethodId::parse("bradley-terry").unwrap();
        assert_eq!(good.methods[&id]["alternatives"], 4);
        for (table, key) in [
            ("[methods.bradley-terry]\npairs = 3", "pairs"),
            ("[methods.bradley-terry]\nalternatives = 0", "alternatives"),
            ("[methods.lcrl]\nlambda = 3", "[training]"),
        ] {
            let e = Scenario::parse(&format!("{head}{table}\n"), p)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("methods.") && e.contains(key) && e.contains("s.toml"),
                "{table}: {e}"
            );
        }
        let e = Scenario::parse(&format!("{head}[methods.nope]\nx = 1\n"), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope") && e.contains("registered: lcrl"), "{e}");
    }

    #[test]
    fn per_world_seeds_nest_the_training_seeds_in_their_worlds() {
        let p = Path::new("s.toml");
        let head = "name = 'x'\nseed = 1\n[sweep]\nmethods = ['lcrl']\nseeds = [7]\n\
                    dataset_seeds = [5, 6]\n";
        let nested = Scenario::parse(
            &format!("{head}[sweep.seeds_by_dataset]\n5 = [11, 12]\n"),
            p,
        )
        .unwrap();
        let worlds = nested.worlds();
        let seeds: Vec<(u64, Vec<u64>)> = worlds
            .iter()
            .map(|(w, _)| (w.seed, w.sweep.seeds.clone()))
            .collect();
        // World 5 trains with its own seeds, world 6 with `seeds`; neither keeps the table.
        assert_eq!(seeds, vec![(5, vec![11, 12]), (6, vec![7])]);
        assert!(
            worlds
                .iter()
                .all(|(w, _)| w.sweep.seeds_by_dataset.is_empty())
        );
        for (table, key) in [
            ("9 = [11]", "sweep.seeds_by_dataset.9"),
            ("x = [11]", "sweep.seeds_by_dataset.x"),
            ("5 = []", "sweep.seeds_by_dataset.5"),
            ("5 = [11, 11]", "sweep.seeds_by_dataset.5[1]"),
        ] {
            let e = Scenario::parse(&format!("{head}[sweep.seeds_by_dataset]\n{table}\n"), p)
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains("s.toml"), "{table}: {e}");
        }
    }

    #[test]
    fn mask_noise_levels_are_checked_and_named() {
        let p = Path::new("s.toml");
        let good = Scenario::parse(
            "name = 'x'\nseed = 1\n[sweep]\nmask_noise = [{ false_positive = 0.2, false_negative = 0.0 }]\n",
            p,
        )
        .unwrap();
        assert_eq!(
            good.sweep.mask_noise,
            vec![MaskNoise {
                false_positive: 0.2,
                false_negative: 0.0
            }]
        );
        let e = Scenario::parse(
            "name = 'x'\nseed = 1\n[sweep]\nmask_noise = [{ false_positive = 0.2, false_negative = 0.0 }, { false_positive = 0.1, false_negative = 1.5 }]\n",
            p,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("sweep.mask_noise[1].false_negative"),
            "{e}"
        );
        let e = Scenario::parse(
            "name = 'x'\nseed = 1\n[sweep]\nmask_noise = [{ false_positive = nan, false_negative = 0.0 }]\n",
            p,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("sweep.mask_noise[0].false_positive"),
            "{e}"
        );
        let e = Scenario::parse(
            "name = 'x'\nseed = 1\n[sweep]\nmask_noise = [{ false_positive = 0.1, fn = 0.0 }]\n",
            p,
        )
        .unwrap_err();
        assert!(e.to_string().contains("fn"), "{e}");
    }

    #[test]
    fn listed_splits_and_instruction_kinds_are_checked_and_named() {
        let p = Path::new("s.toml");
        let head = "name = 'x'\nseed = 1\n[training]\n";
        let good = Scenario::parse(
            &format!(
                "{head}preference_split = 'listed'\ntrain_preference_keys = ['-1_0_0_0_0']\n\
                 test_preference_keys = ['1_0_0_0_0']\ndisambiguator = 'geometric'\n\
                 [sweep]\ninstructions = ['ambiguous', 'disambiguated']\n"
            ),
            p,
        )
        .unwrap();
        assert_eq!(good.sweep.instructions.len(), 2);
        let err = |body: &str| {
            Scenario::parse(&format!("{head}{body}"), p)
                .unwrap_err()
                .to_string()
        };
        let e = err("preference_split = 'listed'\ntrain_preference_keys = ['1_2_0_0_0']\n");
        assert!(
            e.contains("training.train_preference_keys[0]") && e.contains("1_2_0_0_0"),
            "{e}"
        );
        let e = err("preference_split = 'listed'\n");
        assert!(e.contains("at least one train preference"), "{e}");
        let e = err("train_preference_keys = ['1_0_0_0_0']\n");
        assert!(e.contains("listed"), "{e}");
        let e = err(
            "preference_split = 'listed'\ntrain_preference_keys = ['1_0_0_0_0']\ntest_preference_keys = ['1_0_0_0_0']\n",
        );
        assert!(e.contains("also a train preference"), "{e}");
        let e = err("instructions = 'vague'\n");
        assert!(e.contains("vague"), "{e}");
        let e = err("disambiguator = 'oracle'\n");
        assert!(e.contains("oracle"), "{e}");
    }

    #[test]
    fn llm_mask_corrections_are_read_and_bad_ones_named() {
        let p = Path::new("s.toml");
        let head = "name = 'x'\nseed = 1\n[[training.llm_mask_corrections]]\n";
        let good = Scenario::parse(
            &format!(
                "{head}feature = 'coffee'\nrelevant = ['R20']\n\
                 [[training.llm_mask_corrections]]\nfeature = 'table'\nrelevant = [2, 18]\n"
            ),
            p,
        )
        .unwrap();
        let c = &good.training.llm_mask_corrections;
        assert_eq!((c.len(), c[0].relevant.clone()), (2, vec![9]));
        assert_eq!(c[1].relevant, vec![2, 18]);
        let err = |body: &str| {
            Scenario::parse(&format!("{head}{body}"), p)
                .unwrap_err()
                .to_string()
        };
        for (body, needles) in [
            (
                "feature = 'cup'\nrelevant = [9]\n",
                vec!["s.toml", "cup", "coffee"],
            ),
            (
                "feature = 'coffee'\nrelevant = [19]\n",
                vec!["out of range", "9 R20"],
            ),
            (
                "feature = 'coffee'\nrelevant = ['R3']\n",
                vec!["\"R3\" is not a state dimension"],
            ),
            ("feature = 'coffee'\n", vec!["relevant"]),
            (
                "feature = 'coffee'\nrelevant = [9]\nwhen = 1\n",
                vec!["when"],
            ),
            (
                "feature = 'coffee'\nrelevant = []\n",
                vec![
                    "training.llm_mask_corrections[0].relevant",
                    "no state dimension",
                ],
            ),
            (
                "feature = 'coffee'\nrelevant = [9, 'R20']\n",
                vec!["training.llm_mask_corrections[0].relevant", "twice"],
            ),
            (
                "feature = 'coffee'\nrelevant = [9]\n[[training.llm_mask_corrections]]\n\
                 feature = 'coffee'\nrelevant = [2]\n",
                vec!["training.llm_mask_corrections[1].feature"],
            ),
        ] {
            let e = err(body);
            for n in needles {
                assert!(e.contains(n), "{body}: {n:?} not in {e}");
            }
        }
        // Absent, the key is not written (run ids of existing scenarios unchanged).
        let plain = Scenario::parse("name = 'x'\nseed = 1\n", p).unwrap();
        let json = serde_json::to_string(&plain.training).unwrap();
        assert!(!json.contains("llm_mask_corrections"), "{json}");
    }
}
