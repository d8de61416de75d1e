//! The reward network's architecture and tensor shapes: the dfdx module tuple (condition,
//! FiLM gamma and beta, cost MLP) and the dimensions of states and embeddings. The model
//! (`model.rs`) and the fused cost MLP (`fused.rs`) both build on it.

use dfdx::prelude::*;
use mirl_lang::encoder::EMBED_DIM;
use mirl_sim::state::{StateLayout, WAYPOINTS};

/// Waypoints per trajectory, as a dfdx dimension.
pub type Waypoints = Const<WAYPOINTS>;
/// State width, as a dfdx dimension.
pub type StateDim = Const<{ StateLayout::DIM }>;
/// Embedding width, as a dfdx dimension.
pub type EmbedDim = Const<EMBED_DIM>;

/// The architecture, as one module tuple so that one gradient set covers every part:
/// (condition, FiLM gamma, FiLM beta, cost MLP).
pub type RewardNetwork = (
    Linear<EMBED_DIM, 128>,
    Linear<128, { StateLayout::DIM }>,
    Linear<128, { StateLayout::DIM }>,
    (
        (Linear<{ StateLayout::DIM }, 128>, ReLU),
        (Linear<128, 256>, Tanh),
        (Linear<256, 128>, Tanh),
        Linear<128, 1>,
    ),
);

/// The built network on the CPU in f32.
pub type Network = <RewardNetwork as BuildOnDevice<Cpu, f32>>::Built;

/// States of a batch of trajectories, (n, 21, 19).
pub type StatesTensor = Tensor<(usize, Waypoints, StateDim), f32, Cpu>;
/// Instruction embeddings of a batch, (n, 384).
pub type EmbeddingsTensor<T = NoneTape> = Tensor<(usize, EmbedDim), f32, Cpu, T>;
