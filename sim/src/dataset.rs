//! The paper's dataset: generation (training set with its train/validation split, test pairs
//! from novel object configurations, feature scaling, demonstrations), its files on disk (`.npy`
//! arrays and a JSON manifest with SHA-256 checksums) and loading them back.
//!
//! Every random draw comes from a ChaCha8 stream derived from the scenario seed and a fixed
//! purpose (object configurations, one stream per start-goal pair, split, demonstrations), so
//! the result does not depend on thread scheduling: same spec and seed, byte-identical files.

use crate::demos::sample_demonstrations;
use crate::error::{Result, SimError};
use crate::features::{
    Feature, FeatureParams, FeatureScaling, FeatureVector, HumanFeature, NUM_FEATURES,
    trajectory_features,
};
use crate::npy::{self, NdArray};
use crate::preferences::Preference;
use crate::rng::stream;
use crate::robot::{NUM_JOINTS, PandaModel};
use crate::scene::{ObjectConfig, ObjectRanges, Scene};
use crate::state::{StateLayout, WAYPOINTS};
use crate::trajectory::{
    DeformationProfiles, GeneratedPair, GenerationStats, GeneratorConfig, PairGenerator,
};
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Identifies the manifest layout.
pub const FORMAT: &str = "mirl-dataset/1";
/// File name of the manifest inside a dataset directory.
pub const MANIFEST: &str = "manifest.json";

/// Demonstrations stored with the dataset.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemoSpec {
    /// Boltzmann rationality coefficient.
    pub beta: f64,
    /// Demonstrations drawn per preference.
    pub per_preference: usize,
}

impl Default for DemoSpec {
    fn default() -> Self {
        DemoSpec {
            beta: crate::demos::DEFAULT_BETA,
            per_preference: 10,
        }
    }
}

/// What to generate: sizes, object ranges, generator settings, features and demonstrations.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetSpec {
    /// Object configurations of the training set.
    pub configs: usize,
    /// Start-goal pairs per training configuration.
    pub pairs_per_config: usize,
    /// Trajectories per training pair.
    pub trajectories_per_pair: usize,
    /// Fraction of the training pairs held out for validation.
    pub validation_fraction: f64,
    /// Novel object configurations of the test set.
    pub test_configs: usize,
    /// Test pairs (two trajectories each) per test configuration.
    pub test_pairs_per_config: usize,
    /// Source of the human position in the human and proxemics features.
    pub human_feature: HumanFeature,
    /// Object sampling ranges.
    pub objects: ObjectRanges,
    /// Trajectory generator settings (including `joint_limits` and `collision_check`).
    pub generator: GeneratorConfig,
    /// Demonstrations to draw per preference.
    pub demonstrations: DemoSpec,
}

impl Default for DatasetSpec {
    /// The paper's sizes.
    fn default() -> Self {
        DatasetSpec {
            configs: 20,
            pairs_per_config: 10,
            trajectories_per_pair: 5,
            validation_fraction: 0.2,
            test_configs: 10,
            test_pairs_per_config: 10,
            human_feature: HumanFeature::Scene,
            objects: ObjectRanges::default(),
            generator: GeneratorConfig::default(),
            demonstrations: DemoSpec::default(),
        }
    }
}

fn invalid(key: String, message: String) -> SimError {
    SimError::InvalidConfig { key, message }
}

