//! The language-conditioned reward model (dfdx): a trainable Linear maps the frozen instruction
//! embedding to a 128-d condition, FiLM (gamma, beta = Linear(condition)) modulates each 19-d
//! state, and an MLP 19 -> 128 ReLU -> 256 Tanh -> 128 Tanh -> 1 gives the per-state cost. A
//! trajectory's cost is the sum over its 21 waypoints; its reward is minus that.

use crate::error::{LearnError, Result};
use dfdx::prelude::*;
use mirl_lang::encoder::EMBED_DIM;
use mirl_sim::state::{StateLayout, WAYPOINTS};
use std::path::Path;

pub use crate::network::{
    EmbedDim, EmbeddingsTensor, Network, RewardNetwork, StateDim, StatesTensor, Waypoints,
};

/// The reward model and the device it lives on.
#[derive(Clone, Debug)]
pub struct RewardModel {
    /// The dfdx device (holds the parameter-initialisation RNG).
    pub dev: Cpu,
    /// The parameters.
    pub net: Network,
}

impl RewardModel {
    /// A freshly initialised model; `seed` fixes the initial parameters.
    pub fn new(seed: u64) -> Self {
        let dev = Cpu::seed_from_u64(seed);
        let net = dev.build_module::<RewardNetwork, f32>();
        RewardModel { dev, net }
    }

    /// A states tensor from (n * 21 * 19) values.
    pub fn states(&self, data: Vec<f32>) -> StatesTensor {
        let n = data.len() / (WAYPOINTS * StateLayout::DIM);
        self.dev.tensor_from_vec(data, (n, Const, Const))
    }

    /// An embeddings tensor from (n * 384) values.
    pub fn embeddings(&self, data: Vec<f32>) -> EmbeddingsTensor {
        let n = data.len() / EMBED_DIM;
        self.dev.tensor_from_vec(data, (n, Const))
    }

    /// Per-state costs (n, 21) of `states` under the instructions embedded in `embeddings`; the
    /// tape (if any) travels with the embeddings.
    pub fn state_costs<T>(
        &self,
        states: &StatesTensor,
        embeddings: EmbeddingsTensor<T>,
    ) -> Tensor<(usize, Waypoints), f32, Cpu, T>
    where
        T: Tape<f32, Cpu> + Merge<NoneTape> + Merge<T> + Default,
    {
        // Every op here accumulates in its CPU backward (dfdx 0.13, checked): Linear (matmul
        // with beta = 1, bias broadcast-add), `with_empty_tape` on the condition used twice (both
        // Linear steps add), `broadcast_like` (a stride-0 view), mul/add (`+=`), contiguous
        // `reshape_like` (same id), the fused MLP (adds). No slice (which assigns).
        let shape = *states.shape();
        let n = shape.0;
        let condition = self.net.0.forward(embeddings);
        let gamma = self.net.1.forward(condition.with_empty_tape());
        let beta = self.net.2.forward(condition);
        let modulated = gamma.broadcast_like::<_, Axis<1>>(&shape) * states.clone()
            + beta.broadcast_like::<_, Axis<1>>(&shape);
        let rows = modulated.reshape_like(&(n * WAYPOINTS, Const::<{ StateLayout::DIM }>));
        crate::fused::mlp_costs(&self.net, &self.dev, rows).reshape_like(&(n, Const::<WAYPOINTS>))
    }

    /// Trajectory costs (no gradient) of `states` under `embeddings`.
    pub fn trajectory_costs(
        &self,
        states: &StatesTensor,
        embeddings: EmbeddingsTensor,
    ) -> Vec<f32> {
        self.state_costs(states, embeddings)
            .sum::<(usize,), Axis<1>>()
            .as_vec()
    }

    /// Saves the parameters as safetensors at `path` (through a temporary file and a rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        let tmp = path.with_extension("safetensors.tmp");
        self.net
            .save_safetensors(&tmp)
            .map_err(|e| LearnError::File {
                path: tmp.clone(),
                message: e.to_string(),
            })?;
        std::fs::rename(&tmp, path).map_err(|e| LearnError::io(path, e))
    }

    /// Loads parameters saved by [`RewardModel::save`].
    pub fn load(path: &Path) -> Result<Self> {
        let mut model = RewardModel::new(0);
        model
            .net
            .load_safetensors(path)
            .map_err(|e| LearnError::File {
                path: path.to_path_buf(),
                message: format!("not a reward-model checkpoint: {e:?}"),
            })?;
        Ok(model)
    }
}
