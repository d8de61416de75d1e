//! What a run is and what it leaves on disk: run specifications, results and their files
//! (`results`), and the names of methods and phases in tables and figures (`labels`).

pub mod labels;
pub mod results;