impl DatasetSpec {
    /// Checks every value; errors name the key under `prefix` (e.g. `dataset`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        for (key, v, max) in [
            ("configs", self.configs, 10_000),
            ("pairs_per_config", self.pairs_per_config, 10_000),
            ("trajectories_per_pair", self.trajectories_per_pair, 100),
            ("test_configs", self.test_configs, 10_000),
            ("test_pairs_per_config", self.test_pairs_per_config, 10_000),
        ] {
            if v == 0 || v > max {
                return Err(invalid(
                    format!("{prefix}.{key}"),
                    format!("must be in 1..={max}, got {v}"),
                ));
            }
        }
        let f = self.validation_fraction;
        if !(0.0..1.0).contains(&f) {
            return Err(invalid(
                format!("{prefix}.validation_fraction"),
                format!("must be in [0, 1), got {f}"),
            ));
        }
        let pairs = self.configs * self.pairs_per_config;
        if pairs - self.validation_pairs() == 0 {
            return Err(invalid(
                format!("{prefix}.validation_fraction"),
                format!("leaves no training pair out of {pairs}"),
            ));
        }
        let beta = self.demonstrations.beta;
        if !(beta.is_finite() && beta >= 0.0) {
            return Err(invalid(
                format!("{prefix}.demonstrations.beta"),
                format!("must be finite and >= 0, got {beta}"),
            ));
        }
        if self.demonstrations.per_preference > 100_000 {
            return Err(invalid(
                format!("{prefix}.demonstrations.per_preference"),
                "must be at most 100000".into(),
            ));
        }
        self.objects.validate(&format!("{prefix}.objects"))?;
        self.generator.validate(&format!("{prefix}.generator"))
    }

    /// Number of training pairs held out for validation.
    pub fn validation_pairs(&self) -> usize {
        let pairs = self.configs * self.pairs_per_config;
        (self.validation_fraction * pairs as f64).round() as usize
    }

    /// Feature parameters of this (simulated) dataset.
    pub fn feature_params(&self) -> FeatureParams {
        FeatureParams::simulation(self.human_feature)
    }
}

/// Purposes of the derived RNG streams.
const STREAM_TRAIN_CONFIGS: u64 = 1;
const STREAM_TEST_CONFIGS: u64 = 2;
const STREAM_SPLIT: u64 = 3;
const STREAM_DEMOS: u64 = 4;
const STREAM_TRAIN_PAIRS: u64 = 1 << 32;
const STREAM_TEST_PAIRS: u64 = 2 << 32;

/// One start-goal pair as recorded in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairRecord {
    /// Index of its object configuration.
    pub config: usize,
    /// Start end-effector position.
    pub start: [f64; 3],
    /// Goal end-effector position.
    pub goal: [f64; 3],
    /// Index of its first trajectory in the split's arrays; the others follow consecutively.
    pub first_trajectory: usize,
    /// Number of trajectories.
    pub trajectories: usize,
    /// Hand orientation targets (x, y, z, w) at start and goal, per trajectory.
    pub orientations: Vec<[[f64; 4]; 2]>,
}

/// A generated set of trajectories (the training set or the test set).
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectorySet {
    /// Object configurations.
    pub configs: Vec<ObjectConfig>,
    /// Start-goal pairs, in order (configuration-major).
    pub pairs: Vec<PairRecord>,
    /// States, (N, 21, 19).
    pub states: NdArray<f32>,
    /// Joint angles, (N, 21, 7).
    pub joints: NdArray<f32>,
    /// Raw (unnormalised) features, (N, 5).
    pub features: Vec<FeatureVector>,
    /// Generation counters.
    pub stats: GenerationStats,
}

impl TrajectorySet {
    /// Number of trajectories.
    pub fn len(&self) -> usize {
        self.features.len()
    }

    /// True when the set holds no trajectory.
    pub fn is_empty(&self) -> bool {
        self.features.is_empty()
    }

    /// The 21 x 19 states of trajectory `i`.
    pub fn trajectory_states(&self, i: usize) -> &[f32] {
        let n = WAYPOINTS * StateLayout::DIM;
        &self.states.data[i * n..(i + 1) * n]
    }
}

/// Train/validation split of the training set, as trajectory indices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Split {
    /// Training trajectories (the demonstration pool and the scaling's fitting set).
    pub train: Vec<usize>,
    /// Validation trajectories.
    pub validation: Vec<usize>,
}

/// Demonstrations: for every preference, indices into the training set.
#[derive(Clone, Debug, PartialEq)]
pub struct Demonstrations {
    /// Rationality coefficient used (Boltzmann demonstrations).
    pub beta: f64,
    /// Preferences, in [`Preference::all`] order for generated datasets.
    pub preferences: Vec<Preference>,
    /// (preferences, per_preference) training-set trajectory indices; rows of recorded
    /// demonstrations are padded with -1 when preferences have different counts.
    pub indices: NdArray<i64>,
    /// True when the demonstrations were recorded (imported), not drawn from the Boltzmann
    /// model: learners then train on these instead of drawing their own.
    pub recorded: bool,
}

