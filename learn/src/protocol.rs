//! One training loop for every method, and the paper's protocol: pretrain on the train
//! preferences, evaluate (train preferences; test preferences zero-shot), fine-tune on the test
//! preferences at a tenth of the learning rate, evaluate again.

use crate::error::{LearnError, Result};
use crate::frozen::FrozenModel;
use crate::instructions::{InstructionKind, LabelMasks, Labelling};
use crate::loss::{IrlSpec, irl_loss};
use crate::method::{IrlEstimator, IrlForm, Method};
use crate::metrics::{
    MetricSummary, PreferenceMetrics, preference_metrics, reward_variance, summarize,
};
use crate::model::RewardModel;
pub use crate::phase::{EvalPhase, TrainingPhase};
use crate::trainer::{ContrastPlan, Draws, SeededDraws, Trainer};
pub use crate::trainer::{ContrastSet, Demo, Instruction, apply_mask};
use dfdx::prelude::ZeroGrads;
use mirl_lang::encoder::{EMBED_DIM, LanguageEncoder};
use mirl_sim::dataset::Dataset;
use mirl_sim::demos::sample_demonstrations;
use mirl_sim::features::{FeatureVector, cost};
use mirl_sim::preferences::{Density, Preference, StateMask};
use mirl_sim::state::{StateLayout, WAYPOINTS};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

const TRAJ: usize = WAYPOINTS * StateLayout::DIM;

/// Training hyper-parameters of the protocol.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainSettings {
    /// Pretraining epochs (paper: 1000).
    pub epochs: usize,
    /// Fine-tuning epochs (paper: 100).
    pub finetune_epochs: usize,
    /// Demonstrations per mini-batch (512).
    pub batch_size: usize,
    /// Adam learning rate of pretraining (1e-3).
    pub lr: f64,
    /// Fine-tuning learning rate as a fraction of `lr` (0.1).
    pub finetune_lr_factor: f64,
    /// Demonstrations per preference.
    pub demos_per_preference: usize,
    /// Seed of parameter initialisation, demonstrations, batches and noise.
    pub seed: u64,
    /// Noise repeats of the reward-variance metric (5).
    pub variance_repeats: usize,
    /// How the contrast set of L_IRL is drawn (default: as the reference builds it).
    #[serde(skip_serializing_if = "is_release_contrast")]
    pub contrast: ContrastSet,
    /// Evaluate win rate, regret and cost spread every this many epochs into the log (0: only
    /// at the end of each phase). Scenario key `[training] eval_every`.
    #[serde(skip_serializing_if = "is_zero")]
    pub eval_every: usize,
    /// At each pretraining learning-curve point, also the loss terms on every pretraining
    /// demonstration and `batch_size` pool samples (L_IRL, the masking loss, the mean
    /// demonstration and pool costs; [`CurveLosses`]), as the reference's over-seeds fixture
    /// records them. Their draws come from a stream of their own: training is unchanged.
    #[serde(skip_serializing_if = "is_false")]
    pub curve_losses: bool,
}

fn is_false(v: &bool) -> bool {
    !*v
}

