//! One optimisation step, one epoch and one training phase, the same code for every method and
//! for the conformance tests: a [`Trainer`] reads trajectory states, instructions and the
//! method; every random draw of a phase (demonstration order, contrast samples, masking noise)
//! comes through the [`Draws`] seam, seeded in training ([`SeededDraws`]) and recorded in the
//! tests that replay the reference trainer.
//!
//! dfdx ops on the training tape, audited for assign-vs-accumulate in their CPU backward (dfdx
//! 0.13): the condition, FiLM and input Linear layers (matmul: accumulates, beta = 1; bias
//! broadcast + add: accumulates), the condition used twice through `with_empty_tape` (both
//! Linear backward steps add into its gradient), `broadcast_like` (a stride-0 view with the
//! same id; the mul/add backward adds through it), `reshape_like` of contiguous tensors (the
//! same id, no backward op), the fused MLP ([`crate::fused`]: adds into every gradient) and the
//! loss ([`crate::loss::loss_op`]: adds). No slice, select, gather or concat is on the tape:
//! dfdx's CPU `slice` backward assigns (`view[i] = grad`), which lost the masking loss's
//! gradient through the demonstrations before this module computed the loss in one place.
//! The output bias's gradient is set to its exact value, 0 (every loss is invariant to a
//! constant added to all state costs), so that f32 rounding does not make Adam walk it.

use crate::costs::{BatchCosts, BatchLayout};
use crate::error::{LearnError, Result};
use crate::loss::{MaskLossForm, Proposal};
use crate::method::{BatchInfo, BatchNeeds, Copies, LossTerms, Method};
use crate::model::{Network, RewardModel};
use dfdx::optim::{Adam, AdamConfig, Optimizer};
use dfdx::prelude::*;
use mirl_lang::encoder::EMBED_DIM;
use mirl_sim::preferences::{Preference, StateMask};
use mirl_sim::state::{StateLayout, WAYPOINTS};
use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

const TRAJ: usize = WAYPOINTS * StateLayout::DIM;

/// One instruction demonstrations are paired with: its text, embedding and the mask the method
/// reads from it.
#[derive(Clone, Debug, PartialEq)]
pub struct Instruction {
    /// The sentence.
    pub text: String,
    /// Its frozen embedding.
    pub embedding: Vec<f32>,
    /// The method's mask of it (all ones for methods without masks).
    pub mask: StateMask,
}

/// A demonstration-instruction pair (or a contrast sample): a trajectory and the instruction
/// it is paired with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Demo {
    /// Index of the trajectory in the trainer's states.
    pub trajectory: usize,
    /// The demonstrated preference (of a contrast sample: the preference of its instruction).
    pub preference: Preference,
    /// Index of the instruction in the trainer's instructions.
    pub instruction: usize,
}

/// How the contrast set S of L_IRL is drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContrastSet {
    /// As the reference builds it: the pool is every (training trajectory, train preference's
    /// instruction) pair. Pretraining: `batch_size` samples per step, the next slice of a fresh
    /// permutation of the pool each epoch, padded with uniform random pool pairs when the
    /// permutation runs out. Fine-tuning: as many samples as the demonstration batch, uniform
    /// with replacement from the same pool (the TRAIN preferences' instructions). The default.
    #[default]
    Release,
    /// This project's earlier choice: as many samples as the demonstration batch, uniform
    /// trajectories with the instructions of the demonstrations being trained (labelled
    /// alternative).
    DemoInstructions,
}

/// How one phase's contrast samples are drawn from its pool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContrastPlan {
    /// `size` samples per batch, slices of a fresh permutation of the pool each epoch, padded
    /// uniformly when it runs out.
    Permutation {
        /// Samples per batch.
        size: usize,
    },
    /// As many samples as the batch's demonstrations, uniform with replacement.
    Uniform,
}

/// Every random draw of a training phase. Training draws them from a seeded RNG
/// ([`SeededDraws`]); the conformance tests replay the reference's recorded draws.
pub trait Draws {
    /// Starts an epoch over `demos` demonstrations: the order in which it visits them.
    fn begin_epoch(&mut self, demos: usize) -> Vec<usize>;
    /// The contrast samples of the epoch's batch `batch` (0-based), which has `demos`
    /// demonstrations.
    fn contrast(&mut self, batch: usize, demos: usize) -> Vec<Demo>;
    /// Adds the masking noise of perturbation `repeat` of the batch's demonstration `demo` to
    /// its states (21 x 19, row-major) on the `irrelevant` dimensions, as `form` perturbs them.
    fn perturb(
        &mut self,
        form: MaskLossForm,
        demo: usize,
        repeat: usize,
        irrelevant: &[usize],
        states: &mut [f32],
    );
}

