//! The authors' real-robot trajectories (RQ3), read and validated: per waypoint the release's 20
//! values (eef xyz, quaternion x, y, z, w, 7 joints, human xyz, laptop xyz) become this project's
//! 19-d state (the table slot 0, as the real data stores it); features use table height 0 and
//! the recorded human position.

use crate::error::{Result, SimError};
use crate::features::{
    FeatureParams, FeatureScaling, FeatureVector, HumanFeature, trajectory_features,
};
use crate::npy::{self, NdArray};
use crate::preferences::Preference;
use crate::robot::NUM_JOINTS;
use crate::state::{StateLayout, WAYPOINTS};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Values per waypoint in the release's real-robot arrays.
pub const RAW_DIM: usize = 20;
/// Names of the raw values, for messages.
pub const RAW_NAMES: [&str; RAW_DIM] = [
    "eef_x", "eef_y", "eef_z", "quat_x", "quat_y", "quat_z", "quat_w", "joint_1", "joint_2",
    "joint_3", "joint_4", "joint_5", "joint_6", "joint_7", "human_x", "human_y", "human_z",
    "laptop_x", "laptop_y", "laptop_z",
];
/// How far from 1 a quaternion's norm may be.
pub const QUATERNION_TOLERANCE: f64 = 1e-4;

/// Feature parameters of the real robot: table height 0, the recorded human position.
pub fn real_feature_params() -> FeatureParams {
    FeatureParams {
        table_height: 0.0,
        human: HumanFeature::Scene,
    }
}

/// Trajectories as 19-d states and joint angles.
#[derive(Clone, Debug, PartialEq)]
pub struct RealTrajectories {
    /// (N, 21, 19) states.
    pub states: NdArray<f32>,
    /// (N, 21, 7) joint angles.
    pub joints: NdArray<f32>,
    /// Hand orientation (x, y, z, w) at the first and the last waypoint, per trajectory.
    pub orientations: Vec<[[f64; 4]; 2]>,
}

impl RealTrajectories {
    /// Number of trajectories.
    pub fn len(&self) -> usize {
        self.states.shape[0]
    }

    /// True when there is none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The 21 x 19 states of trajectory `i`.
    pub fn trajectory_states(&self, i: usize) -> &[f32] {
        let n = WAYPOINTS * StateLayout::DIM;
        &self.states.data[i * n..(i + 1) * n]
    }

    /// Raw features of every trajectory (real-robot parameters).
    pub fn features(&self) -> Vec<FeatureVector> {
        let params = real_feature_params();
        (0..self.len())
            .map(|i| trajectory_features(self.trajectory_states(i), &params))
            .collect()
    }
}