fn is_release_contrast(c: &ContrastSet) -> bool {
    *c == ContrastSet::Release
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

impl Default for TrainSettings {
    fn default() -> Self {
        TrainSettings {
            epochs: 1000,
            finetune_epochs: 100,
            batch_size: 512,
            lr: 1e-3,
            finetune_lr_factor: 0.1,
            demos_per_preference: 10,
            seed: 12345,
            variance_repeats: 5,
            contrast: ContrastSet::Release,
            eval_every: 0,
            curve_losses: false,
        }
    }
}

impl TrainSettings {
    /// Checks the values; errors name the key under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let positive = [
            ("batch_size", self.batch_size),
            ("demos_per_preference", self.demos_per_preference),
        ];
        for (key, v) in positive {
            if v == 0 {
                return Err(LearnError::invalid(
                    format!("{prefix}.{key}"),
                    "must be at least 1",
                ));
            }
        }
        for (key, v) in [
            ("lr", self.lr),
            ("finetune_lr_factor", self.finetune_lr_factor),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(LearnError::invalid(
                    format!("{prefix}.{key}"),
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        if self.curve_losses && self.eval_every == 0 {
            return Err(LearnError::invalid(
                format!("{prefix}.curve_losses"),
                "needs learning-curve points (eval_every > 0)",
            ));
        }
        Ok(())
    }
}

/// The train and test preferences of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PreferenceSplit {
    /// Preferences trained on first.
    pub train: Vec<Preference>,
    /// Unseen preferences, evaluated zero-shot and after fine-tuning.
    pub test: Vec<Preference>,
}

#[derive(Deserialize)]
struct ReleaseSplit {
    sampled_thetas: Vec<[i8; 5]>,
    test_thetas_30: Vec<[i8; 5]>,
}

impl PreferenceSplit {
    /// The release's split file: the first `n_train` of `sampled_thetas`, and `test_thetas_30`.
    pub fn from_release_file(path: &Path, n_train: usize) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| LearnError::io(path, e))?;
        let bad = |message: String| LearnError::File {
            path: path.to_path_buf(),
            message,
        };
        let split: ReleaseSplit = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if split.sampled_thetas.len() < n_train {
            return Err(bad(format!(
                "sampled_thetas has {} preferences, {n_train} asked for",
                split.sampled_thetas.len()
            )));
        }
        let convert = |key: &str, list: &[[i8; 5]]| -> Result<Vec<Preference>> {
            list.iter()
                .enumerate()
                .map(|(i, t)| {
                    Preference::from_theta(*t)
                        .ok_or_else(|| bad(format!("{key}[{i}] = {t:?} is not a preference")))
                })
                .collect()
        };
        Ok(PreferenceSplit {
            train: convert("sampled_thetas", &split.sampled_thetas[..n_train])?,
            test: convert("test_thetas_30", &split.test_thetas_30)?,
        })
    }

    /// A seeded draw of `n_train` + `n_test` distinct preferences out of the 242.
    pub fn seeded(n_train: usize, n_test: usize, seed: u64) -> Result<Self> {
        let mut all = Preference::all();
        if n_train + n_test > all.len() || n_train == 0 {
            return Err(LearnError::invalid(
                "preferences",
                format!(
                    "{n_train} train + {n_test} test preferences: need 1..=242 in total, at least one to train on"
                ),
            ));
        }
        all.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        Ok(PreferenceSplit {
            train: all[..n_train].to_vec(),
            test: all[n_train..n_train + n_test].to_vec(),
        })
    }
}

/// One line of the training log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum LogEvent {
    /// Mean losses of one epoch.
    Epoch {
        /// The training phase.
        phase: TrainingPhase,
        /// 1-based epoch.
        epoch: usize,
        /// Total loss.
        loss: f32,
        /// L_IRL part.
        irl: f32,
        /// Masking-loss part (before lambda).
        mask: f32,
    },
    /// A learning-curve point (`eval_every`).
    Curve(CurvePoint),
    /// Evaluation of one phase.
    Evaluation(PhaseReport),
}

/// A learning-curve point (`eval_every`): metrics over `preferences` (`train` or `test`) after
/// `epoch` epochs of `phase`, without the reward-variance noise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurvePoint {
    /// The training phase.
    pub phase: TrainingPhase,
    /// 1-based epoch.
    pub epoch: usize,
    /// `train` or `test` preferences.
    pub preferences: String,
    /// Mean win rate.
    pub win_rate: f64,
    /// Mean regret.
    pub regret: f64,
    /// Mean cost spread (near 0: a near-constant reward).
    pub cost_spread: f64,
    /// The loss terms at this point (pretraining, train preferences, `curve_losses`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub losses: Option<CurveLosses>,
}

