//! The five trajectory features, their min-max normalisation, and the cost of a preference.
//!
//! Features are sums over the waypoints of a trajectory, computed in f64 from states.

use crate::error::{Result, SimError};
use crate::state::StateLayout;
use serde::{Deserialize, Serialize};

/// Number of features.
pub const NUM_FEATURES: usize = 5;

/// A trajectory's five feature values, in [`Feature::ALL`] order.
pub type FeatureVector = [f64; NUM_FEATURES];

/// One of the five semantic features.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Feature {
    /// Height of the end effector above the tabletop.
    Table,
    /// Closeness of the end effector to the human (xy).
    Human,
    /// Closeness of the end effector to the laptop (xy).
    Laptop,
    /// Closeness to the human's face: like `Human` with y divided by 3.
    Proxemics,
    /// Tilt of the held cup: 1 - R20.
    Coffee,
}

impl Feature {
    /// All features, in the order of feature vectors and preference weights.
    pub const ALL: [Feature; NUM_FEATURES] = [
        Feature::Table,
        Feature::Human,
        Feature::Laptop,
        Feature::Proxemics,
        Feature::Coffee,
    ];

    /// Lower-case name (as in the release's scaling files).
    pub fn name(self) -> &'static str {
        match self {
            Feature::Table => "table",
            Feature::Human => "human",
            Feature::Laptop => "laptop",
            Feature::Proxemics => "proxemics",
            Feature::Coffee => "coffee",
        }
    }
}

/// Where the human and proxemics features take the human's position from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HumanFeature {
    /// From the state, i.e. the scene's actual human (correct).
    #[default]
    Scene,
    /// The release's fixed position (-0.2, -0.6), whatever the scene (compatibility only).
    ReleaseFixed,
}

/// The release's fixed human xy used by [`HumanFeature::ReleaseFixed`].
pub const RELEASE_FIXED_HUMAN_XY: [f64; 2] = [-0.2, -0.6];

/// Parameters of the feature functions.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureParams {
    /// Height subtracted by the table feature: 0.65 in simulation, 0 on the real robot.
    pub table_height: f64,
    /// Source of the human position.
    pub human: HumanFeature,
}

impl FeatureParams {
    /// Simulation features with the given human source.
    pub fn simulation(human: HumanFeature) -> Self {
        FeatureParams {
            table_height: 0.65,
            human,
        }
    }
}

/// Distance within which the human and laptop features grow (m).
const REACH: f64 = 0.8;

/// Raw features of one trajectory given as consecutive 19-d states.
pub fn trajectory_features<T: Copy + Into<f64>>(
    states: &[T],
    params: &FeatureParams,
) -> FeatureVector {
    let mut f = [0.0; NUM_FEATURES];
    for s in states.chunks_exact(StateLayout::DIM) {
        let g = |i: usize| -> f64 { s[i].into() };
        let (x, y, z) = (
            g(StateLayout::EEF_X),
            g(StateLayout::EEF_Y),
            g(StateLayout::EEF_Z),
        );
        let (hx, hy) = match params.human {
            HumanFeature::Scene => (g(StateLayout::HUMAN_X), g(StateLayout::HUMAN_Y)),
            HumanFeature::ReleaseFixed => (RELEASE_FIXED_HUMAN_XY[0], RELEASE_FIXED_HUMAN_XY[1]),
        };
        let (lx, ly) = (g(StateLayout::LAPTOP_X), g(StateLayout::LAPTOP_Y));
        f[0] += z - params.table_height;
        f[1] += (REACH - (x - hx).hypot(y - hy)).max(0.0);
        f[2] += (REACH - (x - lx).hypot(y - ly)).max(0.0);
        f[3] += (REACH - (x - hx).hypot(y / 3.0 - hy / 3.0)).max(0.0);
        f[4] += 1.0 - g(StateLayout::rotation(2, 0));
    }
    f
}

/// Per-feature minimum and maximum used for min-max normalisation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureScaling {
    /// Minimum of each feature over the fitting set.
    pub min: FeatureVector,
    /// Maximum of each feature over the fitting set.
    pub max: FeatureVector,
}

#[derive(Deserialize)]
struct MinMax {
    min: f64,
    max: f64,
}

impl FeatureScaling {
    /// Fits min and max over `features` (the training trajectories only).
    pub fn fit(features: &[FeatureVector]) -> Result<Self> {
        if features.is_empty() {
            return Err(SimError::InvalidConfig {
                key: "features".into(),
                message: "cannot fit a scaling on zero trajectories".into(),
            });
        }
        let mut min = [f64::INFINITY; NUM_FEATURES];
        let mut max = [f64::NEG_INFINITY; NUM_FEATURES];
        for f in features {
            for k in 0..NUM_FEATURES {
                min[k] = min[k].min(f[k]);
                max[k] = max[k].max(f[k]);
            }
        }
        Ok(FeatureScaling { min, max })
    }

    /// (f - min) / (max - min) per feature; a constant feature maps to 0.
    pub fn normalize(&self, f: &FeatureVector) -> FeatureVector {
        std::array::from_fn(|k| {
            let span = self.max[k] - self.min[k];
            if span > 0.0 {
                (f[k] - self.min[k]) / span
            } else {
                0.0
            }
        })
    }

    /// Reads the release's `scaling.json` layout: `{"table": {"min": .., "max": ..}, ...}`.
    pub fn from_release_json(text: &str, path: &std::path::Path) -> Result<Self> {
        let map: std::collections::HashMap<String, MinMax> =
            serde_json::from_str(text).map_err(|e| SimError::Json {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
        let mut min = [0.0; NUM_FEATURES];
        let mut max = [0.0; NUM_FEATURES];
        for (k, feature) in Feature::ALL.iter().enumerate() {
            let mm = map.get(feature.name()).ok_or_else(|| SimError::Json {
                path: path.to_path_buf(),
                message: format!("missing key `{}`", feature.name()),
            })?;
            min[k] = mm.min;
            max[k] = mm.max;
        }
        Ok(FeatureScaling { min, max })
    }
}

/// Cost theta . phi of normalised features under preference weights `theta`.
pub fn cost(theta: &[i8; NUM_FEATURES], normalized: &FeatureVector) -> f64 {
    theta
        .iter()
        .zip(normalized)
        .map(|(t, f)| *t as f64 * f)
        .sum()
}