/// Draws from one seeded RNG: shuffled demonstrations, contrast samples by a [`ContrastPlan`]
/// from a pool of (trajectory, instruction) pairs, N(0,1) (release) or U(0,1) on one dimension
/// per state (paper) masking noise.
pub struct SeededDraws {
    rng: ChaCha8Rng,
    trajectories: Vec<usize>,
    instructions: Vec<(Preference, usize)>,
    plan: ContrastPlan,
    permutation: Vec<u32>,
}

impl SeededDraws {
    /// Draws from `rng`; the contrast pool is every pair of `trajectories` and `instructions`.
    pub fn new(
        rng: ChaCha8Rng,
        trajectories: Vec<usize>,
        instructions: Vec<(Preference, usize)>,
        plan: ContrastPlan,
    ) -> Result<Self> {
        if trajectories.is_empty() || instructions.is_empty() {
            return Err(LearnError::invalid(
                "training",
                "the contrast pool is empty (no trajectory or no instruction)",
            ));
        }
        if trajectories.len() * instructions.len() > u32::MAX as usize {
            return Err(LearnError::invalid(
                "training",
                "the contrast pool is too large",
            ));
        }
        Ok(SeededDraws {
            rng,
            trajectories,
            instructions,
            plan,
            permutation: Vec::new(),
        })
    }

    /// A seeded stream `id` of `seed` ([`mirl_sim::rng::stream`]).
    pub fn stream(seed: u64, id: u64) -> ChaCha8Rng {
        mirl_sim::rng::stream(seed, id)
    }

    fn pair(&self, k: usize) -> Demo {
        let n = self.instructions.len();
        let (preference, instruction) = self.instructions[k % n];
        Demo {
            trajectory: self.trajectories[k / n],
            preference,
            instruction,
        }
    }

    fn pool_size(&self) -> usize {
        self.trajectories.len() * self.instructions.len()
    }
}

impl Draws for SeededDraws {
    fn begin_epoch(&mut self, demos: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..demos).collect();
        order.shuffle(&mut self.rng);
        if let ContrastPlan::Permutation { .. } = self.plan {
            self.permutation = (0..self.pool_size() as u32).collect();
            self.permutation.shuffle(&mut self.rng);
        }
        order
    }

    fn contrast(&mut self, batch: usize, demos: usize) -> Vec<Demo> {
        let pool = self.pool_size();
        match self.plan {
            ContrastPlan::Permutation { size } => {
                let start = (batch * size).min(self.permutation.len());
                let end = (start + size).min(self.permutation.len());
                let mut picks: Vec<usize> = self.permutation[start..end]
                    .iter()
                    .map(|k| *k as usize)
                    .collect();
                while picks.len() < size {
                    picks.push(self.rng.random_range(0..pool));
                }
                picks.into_iter().map(|k| self.pair(k)).collect()
            }
            ContrastPlan::Uniform => (0..demos)
                .map(|_| {
                    let t = self.rng.random_range(0..self.trajectories.len());
                    let i = self.rng.random_range(0..self.instructions.len());
                    self.pair(t * self.instructions.len() + i)
                })
                .collect(),
        }
    }

    fn perturb(
        &mut self,
        form: MaskLossForm,
        _demo: usize,
        _repeat: usize,
        irrelevant: &[usize],
        states: &mut [f32],
    ) {
        if irrelevant.is_empty() {
            return;
        }
        for row in states.chunks_exact_mut(StateLayout::DIM) {
            match form {
                MaskLossForm::Release => {
                    for j in irrelevant {
                        let z: f32 = StandardNormal.sample(&mut self.rng);
                        row[*j] += z;
                    }
                }
                MaskLossForm::Paper => {
                    let j = irrelevant[self.rng.random_range(0..irrelevant.len())];
                    row[j] += self.rng.random::<f32>();
                }
            }
        }
    }
}

/// The loss terms of one optimisation step, before its update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepTerms {
    /// Demonstrations in the step's mini-batch.
    pub demos: usize,
    /// Contrast samples of the step.
    pub samples: usize,
    /// Total loss.
    pub loss: f64,
    /// L_IRL.
    pub irl: f64,
    /// Masking loss before lambda.
    pub mask: f64,
}