/// The loss terms of the model at a learning-curve point, evaluated without an update on every
/// pretraining demonstration and `batch_size` contrast samples drawn (with the masking noise)
/// from the point's own stream.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurveLosses {
    /// L_IRL, in the method's form (the reference's executed one unless the method says
    /// otherwise).
    pub irl: f64,
    /// L_IRL on the same costs in the elementwise reading of the release's line,
    /// `mean(c_D) + log( sum e^{-c_S} + sum e^{-c_D} )` (q the softmax of these costs): the
    /// value the reference's over-seeds fixture records as `l_irl` (pooled over instructions,
    /// for every method). It is at most the executed
    /// value, equal when every cost is equal.
    pub irl_elementwise: f64,
    /// The masking loss before lambda (0 for methods without one).
    pub mask: f64,
    /// Mean trajectory cost of the demonstrations.
    pub mean_demo_cost: f64,
    /// Mean trajectory cost of the contrast samples.
    pub mean_pool_cost: f64,
}

/// Metrics of one evaluated phase.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseReport {
    /// What was evaluated.
    pub phase: EvalPhase,
    /// Per-preference metrics.
    pub preferences: Vec<PreferenceMetrics>,
    /// Means over all preferences.
    pub overall: MetricSummary,
    /// Means per density class (sparse, medium, dense), for the classes present.
    pub by_density: Vec<(Density, MetricSummary)>,
}

impl PhaseReport {
    /// Mean win rate of `density`'s preferences, if any were evaluated.
    pub fn density_win_rate(&self, density: Density) -> Option<f64> {
        self.by_density
            .iter()
            .find(|(d, _)| *d == density)
            .map(|(_, s)| s.win_rate)
    }

    fn new(phase: EvalPhase, preferences: Vec<PreferenceMetrics>) -> Self {
        let by_density = Density::ALL
            .iter()
            .map(|d| (*d, summarize(&preferences, Some(*d))))
            .filter(|(_, s)| s.preferences > 0)
            .collect();
        PhaseReport {
            phase,
            overall: summarize(&preferences, None),
            by_density,
            preferences,
        }
    }
}

/// What a run produced.
pub struct RunOutcome {
    /// The model after pretraining.
    pub pretrained: RewardModel,
    /// The model after fine-tuning.
    pub finetuned: RewardModel,
    /// Evaluations: pretrain, zero_shot, finetuned.
    pub reports: Vec<PhaseReport>,
}

/// Receives log events and progress (one call per finished epoch).
pub trait Observer {
    /// A log line.
    fn log(&mut self, event: &LogEvent) -> Result<()>;
    /// `done` of `total` epochs finished.
    fn progress(&mut self, _done: usize, _total: usize) {}
}

/// Everything a training or evaluation pass reads, prepared once.
pub struct Learner<'a> {
    dataset: &'a Dataset,
    method: &'a Method,
    instructions: Vec<Instruction>,
    /// Labelled demonstrations of every preference of the split.
    demos: HashMap<Preference, Vec<Demo>>,
    /// Per preference, the instructions it is evaluated with and their weights (how many of its
    /// demonstrations carry each).
    evaluation: HashMap<Preference, Vec<(usize, f64)>>,
    settings: TrainSettings,
    split: PreferenceSplit,
    pool: Vec<usize>,
    test_features: Vec<FeatureVector>,
}

/// The weighted mean of one preference's metrics under several instructions (the single entry
/// itself when there is one).
fn weighted_metrics(mut parts: Vec<(PreferenceMetrics, f64)>) -> PreferenceMetrics {
    if parts.len() == 1 {
        return parts.remove(0).0;
    }
    let total: f64 = parts.iter().map(|(_, w)| w).sum();
    let mean = |f: &dyn Fn(&PreferenceMetrics) -> f64| {
        parts.iter().map(|(m, w)| f(m) * w).sum::<f64>() / total
    };
    let variance = parts
        .iter()
        .all(|(m, _)| m.reward_variance.is_some())
        .then(|| mean(&|m| m.reward_variance.unwrap_or(0.0)));
    let spread = parts
        .iter()
        .all(|(m, _)| m.cost_spread.is_some())
        .then(|| mean(&|m| m.cost_spread.unwrap_or(0.0)));
    PreferenceMetrics {
        win_rate: mean(&|m| m.win_rate),
        regret: mean(&|m| m.regret),
        reward_variance: variance,
        cost_spread: spread,
        ..parts[0].0.clone()
    }
}

use mirl_sim::rng::stream;

