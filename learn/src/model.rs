//! The language-conditioned reward model (dfdx): a trainable Linear maps the frozen instruction
//! embedding to a 128-d condition, FiLM (gamma, beta = Linear(condition)) modulates each 19-d
//! state, and an MLP 19 -> 128 ReLU -> 256 Tanh -> 128 Tanh -> 1 gives the per-state cost. A
//! trajectory's cost is the sum over its 21 waypoints; its reward is minus that.

use crate::error::{LearnError, Result};
use dfdx::prelude::*;
use mirl_lang::encoder::EMBED_DIM;
use mirl_sim::state::{StateLayout, WAYPOINTS};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub use crate::network::{
    EmbedDim, EmbeddingsTensor, Network, RewardNetwork, StateDim, StatesTensor, Waypoints,
};

/// The reference's (PyTorch) names of the parameters, in its order: the condition Linear
/// (`cond`), the FiLM scale and shift Linears, `fc1`..`fc3` and `out`; weights (out, in).
pub const PARAMETER_NAMES: [&str; 14] = [
    "cond.weight",
    "cond.bias",
    "film_scale.weight",
    "film_scale.bias",
    "film_shift.weight",
    "film_shift.bias",
    "fc1.weight",
    "fc1.bias",
    "fc2.weight",
    "fc2.bias",
    "fc3.weight",
    "fc3.bias",
    "out.weight",
    "out.bias",
];

/// Runs `$body` with `$t` bound to the parameter tensor named `$name` (see [`PARAMETER_NAMES`]),
/// or evaluates `$unknown` for another name.
macro_rules! with_parameter {
    (ref $net:expr, $name:expr, |$t:ident| $body:expr, $unknown:expr) => {
        match $name {
            "cond.weight" => {
                let $t = &$net.0.weight;
                $body
            }
            "cond.bias" => {
                let $t = &$net.0.bias;
                $body
            }
            "film_scale.weight" => {
                let $t = &$net.1.weight;
                $body
            }
            "film_scale.bias" => {
                let $t = &$net.1.bias;
                $body
            }
            "film_shift.weight" => {
                let $t = &$net.2.weight;
                $body
            }
            "film_shift.bias" => {
                let $t = &$net.2.bias;
                $body
            }
            "fc1.weight" => {
                let $t = &$net.3.0.0.weight;
                $body
            }
            "fc1.bias" => {
                let $t = &$net.3.0.0.bias;
                $body
            }
            "fc2.weight" => {
                let $t = &$net.3.1.0.weight;
                $body
            }
            "fc2.bias" => {
                let $t = &$net.3.1.0.bias;
                $body
            }
            "fc3.weight" => {
                let $t = &$net.3.2.0.weight;
                $body
            }
            "fc3.bias" => {
                let $t = &$net.3.2.0.bias;
                $body
            }
            "out.weight" => {
                let $t = &$net.3.3.weight;
                $body
            }
            "out.bias" => {
                let $t = &$net.3.3.bias;
                $body
            }
            _ => $unknown,
        }
    };
    (mut $net:expr, $name:expr, |$t:ident| $body:expr, $unknown:expr) => {
        match $name {
            "cond.weight" => {
                let $t = &mut $net.0.weight;
                $body
            }
            "cond.bias" => {
                let $t = &mut $net.0.bias;
                $body
            }
            "film_scale.weight" => {
                let $t = &mut $net.1.weight;
                $body
            }
            "film_scale.bias" => {
                let $t = &mut $net.1.bias;
                $body
            }
            "film_shift.weight" => {
                let $t = &mut $net.2.weight;
                $body
            }
            "film_shift.bias" => {
                let $t = &mut $net.2.bias;
                $body
            }
            "fc1.weight" => {
                let $t = &mut $net.3.0.0.weight;
                $body
            }
            "fc1.bias" => {
                let $t = &mut $net.3.0.0.bias;
                $body
            }
            "fc2.weight" => {
                let $t = &mut $net.3.1.0.weight;
                $body
            }
            "fc2.bias" => {
                let $t = &mut $net.3.1.0.bias;
                $body
            }
            "fc3.weight" => {
                let $t = &mut $net.3.2.0.weight;
                $body
            }
            "fc3.bias" => {
                let $t = &mut $net.3.2.0.bias;
                $body
            }
            "out.weight" => {
                let $t = &mut $net.3.3.weight;
                $body
            }
            "out.bias" => {
                let $t = &mut $net.3.3.bias;
                $body
            }
            _ => $unknown,
        }
    };
}

