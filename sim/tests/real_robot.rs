//! The release's real-robot data read through `mirl_sim::real`: features recomputed from the raw
//! arrays match the release's normalised test-pair features to 1e-6 and its scaling; malformed
//! files are refused naming the file, trajectory, waypoint or key. The comparisons with the
//! release's normalised features (`test_paired_features.npy`, a conformance fixture, not
//! committed) need `MIRL_REFERENCE_DATA`: `#[ignore = "needs ..."]`, run by `.ci/run`.

use mirl_sim::features::{FeatureScaling, NUM_FEATURES};
use mirl_sim::npy::{self, NdArray};
use mirl_sim::real::{RAW_DIM, RealRobotData, from_raw};
use std::path::{Path, PathBuf};

/// The reference data with its conformance fixtures; a failure naming it when unset.
fn release_data() -> PathBuf {
    std::env::var_os("MIRL_REFERENCE_DATA")
        .map(PathBuf::from)
        .expect("needs MIRL_REFERENCE_DATA (real-robot/test_paired_features.npy)")
}

#[test]
#[ignore = "needs MIRL_REFERENCE_DATA"]
fn real_robot_features_match_the_release() {
    let root = release_data();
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

/// `import` of the real-robot layout, written and read back as a dataset: the normalised test
/// features are still the release's (1e-6), the scaling is the release's, the demonstrations are
/// the 802 recorded ones, and the origin names the layout.
#[test]
#[ignore = "needs MIRL_REFERENCE_DATA"]
fn the_imported_real_robot_dataset_keeps_the_release_features() {
    use mirl_sim::dataset::Dataset;
    use mirl_sim::import::{Layout, import};
    let root = release_data();
    let dir = root.join("real-robot");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("real");
    import(Layout::RealRobot, &dir)
        .unwrap()
        .write(&out, &serde_json::json!({}))
        .unwrap();
    let (dataset, manifest) = Dataset::load(&out).unwrap();
    assert_eq!(dataset.train.len(), 1186);
    assert_eq!(
        (dataset.split.train.len(), dataset.split.validation.len()),
        (802, 384)
    );
    assert_eq!(dataset.test.len(), 330);
    assert_eq!(dataset.test.pairs.len(), 165);
    assert!(dataset.demos.recorded && manifest.demos_recorded);
    let total: usize = dataset
        .demos
        .preferences
        .iter()
        .map(|p| dataset.demos.of(p).len())
        .sum();
    assert_eq!((dataset.demos.preferences.len(), total), (50, 802));
    for p in &dataset.demos.preferences {
        for i in dataset.demos.of(p) {
            assert!(dataset.split.train.contains(&i));
        }
    }
    assert_eq!(dataset.feature_params.table_height, 0.0);
    assert_eq!(manifest.origin.as_ref().unwrap().layout, "real-robot");
    // Every training state is the release's `calc_eef_object_states` (state_dim 19) of the raw
    // waypoint [eef xyz, quaternion x y z w, 7 joints, human xyz, laptop xyz]: eef position,
    // PyBullet's getMatrixFromQuaternion (row-major, s = 2 / |q|^2), human, laptop, table 0.
    let raw = npy::read::<f32>(&dir.join("filtered_trajs.npy")).unwrap();
    assert_eq!(raw.shape, [1186, 21, RAW_DIM]);
    let states = &dataset.train.states.data;
    let mut worst = 0f64;
    for (w, (r, st)) in raw
        .data
        .chunks_exact(RAW_DIM)
        .zip(states.chunks_exact(19))
        .enumerate()
    {
        let r: Vec<f64> = r.iter().map(|v| *v as f64).collect();
        let (x, y, z, qw) = (r[3], r[4], r[5], r[6]);
        let q = 2.0 / (x * x + y * y + z * z + qw * qw);
        let rotation = [
            1.0 - q * (y * y + z * z),
            q * (x * y - z * qw),
            q * (x * z + y * qw),
            q * (x * y + z * qw),
            1.0 - q * (x * x + z * z),
            q * (y * z - x * qw),
            q * (x * z - y * qw),
            q * (y * z + x * qw),
            1.0 - q * (x * x + y * y),
        ];
        let mut want = Vec::with_capacity(19);
        want.extend_from_slice(&r[0..3]);
        want.extend_from_slice(&rotation);
        want.extend_from_slice(&r[14..17]);
        want.extend_from_slice(&r[17..20]);
        want.push(0.0);
        for (j, (a, b)) in st.iter().zip(&want).enumerate() {
            let d = (*a as f64 - b).abs();
            assert!(
                d <= 1e-5,
                "trajectory {} waypoint {} state {j}: {a} vs the release's {b}",
                w / 21,
                w % 21
            );
            worst = worst.max(d);
        }
    }
    println!("largest difference from the release's real-robot states: {worst:.1e}");
    let want =
        npy::read_shaped::<f64>(&dir.join("test_paired_features.npy"), &[Some(330), Some(5)])
            .unwrap();
    let worst = dataset
        .normalized_test_features()
        .iter()
        .flatten()
        .zip(&want.data)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst <= 1e-6, "{worst}");
    let path = dir.join("scaling_seed12345.json");
    let release =
        FeatureScaling::from_release_json(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
    for k in 0..NUM_FEATURES {
        assert!(
            (dataset.scaling.max[k] - release.max[k]).abs() <= 1e-6 * release.max[k].abs().max(1.0)
        );
    }
}

/// A `states19` directory from a few hand-made trajectories, and the ways it can be wrong.
#[test]
fn states19_directories_import_and_bad_ones_are_named() {
    use mirl_sim::dataset::Dataset;
    use mirl_sim::import::{Layout, import};
    use mirl_sim::preferences::Preference;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("mine");
    std::fs::create_dir_all(&dir).unwrap();
    let n = 8;
    let states = from_raw(&raw(n), Path::new("raw.npy")).unwrap().states;
    // Vary the end effector so the features differ.
    let mut states = states;
    for (k, v) in states.data.chunks_exact_mut(19).enumerate() {
        v[0] += 0.01 * (k % 21) as f32 * (k / 21) as f32;
        v[2] += 0.02 * (k / 21) as f32;
    }
    let write = |a: &NdArray<f32>| std::fs::write(dir.join("states.npy"), npy::encode(a)).unwrap();
    write(&states);
    let desc = |body: &str| std::fs::write(dir.join("description.json"), body).unwrap();
    desc(
        r#"{"train": [0, 1, 2, 3, 4], "test_pairs": [[5, 6], [7, 0]], "demos": {"-1_0_0_0_0": [1, 2]}, "table_height": 0.65}"#,
    );
    let dataset = import(Layout::States19, &dir).unwrap();
    assert_eq!((dataset.train.len(), dataset.test.len()), (8, 4));
    assert_eq!(dataset.split.validation, [5, 6, 7]);
    assert_eq!(
        dataset.test.trajectory_states(2),
        dataset.train.trajectory_states(7)
    );
    let p = Preference::from_key("-1_0_0_0_0").unwrap();
    assert_eq!(dataset.demos.of(&p), [1, 2]);
    assert_eq!(dataset.feature_params.table_height, 0.65);
    let out = tmp.path().join("out");
    dataset.write(&out, &serde_json::json!({})).unwrap();
    assert_eq!(Dataset::load(&out).unwrap().0.demos.of(&p), [1, 2]);

    let err = |case: &str| {
        import(Layout::States19, &dir)
            .err()
            .unwrap_or_else(|| panic!("{case}: imported"))
            .to_string()
    };
    desc(r#"{"train": [0, 9], "test_pairs": [[5, 6]]}"#);
    let e = err("index");
    assert!(
        e.contains("description.json") && e.contains("train[1] = 9"),
        "{e}"
    );
    desc(r#"{"train": [0], "test_pairs": [[5, 6]], "demos": {"-1_0_0_0_0": [3]}}"#);
    let e = err("demo");
    assert!(
        e.contains("demos.-1_0_0_0_0[0] = 3 is not a training trajectory"),
        "{e}"
    );
    desc(r#"{"train": [0], "test_pairs": [[5, 6]], "demos": {"2_0_0_0_0": [0]}}"#);
    assert!(err("key").contains("\"2_0_0_0_0\" is not a preference key"));
    desc(r#"{"train": [0], "test_pairs": [[5, 6]], "colour": 1}"#);
    assert!(err("unknown").contains("colour"));
    desc(r#"{"train": [0], "test_pairs": [[5, 6]]}"#);
    let mut bad = states.clone();
    bad.data[3 * 21 * 19 + 4 * 19 + 13] = f32::NAN;
    write(&bad);
    let e = err("nan");
    assert!(
        e.contains("states.npy") && e.contains("trajectory 3, waypoint 4") && e.contains("human_y"),
        "{e}"
    );
    let mut bad = states.clone();
    bad.data[2 * 21 * 19 + 3] = 2.0;
    write(&bad);
    let e = err("rotation");
    assert!(
        e.contains("trajectory 2, waypoint 0") && e.contains("orthonormal"),
        "{e}"
    );
    write(&NdArray {
        shape: vec![2, 21, 18],
        data: vec![0.0; 2 * 21 * 18],
    });
    let e = err("shape");
    assert!(e.contains("states.npy"), "{e}");
}
