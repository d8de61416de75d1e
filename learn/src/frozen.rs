//! A forward-only copy of the reward model for evaluation: the parameters read out of the dfdx
//! network once; the condition and FiLM per instruction, then the MLP through the fused
//! operation's forward path (no tape, no kept activations). A test checks it against dfdx.

use crate::fused::Weights;
use crate::model::{Conditioning, RewardModel};
use mirl_lang::encoder::EMBED_DIM;
use mirl_sim::state::{StateLayout, WAYPOINTS};

const D: usize = StateLayout::DIM;

/// The reward model's parameters, ready for evaluation.
#[derive(Clone, Debug)]
pub struct FrozenModel {
    conditioning: Conditioning,
    cond_w: Vec<f32>,
    cond_b: Vec<f32>,
    gamma_w: Vec<f32>,
    gamma_b: Vec<f32>,
    beta_w: Vec<f32>,
    beta_b: Vec<f32>,
    mlp: Weights,
}

/// w (out x in, row-major) x + b.
fn matvec(w: &[f32], b: &[f32], x: &[f32]) -> Vec<f32> {
    b.iter()
        .enumerate()
        .map(|(o, bias)| {
            bias + w[o * x.len()..(o + 1) * x.len()]
                .iter()
                .zip(x)
                .map(|(a, v)| a * v)
                .sum::<f32>()
        })
        .collect()
}

impl FrozenModel {
    /// Reads the parameters of `model`.
    pub fn new(model: &RewardModel) -> Self {
        let n = &model.net;
        FrozenModel {
            conditioning: model.conditioning,
            cond_w: n.0.weight.as_vec(),
            cond_b: n.0.bias.as_vec(),
            gamma_w: n.1.weight.as_vec(),
            gamma_b: n.1.bias.as_vec(),
            beta_w: n.2.weight.as_vec(),
            beta_b: n.2.bias.as_vec(),
            mlp: Weights::from_network(n),
        }
    }

    /// Trajectory costs of `states` (n x 21 x 19) under one instruction embedding.
    pub fn trajectory_costs(&self, states: &[f32], embedding: &[f32]) -> Vec<f32> {
        assert_eq!(embedding.len(), EMBED_DIM, "embedding width");
        if self.conditioning == Conditioning::None {
            return self
                .mlp
                .costs(states)
                .chunks_exact(WAYPOINTS)
                .map(|c| c.iter().sum())
                .collect();
        }
        let cond = matvec(&self.cond_w, &self.cond_b, embedding);
        let gamma = matvec(&self.gamma_w, &self.gamma_b, &cond);
        let beta = matvec(&self.beta_w, &self.beta_b, &cond);
        let x: Vec<f32> = states
            .iter()
            .enumerate()
            .map(|(k, s)| gamma[k % D] * s + beta[k % D])
            .collect();
        self.mlp
            .costs(&x)
            .chunks_exact(WAYPOINTS)
            .map(|c| c.iter().sum())
            .collect()
    }
}
