//! End-to-end tests of `mirl generate` and `mirl inspect`.

use mirl_sim::dataset::{Dataset, read_manifest};
use mirl_sim::features::trajectory_features;
use mirl_sim::robot::PandaModel;
use mirl_sim::state::{StateLayout, WAYPOINTS};
use std::path::{Path, PathBuf};

mod common;
use common::{fails, mirl, ok};

fn generate_smoke(dir: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "generate",
        "--scenario",
        "scenarios/smoke.toml",
        "--out",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ok(&mirl(&args))
}

fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn generate_writes_a_consistent_dataset_and_inspect_reads_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("smoke");
    let stdout = generate_smoke(&dir, &[]);
    assert!(
        stdout.contains("400 training + 40 test trajectories"),
        "{stdout}"
    );

    let (dataset, manifest) = Dataset::load(&dir).unwrap();
    assert_eq!(manifest.scenario["name"], "smoke");
    assert_eq!(manifest.seed, 7);
    assert_eq!(
        dataset.train.states.shape,
        vec![400, WAYPOINTS, StateLayout::DIM]
    );
    assert_eq!(dataset.train.joints.shape, vec![400, WAYPOINTS, 7]);
    assert_eq!(
        dataset.test.states.shape,
        vec![40, WAYPOINTS, StateLayout::DIM]
    );
    assert_eq!(manifest.arrays.len(), 7);

    // Split by pair: 80 pairs, round(0.2 * 80) = 16 held out, so 80 validation trajectories.
    assert_eq!(dataset.split.validation.len(), 80);
    assert_eq!(dataset.split.train.len(), 320);
    let mut all: Vec<usize> = dataset
        .split
        .train
        .iter()
        .chain(&dataset.split.validation)
        .copied()
        .collect();
    all.sort();
    assert_eq!(all, (0..400).collect::<Vec<_>>());
    for pair in &dataset.train.pairs {
        let in_val = dataset.split.validation.contains(&pair.first_trajectory);
        for t in pair.first_trajectory..pair.first_trajectory + pair.trajectories {
            assert_eq!(
                dataset.split.validation.contains(&t),
                in_val,
                "a pair is split across train/validation"
            );
        }
    }

    // Test pairs: two trajectories of one start-goal pair, stored consecutively.
    let model = PandaModel::new().unwrap();
    for (k, pair) in dataset.test.pairs.iter().enumerate() {
        assert_eq!((pair.first_trajectory, pair.trajectories), (2 * k, 2));
        for t in [2 * k, 2 * k + 1] {
            let s = dataset.test.trajectory_states(t);
            let eef0 = &s[StateLayout::EEF_POSITION];
            let last = (WAYPOINTS - 1) * StateLayout::DIM;
            let eef1 = &s[last..last + 3];
            for j in 0..3 {
                assert!((eef0[j] as f64 - pair.start[j]).abs() < 1.1e-3);
                assert!((eef1[j] as f64 - pair.goal[j]).abs() < 1.1e-3);
            }
            // Objects in the state are the pair's configuration.
            let objects = dataset.test.configs[pair.config];
            assert_eq!(s[StateLayout::HUMAN_X], objects.human[0] as f32);
            assert_eq!(s[StateLayout::LAPTOP.start + 1], objects.laptop[1] as f32);
            assert_eq!(s[StateLayout::TABLE], -0.65);
        }
    }
    // States are the forward kinematics of the stored joints.
    let q: [f64; 7] =
        std::array::from_fn(|j| dataset.train.joints.data[5 * WAYPOINTS * 7 + 3 * 7 + j] as f64);
    let hand = model.hand_pose(&q);
    let s = &dataset.train.trajectory_states(5)[3 * StateLayout::DIM..4 * StateLayout::DIM];
    assert!((s[StateLayout::EEF_Z] as f64 - hand.eef.z).abs() < 1e-3);

    // Raw features recompute from the stored states.
    let params = dataset.spec.feature_params();
    for i in 0..dataset.train.len() {
        let f = trajectory_features(dataset.train.trajectory_states(i), &params);
        for (a, b) in f.iter().zip(&dataset.train.features[i]) {
            assert!((a - b).abs() < 1e-9);
        }
    }
    // Scaling is fitted on the training split only.
    let norm: Vec<_> = dataset
        .split
        .train
        .iter()
        .map(|i| dataset.scaling.normalize(&dataset.train.features[*i]))
        .collect();
    for k in 0..5 {
        let lo = norm.iter().map(|v| v[k]).fold(f64::INFINITY, f64::min);
        let hi = norm.iter().map(|v| v[k]).fold(f64::NEG_INFINITY, f64::max);
        assert!(lo.abs() < 1e-12 && (hi - 1.0).abs() < 1e-12);
    }
    // Demonstrations come from the training split only.
    assert_eq!(dataset.demos.indices.shape, vec![242, 3]);
    for v in &dataset.demos.indices.data {
        assert!(dataset.split.train.contains(&(*v as usize)));
    }

    let png = tmp.path().join("top.png");
    let stdout = ok(&mirl(&[
        "inspect",
        dir.to_str().unwrap(),
        "--config",
        "1",
        "--png",
        png.to_str().unwrap(),
    ]));
    assert!(
        stdout.contains("IK:") && stdout.contains("converged"),
        "{stdout}"
    );
    assert!(stdout.contains("SHA-256 verified"), "{stdout}");
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let err = fails(&mirl(&["inspect", dir.to_str().unwrap(), "--config", "9"]));
    assert!(err.contains("--config 9"), "{err}");
}