fn unknown_parameter(name: &str) -> LearnError {
    LearnError::invalid(
        "parameter",
        format!("{name:?} is not one of {}", PARAMETER_NAMES.join(", ")),
    )
}

/// What the cost MLP sees: the states modulated by the instruction (FiLM), or the states alone
/// (the release's `*_no_lang` ablations: the same network with the FiLM block removed; the
/// condition and FiLM parameters are built, drawn and saved as always, and stay untouched).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Conditioning {
    /// FiLM on the instruction's condition.
    #[default]
    Language,
    /// No language: the MLP reads the (masked) states directly.
    None,
}

/// The reward model and the device it lives on.
#[derive(Clone, Debug)]
pub struct RewardModel {
    /// The dfdx device (holds the parameter-initialisation RNG).
    pub dev: Cpu,
    /// The parameters.
    pub net: Network,
    /// Whether the instruction conditions the costs.
    pub conditioning: Conditioning,
}

impl RewardModel {
    /// A freshly initialised model; `seed` fixes the initial parameters.
    pub fn new(seed: u64) -> Self {
        let dev = Cpu::seed_from_u64(seed);
        let net = dev.build_module::<RewardNetwork, f32>();
        RewardModel {
            dev,
            net,
            conditioning: Conditioning::Language,
        }
    }

    /// This model with `conditioning`.
    pub fn with_conditioning(mut self, conditioning: Conditioning) -> Self {
        self.conditioning = conditioning;
        self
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
        if self.conditioning == Conditioning::None {
            // The states alone, with the tape the embeddings carried.
            let (_, tape) = embeddings.split_tape();
            let rows = states
                .clone()
                .put_tape(tape)
                .reshape_like(&(n * WAYPOINTS, Const::<{ StateLayout::DIM }>));
            return crate::fused::mlp_costs(&self.net, &self.dev, rows)
                .reshape_like(&(n, Const::<WAYPOINTS>));
        }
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

    /// The values of parameter `name` (a [`PARAMETER_NAMES`] entry), row-major as the reference
    /// stores it.
    pub fn parameter(&self, name: &str) -> Result<Vec<f32>> {
        with_parameter!(ref self.net, name, |t| Ok(t.as_vec()), Err(unknown_parameter(name)))
    }

    /// Sets parameter `name` (a [`PARAMETER_NAMES`] entry) to `values`, row-major as the
    /// reference stores it; an unknown name or a wrong length is an error.
    pub fn set_parameter(&mut self, name: &str, values: &[f32]) -> Result<()> {
        with_parameter!(
            mut self.net,
            name,
            |t| {
                let want = t.shape().num_elements();
                if values.len() != want {
                    return Err(LearnError::invalid(
                        "parameter",
                        format!("{name} has {want} values, got {}", values.len()),
                    ));
                }
                t.copy_from(values);
                Ok(())
            },
            Err(unknown_parameter(name))
        )
    }

    /// The gradient of parameter `name` (a [`PARAMETER_NAMES`] entry) in `grads`.
    pub fn gradient(&self, grads: &Gradients<f32, Cpu>, name: &str) -> Result<Vec<f32>> {
        with_parameter!(
            ref self.net,
            name,
            |t| Ok(grads.get(t).as_vec()),
            Err(unknown_parameter(name))
        )
    }
}
