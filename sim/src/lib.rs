//! mirl-sim: the Franka Panda tabletop simulator and the Masked IRL dataset.
//!
//! Robot model (URDF -> rapier3d multibody), scene (parry3d shapes), inverse kinematics,
//! trajectory generation, the 19-d state, features, preferences and language, oracle masks,
//! Boltzmann demonstrations and the dataset files. It knows nothing of learning.

#![warn(missing_docs)]

pub mod dataset;
pub mod demos;
pub mod error;
pub mod features;
pub mod ik;
pub mod import;
pub mod npy;
pub mod preferences;
pub mod real;
pub mod rng;
pub mod robot;
pub mod scene;
pub mod state;
pub mod trajectory;

pub use error::{Result, SimError};