/// Mean losses of one epoch (over its batches) and the terms of each of its steps.
#[derive(Clone, Debug, PartialEq)]
pub struct EpochLoss {
    /// Total loss.
    pub loss: f32,
    /// L_IRL.
    pub irl: f32,
    /// Masking loss before lambda.
    pub mask: f32,
    /// Every step of the epoch, in order.
    pub steps: Vec<StepTerms>,
}

/// The loss of one step, before the update.
#[derive(Clone, Debug, PartialEq)]
pub struct StepLoss {
    /// Its terms.
    pub loss: LossTerms,
    /// d total / d state cost, laid out as the state costs (rows x 21), as the tape computed it.
    pub grad: Vec<f32>,
    /// The importance-sampling proposal the method's loss used, if it has one.
    pub proposal: Option<Proposal>,
    /// Trajectory costs of every row: demonstrations, contrast samples, perturbed copies (the
    /// repeats of each demonstration consecutive).
    pub costs: Vec<f32>,
}

/// The optimiser of a phase.
pub type Optimiser = Adam<Network, f32, Cpu>;

/// Reads what a step needs: trajectory states, instructions and the method.
#[derive(Clone, Copy)]
pub struct Trainer<'a> {
    /// States of the trajectories that demonstrations and samples name (n x 21 x 19, flat).
    pub states: &'a [f32],
    /// Instructions that demonstrations and samples name.
    pub instructions: &'a [Instruction],
    /// The method.
    pub method: &'a Method,
    /// Demonstrations per mini-batch.
    pub batch_size: usize,
}

/// Multiplies every 19-d state in `states` by `mask` (explicit masking).
pub fn apply_mask(states: &mut [f32], mask: &StateMask) {
    for s in states.chunks_exact_mut(StateLayout::DIM) {
        for (v, m) in s.iter_mut().zip(mask) {
            *v *= *m as f32;
        }
    }
}

