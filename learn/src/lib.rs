//! mirl-learn: mask sources, instructions, methods, the language-conditioned reward model, its
//! losses, training and metrics. Built on the datasets of `mirl-sim` and the encoders and
//! recorded LLM outputs of `mirl-lang`; knows nothing of sweeps, result files or LLM requests.

#![warn(missing_docs)]

pub mod costs;
pub mod error;
pub mod frozen;
pub mod fused;
pub mod instructions;
pub mod loss;
pub mod masks;
pub mod method;
pub mod metrics;
pub mod model;
pub mod network;
pub mod phase;
pub mod protocol;
pub mod trainer;

pub use dfdx;
pub use error::{LearnError, Result};
pub use mirl_lang::write_atomically;