const STREAM_BATCHES: u64 = 1 << 20;
const STREAM_FINETUNE: u64 = 2 << 20;
const STREAM_VARIANCE: u64 = 3 << 20;
/// The loss probes of learning-curve points (`curve_losses`): one stream per epoch.
const STREAM_LOSS_PROBE: u64 = 4 << 20;

/// The inputs a learner cannot train on: invalid settings, a split without train preferences, a
/// dataset without a training split or test pair.
fn check_inputs(
    dataset: &Dataset,
    split: &PreferenceSplit,
    settings: &TrainSettings,
) -> Result<()> {
    settings.validate("training")?;
    if split.train.is_empty() {
        return Err(LearnError::invalid(
            "preferences",
            "the split has no train preference",
        ));
    }
    if dataset.split.train.is_empty() {
        return Err(LearnError::invalid(
            "dataset",
            "the dataset's training split is empty",
        ));
    }
    if dataset.test.len() < 2 {
        return Err(LearnError::invalid(
            "dataset",
            "the dataset has no test pair",
        ));
    }
    Ok(())
}

/// The demonstrations of `p`: recorded ones (imported data) as they are, the first
/// `demos_per_preference`; otherwise `demos_per_preference` Boltzmann draws from the pool (its
/// normalised features `pool_features`) from the preference's own stream.
fn demonstration_trajectories(
    dataset: &Dataset,
    p: &Preference,
    settings: &TrainSettings,
    pool: &[usize],
    pool_features: &[FeatureVector],
) -> Vec<usize> {
    if dataset.demos.recorded {
        let mut v = dataset.demos.of(p);
        v.truncate(settings.demos_per_preference);
        v
    } else {
        let mut rng = stream(settings.seed, p.code() as u64);
        sample_demonstrations(
            p,
            pool_features,
            dataset.demos.beta,
            settings.demos_per_preference,
            &mut rng,
        )
        .into_iter()
        .map(|k| pool[k])
        .collect()
    }
}

/// The learner's instructions as they are met: one per distinct (text, mask), each text
/// embedded once.
#[derive(Default)]
struct InstructionTable {
    instructions: Vec<Instruction>,
    embeddings: HashMap<String, Vec<f32>>,
}

impl InstructionTable {
    /// The id of the instruction (`text`, `mask`), added (and its text embedded by `encoder`,
    /// checked to give [`EMBED_DIM`] values) when new.
    fn id(
        &mut self,
        text: String,
        mask: StateMask,
        encoder: &dyn LanguageEncoder,
    ) -> Result<usize> {
        let embedding = match self.embeddings.get(&text) {
            Some(e) => e.clone(),
            None => {
                let e = encoder.encode(&text)?;
                if e.len() != EMBED_DIM {
                    return Err(LearnError::invalid(
                        "encoder",
                        format!(
                            "{} gave {} values, expected {EMBED_DIM}",
                            encoder.name(),
                            e.len()
                        ),
                    ));
                }
                self.embeddings.insert(text.clone(), e.clone());
                e
            }
        };
        Ok(
            match self
                .instructions
                .iter()
                .position(|i| i.text == text && i.mask == mask)
            {
                Some(id) => id,
                None => {
                    self.instructions.push(Instruction {
                        text,
                        embedding,
                        mask,
                    });
                    self.instructions.len() - 1
                }
            },
        )
    }
}

impl<'a> Learner<'a> {
    /// Prepares a learner with clear instructions: embeds the clear instruction of every
    /// preference of `split`, resolves the method's masks for them and draws the demonstrations.
    pub fn new(
        dataset: &'a Dataset,
        method: &'a Method,
        encoder: &dyn LanguageEncoder,
        split: &PreferenceSplit,
        settings: TrainSettings,
    ) -> Result<Self> {
        Self::with_labelling(dataset, method, encoder, split, settings, &Labelling::Clear)
    }

