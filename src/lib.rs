//! masked-irl: scenario files, dataset commands, sweeps, tables, figures and the `mirl`
//! command-line interface.

#![warn(missing_docs)]

pub mod analysis;
pub mod commands;
pub mod gate;
pub mod language;
pub mod records;
pub mod run;
pub mod scenario;
