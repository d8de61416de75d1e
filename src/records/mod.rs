//! What a run is and what it leaves on disk: run specifications, results and their files
//! (`results`), and the names of methods and phases in tables and figures (`labels`).

mod labels;
mod results;

pub use labels::{
    CORRECTED_LLM_MASKS, DENSITIES, DisplayNames, FIG3_DEMOS, FIG3_PHASES, label, lambda_value,
    method_label, method_rank, paper_name, phase_description,
};
pub use results::{
    PlannedRun, RunResult, RunSpec, SummaryRow, Unreadable, WORLDS_FILE, Worlds, build_commit,
    display_names, load_result, load_results, write_json,
};