impl Demonstrations {
    /// The demonstrations of `preference` (training-set indices), none when it has no row.
    pub fn of(&self, preference: &Preference) -> Vec<usize> {
        let per = self.indices.shape.get(1).copied().unwrap_or(0);
        self.preferences
            .iter()
            .position(|p| p == preference)
            .map(|row| {
                self.indices.data[row * per..(row + 1) * per]
                    .iter()
                    .filter(|v| **v >= 0)
                    .map(|v| *v as usize)
                    .collect()
            })
            .unwrap_or_default()
    }
}

/// Where an imported dataset came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Origin {
    /// Importer layout (`real-robot`, `states19`).
    pub layout: String,
    /// The directory it was read from.
    pub source: String,
    /// SHA-256 over the SHA-256 of every file read, in reading order.
    pub sha256: String,
}

/// A whole dataset in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    /// The spec it was generated from.
    pub spec: DatasetSpec,
    /// The seed it was generated with.
    pub seed: u64,
    /// The training set (train + validation trajectories).
    pub train: TrajectorySet,
    /// The test set: pairs of trajectories of the same start-goal pair, stored consecutively.
    pub test: TrajectorySet,
    /// Train/validation split of `train`.
    pub split: Split,
    /// Min-max scaling fitted on the training split.
    pub scaling: FeatureScaling,
    /// Demonstrations per preference.
    pub demos: Demonstrations,
    /// Feature parameters the features were computed with (table height, human position).
    pub feature_params: FeatureParams,
    /// Where an imported dataset came from (`None` for generated ones).
    pub origin: Option<Origin>,
}

/// What one trajectory set consists of.
struct SetPlan {
    configs: Vec<ObjectConfig>,
    pairs_per_config: usize,
    trajectories_per_pair: usize,
    /// First RNG stream of its pairs (pair k draws from `pair_stream + k`).
    pair_stream: u64,
}

