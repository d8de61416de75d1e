//! The 19-dimensional state of one waypoint and its named layout.
//!
//! `[eef x, y, z, R00, R01, R02, R10, R11, R12, R20, R21, R22, human x, y, z, laptop x, y, z,
//! table]`, R row-major (R_ji = component of the hand's local axis i along world axis j). All
//! code outside this module names dimensions through [`StateLayout`], never by number.

use crate::robot::HandPose;
use crate::scene::{ObjectConfig, TABLE_CENTRE};
use std::ops::Range;

/// Number of waypoints of every trajectory (10 s horizon, 0.5 s step).
pub const WAYPOINTS: usize = 21;

/// The named layout of the 19-d state.
pub struct StateLayout;

impl StateLayout {
    /// Number of state dimensions.
    pub const DIM: usize = 19;
    /// End-effector position x, y, z.
    pub const EEF_POSITION: Range<usize> = 0..3;
    /// End-effector x.
    pub const EEF_X: usize = 0;
    /// End-effector y.
    pub const EEF_Y: usize = 1;
    /// End-effector z.
    pub const EEF_Z: usize = 2;
    /// Hand rotation matrix, row-major.
    pub const EEF_ROTATION: Range<usize> = 3..12;
    /// Human position x, y, z.
    pub const HUMAN: Range<usize> = 12..15;
    /// Human x.
    pub const HUMAN_X: usize = 12;
    /// Human y.
    pub const HUMAN_Y: usize = 13;
    /// Laptop position x, y, z.
    pub const LAPTOP: Range<usize> = 15..18;
    /// Laptop x.
    pub const LAPTOP_X: usize = 15;
    /// Laptop y.
    pub const LAPTOP_Y: usize = 16;
    /// The table slot (the simulation stores the table centre's x, -0.65; real data stores 0).
    pub const TABLE: usize = 18;

    /// Index of rotation element R_row,col.
    pub const fn rotation(row: usize, col: usize) -> usize {
        3 + 3 * row + col
    }

    /// Short name of every dimension, in order.
    pub const NAMES: [&'static str; 19] = [
        "eef_x", "eef_y", "eef_z", "R00", "R01", "R02", "R10", "R11", "R12", "R20", "R21", "R22",
        "human_x", "human_y", "human_z", "laptop_x", "laptop_y", "laptop_z", "table",
    ];

    /// The state of one waypoint from the hand pose and the objects.
    pub fn state(hand: &HandPose, objects: &ObjectConfig) -> [f32; 19] {
        let mut s = [0f32; 19];
        for j in 0..3 {
            s[Self::EEF_POSITION.start + j] = hand.eef[j] as f32;
            for i in 0..3 {
                s[Self::rotation(j, i)] = hand.rotation.col(i)[j] as f32;
            }
            s[Self::HUMAN.start + j] = objects.human[j] as f32;
            s[Self::LAPTOP.start + j] = objects.laptop[j] as f32;
        }
        s[Self::TABLE] = TABLE_CENTRE[0] as f32;
        s
    }
}
