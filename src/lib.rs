//! masked-irl: scenario files, dataset commands and the `mirl` command-line interface.

pub mod inspect;
pub mod scenario;
