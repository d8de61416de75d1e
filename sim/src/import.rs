//! Importers of trajectory sets recorded elsewhere into this project's dataset format: the
//! release's real-robot layout (RQ3) and `states19`, any (N, 21, 19) array of states with a JSON
//! description, so users can bring their own trajectories. Everything is validated before a
//! dataset exists; writing it is [`Dataset::write`]'s atomic rename.

use crate::dataset::{
    Dataset, DatasetSpec, Demonstrations, Origin, PairRecord, Split, TrajectorySet,
};
use crate::error::{Result, SimError};
use crate::features::{
    FeatureParams, FeatureScaling, FeatureVector, HumanFeature, trajectory_features,
};
use crate::npy::{self, NdArray};
use crate::preferences::Preference;
use crate::real::{RealRobotData, RealTrajectories, real_feature_params};
use crate::robot::NUM_JOINTS;
use crate::scene::ObjectConfig;
use crate::state::{StateLayout, WAYPOINTS};
use crate::trajectory::GenerationStats;
use serde::Deserialize;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::Path;

/// The layouts `mirl import` reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// The release's real-robot directory (`filtered_trajs.npy`, `filtered_data_dict.json`,
    /// `split_indices.json`, `demo_indices.json`, `test_paired_trajs.npy`).
    RealRobot,
    /// `states.npy` (N, 21, 19), optional `joints.npy` (N, 21, 7) and `description.json`.
    States19,
}

impl Layout {
    /// The layout's name (`real-robot`, `states19`).
    pub fn name(&self) -> &'static str {
        match self {
            Layout::RealRobot => "real-robot",
            Layout::States19 => "states19",
        }
    }

    /// The files of `dir` the layout reads, in reading order (for the origin's checksum).
    pub fn files(&self) -> &'static [&'static str] {
        match self {
            Layout::RealRobot => &[
                "filtered_trajs.npy",
                "filtered_data_dict.json",
                "split_indices.json",
                "demo_indices.json",
                "test_paired_trajs.npy",
            ],
            Layout::States19 => &["states.npy", "joints.npy", "description.json"],
        }
    }
}

impl std::str::FromStr for Layout {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "real-robot" => Ok(Layout::RealRobot),
            "states19" => Ok(Layout::States19),
            other => Err(format!(
                "unknown layout {other:?} (known: real-robot, states19)"
            )),
        }
    }
}