    /// Prepares a learner whose demonstrations are paired with instructions by `labelling`
    /// (clear, ambiguous or disambiguated); each instruction's mask is the method's reading of it.
    pub fn with_labelling(
        dataset: &'a Dataset,
        method: &'a Method,
        encoder: &dyn LanguageEncoder,
        split: &PreferenceSplit,
        settings: TrainSettings,
        labelling: &Labelling<'_>,
    ) -> Result<Self> {
        check_inputs(dataset, split, &settings)?;
        let prefs: Vec<Preference> = split.train.iter().chain(&split.test).copied().collect();
        let kind = labelling.kind();
        // Clear instructions read the method's masks of the split's preferences at once (a
        // missing one is an error before anything trains).
        let clear_masks = match (kind, method.mask_source()) {
            (InstructionKind::Clear, Some(source)) => Some(source.resolve(&prefs)?),
            _ => None,
        };
        let mut label_masks = LabelMasks::new(method.mask_source(), labelling);
        let pool = dataset.split.train.clone();
        let pool_features: Vec<FeatureVector> = pool
            .iter()
            .map(|i| dataset.scaling.normalize(&dataset.train.features[*i]))
            .collect();
        let mut table = InstructionTable::default();
        let mut demos = HashMap::new();
        let mut evaluation = HashMap::new();
        for p in &prefs {
            let trajectories =
                demonstration_trajectories(dataset, p, &settings, &pool, &pool_features);
            let mut labelled = Vec::new();
            let mut weights: Vec<(usize, f64)> = Vec::new();
            // A preference without demonstrations (zero-shot on recorded data) is evaluated under
            // the instructions of its sentence alone.
            let unlabelled = trajectories.is_empty() && kind != InstructionKind::Disambiguated;
            for (trajectory, demo) in trajectories
                .iter()
                .map(|t| (*t, true))
                .chain(unlabelled.then_some((0, false)))
            {
                for label in labelling.labels(p, trajectory)? {
                    let mask = match (&clear_masks, label.meaning) {
                        (Some(table), Some(meaning)) => table.get(&meaning),
                        _ => label_masks.mask(p, &label)?,
                    };
                    let id = table.id(label.text, mask, encoder)?;
                    match weights.iter_mut().find(|(i, _)| *i == id) {
                        Some((_, w)) => *w += 1.0,
                        None => weights.push((id, 1.0)),
                    }
                    if demo {
                        labelled.push(Demo {
                            trajectory,
                            preference: *p,
                            instruction: id,
                        });
                    }
                }
            }
            demos.insert(*p, labelled);
            evaluation.insert(*p, weights);
        }
        Ok(Learner {
            dataset,
            method,
            instructions: table.instructions,
            demos,
            evaluation,
            settings,
            split: split.clone(),
            pool,
            test_features: dataset.normalized_test_features(),
        })
    }

    /// Instruction `id` of [`Demo::instruction`].
    pub fn instruction(&self, id: usize) -> &Instruction {
        &self.instructions[id]
    }

    /// The demonstration-instruction pairs of `prefs`: `demos_per_preference` Boltzmann
    /// demonstrations of each, paired with its instructions. Each preference draws from its own
    /// stream, so a smaller count is a prefix of a larger one. Preferences outside the split have
    /// none.
    pub fn demonstrations(&self, prefs: &[Preference]) -> Vec<Demo> {
        prefs
            .iter()
            .flat_map(|p| self.demos.get(p).into_iter().flatten().copied())
            .collect()
    }

