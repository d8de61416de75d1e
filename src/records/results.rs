//! The records of a results directory and their files: what a run is (`RunSpec`, its id the
//! hash of its JSON), a plan's entries (`PlannedRun`), a finished run (`RunResult`, one file
//! `RESULTS/runs/<id>.json`), a summary row read back (`SummaryRow`), and the JSON and SHA-256
//! helpers every writer of results uses. Sweeps, reports, figures, the gate and the language
//! commands depend on this module; it depends on none of them.

use crate::records::{DisplayNames, label, method_label};
use crate::scenario::{MaskNoise, TrainingSection};
use anyhow::{Context, Result, bail};
use mirl_learn::instructions::InstructionKind;
use mirl_learn::method::{MaskOrigin, MethodId};
use mirl_learn::phase::EvalPhase;
use mirl_learn::protocol::{CurvePoint, PhaseReport};
use mirl_sim::dataset::DatasetSpec;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Everything that determines one run's numbers; its hash is the run's id.
///
/// Each value is held once: the seed, the demonstrations per preference and lambda live in
/// `training` (where the learner reads them) and are read through [`RunSpec::seed`],
/// [`RunSpec::demos`] and [`RunSpec::lambda`]. The run file also names the three at its top level
/// (its layout, and so every committed run id, is unchanged); reading a file checks that those
/// copies agree with `training` and that the method is registered.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RunSpecFile", into = "RunSpecFile")]
pub struct RunSpec {
    /// Scenario name.
    pub scenario: String,
    /// Method preset (a registered id).
    pub method: MethodId,
    /// The dataset's specification and seed.
    pub dataset: DatasetSpec,
    /// Seed the dataset was generated with.
    pub dataset_seed: u64,
    /// The scenario's training section with this run's seed, demonstrations and lambda.
    pub training: TrainingSection,
    /// Train preference keys of the resolved split.
    pub train_preferences: Vec<String>,
    /// Test preference keys of the resolved split.
    pub test_preferences: Vec<String>,
    /// SHA-256 of the recorded LLM mask file (the `-llm` methods).
    pub llm_masks_sha256: Option<String>,
    /// Corruption of the oracle masks (oracle-mask methods of a mask-noise sweep).
    pub mask_noise: Option<MaskNoise>,
    /// SHA-256 of the imported dataset's source files (scenarios with `[import]`).
    pub imported: Option<String>,
    /// SHA-256 of the recorded files the run's instructions read (ambiguous LLM masks, recorded
    /// disambiguations); absent for clear instructions.
    pub instructions_sha256: Option<String>,
    /// The method's own settings table (`[methods.<id>]` of the scenario); absent when the
    /// scenario has none, so that every run planned before it existed keeps its id.
    pub method_settings: Option<serde_json::Value>,
}

/// A run spec as its file writes it: the field order the ids hash, with the seed, demonstration
/// count and lambda also at the top level. Optional fields that a plain run lacks are absent, so
/// that runs planned before they existed keep their ids.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunSpecFile {
    scenario: String,
    method: MethodId,
    seed: u64,
    demos: usize,
    lambda: Option<f32>,
    dataset: DatasetSpec,
    dataset_seed: u64,
    training: TrainingSection,
    train_preferences: Vec<String>,
    test_preferences: Vec<String>,
    llm_masks_sha256: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mask_noise: Option<MaskNoise>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    imported: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    instructions_sha256: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    method_settings: Option<serde_json::Value>,
}

impl From<RunSpec> for RunSpecFile {
    fn from(s: RunSpec) -> Self {
        RunSpecFile {
            seed: s.seed(),
            demos: s.demos(),
            lambda: s.lambda(),
            scenario: s.scenario,
            method: s.method,
            dataset: s.dataset,
            dataset_seed: s.dataset_seed,
            training: s.training,
            train_preferences: s.train_preferences,
            test_preferences: s.test_preferences,
            llm_masks_sha256: s.llm_masks_sha256,
            mask_noise: s.mask_noise,
            imported: s.imported,
            instructions_sha256: s.instructions_sha256,
            method_settings: s.method_settings,
        }
    }
}

impl TryFrom<RunSpecFile> for RunSpec {
    type Error = String;

    fn try_from(f: RunSpecFile) -> std::result::Result<Self, String> {
        let preset = f.method.info();
        let settings = &f.training.settings;
        if f.seed != settings.seed {
            return Err(format!(
                "seed {} disagrees with training.settings.seed {}",
                f.seed, settings.seed
            ));
        }
        if f.demos != settings.demos_per_preference {
            return Err(format!(
                "demos {} disagrees with training.settings.demos_per_preference {}",
                f.demos, settings.demos_per_preference
            ));
        }
        let lambda = preset.has_lambda().then_some(f.training.lambda);
        if f.lambda != lambda {
            return Err(format!(
                "lambda {:?} disagrees with {} (training.lambda {})",
                f.lambda, f.method, f.training.lambda
            ));
        }
        Ok(RunSpec {
            scenario: f.scenario,
            method: f.method,
            dataset: f.dataset,
            dataset_seed: f.dataset_seed,
            training: f.training,
            train_preferences: f.train_preferences,
            test_preferences: f.test_preferences,
            llm_masks_sha256: f.llm_masks_sha256,
            mask_noise: f.mask_noise,
            imported: f.imported,
            instructions_sha256: f.instructions_sha256,
            method_settings: f.method_settings,
        })
    }
}