/// Generates the trajectories of `plan`'s configurations x pairs in parallel.
fn generate_set(
    model: &PandaModel,
    spec: &DatasetSpec,
    plan: SetPlan,
    seed: u64,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<TrajectorySet> {
    let SetPlan {
        configs,
        pairs_per_config,
        trajectories_per_pair,
        pair_stream,
    } = plan;
    let profiles = DeformationProfiles::new();
    let scenes: Vec<Scene> = configs.iter().map(|c| Scene::new(*c)).collect();
    let params = spec.feature_params();
    let tasks: Vec<(usize, usize)> = (0..configs.len())
        .flat_map(|c| (0..pairs_per_config).map(move |p| (c, p)))
        .collect();
    type PairOutput = (
        GeneratedPair,
        GenerationStats,
        Vec<[f32; WAYPOINTS * StateLayout::DIM]>,
    );
    let results: Vec<Result<PairOutput>> = tasks
        .par_iter()
        .enumerate()
        .map(|(index, (c, _))| {
            let scene = &scenes[*c];
            let mut rng = stream(seed, pair_stream + index as u64);
            let mut generator = PairGenerator::new(model, scene, spec.generator, &profiles);
            let (pair, stats) = generator.generate(trajectories_per_pair, &mut rng)?;
            let states = pair
                .trajectories
                .iter()
                .map(|t| {
                    let mut s = [0f32; WAYPOINTS * StateLayout::DIM];
                    for (w, q) in t.joints.iter().enumerate() {
                        let hand = model.hand_pose(q);
                        s[w * StateLayout::DIM..(w + 1) * StateLayout::DIM]
                            .copy_from_slice(&StateLayout::state(&hand, &scene.config));
                    }
                    s
                })
                .collect();
            progress(trajectories_per_pair as u64);
            Ok((pair, stats, states))
        })
        .collect();

    let n = tasks.len() * trajectories_per_pair;
    let mut set = TrajectorySet {
        configs,
        pairs: Vec::with_capacity(tasks.len()),
        states: NdArray {
            shape: vec![n, WAYPOINTS, StateLayout::DIM],
            data: Vec::with_capacity(n * WAYPOINTS * StateLayout::DIM),
        },
        joints: NdArray {
            shape: vec![n, WAYPOINTS, NUM_JOINTS],
            data: Vec::with_capacity(n * WAYPOINTS * NUM_JOINTS),
        },
        features: Vec::with_capacity(n),
        stats: GenerationStats::default(),
    };
    for ((c, _), result) in tasks.iter().zip(results) {
        let (pair, stats, states) = result?;
        set.stats.merge(&stats);
        set.pairs.push(PairRecord {
            config: *c,
            start: pair.start,
            goal: pair.goal,
            first_trajectory: set.features.len(),
            trajectories: pair.trajectories.len(),
            orientations: pair
                .trajectories
                .iter()
                .map(|t| [t.start_orientation, t.goal_orientation])
                .collect(),
        });
        for (t, s) in pair.trajectories.iter().zip(states) {
            set.features.push(trajectory_features(&s, &params));
            set.states.data.extend_from_slice(&s);
            for q in &t.joints {
                set.joints.data.extend(q.iter().map(|v| *v as f32));
            }
        }
    }
    Ok(set)
}

impl Dataset {
    /// Generates the dataset of `spec` with `seed`; `progress` receives the number of
    /// trajectories finished since its last call.
    pub fn generate(
        model: &PandaModel,
        spec: &DatasetSpec,
        seed: u64,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Dataset> {
        spec.validate("dataset")?;
        let mut rng = stream(seed, STREAM_TRAIN_CONFIGS);
        let configs = (0..spec.configs)
            .map(|_| spec.objects.sample(&mut rng))
            .collect();
        let mut rng = stream(seed, STREAM_TEST_CONFIGS);
        let test_configs = (0..spec.test_configs)
            .map(|_| spec.objects.sample(&mut rng))
            .collect();
        let train_plan = SetPlan {
            configs,
            pairs_per_config: spec.pairs_per_config,
            trajectories_per_pair: spec.trajectories_per_pair,
            pair_stream: STREAM_TRAIN_PAIRS,
        };
        let test_plan = SetPlan {
            configs: test_configs,
            pairs_per_config: spec.test_pairs_per_config,
            trajectories_per_pair: 2,
            pair_stream: STREAM_TEST_PAIRS,
        };
        let train = generate_set(model, spec, train_plan, seed, progress)?;
        let test = generate_set(model, spec, test_plan, seed, progress)?;

        // Split by start-goal pair, so a pair's trajectories stay together.
        let mut order: Vec<usize> = (0..train.pairs.len()).collect();
        order.shuffle(&mut stream(seed, STREAM_SPLIT));
        let held_out = spec.validation_pairs();
        let indices_of = |pairs: &[usize]| {
            let mut v: Vec<usize> = pairs
                .iter()
                .flat_map(|p| {
                    let r = &train.pairs[*p];
                    r.first_trajectory..r.first_trajectory + r.trajectories
                })
                .collect();
            v.sort_unstable();
            v
        };
        let split = Split {
            validation: indices_of(&order[..held_out]),
            train: indices_of(&order[held_out..]),
        };
        let fitting: Vec<FeatureVector> = split.train.iter().map(|i| train.features[*i]).collect();
        let scaling = FeatureScaling::fit(&fitting)?;
        let demos = Self::draw_demonstrations(&train, &split, &scaling, &spec.demonstrations, seed);
        Ok(Dataset {
            spec: *spec,
            seed,
            train,
            test,
            split,
            scaling,
            demos,
            feature_params: spec.feature_params(),
            origin: None,
        })
    }

    fn draw_demonstrations(
        train: &TrajectorySet,
        split: &Split,
        scaling: &FeatureScaling,
        spec: &DemoSpec,
        seed: u64,
    ) -> Demonstrations {
        let pool: Vec<FeatureVector> = split
            .train
            .iter()
            .map(|i| scaling.normalize(&train.features[*i]))
            .collect();
        let preferences = Preference::all();
        let mut rng = stream(seed, STREAM_DEMOS);
        let mut data = Vec::with_capacity(preferences.len() * spec.per_preference);
        for p in &preferences {
            let picks = sample_demonstrations(p, &pool, spec.beta, spec.per_preference, &mut rng);
            data.extend(picks.into_iter().map(|k| split.train[k] as i64));
        }
        Demonstrations {
            beta: spec.beta,
            indices: NdArray {
                shape: vec![preferences.len(), spec.per_preference],
                data,
            },
            preferences,
            recorded: false,
        }
    }

    /// Normalised features of every training-set trajectory.
    pub fn normalized_train_features(&self) -> Vec<FeatureVector> {
        self.train
            .features
            .iter()
            .map(|f| self.scaling.normalize(f))
            .collect()
    }

    /// Normalised features of every test trajectory.
    pub fn normalized_test_features(&self) -> Vec<FeatureVector> {
        self.test
            .features
            .iter()
            .map(|f| self.scaling.normalize(f))
            .collect()
    }
}

/// Checksum, dtype and shape of one array file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArrayRecord {
    /// Path relative to the dataset directory.
    pub file: String,
    /// NumPy dtype.
    pub dtype: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Hex SHA-256 of the file's bytes.
    pub sha256: String,
}

/// Per-set description in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetRecord {
    /// Number of trajectories.
    pub trajectories: usize,
    /// Object configurations.
    pub object_configs: Vec<ObjectConfig>,
    /// Start-goal pairs.
    pub pairs: Vec<PairRecord>,
    /// Generation counters.
    pub statistics: GenerationStats,
    /// Fraction of IK solves that converged.
    pub ik_success_rate: f64,
}