    /// The trainer of this learner's dataset, instructions and method.
    pub fn trainer(&self) -> Trainer<'_> {
        Trainer {
            states: &self.dataset.train.states.data,
            instructions: &self.instructions,
            method: self.method,
            batch_size: self.settings.batch_size,
        }
    }

    /// The distinct (preference, instruction) pairs the demonstrations of `prefs` carry.
    fn carried_instructions(&self, prefs: &[Preference]) -> Vec<(Preference, usize)> {
        let mut out: Vec<(Preference, usize)> = Vec::new();
        for d in self.demonstrations(prefs) {
            if !out.iter().any(|(_, i)| *i == d.instruction) {
                out.push((d.preference, d.instruction));
            }
        }
        out
    }

    /// The seeded draws of `phase`: its stream of the run's seed, and the contrast set
    /// `settings.contrast` says (see [`ContrastSet`]).
    pub fn phase_draws(&self, phase: TrainingPhase) -> Result<SeededDraws> {
        let s = self.settings;
        let (prefs, stream_id) = match phase {
            TrainingPhase::Pretrain => (&self.split.train, STREAM_BATCHES),
            TrainingPhase::Finetune => (&self.split.test, STREAM_FINETUNE),
        };
        let (instructions, plan) = match (s.contrast, phase) {
            (ContrastSet::Release, TrainingPhase::Pretrain) => (
                self.carried_instructions(&self.split.train),
                ContrastPlan::Permutation { size: s.batch_size },
            ),
            (ContrastSet::Release, TrainingPhase::Finetune) => (
                self.carried_instructions(&self.split.train),
                ContrastPlan::Uniform,
            ),
            (ContrastSet::DemoInstructions, _) => {
                (self.carried_instructions(prefs), ContrastPlan::Uniform)
            }
        };
        SeededDraws::new(
            stream(s.seed, stream_id),
            self.pool.clone(),
            instructions,
            plan,
        )
    }

    /// Trains `model` for `epochs` of `phase`: pretraining on the split's train preferences at
    /// `lr`, fine-tuning on its test preferences at `lr * finetune_lr_factor`, with contrast
    /// samples drawn as `settings.contrast` says and learning-curve points every
    /// `settings.eval_every` epochs. `progress_offset` and `progress_total` place the epochs in
    /// the run's progress.
    pub fn train(
        &self,
        model: &mut RewardModel,
        phase: TrainingPhase,
        epochs: usize,
        observer: &mut dyn Observer,
        progress_offset: usize,
        progress_total: usize,
    ) -> Result<()> {
        let s = self.settings;
        let (prefs, lr) = match phase {
            TrainingPhase::Pretrain => (&self.split.train, s.lr),
            TrainingPhase::Finetune => (&self.split.test, s.lr * s.finetune_lr_factor),
        };
        let demos = self.demonstrations(prefs);
        if demos.is_empty() {
            return Err(LearnError::invalid(
                phase.name(),
                "no demonstration to train on",
            ));
        }
        let mut draws = self.phase_draws(phase)?;
        let curve_sets: Vec<(&str, EvalPhase, &[Preference])> = match phase {
            TrainingPhase::Pretrain => vec![
                ("train", EvalPhase::Pretrain, &self.split.train),
                ("test", EvalPhase::ZeroShot, &self.split.test),
            ],
            TrainingPhase::Finetune => vec![("test", EvalPhase::Finetuned, &self.split.test)],
        };
        let mut after_epoch = |epoch: usize,
                               model: &RewardModel,
                               loss: &crate::trainer::EpochLoss| {
            observer.log(&LogEvent::Epoch {
                phase,
                epoch,
                loss: loss.loss,
                irl: loss.irl,
                mask: loss.mask,
            })?;
            if s.eval_every > 0 && epoch.is_multiple_of(s.eval_every) {
                for (name, evaluated, set) in &curve_sets {
                    if set.is_empty() {
                        continue;
                    }
                    let report = self.evaluate_with(model, *evaluated, set, false)?;
                    let losses =
                        (s.curve_losses && phase == TrainingPhase::Pretrain && *name == "train")
                            .then(|| self.probe_losses(model, &demos, epoch))
                            .transpose()?;
                    observer.log(&LogEvent::Curve(CurvePoint {
                        phase,
                        epoch,
                        preferences: name.to_string(),
                        win_rate: report.overall.win_rate,
                        regret: report.overall.regret,
                        // Always computed by this evaluation.
                        cost_spread: report.overall.cost_spread.unwrap_or(f64::NAN),
                        losses,
                    }))?;
                }
            }
            observer.progress(progress_offset + epoch, progress_total);
            Ok(())
        };
        self.trainer()
            .train(model, &demos, epochs, lr, &mut draws, &mut after_epoch)
            .map_err(|e| match e {
                LearnError::NonFinite { epoch, value, .. } => LearnError::NonFinite {
                    phase: Some(phase),
                    epoch,
                    value,
                },
                other => other,
            })
    }

    /// The loss terms of `model` on every demonstration of `demos` (in order) and `batch_size`
    /// contrast samples of the pretraining pool, the samples and masking noise drawn from the
    /// stream of `epoch`'s probe: no draw of training's streams, no update.
    fn probe_losses(
        &self,
        model: &RewardModel,
        demos: &[Demo],
        epoch: usize,
    ) -> Result<CurveLosses> {
        let s = self.settings;
        let mut probe = SeededDraws::new(
            stream(s.seed, STREAM_LOSS_PROBE + epoch as u64),
            self.pool.clone(),
            self.carried_instructions(&self.split.train),
            ContrastPlan::Permutation { size: s.batch_size },
        )?;
        probe.begin_epoch(demos.len());
        let samples = probe.contrast(0, demos.len());
        let (step, _) = self.trainer().loss_and_gradients(
            model,
            model.net.alloc_grads(),
            demos,
            &samples,
            &mut probe,
        )?;
        let mean = |c: &[f32]| c.iter().map(|x| *x as f64).sum::<f64>() / c.len() as f64;
        let (nd, ns) = (demos.len(), samples.len());
        let wide = |c: &[f32]| c.iter().map(|x| *x as f64).collect::<Vec<f64>>();
        let groups = |d: &[Demo]| d.iter().map(|x| x.instruction).collect::<Vec<usize>>();
        let (demo_groups, sample_groups) = (groups(demos), groups(&samples));
        // Pooled, as the fixture computes it, whatever the method's own loss.
        let elementwise = IrlSpec {
            estimator: IrlEstimator::Pooled,
            form: IrlForm::Elementwise,
            demo_groups: &demo_groups,
            sample_groups: &sample_groups,
        };
        let (irl_elementwise, ..) = irl_loss(
            &wide(&step.costs[..nd]),
            &wide(&step.costs[nd..nd + ns]),
            &elementwise,
            None,
        );
        Ok(CurveLosses {
            irl: step.loss.irl,
            irl_elementwise,
            mask: step.loss.mask,
            mean_demo_cost: mean(&step.costs[..nd]),
            mean_pool_cost: mean(&step.costs[nd..nd + ns]),
        })
    }

    /// Learned costs of trajectories (`states`: n x 21 x 19) under `pref`'s (first evaluation)
    /// instruction, with the method's input masking applied (explicit masks hide the masked
    /// dimensions).
    pub fn learned_costs(
        &self,
        model: &RewardModel,
        pref: &Preference,
        states: Vec<f32>,
    ) -> Result<Vec<f32>> {
        let (id, _) = self.evaluation_instructions(pref)?[0];
        Ok(self.frozen_costs(&FrozenModel::new(model), id, states))
    }

    /// The instructions `pref` is evaluated with, and their weights.
    fn evaluation_instructions(&self, pref: &Preference) -> Result<&[(usize, f64)]> {
        self.evaluation
            .get(pref)
            .map(Vec::as_slice)
            .filter(|w| !w.is_empty())
            .ok_or_else(|| {
                LearnError::invalid(
                    "preferences",
                    format!("preference {} is not in the learner's split", pref.key()),
                )
            })
    }

    fn frozen_costs(
        &self,
        model: &FrozenModel,
        instruction: usize,
        mut states: Vec<f32>,
    ) -> Vec<f32> {
        let i = &self.instructions[instruction];
        if self.method.is_explicit() {
            apply_mask(&mut states, &i.mask);
        }
        model.trajectory_costs(&states, &i.embedding)
    }

    /// Learned test-trajectory costs under `instruction`, with optional noise (21 x 19) on the
    /// dims where `noise_mask` is 0.
    fn test_costs(
        &self,
        model: &FrozenModel,
        instruction: usize,
        noise: Option<(&[f32], &StateMask)>,
    ) -> Vec<f32> {
        let test = &self.dataset.test;
        let mut states = test.states.data.clone();
        if let Some((noise, mask)) = noise {
            for traj in states.chunks_exact_mut(TRAJ) {
                for (k, v) in traj.iter_mut().enumerate() {
                    if mask[k % StateLayout::DIM] == 0 {
                        *v += noise[k];
                    }
                }
            }
        }
        self.frozen_costs(model, instruction, states)
    }

    /// Evaluates `model` on the test set for `prefs`. A preference whose demonstrations carry
    /// several instructions is evaluated under each, and its metrics are the means weighted by
    /// how many demonstrations carry each instruction.
    pub fn evaluate(
        &self,
        model: &RewardModel,
        phase: EvalPhase,
        prefs: &[Preference],
    ) -> Result<PhaseReport> {
        self.evaluate_with(model, phase, prefs, true)
    }

    /// [`Learner::evaluate`], with the reward-variance noise only when `variance` is set.
    fn evaluate_with(
        &self,
        model: &RewardModel,
        phase: EvalPhase,
        prefs: &[Preference],
        variance: bool,
    ) -> Result<PhaseReport> {
        let model = &FrozenModel::new(model);
        let mut rng = stream(self.settings.seed, STREAM_VARIANCE);
        let repeats = if variance {
            self.settings.variance_repeats
        } else {
            0
        };
        let noises: Vec<Vec<f32>> = (0..repeats)
            .map(|_| (0..TRAJ).map(|_| StandardNormal.sample(&mut rng)).collect())
            .collect();
        // One entry per (preference, instruction).
        let mut entries: Vec<(usize, f64)> = Vec::new();
        let mut noisy = Vec::new();
        let mut learned = Vec::new();
        for (k, p) in prefs.iter().enumerate() {
            let oracle = p.oracle_mask();
            for (id, w) in self.evaluation_instructions(p)? {
                entries.push((k, *w));
                learned.push(self.test_costs(model, *id, None));
                noisy.push(
                    noises
                        .iter()
                        .map(|z| {
                            self.test_costs(model, *id, Some((z, &oracle)))
                                .iter()
                                .map(|c| -c)
                                .collect()
                        })
                        .collect::<Vec<Vec<f32>>>(),
                );
            }
        }
        let variances = if noises.is_empty() {
            vec![]
        } else {
            reward_variance(&noisy)
        };
        let mut metrics = Vec::with_capacity(prefs.len());
        for (k, p) in prefs.iter().enumerate() {
            let gt: Vec<f64> = self
                .test_features
                .iter()
                .map(|f| cost(&p.theta, f))
                .collect();
            let mut parts = Vec::new();
            for (e, (owner, w)) in entries.iter().enumerate() {
                if *owner == k {
                    parts.push((
                        preference_metrics(p, &gt, &learned[e], variances.get(e).copied()),
                        *w,
                    ));
                }
            }
            metrics.push(weighted_metrics(parts));
        }
        Ok(PhaseReport::new(phase, metrics))
    }

    /// The paper's protocol: pretrain, evaluate, fine-tune, evaluate (on the learner's split).
    pub fn run(&self, observer: &mut dyn Observer) -> Result<RunOutcome> {
        let s = self.settings;
        let split = &self.split;
        let total = s.epochs
            + if split.test.is_empty() {
                0
            } else {
                s.finetune_epochs
            };
        let mut model = RewardModel::new(s.seed).with_conditioning(self.method.conditioning());
        self.train(
            &mut model,
            TrainingPhase::Pretrain,
            s.epochs,
            observer,
            0,
            total,
        )?;
        let mut reports = vec![self.evaluate(&model, EvalPhase::Pretrain, &split.train)?];
        let pretrained = model.clone();
        if !split.test.is_empty() {
            reports.push(self.evaluate(&model, EvalPhase::ZeroShot, &split.test)?);
        }
        // No fine-tuning epochs: the zero-shot protocol (RQ3).
        if !split.test.is_empty() && s.finetune_epochs > 0 {
            self.train(
                &mut model,
                TrainingPhase::Finetune,
                s.finetune_epochs,
                observer,
                s.epochs,
                total,
            )?;
            reports.push(self.evaluate(&model, EvalPhase::Finetuned, &split.test)?);
        }
        for r in &reports {
            observer.log(&LogEvent::Evaluation(r.clone()))?;
        }
        Ok(RunOutcome {
            pretrained,
            finetuned: model,
            reports,
        })
    }
}