/// Rotation matrix (row-major, R_ji = local axis i along world axis j) of a unit quaternion.
pub fn quaternion_rotation([x, y, z, w]: [f64; 4]) -> [[f64; 3]; 3] {
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Converts a (N, 21, 20) array of the release's layout into states and joints, checking that
/// every value is finite and every quaternion is a unit one (errors name the file, trajectory,
/// waypoint and field).
pub fn from_raw(raw: &NdArray<f32>, path: &Path) -> Result<RealTrajectories> {
    if raw.shape.len() != 3 || raw.shape[1] != WAYPOINTS || raw.shape[2] != RAW_DIM {
        return Err(SimError::Npy {
            path: path.to_path_buf(),
            message: format!(
                "shape {:?}, expected (N, {WAYPOINTS}, {RAW_DIM})",
                raw.shape
            ),
        });
    }
    let n = raw.shape[0];
    let bad = |i: usize, w: usize, message: String| SimError::Npy {
        path: path.to_path_buf(),
        message: format!("trajectory {i}, waypoint {w}: {message}"),
    };
    let mut states = Vec::with_capacity(n * WAYPOINTS * StateLayout::DIM);
    let mut joints = Vec::with_capacity(n * WAYPOINTS * NUM_JOINTS);
    let mut orientations = vec![[[0.0; 4]; 2]; n];
    for (k, row) in raw.data.chunks_exact(RAW_DIM).enumerate() {
        let (i, w) = (k / WAYPOINTS, k % WAYPOINTS);
        if let Some(f) = row.iter().position(|v| !v.is_finite()) {
            return Err(bad(i, w, format!("{} is {}", RAW_NAMES[f], row[f])));
        }
        let q = [row[3], row[4], row[5], row[6]].map(f64::from);
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_TOLERANCE {
            return Err(bad(
                i,
                w,
                format!("quaternion norm {norm:.6}, not 1 within {QUATERNION_TOLERANCE}"),
            ));
        }
        if w == 0 {
            orientations[i][0] = q;
        } else if w == WAYPOINTS - 1 {
            orientations[i][1] = q;
        }
        let r = quaternion_rotation(q);
        let mut s = [0f32; StateLayout::DIM];
        s[..3].copy_from_slice(&row[..3]);
        for (j, r_row) in r.iter().enumerate() {
            for (c, v) in r_row.iter().enumerate() {
                s[StateLayout::rotation(j, c)] = *v as f32;
            }
        }
        s[StateLayout::HUMAN.start..StateLayout::HUMAN.end].copy_from_slice(&row[14..17]);
        s[StateLayout::LAPTOP.start..StateLayout::LAPTOP.end].copy_from_slice(&row[17..20]);
        s[StateLayout::TABLE] = 0.0;
        states.extend_from_slice(&s);
        joints.extend_from_slice(&row[7..14]);
    }
    Ok(RealTrajectories {
        states: NdArray {
            shape: vec![n, WAYPOINTS, StateLayout::DIM],
            data: states,
        },
        joints: NdArray {
            shape: vec![n, WAYPOINTS, NUM_JOINTS],
            data: joints,
        },
        orientations,
    })
}

/// The release's real-robot directory, read and cross-checked.
#[derive(Clone, Debug, PartialEq)]
pub struct RealRobotData {
    /// Where it was read from.
    pub dir: PathBuf,
    /// The 1186 trajectories.
    pub trajectories: RealTrajectories,
    /// The preference each trajectory was demonstrated for.
    pub preferences: Vec<Preference>,
    /// Training trajectories (802): the pool of demonstrations and the scaling's fitting set.
    pub train: Vec<usize>,
    /// Test trajectories (384).
    pub test: Vec<usize>,
    /// Recorded demonstrations per preference (`demo_indices.json`), training-set indices.
    pub demos: BTreeMap<Preference, Vec<usize>>,
    /// The 165 test pairs (330 trajectories, pairs stored consecutively).
    pub test_pairs: RealTrajectories,
}

fn read_json(path: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(path).map_err(|e| SimError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| SimError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn json_error(path: &Path, message: String) -> SimError {
    SimError::Json {
        path: path.to_path_buf(),
        message,
    }
}

fn indices(v: &Value, path: &Path, at: &str, n: usize) -> Result<Vec<usize>> {
    let list = v
        .as_array()
        .ok_or_else(|| json_error(path, format!("{at}: expected a list of indices")))?;
    list.iter()
        .enumerate()
        .map(|(k, x)| match x.as_u64() {
            Some(i) if (i as usize) < n => Ok(i as usize),
            _ => Err(json_error(
                path,
                format!("{at}[{k}]: {x} is not an index below {n}"),
            )),
        })
        .collect()
}

impl RealRobotData {
    /// Reads `filtered_trajs.npy`, `filtered_data_dict.json`, `split_indices.json`,
    /// `demo_indices.json` and `test_paired_trajs.npy` from `dir`.
    pub fn load(dir: &Path) -> Result<RealRobotData> {
        let trajs_path = dir.join("filtered_trajs.npy");
        let trajectories = from_raw(
            &npy::read_shaped::<f32>(&trajs_path, &[None, Some(WAYPOINTS), Some(RAW_DIM)])?,
            &trajs_path,
        )?;
        let n = trajectories.len();
        let dict_path = dir.join("filtered_data_dict.json");
        let dict = read_json(&dict_path)?;
        let thetas = dict
            .get("theta")
            .and_then(Value::as_array)
            .ok_or_else(|| json_error(&dict_path, "missing list `theta`".into()))?;
        if let Some((key, len)) = dict
            .as_object()
            .into_iter()
            .flatten()
            .filter_map(|(k, v)| v.as_array().map(|a| (k, a.len())))
            .find(|(_, len)| *len != n)
        {
            return Err(json_error(
                &dict_path,
                format!(
                    "`{key}` has {len} entries but {} holds {n} trajectories",
                    trajs_path.display()
                ),
            ));
        }
        let preferences = thetas
            .iter()
            .enumerate()
            .map(|(i, t)| {
                t.as_str().and_then(Preference::from_key).ok_or_else(|| {
                    json_error(
                        &dict_path,
                        format!("theta[{i}]: {t} is not a preference key"),
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let split_path = dir.join("split_indices.json");
        let split = read_json(&split_path)?;
        let field = |name: &str| -> Result<Vec<usize>> {
            let v = split
                .get(name)
                .ok_or_else(|| json_error(&split_path, format!("missing list `{name}`")))?;
            indices(v, &split_path, name, n)
        };
        let (train, test) = (field("train_indices")?, field("test_indices")?);
        let demos_path = dir.join("demo_indices.json");
        let demos_json = read_json(&demos_path)?;
        let mut demos = BTreeMap::new();
        for (key, v) in demos_json.as_object().ok_or_else(|| {
            json_error(&demos_path, "expected an object keyed by preference".into())
        })? {
            let p = Preference::from_key(key).ok_or_else(|| {
                json_error(&demos_path, format!("{key:?} is not a preference key"))
            })?;
            let list = indices(v, &demos_path, key, n)?;
            if let Some(i) = list.iter().find(|i| preferences[**i] != p) {
                return Err(json_error(
                    &demos_path,
                    format!(
                        "{key}: trajectory {i} was demonstrated for {}",
                        preferences[*i].key()
                    ),
                ));
            }
            demos.insert(p, list);
        }
        let pairs_path = dir.join("test_paired_trajs.npy");
        let test_pairs = from_raw(
            &npy::read_shaped::<f32>(&pairs_path, &[None, Some(WAYPOINTS), Some(RAW_DIM)])?,
            &pairs_path,
        )?;
        if test_pairs.len() % 2 != 0 {
            return Err(SimError::Npy {
                path: pairs_path,
                message: format!("{} trajectories, expected pairs", test_pairs.len()),
            });
        }
        Ok(RealRobotData {
            dir: dir.to_path_buf(),
            trajectories,
            preferences,
            train,
            test,
            demos,
            test_pairs,
        })
    }

    /// Min-max scaling of the raw features over the training trajectories.
    pub fn scaling(&self) -> Result<FeatureScaling> {
        let all = self.trajectories.features();
        let train: Vec<FeatureVector> = self.train.iter().map(|i| all[*i]).collect();
        FeatureScaling::fit(&train)
    }
}