impl<'a> Trainer<'a> {
    fn trajectory(&self, i: usize) -> &'a [f32] {
        &self.states[i * TRAJ..(i + 1) * TRAJ]
    }

    /// The loss of one batch and its gradients (accumulated into `grads`), without updating.
    pub fn loss_and_gradients(
        &self,
        model: &RewardModel,
        grads: Gradients<f32, Cpu>,
        batch: &[Demo],
        samples: &[Demo],
        draws: &mut dyn Draws,
    ) -> Result<(StepLoss, Gradients<f32, Cpu>)> {
        self.loss_with_proposal(model, grads, batch, samples, draws, None)
    }

    /// An error naming the first demonstration of `batch` or `samples` whose trajectory or
    /// instruction is out of range.
    fn check_batch(&self, batch: &[Demo], samples: &[Demo]) -> Result<()> {
        for d in batch.iter().chain(samples) {
            if (d.trajectory + 1) * TRAJ > self.states.len()
                || d.instruction >= self.instructions.len()
            {
                return Err(LearnError::invalid(
                    "training",
                    format!(
                        "batch names trajectory {} / instruction {}: out of range",
                        d.trajectory, d.instruction
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The rows one step evaluates, as the network reads them: the states and instruction
    /// embeddings of the demonstrations, then of the samples (each masked by its instruction
    /// under an explicit mask), then, with `copies`, `repeats` perturbations of each
    /// demonstration's irrelevant dimensions, then `alternatives` contrast trajectories per
    /// demonstration under its instruction; and the number of irrelevant dimensions of each
    /// demonstration (empty without copies); and the batch's layout of rows.
    fn batch_rows(
        &self,
        batch: &[Demo],
        samples: &[Demo],
        needs: BatchNeeds,
        draws: &mut dyn Draws,
    ) -> (Vec<f32>, Vec<f32>, Vec<usize>, BatchLayout) {
        let (nd, ns) = (batch.len(), samples.len());
        let copies = needs.copies;
        // Alternatives are contrast trajectories: none without samples.
        let alternatives = if ns == 0 { 0 } else { needs.alternatives };
        let layout = BatchLayout {
            demos: nd,
            samples: ns,
            copies: nd * copies.map_or(0, |c| c.repeats),
            alternatives: nd * alternatives,
        };
        let rows = nd + ns + layout.copies + layout.alternatives;
        let mut states = Vec::with_capacity(rows * TRAJ);
        let mut emb = Vec::with_capacity(rows * EMBED_DIM);
        let explicit = self.method.is_explicit();
        for d in batch.iter().chain(samples) {
            let i = &self.instructions[d.instruction];
            let start = states.len();
            states.extend_from_slice(self.trajectory(d.trajectory));
            if explicit {
                apply_mask(&mut states[start..], &i.mask);
            }
            emb.extend_from_slice(&i.embedding);
        }
        let mut irrelevant_dims = Vec::with_capacity(nd);
        if let Some(Copies { form, repeats }) = copies {
            for (k, d) in batch.iter().enumerate() {
                let i = &self.instructions[d.instruction];
                let irrelevant: Vec<usize> =
                    (0..StateLayout::DIM).filter(|j| i.mask[*j] == 0).collect();
                for r in 0..repeats {
                    let start = states.len();
                    states.extend_from_slice(self.trajectory(d.trajectory));
                    draws.perturb(form, k, r, &irrelevant, &mut states[start..]);
                    emb.extend_from_slice(&i.embedding);
                }
                irrelevant_dims.push(irrelevant.len());
            }
        }
        for (k, d) in batch.iter().enumerate() {
            let i = &self.instructions[d.instruction];
            for r in 0..alternatives {
                let start = states.len();
                let sample = samples[(k * alternatives + r) % ns];
                states.extend_from_slice(self.trajectory(sample.trajectory));
                if explicit {
                    apply_mask(&mut states[start..], &i.mask);
                }
                emb.extend_from_slice(&i.embedding);
            }
        }
        (states, emb, irrelevant_dims, layout)
    }

    /// [`Trainer::loss_and_gradients`] with L_IRL's detached proposal held at `proposal` (from
    /// an earlier step's [`StepLoss::proposal`]): the loss whose derivative the step's
    /// gradient is, for finite-difference checks. `None` is what training computes.
    pub fn loss_with_proposal(
        &self,
        model: &RewardModel,
        grads: Gradients<f32, Cpu>,
        batch: &[Demo],
        samples: &[Demo],
        draws: &mut dyn Draws,
        proposal: Option<&Proposal>,
    ) -> Result<(StepLoss, Gradients<f32, Cpu>)> {
        self.check_batch(batch, samples)?;
        let objective = &self.method.objective;
        let needs = objective.batch();
        let (states, emb, irrelevant_dims, layout) = self.batch_rows(batch, samples, needs, draws);
        let states = model.states(states);
        let emb = model.embeddings(emb);
        // The network's tape stays here; the method's loss reads the costs on tapes of their
        // own, and the two are joined before the backward pass. Its backward steps run in
        // reverse order of creation: the loss's, then `captured`'s (which allocates the costs'
        // gradient, should the loss reach none of them, and keeps a copy), then the network's.
        let (state_costs, mut tape) = model.state_costs(&states, emb.traced(grads)).split_tape();
        let captured = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        {
            let (ghost, captured) = (state_costs.ghost(), captured.clone());
            tape.add_backward_op(move |grads| {
                let g = grads.get_or_alloc_mut(&ghost)?;
                *captured.lock().expect("one backward pass at a time") = g.to_vec();
                Ok(())
            });
        }
        let costs = BatchCosts::new(state_costs, layout);
        let demo_instructions: Vec<usize> = batch.iter().map(|d| d.instruction).collect();
        let sample_instructions: Vec<usize> = samples.iter().map(|d| d.instruction).collect();
        let info = BatchInfo {
            demo_instructions: &demo_instructions,
            sample_instructions: &sample_instructions,
            irrelevant_dims: &irrelevant_dims,
            proposal,
        };
        let loss = objective.loss(&costs, &info)?;
        if !loss.terms.total.is_finite() {
            return Err(LearnError::NonFinite {
                phase: None,
                epoch: 0,
                value: loss.terms.total as f32,
            });
        }
        let (scalar, loss_tape) = loss.loss.split_tape();
        let mut grads = scalar.put_tape(loss_tape.merge(tape)).backward();
        // A loss invariant to a constant added to every state cost has d loss / d out.bias
        // exactly 0 (L_IRL's demo mean and log-partition shift by opposite amounts with q
        // detached; the masking loss compares costs of the same number of states). Its f32
        // value is the rounding of a sum of row gradients (~1e-6), which Adam's per-entry
        // normalisation would turn into a step of about lr every update: a random walk of the
        // output bias that the reference (float64, ~1e-15, below Adam's epsilon) does not take.
        // Measured by the multi-batch replay: 0.32 relative after one epoch of two steps
        // without this line, 0 with it.
        if objective.shift_invariant() {
            grads
                .get_or_alloc_mut(&model.net.3.3.bias)
                .map_err(|e| LearnError::invalid("training", format!("{e:?}")))?
                .fill(0.0);
        }
        let grad = std::mem::take(&mut *captured.lock().expect("the backward pass is done"));
        let trajectory_costs = costs
            .state_values()
            .chunks_exact(WAYPOINTS)
            .map(|r| r.iter().sum())
            .collect();
        Ok((
            StepLoss {
                loss: loss.terms,
                grad,
                proposal: loss.proposal,
                costs: trajectory_costs,
            },
            grads,
        ))
    }

    /// One optimisation step on a batch: loss, gradients, Adam update. `grads` is a reused
    /// gradient buffer (allocated on first use).
    pub fn step(
        &self,
        model: &mut RewardModel,
        opt: &mut Optimiser,
        grads: &mut Option<Gradients<f32, Cpu>>,
        batch: &[Demo],
        samples: &[Demo],
        draws: &mut dyn Draws,
    ) -> Result<StepLoss> {
        let g = grads.take().unwrap_or_else(|| model.net.alloc_grads());
        let (loss, mut g) = self.loss_and_gradients(model, g, batch, samples, draws)?;
        opt.update(&mut model.net, &g)
            .map_err(|e| LearnError::invalid("optimizer", format!("{e:?}")))?;
        model.net.zero_grads(&mut g);
        *grads = Some(g);
        Ok(loss)
    }

    /// One epoch over `demos`: visited in the draws' order in mini-batches of `batch_size`,
    /// each with its contrast samples; returns the mean losses over the batches.
    pub fn epoch(
        &self,
        model: &mut RewardModel,
        opt: &mut Optimiser,
        grads: &mut Option<Gradients<f32, Cpu>>,
        demos: &[Demo],
        draws: &mut dyn Draws,
    ) -> Result<EpochLoss> {
        let order = draws.begin_epoch(demos.len());
        if order.len() != demos.len() || order.iter().any(|i| *i >= demos.len()) {
            return Err(LearnError::invalid(
                "training",
                format!(
                    "the epoch's order does not index the {} demonstrations",
                    demos.len()
                ),
            ));
        }
        let mut steps = Vec::with_capacity(order.len().div_ceil(self.batch_size.max(1)));
        for (b, chunk) in order.chunks(self.batch_size.max(1)).enumerate() {
            let batch: Vec<Demo> = chunk.iter().map(|i| demos[*i]).collect();
            let samples = if self.method.objective.batch().contrast {
                draws.contrast(b, batch.len())
            } else {
                Vec::new()
            };
            let s = self.step(model, opt, grads, &batch, &samples, draws)?;
            steps.push(StepTerms {
                demos: batch.len(),
                samples: samples.len(),
                loss: s.loss.total,
                irl: s.loss.irl,
                mask: s.loss.mask,
            });
        }
        let mean = |f: fn(&StepTerms) -> f64| {
            (steps.iter().map(f).sum::<f64>() / steps.len().max(1) as f64) as f32
        };
        Ok(EpochLoss {
            loss: mean(|t| t.loss),
            irl: mean(|t| t.irl),
            mask: mean(|t| t.mask),
            steps,
        })
    }

    /// A training phase: Adam at `lr` for `epochs` epochs over `demos`; `after_epoch` sees each
    /// finished epoch (1-based), the model and its losses. A non-finite loss stops the phase with
    /// an error naming the epoch.
    pub fn train(
        &self,
        model: &mut RewardModel,
        demos: &[Demo],
        epochs: usize,
        lr: f64,
        draws: &mut dyn Draws,
        after_epoch: &mut dyn FnMut(usize, &RewardModel, &EpochLoss) -> Result<()>,
    ) -> Result<()> {
        if demos.is_empty() {
            return Err(LearnError::invalid(
                "training",
                "no demonstration to train on",
            ));
        }
        let mut opt = Adam::new(
            &model.net,
            AdamConfig {
                lr,
                ..Default::default()
            },
        );
        let mut grads = None;
        for epoch in 1..=epochs {
            let loss = self
                .epoch(model, &mut opt, &mut grads, demos, draws)
                .map_err(|e| match e {
                    LearnError::NonFinite { phase, value, .. } => LearnError::NonFinite {
                        phase,
                        epoch,
                        value,
                    },
                    other => other,
                })?;
            after_epoch(epoch, model, &loss)?;
        }
        Ok(())
    }
}
