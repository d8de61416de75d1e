//! mirl-learn: language encoders, mask sources, the language-conditioned reward model, its
//! losses, training and metrics. Built on the datasets of `mirl-sim`; knows nothing of sweeps or
//! result files.

#![warn(missing_docs)]
