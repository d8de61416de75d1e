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

/// The one atomic file writer of the workspace (it lives in the lowest crate, `mirl-sim`).
pub use mirl_sim::dataset::write_atomically;