#[test]
fn same_scenario_and_seed_give_identical_files() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    // stderr is a pipe: progress as plain lines; `--quiet` silences it and changes no file.
    let loud = mirl(&[
        "generate",
        "--scenario",
        "scenarios/smoke.toml",
        "--out",
        a.to_str().unwrap(),
    ]);
    ok(&loud);
    let stderr = String::from_utf8_lossy(&loud.stderr);
    assert!(
        stderr.contains("generating smoke: ") && stderr.contains("trajectories done in"),
        "{stderr}"
    );
    let quiet = mirl(&[
        "--quiet",
        "generate",
        "--scenario",
        "scenarios/smoke.toml",
        "--out",
        b.to_str().unwrap(),
    ]);
    ok(&quiet);
    assert!(
        quiet.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&quiet.stderr)
    );
    assert_eq!(files(&a), files(&b));
    generate_smoke(&c, &["--seed", "8"]);
    let (fa, fc) = (files(&a), files(&c));
    let states = |f: &[(PathBuf, Vec<u8>)]| {
        f.iter()
            .find(|(p, _)| p.ends_with("train/states.npy"))
            .unwrap()
            .1
            .clone()
    };
    assert_ne!(states(&fa), states(&fc));
    assert_eq!(read_manifest(&c).unwrap().seed, 8);
}

#[test]
fn corrupted_arrays_are_detected() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    generate_smoke(&dir, &[]);
    let path = dir.join("test/states.npy");
    let original = std::fs::read(&path).unwrap();
    let mut bytes = original.clone();
    let n = bytes.len();
    bytes[n - 3] ^= 0x55;
    std::fs::write(&path, bytes).unwrap();
    let err = fails(&mirl(&["inspect", dir.to_str().unwrap()]));
    assert!(
        err.contains("test/states.npy") && err.contains("SHA-256"),
        "{err}"
    );
    std::fs::write(&path, original).unwrap();
    ok(&mirl(&["inspect", dir.to_str().unwrap()]));
    std::fs::remove_file(dir.join("demos.npy")).unwrap();
    let err = fails(&mirl(&["inspect", dir.to_str().unwrap()]));
    assert!(err.contains("demos.npy"), "{err}");
}