/// SHA-256 over the SHA-256 of the layout's files present in `dir`.
pub fn source_sha256(layout: Layout, dir: &Path) -> Result<String> {
    let mut all = Sha256::new();
    for f in layout.files() {
        let path = dir.join(f);
        if !path.exists() {
            continue;
        }
        let bytes = std::fs::read(&path).map_err(|e| SimError::io(&path, e))?;
        all.update(Sha256::digest(&bytes));
    }
    Ok(all.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// Reads `dir` in `layout` into a dataset (nothing is written).
pub fn import(layout: Layout, dir: &Path) -> Result<Dataset> {
    let mut dataset = match layout {
        Layout::RealRobot => from_real_robot(&RealRobotData::load(dir)?)?,
        Layout::States19 => from_states19(dir)?,
    };
    dataset.origin = Some(Origin {
        layout: layout.name().to_string(),
        source: dir.display().to_string(),
        sha256: source_sha256(layout, dir)?,
    });
    Ok(dataset)
}

/// A trajectory set of `states` and `joints`; one object configuration per distinct (human,
/// laptop) position at the first waypoint; one pair record per `group` consecutive trajectories.
fn trajectory_set(
    states: NdArray<f32>,
    joints: NdArray<f32>,
    orientations: &[[[f64; 4]; 2]],
    group: usize,
    params: &FeatureParams,
) -> TrajectorySet {
    let n = states.shape[0];
    let per = WAYPOINTS * StateLayout::DIM;
    let traj = |i: usize| &states.data[i * per..(i + 1) * per];
    let mut configs: Vec<ObjectConfig> = Vec::new();
    let mut pairs = Vec::new();
    for first in (0..n).step_by(group) {
        let s = traj(first);
        let pos = |r: std::ops::Range<usize>| -> [f64; 3] {
            std::array::from_fn(|k| f64::from(s[r.start + k]))
        };
        let config = ObjectConfig {
            human: pos(StateLayout::HUMAN),
            laptop: pos(StateLayout::LAPTOP),
        };
        let index = match configs.iter().position(|c| *c == config) {
            Some(i) => i,
            None => {
                configs.push(config);
                configs.len() - 1
            }
        };
        let last = &traj(first)[(WAYPOINTS - 1) * StateLayout::DIM..];
        let eef = |row: &[f32]| -> [f64; 3] { std::array::from_fn(|k| f64::from(row[k])) };
        let count = group.min(n - first);
        pairs.push(PairRecord {
            config: index,
            start: eef(s),
            goal: eef(last),
            first_trajectory: first,
            trajectories: count,
            orientations: orientations[first..first + count].to_vec(),
        });
    }
    let features = (0..n)
        .map(|i| trajectory_features(traj(i), params))
        .collect();
    TrajectorySet {
        configs,
        pairs,
        states,
        joints,
        features,
        stats: GenerationStats::default(),
    }
}

/// Recorded demonstrations as a (preferences, max count) array padded with -1.
fn recorded_demos(demos: &BTreeMap<Preference, Vec<usize>>) -> Demonstrations {
    let per = demos.values().map(Vec::len).max().unwrap_or(0);
    let mut data = Vec::with_capacity(demos.len() * per);
    for list in demos.values() {
        data.extend(list.iter().map(|i| *i as i64));
        data.extend(std::iter::repeat_n(-1, per - list.len()));
    }
    Demonstrations {
        beta: 0.0,
        preferences: demos.keys().copied().collect(),
        indices: NdArray {
            shape: vec![demos.len(), per],
            data,
        },
        recorded: true,
    }
}

fn spec_for(train: &TrajectorySet, test: &TrajectorySet, demos: &Demonstrations) -> DatasetSpec {
    let mut spec = DatasetSpec {
        configs: train.configs.len(),
        test_configs: test.configs.len(),
        ..DatasetSpec::default()
    };
    spec.demonstrations.per_preference = demos.indices.shape[1];
    spec
}

fn fit_scaling(set: &TrajectorySet, train: &[usize]) -> Result<FeatureScaling> {
    let fitting: Vec<FeatureVector> = train.iter().map(|i| set.features[*i]).collect();
    FeatureScaling::fit(&fitting)
}

/// The release's real-robot data: every trajectory in the training set (split: the release's
/// 802 train, 384 held out), the 165 test pairs as the test set, the recorded demonstrations,
/// features with table height 0 and the recorded human, scaled on the 802.
pub fn from_real_robot(data: &RealRobotData) -> Result<Dataset> {
    let params = real_feature_params();
    let RealTrajectories {
        states,
        joints,
        orientations,
    } = data.trajectories.clone();
    let train = trajectory_set(states, joints, &orientations, 1, &params);
    let p = data.test_pairs.clone();
    let test = trajectory_set(p.states, p.joints, &p.orientations, 2, &params);
    let split = Split {
        train: data.train.clone(),
        validation: data.test.clone(),
    };
    for (k, i) in data.demos.values().flatten().enumerate() {
        if !split.train.contains(i) {
            return Err(SimError::Json {
                path: data.dir.join("demo_indices.json"),
                message: format!("demonstration {k}: trajectory {i} is not a training trajectory"),
            });
        }
    }
    let scaling = fit_scaling(&train, &split.train)?;
    let demos = recorded_demos(&data.demos);
    Ok(Dataset {
        spec: spec_for(&train, &test, &demos),
        seed: 0,
        train,
        test,
        split,
        scaling,
        demos,
        feature_params: params,
        origin: None,
    })
}

/// `description.json` of the `states19` layout.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Description {
    /// Training trajectories (the demonstration pool and the scaling's fitting set).
    train: Vec<usize>,
    /// Test pairs: two trajectories of the same start and goal each.
    test_pairs: Vec<[usize; 2]>,
    /// Recorded demonstrations per preference key (training trajectories).
    #[serde(default)]
    demos: BTreeMap<String, Vec<usize>>,
    /// Height of the table surface (default 0, as on the real robot).
    #[serde(default)]
    table_height: f64,
}

fn read_states(path: &Path) -> Result<NdArray<f32>> {
    let shape = [None, Some(WAYPOINTS), Some(StateLayout::DIM)];
    match npy::read_shaped::<f32>(path, &shape) {
        Ok(a) => Ok(a),
        Err(first) => match npy::read_shaped::<f64>(path, &shape) {
            Ok(a) => Ok(NdArray {
                shape: a.shape,
                data: a.data.iter().map(|v| *v as f32).collect(),
            }),
            Err(_) => Err(first),
        },
    }
}

/// How far the rotation part of a state may be from orthonormal.
pub const ROTATION_TOLERANCE: f64 = 1e-3;

/// `states.npy` of a `states19` directory: finite, each rotation orthonormal (errors name the
/// trajectory, waypoint and field).
fn read_checked_states(states_path: &Path) -> Result<NdArray<f32>> {
    let states = read_states(states_path)?;
    let bad_npy = |message: String| SimError::Npy {
        path: states_path.to_path_buf(),
        message,
    };
    for (k, row) in states.data.chunks_exact(StateLayout::DIM).enumerate() {
        let (i, w) = (k / WAYPOINTS, k % WAYPOINTS);
        if let Some(f) = row.iter().position(|v| !v.is_finite()) {
            return Err(bad_npy(format!(
                "trajectory {i}, waypoint {w}: {} is {}",
                StateLayout::NAMES[f],
                row[f]
            )));
        }
        let r = |j: usize, c: usize| f64::from(row[StateLayout::rotation(j, c)]);
        for a in 0..3 {
            for b in 0..3 {
                let dot: f64 = (0..3).map(|j| r(j, a) * r(j, b)).sum();
                let want = if a == b { 1.0 } else { 0.0 };
                if (dot - want).abs() > ROTATION_TOLERANCE {
                    return Err(bad_npy(format!(
                        "trajectory {i}, waypoint {w}: the rotation is not orthonormal (columns {a} . {b} = {dot:.5})"
                    )));
                }
            }
        }
    }
    Ok(states)
}

/// `joints.npy` of a `states19` directory for `n` trajectories (zeros when absent), finite.
fn read_checked_joints(joints_path: &Path, n: usize) -> Result<NdArray<f32>> {
    let joints = if joints_path.exists() {
        npy::read_shaped::<f32>(joints_path, &[Some(n), Some(WAYPOINTS), Some(NUM_JOINTS)])?
    } else {
        NdArray {
            shape: vec![n, WAYPOINTS, NUM_JOINTS],
            data: vec![0.0; n * WAYPOINTS * NUM_JOINTS],
        }
    };
    if let Some(k) = joints.data.iter().position(|v| !v.is_finite()) {
        return Err(SimError::Npy {
            path: joints_path.to_path_buf(),
            message: format!(
                "trajectory {}, waypoint {}: joint {} is {}",
                k / (WAYPOINTS * NUM_JOINTS),
                k / NUM_JOINTS % WAYPOINTS,
                k % NUM_JOINTS + 1,
                joints.data[k]
            ),
        });
    }
    Ok(joints)
}

/// `description.json` of a `states19` directory of `n` trajectories, every index checked, and
/// its demonstrations by preference.
fn read_description(
    desc_path: &Path,
    n: usize,
) -> Result<(Description, BTreeMap<Preference, Vec<usize>>)> {
    let text = std::fs::read_to_string(desc_path).map_err(|e| SimError::io(desc_path, e))?;
    let desc: Description = serde_json::from_str(&text).map_err(|e| SimError::Json {
        path: desc_path.to_path_buf(),
        message: e.to_string(),
    })?;
    let bad = |message: String| SimError::Json {
        path: desc_path.to_path_buf(),
        message,
    };
    if !desc.table_height.is_finite() {
        return Err(bad(format!("table_height is {}", desc.table_height)));
    }
    let check = |what: String, i: usize| -> Result<()> {
        if i >= n {
            return Err(bad(format!(
                "{what} = {i} is not below the {n} trajectories of states.npy"
            )));
        }
        Ok(())
    };
    for (k, i) in desc.train.iter().enumerate() {
        check(format!("train[{k}]"), *i)?;
    }
    if desc.train.is_empty() {
        return Err(bad("train is empty".into()));
    }
    if desc.test_pairs.is_empty() {
        return Err(bad("test_pairs is empty".into()));
    }
    for (k, pair) in desc.test_pairs.iter().enumerate() {
        for (side, i) in pair.iter().enumerate() {
            check(format!("test_pairs[{k}][{side}]"), *i)?;
        }
    }
    let mut demos = BTreeMap::new();
    for (key, list) in &desc.demos {
        let p = Preference::from_key(key)
            .ok_or_else(|| bad(format!("demos: {key:?} is not a preference key")))?;
        for (k, i) in list.iter().enumerate() {
            check(format!("demos.{key}[{k}]"), *i)?;
            if !desc.train.contains(i) {
                return Err(bad(format!(
                    "demos.{key}[{k}] = {i} is not a training trajectory"
                )));
            }
        }
        demos.insert(p, list.clone());
    }
    Ok((desc, demos))
}

/// A `states19` directory: `states.npy` (N, 21, 19, f4 or f8) in this project's state layout,
/// optional `joints.npy` (N, 21, 7; zeros when absent, which only the geometric disambiguator's
/// reference paths need) and `description.json` (`train`, `test_pairs`, `demos`,
/// `table_height`). Errors name the file, trajectory, waypoint and field.
pub fn from_states19(dir: &Path) -> Result<Dataset> {
    let states = read_checked_states(&dir.join("states.npy"))?;
    let n = states.shape[0];
    let joints = read_checked_joints(&dir.join("joints.npy"), n)?;
    let (desc, demos) = read_description(&dir.join("description.json"), n)?;
    let params = FeatureParams {
        table_height: desc.table_height,
        human: HumanFeature::Scene,
    };
    // Orientations are recorded from the states' rotation (as quaternions).
    let per = WAYPOINTS * StateLayout::DIM;
    let orientation = |i: usize, w: usize| -> [f64; 4] {
        let row = &states.data[i * per + w * StateLayout::DIM..];
        rotation_quaternion(std::array::from_fn(|j| {
            std::array::from_fn(|c| f64::from(row[StateLayout::rotation(j, c)]))
        }))
    };
    let orientations: Vec<[[f64; 4]; 2]> = (0..n)
        .map(|i| [orientation(i, 0), orientation(i, WAYPOINTS - 1)])
        .collect();
    let picked: Vec<usize> = desc.test_pairs.iter().flatten().copied().collect();
    let pick = |a: &NdArray<f32>, width: usize| NdArray {
        shape: vec![picked.len(), WAYPOINTS, width],
        data: picked
            .iter()
            .flat_map(|i| a.data[i * WAYPOINTS * width..(i + 1) * WAYPOINTS * width].to_vec())
            .collect(),
    };
    let test_orientations: Vec<[[f64; 4]; 2]> = picked.iter().map(|i| orientations[*i]).collect();
    let test = trajectory_set(
        pick(&states, StateLayout::DIM),
        pick(&joints, NUM_JOINTS),
        &test_orientations,
        2,
        &params,
    );
    let mut train_idx = desc.train.clone();
    train_idx.sort_unstable();
    train_idx.dedup();
    let validation: Vec<usize> = (0..n)
        .filter(|i| train_idx.binary_search(i).is_err())
        .collect();
    let train = trajectory_set(states, joints, &orientations, 1, &params);
    let scaling = fit_scaling(&train, &train_idx)?;
    let demos = recorded_demos(&demos);
    Ok(Dataset {
        spec: spec_for(&train, &test, &demos),
        seed: 0,
        train,
        test,
        split: Split {
            train: train_idx,
            validation,
        },
        scaling,
        demos,
        feature_params: params,
        origin: None,
    })
}

/// The unit quaternion (x, y, z, w) of a rotation matrix (row-major, as in the state).
pub fn rotation_quaternion(r: [[f64; 3]; 3]) -> [f64; 4] {
    let trace = r[0][0] + r[1][1] + r[2][2];
    let q = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        [
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
            0.25 * s,
        ]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [
            0.25 * s,
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[2][1] - r[1][2]) / s,
        ]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [
            (r[0][1] + r[1][0]) / s,
            0.25 * s,
            (r[1][2] + r[2][1]) / s,
            (r[0][2] - r[2][0]) / s,
        ]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            0.25 * s,
            (r[1][0] - r[0][1]) / s,
        ]
    };
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / norm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::real::quaternion_rotation;

    #[test]
    fn quaternions_round_trip_through_rotations() {
        for q in [
            [0.0, 0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 0.0],
            [0.5, -0.5, 0.5, 0.5],
            [0.1, 0.7, -0.2, 0.676],
        ] {
            let n = q.iter().map(|v: &f64| v * v).sum::<f64>().sqrt();
            let q = q.map(|v| v / n);
            let back = rotation_quaternion(quaternion_rotation(q));
            // q and -q are the same rotation.
            let dot: f64 = q.iter().zip(back).map(|(a, b)| a * b).sum();
            assert!((dot.abs() - 1.0).abs() < 1e-9, "{q:?} -> {back:?}");
        }
    }
}
