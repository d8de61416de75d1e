//! Typed errors of the learning crate.

use crate::phase::TrainingPhase;
use std::path::PathBuf;

/// Everything that can go wrong while reading masks, training or evaluating.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// A configuration value is missing or out of range.
    #[error("invalid value for `{key}`: {message}")]
    InvalidConfig {
        /// The offending key.
        key: String,
        /// Why it is rejected.
        message: String,
    },
    /// A file is malformed or inconsistent.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the key or index.
        message: String,
    },
    /// An I/O error on a named path.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Training produced a non-finite loss.
    #[error("{}: non-finite loss {value} at epoch {epoch}", phase.map_or("training", TrainingPhase::name))]
    NonFinite {
        /// The training phase (set by the protocol; `None` inside a step).
        phase: Option<TrainingPhase>,
        /// The epoch (1-based).
        epoch: usize,
        /// The value.
        value: f32,
    },
    /// An error from the simulator crate (dataset loading, ...).
    #[error(transparent)]
    Sim(#[from] mirl_sim::SimError),
    /// An error from the language crate (encoders, recorded LLM outputs).
    #[error(transparent)]
    Lang(#[from] mirl_lang::LangError),
}

impl LearnError {
    /// Wraps an I/O error with its path.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        LearnError::Io {
            path: path.into(),
            source,
        }
    }

    /// An invalid configuration value.
    pub fn invalid(key: impl Into<String>, message: impl Into<String>) -> Self {
        LearnError::InvalidConfig {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, LearnError>;
