//! Bradley-Terry pairs: a demonstration preferred to alternatives under its own instruction.
//!
//! A reward learner from the preference-learning literature, in place of MaxEnt IRL's
//! importance-sampled partition function: each demonstration is compared with `alternatives`
//! trajectories of the training pool evaluated under the demonstration's own instruction, and
//! the probability that the demonstration is preferred follows the Bradley-Terry model on the
//! trajectory costs, `P(demo > alt) = sigmoid(scale * (c(alt) - c(demo)))`. The loss is the
//! mean negative log-likelihood of those preferences,
//! `mean softplus(scale * (c(demo) - c(alt)))`. This is the pairwise logistic (Bradley-Terry)
//! loss over trajectory returns of Christiano et al., "Deep reinforcement learning from human
//! preferences" (NeurIPS 2017), and T-REX's ranking loss (Brown et al., "Extrapolating beyond
//! suboptimal demonstrations via inverse reinforcement learning from observations", ICML 2019),
//! with the demonstrations ranked above pool trajectories, as Boltzmann demonstrations are
//! above the pool in expectation. It is conditioned on the instruction like LC-RL and uses no
//! masks. Unlike the pooled L_IRL, each comparison is made under one instruction, so a
//! demonstration is never scored against a sample of another preference.
//!
//! Its settings table `[methods.bradley-terry]`: `alternatives` (per demonstration, default 8)
//! and `scale` (the logistic's inverse temperature, default 1). The loss depends on cost
//! differences only: a constant added to every cost leaves it unchanged.

use super::info::{MaskOrigin, MaskRole, MethodFamily, MethodInfo, MethodSettings};
use super::objective::{BatchInfo, BatchNeeds, LossTerms, MethodLoss, RewardMethod};
use crate::costs::BatchCosts;
use crate::error::{LearnError, Result};
use crate::model::Conditioning;
use dfdx::prelude::*;
use serde::Deserialize;
use std::sync::Arc;

/// Its registration.
pub const BRADLEY_TERRY: MethodInfo = MethodInfo {
    id: "bradley-terry",
    name: "Bradley-Terry pairs",
    family: MethodFamily::Added,
    role: MaskRole::None,
    origin: MaskOrigin::None,
    conditioning: Conditioning::Language,
    color: (60, 160, 90),
    build,
};

/// The pairwise logistic loss of each demonstration against its alternatives.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BradleyTerry {
    /// Pool trajectories compared with each demonstration, under its instruction.
    pub alternatives: usize,
    /// Inverse temperature of the logistic.
    pub scale: f32,
}

impl Default for BradleyTerry {
    fn default() -> Self {
        BradleyTerry {
            alternatives: 8,
            scale: 1.0,
        }
    }
}

fn build(_: &MethodSettings, table: Option<&serde_json::Value>) -> Result<Arc<dyn RewardMethod>> {
    let m: BradleyTerry = match table {
        None => BradleyTerry::default(),
        Some(t) => serde_json::from_value(t.clone())
            .map_err(|e| LearnError::invalid("methods", e.to_string()))?,
    };
    if m.alternatives == 0 {
        return Err(LearnError::invalid(
            "methods.alternatives",
            "must be at least 1",
        ));
    }
    if !(m.scale.is_finite() && m.scale > 0.0) {
        return Err(LearnError::invalid(
            "methods.scale",
            format!("must be finite and > 0, got {}", m.scale),
        ));
    }
    Ok(Arc::new(m))
}

impl RewardMethod for BradleyTerry {
    fn batch(&self) -> BatchNeeds {
        BatchNeeds {
            contrast: true,
            copies: None,
            alternatives: self.alternatives,
        }
    }

    fn shift_invariant(&self) -> bool {
        true
    }

    fn loss(&self, costs: &BatchCosts, _: &BatchInfo<'_>) -> Result<MethodLoss> {
        let (nd, na) = (costs.demo_count(), costs.alternative_count());
        if nd == 0 || na != nd * self.alternatives {
            return Err(LearnError::invalid(
                "training",
                format!(
                    "bradley-terry needs {} alternatives per demonstration, the batch has {na} \
                     for {nd} (no contrast samples?)",
                    self.alternatives
                ),
            ));
        }
        let shape = (nd, self.alternatives);
        let demos = costs.demos().broadcast_like::<_, Axis<1>>(&shape);
        let alternatives = costs.alternatives().reshape_like(&shape);
        let margin = (demos - alternatives) * self.scale;
        // softplus(x) = max(x, 0) + ln(1 + e^{-|x|}), stable for any margin.
        let softplus = margin.with_empty_tape().relu() + (margin.abs().negate().exp() + 1.0).ln();
        let loss = softplus.mean::<(), _>();
        let value = loss.as_vec()[0] as f64;
        Ok(MethodLoss {
            loss,
            terms: LossTerms {
                total: value,
                irl: value,
                mask: 0.0,
            },
            proposal: None,
        })
    }
}
