//! Typed errors of the language crate.

use std::path::PathBuf;

/// Everything that can go wrong while encoding language or reading prompts, replies and
/// recorded LLM outputs.
#[derive(Debug, thiserror::Error)]
pub enum LangError {
    /// A configuration value is missing or out of range.
    #[error("invalid value for `{key}`: {message}")]
    InvalidConfig {
        /// The offending key.
        key: String,
        /// Why it is rejected.
        message: String,
    },
    /// An instruction has no embedding in the table in use.
    #[error(
        "instruction {text:?} is not in the embedding table {table}; add it with `mirl embed --encoder {encoder} --table {table} --add {text:?}`"
    )]
    MissingEmbedding {
        /// The instruction.
        text: String,
        /// The table file.
        table: String,
        /// The encoder that made the table.
        encoder: String,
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
    /// An error from the simulator crate.
    #[error(transparent)]
    Sim(#[from] mirl_sim::SimError),
}

impl LangError {
    /// Wraps an I/O error with its path.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        LangError::Io {
            path: path.into(),
            source,
        }
    }

    /// An invalid configuration value.
    pub fn invalid(key: impl Into<String>, message: impl Into<String>) -> Self {
        LangError::InvalidConfig {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, LangError>;
