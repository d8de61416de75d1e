//! The results directories the claims read and the protocol values they select runs by
//! (Fig. 3's demonstration count and phases are `records::labels::FIG3_DEMOS` and `FIG3_PHASES`).

/// The results directory of RQ1 at the paper's protocol, 1000 pretraining epochs: Fig. 3 at 10
/// seeds and the data-factor points at the paper's 5.
pub(super) const PROTOCOL: &str = "rq1-protocol";

/// The demonstration grid at 300 pretraining epochs and 3 seeds (1 to 50 demonstrations).
pub(super) const GRID: &str = "rq1-demos";

/// The results directory RQ2's rows read: RQ2 at the paper's protocol (1000 pretraining epochs,
/// 10 seeds). `rq2/`, the same at 300 epochs and 5 seeds, sits beside it and no row reads it.
pub(super) const RQ2: &str = "rq2-protocol";

/// Demonstrations per preference on the real robot (the recorded set).
pub(super) const RQ3_DEMOS: usize = 24;

/// The results directory of RQ3 (the real robot, zero-shot).
pub(super) const RQ3: &str = "rq3";

/// The release's no-language ablations at the paper's simulation protocol, paired by seed with
/// [`PROTOCOL`].
pub(super) const NO_LANGUAGE: &str = "no-language";

/// The release's no-language ablations on the real robot, paired by seed with [`RQ3`].
pub(super) const RQ3_NO_LANGUAGE: &str = "rq3-no-language";
