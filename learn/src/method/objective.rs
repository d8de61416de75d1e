//! The learner's one extension point: [`RewardMethod`], a method's training loss. A method
//! says what a training batch must hold besides its demonstrations ([`BatchNeeds`]: contrast
//! samples, perturbed copies of the demonstrations on their irrelevant dimensions, alternatives
//! to each demonstration under its own instruction) and computes
//! its loss from the batch's costs as tensors on the autodiff tape ([`BatchCosts`]), so that a
//! new loss needs no hand-written gradient: the trainer runs the fused cost network, hands the
//! method its costs, and back-propagates whatever scalar it returns. How a method uses its masks
//! in the states and where they come from are facts of its registration
//! ([`super::MethodInfo`]).
//!
//! The tape has no second derivatives (dfdx 0.13): a loss may not differentiate a gradient.

use crate::costs::BatchCosts;
use crate::error::Result;
use crate::loss::{MaskLossForm, Proposal, Scalar};

/// What a training batch holds besides its demonstrations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BatchNeeds {
    /// Contrast samples drawn from the training trajectories under the phase's instructions
    /// (the scenario's `contrast` plan); `false`: none are drawn or evaluated.
    pub contrast: bool,
    /// Perturbed copies of each demonstration on its instruction's irrelevant dimensions.
    pub copies: Option<Copies>,
    /// Alternatives per demonstration: this many contrast trajectories evaluated under the
    /// demonstration's own instruction (with its explicit mask, for an explicit-mask method):
    /// for demonstration `d`, the trajectories of contrast samples `(d * n + r) % samples`,
    /// `r < n` (no further draw). 0: none. Needs `contrast`.
    pub alternatives: usize,
}

/// Perturbed copies of the demonstrations: `repeats` per demonstration, noise drawn as `form`
/// says on the dimensions its instruction's mask marks irrelevant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Copies {
    /// How the noise is drawn (release: N(0,1) on every irrelevant dimension; paper: U(0,1) on
    /// one at a time).
    pub form: MaskLossForm,
    /// Copies per demonstration.
    pub repeats: usize,
}

/// What a loss may read of its batch besides the costs.
#[derive(Clone, Copy, Debug)]
pub struct BatchInfo<'a> {
    /// The instruction (its index in the trainer's instructions) of each demonstration.
    pub demo_instructions: &'a [usize],
    /// The instruction of each contrast sample.
    pub sample_instructions: &'a [usize],
    /// Per demonstration, the number of dimensions its mask marks irrelevant (with copies).
    pub irrelevant_dims: &'a [usize],
    /// An importance-sampling proposal to hold fixed instead of computing it from these costs
    /// (the finite-difference checks of MaxEnt IRL's detached gradient); `None` in training.
    pub proposal: Option<&'a Proposal>,
}

/// A step's loss terms, as logs and learning curves record them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossTerms {
    /// The loss the step minimises.
    pub total: f64,
    /// The demonstrations' term: L_IRL for the MaxEnt IRL methods, a method's own fit term for
    /// the others.
    pub irl: f64,
    /// The masking (or other regularising) term before its weight; 0 without one.
    pub mask: f64,
}

/// A method's loss of one batch.
pub struct MethodLoss {
    /// The scalar to minimise, on the tape of the costs it was computed from.
    pub loss: Scalar,
    /// Its terms.
    pub terms: LossTerms,
    /// The importance-sampling proposal it used, for methods that have one.
    pub proposal: Option<Proposal>,
}

/// A method's training loss: the learner's one extension point. Registered with its facts in a
/// [`super::MethodInfo`] whose constructor builds it from the settings.
pub trait RewardMethod: Send + Sync + std::fmt::Debug {
    /// What a batch holds besides its demonstrations.
    fn batch(&self) -> BatchNeeds;

    /// True when adding one constant to every state cost leaves the loss unchanged. The
    /// trainer then sets the output bias's gradient to its exact value, 0, so that f32
    /// rounding (a sum of row gradients that cancel, ~1e-6) does not make Adam walk the bias
    /// by about the learning rate every step.
    fn shift_invariant(&self) -> bool;

    /// The loss of one batch from its costs.
    fn loss(&self, costs: &BatchCosts, batch: &BatchInfo<'_>) -> Result<MethodLoss>;
}
