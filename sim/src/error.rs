//! Typed errors of the simulator crate.

use std::path::PathBuf;

/// Everything that can go wrong while building the robot, generating or reading a dataset.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The URDF text did not parse.
    #[error("URDF {source_name}: {message}")]
    UrdfParse {
        /// File name (or `built-in`) of the URDF.
        source_name: String,
        /// What the parser said.
        message: String,
    },
    /// The URDF parsed but does not describe the arm this project needs.
    #[error("URDF {source_name}: {message}")]
    UrdfModel {
        /// File name (or `built-in`) of the URDF.
        source_name: String,
        /// What is missing or wrong, naming the joint or link.
        message: String,
    },
    /// A configuration value is out of its allowed range.
    #[error("invalid value for `{key}`: {message}")]
    InvalidConfig {
        /// Dotted key of the offending value.
        key: String,
        /// Why it is rejected.
        message: String,
    },
    /// The generator could not produce what was asked within its attempt budget.
    #[error("generation failed: {0}")]
    Generation(String),
    /// An I/O error on a named path.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory involved.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A `.npy` file is malformed or has an unexpected dtype or shape.
    #[error("{path}: {message}")]
    Npy {
        /// The file involved.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A JSON file is malformed or inconsistent with the arrays beside it.
    #[error("{path}: {message}")]
    Json {
        /// The file involved.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A dataset directory is inconsistent (missing file, checksum mismatch, ...).
    #[error("dataset {path}: {message}")]
    Dataset {
        /// The dataset directory or file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl SimError {
    /// Wraps an I/O error with the path it happened on.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SimError::Io {
            path: path.into(),
            source,
        }
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, SimError>;