/// The manifest written beside the arrays.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Layout identifier, [`FORMAT`].
    pub format: String,
    /// Version of the crate that wrote it.
    pub crate_version: String,
    /// The scenario the dataset came from, as given by the caller.
    pub scenario: serde_json::Value,
    /// The generation seed.
    pub seed: u64,
    /// The dataset spec.
    pub spec: DatasetSpec,
    /// Names of the state dimensions.
    pub state_layout: Vec<String>,
    /// Names of the features, in column order.
    pub features: Vec<String>,
    /// Feature function parameters.
    pub feature_params: FeatureParams,
    /// The training set (train + validation).
    pub train: SetRecord,
    /// The test set.
    pub test: SetRecord,
    /// Train/validation split (training-set trajectory indices).
    pub split: Split,
    /// Min-max scaling fitted on the training split.
    pub scaling: FeatureScaling,
    /// Preference keys, in the row order of `demos.npy`.
    pub demo_preferences: Vec<String>,
    /// Beta used for the demonstrations.
    pub demo_beta: f64,
    /// True when the demonstrations were recorded (imported datasets), padded with -1.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub demos_recorded: bool,
    /// Where an imported dataset came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<Origin>,
    /// The array files.
    pub arrays: Vec<ArrayRecord>,
}

/// Array files of a dataset directory, relative paths.
pub const TRAIN_STATES: &str = "train/states.npy";
/// Training joint angles.
pub const TRAIN_JOINTS: &str = "train/joints.npy";
/// Training raw features.
pub const TRAIN_FEATURES: &str = "train/features.npy";
/// Test states.
pub const TEST_STATES: &str = "test/states.npy";
/// Test joint angles.
pub const TEST_JOINTS: &str = "test/joints.npy";
/// Test raw features.
pub const TEST_FEATURES: &str = "test/features.npy";
/// Demonstration indices.
pub const DEMOS: &str = "demos.npy";

fn features_array(features: &[FeatureVector]) -> NdArray<f64> {
    NdArray {
        shape: vec![features.len(), NUM_FEATURES],
        data: features.iter().flatten().copied().collect(),
    }
}

/// SHA-256 of `bytes`, as lowercase hex (the manifest's checksums; results files use it too).
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn set_record(set: &TrajectorySet) -> SetRecord {
    SetRecord {
        trajectories: set.len(),
        object_configs: set.configs.clone(),
        pairs: set.pairs.clone(),
        statistics: set.stats,
        ik_success_rate: set.stats.ik_success_rate(),
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|e| SimError::io(parent, e))?;
    }
    std::fs::write(path, bytes).map_err(|e| SimError::io(path, e))
}

/// Writes `bytes` to `path` through a temporary sibling file and a rename, so that `path` never
/// holds a half-written file: the workspace's one atomic file writer (a directory's is
/// [`write_dir_atomically`]). The parent directory is created when missing.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| SimError::io(parent, e))?;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    // A name of its own per writer, so concurrent writers of one path (two runs caching the same
    // LLM answer) never rename each other's half-written file.
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = path.with_file_name(format!(".{name}.{}-{n}.tmp", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| SimError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| SimError::io(path, e))
}

