//! masked-irl: scenario files, dataset commands, sweeps, tables, figures and the `mirl`
//! command-line interface.

#![warn(missing_docs)]

pub mod assemble;
pub mod check;
pub mod claims;
pub mod commands;
pub mod curves;
pub mod efficiency;
pub mod figures;
pub mod inspect;
pub mod labels;
pub mod language;
pub mod progress;
pub mod reliability;
pub mod report;
pub mod results;
pub mod scenario;
pub mod stats;
pub mod sweep;