#[test]
fn bad_input_is_named_and_leaves_nothing_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let out_s = out.to_str().unwrap();
    let write = |name: &str, text: &str| {
        let p = tmp.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };

    let err = fails(&mirl(&[
        "generate",
        "--scenario",
        "no/such.toml",
        "--out",
        out_s,
    ]));
    assert!(err.contains("no/such.toml"), "{err}");

    let s = write(
        "unknown.toml",
        "name = 'x'\nseed = 1\n[dataset]\npairs = 3\n",
    );
    let err = fails(&mirl(&["generate", "--scenario", &s, "--out", out_s]));
    assert!(
        err.contains("unknown.toml") && err.contains("pairs"),
        "{err}"
    );

    let s = write(
        "range.toml",
        "name = 'x'\nseed = 1\n[dataset.generator]\nuninteresting_reject_probability = 2.0\n",
    );
    let err = fails(&mirl(&["generate", "--scenario", &s, "--out", out_s]));
    assert!(
        err.contains("dataset.generator.uninteresting_reject_probability"),
        "{err}"
    );

    let s = write("malformed.toml", "name = 'x\nseed = 1\n");
    let err = fails(&mirl(&["generate", "--scenario", &s, "--out", out_s]));
    assert!(err.contains("malformed.toml"), "{err}");

    // Generation that cannot succeed: nothing is left in the output's parent.
    let s = write(
        "impossible.toml",
        "name = 'x'\nseed = 1\n[dataset]\nconfigs = 1\npairs_per_config = 1\ntest_configs = 1\ntest_pairs_per_config = 1\n[dataset.generator]\nmin_pair_distance = 50.0\nmax_pair_attempts = 5\n",
    );
    let before: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let err = fails(&mirl(&["generate", "--scenario", &s, "--out", out_s]));
    assert!(err.contains("5 attempts"), "{err}");
    let after: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        before.len(),
        after.len(),
        "generation left files behind: {after:?}"
    );

    // A non-empty output directory is refused and left as it was.
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let err = fails(&mirl(&[
        "generate",
        "--scenario",
        "scenarios/smoke.toml",
        "--out",
        out_s,
    ]));
    assert!(err.contains("not empty") && err.contains(out_s), "{err}");
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1);

    // URDFs: malformed, and lacking a joint.
    let empty_out = tmp.path().join("fresh");
    let empty_s = empty_out.to_str().unwrap();
    let with_urdf = |urdf: &str| {
        let args = [
            "generate",
            "--scenario",
            "scenarios/smoke.toml",
            "--out",
            empty_s,
            "--urdf",
            urdf,
        ];
        fails(&mirl(&args))
    };
    let err = with_urdf(&write("broken.urdf", "<robot name='x'><link name='a'>"));
    assert!(err.contains("broken.urdf"), "{err}");
    let text = mirl_sim::robot::PANDA_URDF.replace("panda_joint5", "panda_jointX");
    let err = with_urdf(&write("nojoint.urdf", &text));
    assert!(
        err.contains("nojoint.urdf") && err.contains("panda_joint5"),
        "{err}"
    );
    assert!(!empty_out.exists());
}

#[test]
fn scenario_switches_change_generation_as_documented() {
    let tmp = tempfile::tempdir().unwrap();
    let smoke =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/smoke.toml"))
            .unwrap();
    let variant = |name: &str, dataset_keys: &str, generator_keys: &str| {
        let text = smoke
            .replace("[dataset]\n", &format!("[dataset]\n{dataset_keys}\n"))
            .replace(
                "[dataset.demonstrations]",
                &format!("[dataset.generator]\n{generator_keys}\n\n[dataset.demonstrations]"),
            );
        let path = tmp.path().join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = tmp.path().join(name);
        ok(&mirl(&[
            "generate",
            "--scenario",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]));
        Dataset::load(&out).unwrap().0
    };
    let model = PandaModel::new().unwrap();
    let within_limits = |d: &Dataset| {
        d.train.joints.data.chunks_exact(7).all(|q| {
            let q: [f64; 7] = std::array::from_fn(|j| q[j] as f64);
            // Stored as f32: allow its rounding.
            (0..7).all(|j| {
                q[j] >= model.limits().lower[j] - 1e-6 && q[j] <= model.limits().upper[j] + 1e-6
            })
        })
    };

    let default = variant("default", "", "");
    assert!(within_limits(&default));
    assert!(default.train.stats.rejected_joint_limits > 0);

    let free = variant("free", "", "joint_limits = false");
    assert_eq!(free.train.stats.rejected_joint_limits, 0);
    assert!(
        !within_limits(&free),
        "without the joint-limit check some waypoints should leave the limits"
    );

    let checked = variant("checked", "", "collision_check = true");
    let st = checked.train.stats;
    assert_eq!(
        st.penetrating_table + st.penetrating_laptop + st.penetrating_human,
        0
    );
    assert!(st.rejected_collision > 0);

    let fixed = variant("fixed", "human_feature = \"release_fixed\"", "");
    assert_eq!(
        fixed.train.states.data, default.train.states.data,
        "the switch changes features only"
    );
    let params = fixed.spec.feature_params();
    assert_eq!(params.human, mirl_sim::features::HumanFeature::ReleaseFixed);
    let differs = (0..fixed.train.len())
        .any(|i| (fixed.train.features[i][1] - default.train.features[i][1]).abs() > 1e-6);
    assert!(differs);
    for i in 0..fixed.train.len() {
        let f = trajectory_features(fixed.train.trajectory_states(i), &params);
        assert!((f[1] - fixed.train.features[i][1]).abs() < 1e-9);
        assert_eq!(fixed.train.features[i][0], default.train.features[i][0]);
    }
}

#[test]
fn unwritable_output_is_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let out = file.join("dataset");
    let err = fails(&mirl(&[
        "generate",
        "--scenario",
        "scenarios/smoke.toml",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(err.contains("a-file"), "{err}");
    let err = fails(&mirl(&[
        "generate",
        "--scenario",
        "scenarios/smoke.toml",
        "--out",
        file.to_str().unwrap(),
    ]));
    assert!(err.contains("not a directory"), "{err}");
}
