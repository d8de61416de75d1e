//! The release's real-robot data read through `mirl_sim::real`: features recomputed from the raw
//! arrays match the release's normalised test-pair features to 1e-6 and its scaling; malformed
//! files are refused naming the file, trajectory, waypoint or key. The conformance test needs
//! `MIRL_REFERENCE_DATA` (skipped, with a message, when it is unset).

use mirl_sim::features::{FeatureScaling, NUM_FEATURES};
use mirl_sim::npy::{self, NdArray};
use mirl_sim::real::{RAW_DIM, RealRobotData, from_raw};
use std::path::{Path, PathBuf};

#[test]
fn real_robot_features_match_the_release() {
    let Some(root) = std::env::var_os("MIRL_REFERENCE_DATA").map(PathBuf::from) else {
        eprintln!("skipped: MIRL_REFERENCE_DATA is not set");
        return;
    };
    let dir = root.join("real-robot");
    let data = RealRobotData::load(&dir).unwrap();
    assert_eq!(data.trajectories.len(), 1186);
    assert_eq!((data.train.len(), data.test.len()), (802, 384));
    assert_eq!(data.test_pairs.len(), 330);
    assert_eq!(data.demos.values().map(Vec::len).sum::<usize>(), 802);
    let scaling = data.scaling().unwrap();
    let path = dir.join("scaling_seed12345.json");
    let release =
        FeatureScaling::from_release_json(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
    for k in 0..NUM_FEATURES {
        for (a, b) in [
            (scaling.min[k], release.min[k]),
            (scaling.max[k], release.max[k]),
        ] {
            assert!(
                (a - b).abs() <= 1e-6 * b.abs().max(1.0),
                "feature {k}: {a} vs {b}"
            );
        }
    }
    let want =
        npy::read_shaped::<f64>(&dir.join("test_paired_features.npy"), &[Some(330), Some(5)])
            .unwrap();
    let mut worst = 0f64;
    for (i, f) in data.test_pairs.features().iter().enumerate() {
        let n = scaling.normalize(f);
        let row = &want.data[i * NUM_FEATURES..(i + 1) * NUM_FEATURES];
        for (a, b) in n.iter().zip(row) {
            worst = worst.max((a - b).abs());
        }
    }
    println!("largest difference of the normalised test-pair features: {worst:.2e}");
    assert!(worst <= 1e-6, "{worst}");
}

fn raw(n: usize) -> NdArray<f32> {
    let mut data = Vec::new();
    for _ in 0..n * 21 {
        data.extend_from_slice(&[
            -0.5, 0.1, 0.9, 0.0, 0.0, 0.0, 1.0, 0.1, 0.2, 0.3, -1.5, 0.0, 1.6, 0.7, -0.4, -0.8,
            0.9, -0.6, 0.1, 0.0,
        ]);
    }
    NdArray {
        shape: vec![n, 21, RAW_DIM],
        data,
    }
}

#[test]
fn raw_arrays_become_states_and_bad_rows_are_named() {
    let p = Path::new("trajs.npy");
    let t = from_raw(&raw(2), p).unwrap();
    let s = t.trajectory_states(1);
    assert_eq!(&s[..3], &[-0.5, 0.1, 0.9]);
    // Identity rotation, human and laptop copied, table slot 0.
    assert_eq!(&s[3..12], &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    assert_eq!(&s[12..19], &[-0.4, -0.8, 0.9, -0.6, 0.1, 0.0, 0.0]);
    assert_eq!(&t.joints.data[..7], &[0.1, 0.2, 0.3, -1.5, 0.0, 1.6, 0.7]);

    let mut nan = raw(2);
    nan.data[(21 + 4) * RAW_DIM + 15] = f32::NAN;
    let e = from_raw(&nan, p).unwrap_err().to_string();
    assert!(
        e.contains("trajs.npy") && e.contains("trajectory 1, waypoint 4") && e.contains("human_y"),
        "{e}"
    );
    let mut quat = raw(1);
    quat.data[3 * RAW_DIM + 6] = 0.9;
    let e = from_raw(&quat, p).unwrap_err().to_string();
    assert!(
        e.contains("waypoint 3") && e.contains("quaternion norm"),
        "{e}"
    );
    let wrong = NdArray {
        shape: vec![1, 21, 19],
        data: vec![0.0; 21 * 19],
    };
    assert!(
        from_raw(&wrong, p)
            .unwrap_err()
            .to_string()
            .contains("(N, 21, 20)")
    );
}

#[test]
fn inconsistent_json_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("filtered_trajs.npy"), npy::encode(&raw(3))).unwrap();
    std::fs::write(d.join("test_paired_trajs.npy"), npy::encode(&raw(2))).unwrap();
    std::fs::write(
        d.join("filtered_data_dict.json"),
        r#"{"theta": ["1_0_0_0_0", "1_0_0_0_0", "0_1_0_0_0"], "split": ["train", "train"]}"#,
    )
    .unwrap();
    std::fs::write(
        d.join("split_indices.json"),
        r#"{"train_indices": [0, 1], "test_indices": [2]}"#,
    )
    .unwrap();
    std::fs::write(d.join("demo_indices.json"), r#"{"1_0_0_0_0": [0, 1]}"#).unwrap();
    let e = RealRobotData::load(d).unwrap_err().to_string();
    assert!(
        e.contains("`split` has 2 entries") && e.contains("3 trajectories"),
        "{e}"
    );
    std::fs::write(
        d.join("filtered_data_dict.json"),
        r#"{"theta": ["1_0_0_0_0", "1_0_0_0_0", "0_1_0_0_0"]}"#,
    )
    .unwrap();
    let data = RealRobotData::load(d).unwrap();
    assert_eq!(data.train, [0, 1]);
    std::fs::write(
        d.join("split_indices.json"),
        r#"{"train_indices": [0, 7], "test_indices": [2]}"#,
    )
    .unwrap();
    let e = RealRobotData::load(d).unwrap_err().to_string();
    assert!(
        e.contains("train_indices[1]") && e.contains("below 3"),
        "{e}"
    );
    std::fs::write(
        d.join("split_indices.json"),
        r#"{"train_indices": [0, 1], "test_indices": [2]}"#,
    )
    .unwrap();
    std::fs::write(d.join("demo_indices.json"), r#"{"1_0_0_0_0": [0, 2]}"#).unwrap();
    let e = RealRobotData::load(d).unwrap_err().to_string();
    assert!(
        e.contains("trajectory 2 was demonstrated for 0_1_0_0_0"),
        "{e}"
    );
}