impl RunSpec {
    /// Training seed.
    pub fn seed(&self) -> u64 {
        self.training.settings.seed
    }

    /// Demonstrations per preference.
    pub fn demos(&self) -> usize {
        self.training.settings.demos_per_preference
    }

    /// Weight of the masking loss (methods with the implicit mask only).
    pub fn lambda(&self) -> Option<f32> {
        self.method
            .info()
            .has_lambda()
            .then_some(self.training.lambda)
    }

    /// The instructions the run's demonstrations carry.
    pub fn instructions(&self) -> InstructionKind {
        self.training.instructions
    }

    /// Stable id: the first 16 hex digits of the SHA-256 of the spec's JSON.
    pub fn id(&self) -> String {
        let json = serde_json::to_vec(self).expect("run specs serialise");
        Sha256::digest(&json)
            .iter()
            .take(8)
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// The run in a few words for progress lines: `masked-oracle seed 2 demos 3` (and its
    /// lambda, mask noise and instructions where they are set).
    pub fn describe(&self) -> String {
        let mut s = format!(
            "{} seed {} demos {}",
            self.method,
            self.seed(),
            self.demos()
        );
        if let Some(l) = self.lambda() {
            s.push_str(&format!(" lambda {l}"));
        }
        if let Some(n) = &self.mask_noise {
            s.push_str(&format!(
                " noise FP {} FN {}",
                n.false_positive, n.false_negative
            ));
        }
        if self.instructions() != InstructionKind::Clear {
            s.push_str(&format!(" {} instructions", self.instructions().name()));
        }
        s
    }

    /// True when the run's LLM masks carry the scenario's `training.llm_mask_corrections`.
    pub fn corrected_masks(&self) -> bool {
        self.method.info().reads_llm_masks() && !self.training.llm_mask_corrections.is_empty()
    }

    /// The label of the run's method, as the summary tables and the gate write it (method,
    /// lambda, mask noise, corrected masks, instructions: `masked-oracle (lambda 10) AI`).
    pub fn label(&self) -> String {
        label(
            &self.method,
            self.lambda().map(crate::records::lambda_value),
            self.mask_noise
                .map(|n| (n.false_positive, n.false_negative)),
            self.corrected_masks(),
            self.instructions().name(),
        )
    }

    /// The mask source column of the tables: none, oracle, noisy_oracle, llm or llm_corrected.
    pub fn mask_source(&self) -> &'static str {
        match self.method.info().origin {
            MaskOrigin::None => "none",
            MaskOrigin::Llm if self.corrected_masks() => crate::records::CORRECTED_LLM_MASKS,
            MaskOrigin::Llm => "llm",
            MaskOrigin::Oracle if self.mask_noise.is_some() => "noisy_oracle",
            MaskOrigin::Oracle => "oracle",
        }
    }
}

/// One run of a plan: what it is, and why it is skipped if it cannot run here.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannedRun {
    /// The run's id.
    pub id: String,
    /// The run.
    pub spec: RunSpec,
    /// Why the run is not executed (e.g. no recorded LLM masks), if so.
    pub skipped: Option<String>,
}

/// A finished run, as stored in `RESULTS/runs/<id>.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunResult {
    /// The run's id.
    pub id: String,
    /// The run.
    pub spec: RunSpec,
    /// Evaluations: pretrain, zero_shot, finetuned.
    pub reports: Vec<PhaseReport>,
    /// Wall-clock training and evaluation time.
    pub seconds: f64,
    /// Version of the harness that produced it.
    pub crate_version: String,
    /// The commit the harness was built from (`+dirty` when its code had uncommitted changes),
    /// when known; absent in run files written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub commit: Option<String>,
    /// Learning-curve points (`training.eval_every`), in the order they were measured; absent in
    /// run files written before curves were recorded (an empty list: `eval_every = 0`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curves: Option<Vec<CurvePoint>>,
}

/// The commit this binary was built from, as `build.rs` found it (`+dirty` when the code had
/// uncommitted changes), if it was built in a git checkout.
pub fn build_commit() -> Option<String> {
    option_env!("MIRL_BUILD_COMMIT")
        .filter(|c| !c.is_empty())
        .map(str::to_string)
}

