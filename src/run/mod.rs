//! Assembling and executing runs: a run's parts from a scenario and the one run assembler
//! (`assemble`), plans, sweeps and Slurm arrays (`sweep`), the LLM set-up a run needs (`llm`) and
//! the progress of long work (`progress`). Runs nothing of the analysis: `mirl sweep` reports
//! after the sweep.

pub mod assemble;
pub mod llm;
pub mod progress;
pub mod sweep;
