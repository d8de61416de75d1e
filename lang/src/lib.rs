//! mirl-lang: the language side of Masked IRL. Language encoders (hashing, embedding tables,
//! the native all-MiniLM-L6-v2), the chat-completions client with its cache, prompts, reply
//! parsing, the release's recorded LLM outputs and the geometric disambiguator. Built on
//! `mirl-sim` (preferences, states, features); knows nothing of reward learning.

#![warn(missing_docs)]

pub mod disambiguate;
pub mod encoder;
pub mod error;
pub mod llm;
#[cfg(feature = "minilm")]
pub mod minilm;
pub mod prompts;
pub mod recorded;
pub mod replies;

pub use error::{LangError, Result};

use std::path::Path;

/// Writes `bytes` to `path` through a temporary sibling file and a rename.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| LangError::io(parent, e))?;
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
    std::fs::write(&tmp, bytes).map_err(|e| LangError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| LangError::io(path, e))
}
