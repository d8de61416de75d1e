//! masked-irl: scenario files, dataset commands and the `mirl` command-line interface.

#![warn(missing_docs)]

pub mod inspect;
pub mod scenario;
pub mod training;