/// Checks that `out` can receive a dataset: absent, or an empty directory.
pub fn check_output_dir(out: &Path) -> Result<()> {
    match std::fs::read_dir(out) {
        Ok(mut entries) => {
            if entries.next().is_some() {
                return Err(SimError::Dataset {
                    path: out.to_path_buf(),
                    message: "output directory exists and is not empty".into(),
                });
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => Err(SimError::Dataset {
            path: out.to_path_buf(),
            message: "output path exists and is not a directory".into(),
        }),
        Err(e) => Err(SimError::io(out, e)),
    }
}

/// Fills a directory atomically: `out` must be absent or empty; `fill` writes into a temporary
/// sibling directory, which is renamed to `out` when `fill` succeeds and removed when it fails,
/// so `out` never holds a half-written result.
pub fn write_dir_atomically<T, E: From<SimError>>(
    out: &Path,
    fill: impl FnOnce(&Path) -> std::result::Result<T, E>,
) -> std::result::Result<T, E> {
    check_output_dir(out)?;
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(|e| SimError::io(&parent, e))?;
    let name = out
        .file_name()
        .ok_or_else(|| SimError::Dataset {
            path: out.to_path_buf(),
            message: "output path has no final component".into(),
        })?
        .to_string_lossy()
        .to_string();
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| SimError::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| SimError::io(&tmp, e))?;
    let result = fill(&tmp).and_then(|value| {
        if out.exists() {
            std::fs::remove_dir(out).map_err(|e| SimError::io(out, e))?;
        }
        std::fs::rename(&tmp, out).map_err(|e| SimError::io(out, e))?;
        Ok(value)
    });
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    result
}

impl Dataset {
    /// Writes the dataset into `out` (absent or empty) atomically: files go to a temporary
    /// sibling directory that is renamed to `out` at the end. `scenario` is recorded verbatim.
    pub fn write(&self, out: &Path, scenario: &serde_json::Value) -> Result<Manifest> {
        write_dir_atomically(out, |dir| self.write_into(dir, scenario))
    }

    fn write_into(&self, dir: &Path, scenario: &serde_json::Value) -> Result<Manifest> {
        let mut arrays = Vec::new();
        let mut put = |file: &str, dtype: &str, shape: &[usize], bytes: Vec<u8>| -> Result<()> {
            write_file(&dir.join(file), &bytes)?;
            arrays.push(ArrayRecord {
                file: file.to_string(),
                dtype: dtype.to_string(),
                shape: shape.to_vec(),
                sha256: sha256_hex(&bytes),
            });
            Ok(())
        };
        for (set, s, j, f) in [
            (&self.train, TRAIN_STATES, TRAIN_JOINTS, TRAIN_FEATURES),
            (&self.test, TEST_STATES, TEST_JOINTS, TEST_FEATURES),
        ] {
            put(s, "<f4", &set.states.shape, npy::encode(&set.states))?;
            put(j, "<f4", &set.joints.shape, npy::encode(&set.joints))?;
            let feats = features_array(&set.features);
            put(f, "<f8", &feats.shape, npy::encode(&feats))?;
        }
        put(
            DEMOS,
            "<i8",
            &self.demos.indices.shape,
            npy::encode(&self.demos.indices),
        )?;
        let manifest = Manifest {
            format: FORMAT.to_string(),
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            scenario: scenario.clone(),
            seed: self.seed,
            spec: self.spec,
            state_layout: StateLayout::NAMES.iter().map(|s| s.to_string()).collect(),
            features: Feature::ALL.iter().map(|f| f.name().to_string()).collect(),
            feature_params: self.feature_params,
            train: set_record(&self.train),
            test: set_record(&self.test),
            split: self.split.clone(),
            scaling: self.scaling,
            demo_preferences: self.demos.preferences.iter().map(|p| p.key()).collect(),
            demo_beta: self.demos.beta,
            demos_recorded: self.demos.recorded,
            origin: self.origin.clone(),
            arrays,
        };
        let text = serde_json::to_string_pretty(&manifest).map_err(|e| SimError::Json {
            path: dir.join(MANIFEST),
            message: e.to_string(),
        })?;
        write_file(&dir.join(MANIFEST), format!("{text}\n").as_bytes())?;
        Ok(manifest)
    }

    /// Loads a dataset directory, verifying every array's checksum and shape against the manifest.
    pub fn load(dir: &Path) -> Result<(Dataset, Manifest)> {
        let manifest = read_manifest(dir)?;
        let bad = |message: String| SimError::Dataset {
            path: dir.to_path_buf(),
            message,
        };
        for record in &manifest.arrays {
            let path = dir.join(&record.file);
            let bytes = std::fs::read(&path).map_err(|e| SimError::io(&path, e))?;
            if sha256_hex(&bytes) != record.sha256 {
                return Err(bad(format!(
                    "{} does not match its SHA-256 in the manifest",
                    record.file
                )));
            }
        }
        let n_train = manifest.train.trajectories;
        let train = read_set(
            dir,
            &manifest.train,
            [TRAIN_STATES, TRAIN_JOINTS, TRAIN_FEATURES],
        )?;
        let test = read_set(
            dir,
            &manifest.test,
            [TEST_STATES, TEST_JOINTS, TEST_FEATURES],
        )?;
        let preferences = manifest
            .demo_preferences
            .iter()
            .enumerate()
            .map(|(i, k)| {
                Preference::from_key(k).ok_or_else(|| {
                    bad(format!(
                        "demo_preferences[{i}] = {k:?} is not a preference key"
                    ))
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let indices = npy::read_shaped::<i64>(&dir.join(DEMOS), &[Some(preferences.len()), None])?;
        if let Some((i, v)) = indices.data.iter().enumerate().find(|(_, v)| {
            let padding = manifest.demos_recorded && **v == -1;
            !padding && (**v < 0 || **v as usize >= n_train)
        }) {
            return Err(bad(format!(
                "{DEMOS} element {i} = {v} is not a training trajectory index"
            )));
        }
        for (name, list) in [
            ("split.train", &manifest.split.train),
            ("split.validation", &manifest.split.validation),
        ] {
            if let Some(v) = list.iter().find(|v| **v >= n_train) {
                return Err(bad(format!(
                    "{name} holds {v}, beyond the {n_train} training trajectories"
                )));
            }
        }
        let dataset = Dataset {
            spec: manifest.spec,
            seed: manifest.seed,
            train,
            test,
            split: manifest.split.clone(),
            scaling: manifest.scaling,
            demos: Demonstrations {
                beta: manifest.demo_beta,
                preferences,
                indices,
                recorded: manifest.demos_recorded,
            },
            feature_params: manifest.feature_params,
            origin: manifest.origin.clone(),
        };
        Ok((dataset, manifest))
    }
}

/// The trajectory set of `record` from its `[states, joints, features]` files in `dir`, each
/// array checked to have the record's trajectory count and the layout's shape.
fn read_set(dir: &Path, record: &SetRecord, [s, j, f]: [&str; 3]) -> Result<TrajectorySet> {
    let (n, t) = (Some(record.trajectories), Some(WAYPOINTS));
    let states = npy::read_shaped::<f32>(&dir.join(s), &[n, t, Some(StateLayout::DIM)])?;
    let joints = npy::read_shaped::<f32>(&dir.join(j), &[n, t, Some(NUM_JOINTS)])?;
    let features = npy::read_shaped::<f64>(&dir.join(f), &[n, Some(NUM_FEATURES)])?;
    Ok(TrajectorySet {
        configs: record.object_configs.clone(),
        pairs: record.pairs.clone(),
        states,
        joints,
        features: features
            .data
            .chunks_exact(NUM_FEATURES)
            .map(|c| std::array::from_fn(|k| c[k]))
            .collect(),
        stats: record.statistics,
    })
}

/// Reads and checks the manifest of a dataset directory.
pub fn read_manifest(dir: &Path) -> Result<Manifest> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).map_err(|e| SimError::io(&path, e))?;
    let manifest: Manifest = serde_json::from_str(&text).map_err(|e| SimError::Json {
        path: path.clone(),
        message: e.to_string(),
    })?;
    if manifest.format != FORMAT {
        return Err(SimError::Json {
            path,
            message: format!("format {:?}, expected {FORMAT:?}", manifest.format),
        });
    }
    Ok(manifest)
}
