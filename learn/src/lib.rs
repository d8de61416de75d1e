//! mirl-learn: language encoders, mask sources, the language-conditioned reward model, its
//! losses, training and metrics. Built on the datasets of `mirl-sim`; knows nothing of sweeps or
//! result files.

#![warn(missing_docs)]

pub mod disambiguate;
pub mod encoder;
pub mod error;
pub mod frozen;
pub mod fused;
pub mod instructions;
pub mod llm;
pub mod loss;
pub mod masks;
pub mod method;
pub mod metrics;
#[cfg(feature = "minilm")]
pub mod minilm;
pub mod model;
pub mod network;
pub mod prompts;
pub mod recorded;
pub mod replies;
pub mod train;
pub mod trainer;

pub use error::{LearnError, Result};

use std::path::Path;

/// Writes `bytes` to `path` through a temporary sibling file and a rename.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| LearnError::io(parent, e))?;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    // A name of its own per writer, so concurrent writers of one path (two runs caching the same
    // LLM answer) never rename each other's half-written file.
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = path.with_file_name(format!(".{name}.{}-{n}.tmp", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| LearnError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| LearnError::io(path, e))
}
