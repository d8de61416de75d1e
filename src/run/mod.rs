//! Assembling and executing runs: a run's parts from a scenario and the one run assembler
//! (`assemble`), plans, sweeps and Slurm arrays (`sweep`), the LLM set-up a run needs (`llm`) and
//! the progress of long work (`progress`). Runs nothing of the analysis: `mirl sweep` reports
//! after the sweep.

mod assemble;
mod llm;
mod progress;
mod sweep;

pub(crate) use assemble::instruction_files;
pub use assemble::{
    RunParts, SIM_SPLIT, load_dataset, load_scenario, make_encoder, make_method, preference_split,
};
pub use llm::{LlmDisambiguator, LlmOptions, LlmSetup};
pub use progress::{
    Display, LINE_STEP_PERCENT, MIN_LINE_INTERVAL, Progress, TrainingProgress, human_duration,
    set_quiet,
};
pub use sweep::{
    Quiet, RunChoice, SweepOutcome, TaskLine, dataset_for, emit_slurm, execute,
    generate_with_progress, plan, run_task, single_run, sweep,
};