impl RunResult {
    /// The learner version the run was made with: the crate version and, when known, the
    /// commit's first 12 digits (`0.1.0 3b52f59a1c2d`, `0.1.0 (commit unknown)`).
    pub fn learner_version(&self) -> String {
        match &self.commit {
            Some(c) => {
                let (hash, dirty) = c
                    .split_once('+')
                    .map_or((c.as_str(), ""), |(h, _)| (h, "+dirty"));
                format!(
                    "{} {}{dirty}",
                    self.crate_version,
                    &hash[..hash.len().min(12)]
                )
            }
            None => format!("{} (commit unknown)", self.crate_version),
        }
    }
}

/// Reads a result file; errors name the file.
pub fn load_result(path: &Path) -> Result<RunResult> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let result: RunResult = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a run result", path.display()))?;
    if result.id != result.spec.id() {
        bail!(
            "{}: id {} does not match its spec (hash {})",
            path.display(),
            result.id,
            result.spec.id()
        );
    }
    Ok(result)
}

/// Result files that could not be read, with why.
pub type Unreadable = Vec<(PathBuf, String)>;

/// Every readable result under `RESULTS/runs`, and the files that could not be read.
pub fn load_results(results: &Path) -> Result<(Vec<RunResult>, Unreadable)> {
    let dir = results.join("runs");
    let mut good = Vec::new();
    let mut bad = Vec::new();
    if !dir.exists() {
        return Ok((good, bad));
    }
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("listing {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|e| e == "json")
                && !p
                    .file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        })
        .collect();
    paths.sort();
    for p in paths {
        match load_result(&p) {
            Ok(r) => good.push(r),
            Err(e) => bad.push((p, format!("{e:#}"))),
        }
    }
    Ok((good, bad))
}

/// Writes `value` as pretty JSON through a temporary file and a rename.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    mirl_learn::write_atomically(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// One row of the summary table, read back into Rust for the figures and the Markdown.
#[derive(Clone, Debug, PartialEq)]
pub struct SummaryRow {
    /// Method preset.
    pub method: MethodId,
    /// Instructions of the demonstrations: clear, ambiguous or disambiguated.
    pub instructions: String,
    /// The `mask_source` column: none, oracle, noisy_oracle, llm or llm_corrected.
    pub mask_source: String,
    /// Lambda (implicit-mask methods).
    pub lambda: Option<f64>,
    /// False-positive and false-negative rates of corrupted oracle masks (mask-noise sweeps).
    pub mask_noise: Option<(f64, f64)>,
    /// Demonstrations per preference.
    pub demos: usize,
    /// Phase.
    pub phase: EvalPhase,
    /// Density class or `all`.
    pub density: String,
    /// Mean win rate over seeds.
    pub win_rate: f64,
    /// Its standard error.
    pub win_rate_se: f64,
    /// Seeds averaged.
    pub seeds: u64,
    /// Mean regret.
    pub regret: f64,
    /// Its standard error.
    pub regret_se: f64,
    /// Mean reward variance (when computed).
    pub reward_variance: Option<f64>,
    /// Its standard error.
    pub reward_variance_se: f64,
}

impl SummaryRow {
    /// Method label with lambda and mask noise when the method has them.
    pub fn label(&self) -> String {
        label(
            &self.method,
            self.lambda,
            self.mask_noise,
            self.corrected_masks(),
            &self.instructions,
        )
    }

    /// True when the row's LLM masks carry corrections.
    pub fn corrected_masks(&self) -> bool {
        self.mask_source == crate::records::CORRECTED_LLM_MASKS
    }

    /// The row's method as figures and tables show it (the paper's name).
    pub fn display(&self, names: &DisplayNames) -> String {
        names.full(
            &self.method,
            self.lambda,
            self.mask_noise,
            self.corrected_masks(),
            &self.instructions,
        )
    }

    /// Method label with lambda, without the mask noise (the lines of the mask-noise figure).
    pub fn method_label(&self) -> String {
        method_label(&self.method, self.lambda)
    }
}

/// The display names of the methods of `rows`.
pub fn display_names<'a>(rows: impl IntoIterator<Item = &'a SummaryRow>) -> DisplayNames {
    DisplayNames::new(rows.into_iter().map(|r| (r.method.as_str(), r.lambda)))
}

/// The file at the top of a results directory of several worlds (`sweep.dataset_seeds`): the
/// scenario's name and each world's dataset seed and subdirectory.
pub const WORLDS_FILE: &str = "worlds.json";

/// The worlds of a results directory ([`WORLDS_FILE`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Worlds {
    /// The scenario's name.
    pub scenario: String,
    /// Per world, its dataset seed and results subdirectory.
    pub worlds: Vec<(u64, String)>,
}

impl Worlds {
    /// Reads `results/worlds.json`; `None` when `results` is a directory of one world.
    pub fn read(results: &Path) -> Result<Option<Worlds>> {
        let path = results.join(WORLDS_FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        Ok(Some(
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?,
        ))
    }
}
