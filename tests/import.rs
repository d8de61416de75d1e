//! End-to-end tests of `mirl import` (real-robot and states19 layouts), of models evaluated on
//! imported test sets (`mirl eval --data`), and of zero-shot sweeps on imported data (the RQ3
//! protocol, Fig. 5). The real-robot parts read the release's files from the repository's
//! `reference/`.

mod common;
use common::{fails, mirl, mirl_with_reference, ok, read, s, smoke_data};
use std::path::{Path, PathBuf};

/// A states19 directory made of a generated dataset's 400 training trajectories: the first 30 train,
/// pairs of the next 20 for the test, recorded demonstrations of three preferences.
fn states19_dir(data: &Path, dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::copy(data.join("train/states.npy"), dir.join("states.npy")).unwrap();
    std::fs::copy(data.join("train/joints.npy"), dir.join("joints.npy")).unwrap();
    let train: Vec<usize> = (0..30).collect();
    let pairs: Vec<[usize; 2]> = (0..10).map(|k| [30 + 2 * k, 31 + 2 * k]).collect();
    let desc = serde_json::json!({
        "train": train,
        "test_pairs": pairs,
        "demos": {"-1_0_0_0_0": [0, 3, 5, 7], "0_0_1_0_0": [1, 2, 4], "1_0_0_0_0": [8, 9]},
        "table_height": 0.65,
    });
    std::fs::write(dir.join("description.json"), desc.to_string()).unwrap();
}

#[test]
fn states19_imports_train_and_evaluate_and_bad_input_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("smoke");
    smoke_data(&data);
    let mine = tmp.path().join("mine");
    states19_dir(&data, &mine);
    let imported = tmp.path().join("imported");
    let stdout = ok(&mirl(&[
        "import",
        "--layout",
        "states19",
        s(&mine),
        "--out",
        s(&imported),
    ]));
    assert!(
        stdout.contains("400 trajectories (30 train, 370 held out), 10 test pairs, 9 recorded demonstrations of 3 preferences"),
        "{stdout}"
    );
    let manifest = read(&imported.join("manifest.json"));
    assert!(manifest.contains("\"layout\": \"states19\""), "{manifest}");
    // A model trained on the generated dataset, evaluated on the imported test set.
    let run = tmp.path().join("run");
    ok(&mirl(&[
        "train",
        "--scenario",
        "scenarios/smoke.toml",
        "--data",
        s(&data),
        "--method",
        "masked-oracle",
        "--epochs",
        "3",
        "--finetune-epochs",
        "1",
        "--out",
        s(&run),
    ]));
    let metrics = tmp.path().join("eval.json");
    let stdout = ok(&mirl(&[
        "eval",
        "--model",
        s(&run),
        "--data",
        s(&imported),
        "--out",
        s(&metrics),
    ]));
    assert!(stdout.contains("train_prefs"), "{stdout}");
    let m: serde_json::Value = serde_json::from_str(&read(&metrics)).unwrap();
    let win = m[0]["overall"]["win_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&win), "{m}");

    // Bad input: an error naming the file and the index, and no output directory.
    let bad = tmp.path().join("bad");
    states19_dir(&data, &bad);
    std::fs::write(
        bad.join("description.json"),
        r#"{"train": [0, 1], "test_pairs": [[2, 777]]}"#,
    )
    .unwrap();
    let out = tmp.path().join("never");
    let e = fails(&mirl(&[
        "import",
        "--layout",
        "states19",
        s(&bad),
        "--out",
        s(&out),
    ]));
    assert!(
        e.contains("description.json") && e.contains("test_pairs[0][1] = 777"),
        "{e}"
    );
    assert!(!out.exists(), "a failed import left {}", out.display());
    let e = fails(&mirl(&[
        "import",
        "--layout",
        "csv",
        s(&bad),
        "--out",
        s(&out),
    ]));
    assert!(
        e.contains("unknown layout") && e.contains("states19"),
        "{e}"
    );
    let e = fails(&mirl(&[
        "import",
        "--layout",
        "states19",
        s(&bad),
        "--out",
        s(&imported),
    ]));
    assert!(e.contains("not empty"), "{e}");
}

/// A zero-shot sweep (no fine-tuning) on imported data with recorded demonstrations.
fn zero_shot_scenario(dir: &Path, import: &str, train: &str, test: &str) -> PathBuf {
    let path = dir.join("zero-shot.toml");
    std::fs::write(
        &path,
        format!(
            r#"name = "zero-shot"
seed = 1

[import]
{import}

[training]
encoder = "hash"
preference_split = "listed"
train_preference_keys = [{train}]
test_preference_keys = [{test}]
lambda = 1.0
mask_repeats = 2

[training.settings]
epochs = 3
finetune_epochs = 0
demos_per_preference = 24
variance_repeats = 2

[sweep]
methods = ["lcrl", "masked-oracle"]
seeds = [1, 2]
"#
        ),
    )
    .unwrap();
    path
}

fn check_zero_shot(out: &Path) {
    let md = read(&out.join("summary.md"));
    assert!(md.contains("## Zero-shot on the test preferences"), "{md}");
    assert!(md.contains("| Masked IRL (Oracle) | 24 |"), "{md}");
    assert!(
        md.contains("## Test, zero-shot (`zero_shot`)") && !md.contains("(`finetuned`)"),
        "{md}"
    );
    assert!(out.join("figures/fig5-zero-shot-demos24.png").is_file());
    assert!(out.join("figures/fig5-zero-shot-demos24.svg").is_file());
    for entry in std::fs::read_dir(out.join("runs")).unwrap() {
        let run = read(&entry.unwrap().path());
        assert!(run.contains("\"imported\":"), "{run}");
        assert!(!run.contains("\"finetuned\""), "{run}");
    }
}

#[test]
fn a_zero_shot_sweep_imports_its_dataset_and_draws_fig5() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("smoke");
    smoke_data(&data);
    states19_dir(&data, &tmp.path().join("mine"));
    let scenario = zero_shot_scenario(
        tmp.path(),
        "layout = \"states19\"\ndir = \"mine\"",
        "\"-1_0_0_0_0\", \"0_0_1_0_0\"",
        "\"1_0_0_0_0\", \"0_1_0_0_0\"",
    );
    let out = tmp.path().join("out");
    let stdout = ok(&mirl(&[
        "sweep",
        "--scenario",
        s(&scenario),
        "--out",
        s(&out),
    ]));
    assert!(stdout.contains("4 runs run"), "{stdout}");
    check_zero_shot(&out);
    // The source changed: the imported dataset no longer matches, and the sweep says so.
    std::fs::write(
        tmp.path().join("mine/description.json"),
        r#"{"train": [0, 1, 2], "test_pairs": [[30, 31]], "demos": {"-1_0_0_0_0": [0]}}"#,
    )
    .unwrap();
    let e = fails(&mirl(&[
        "sweep",
        "--scenario",
        s(&scenario),
        "--out",
        s(&out),
    ]));
    assert!(e.contains("not imported from"), "{e}");
}

/// The release's real-robot files, from the repository's `reference/` with no variable set.
#[test]
fn the_real_robot_data_imports_and_runs_the_rq3_protocol() {
    let reference = Path::new(env!("CARGO_MANIFEST_DIR")).join("reference");
    let dir = reference.join("real-robot");
    let mirl = |args: &[&str]| mirl_with_reference(args, None);
    let tmp = tempfile::tempdir().unwrap();
    let imported = tmp.path().join("real");
    let stdout = ok(&mirl(&[
        "import",
        "--layout",
        "real-robot",
        s(&dir),
        "--out",
        s(&imported),
    ]));
    assert!(
        stdout.contains("1186 trajectories (802 train, 384 held out), 165 test pairs, 802 recorded demonstrations of 50 preferences"),
        "{stdout}"
    );
    let info = ok(&mirl(&["inspect", s(&imported)]));
    assert!(
        info.contains("imported (real-robot)") && info.contains("802 recorded"),
        "{info}"
    );
    // `mirl train` on the recorded demonstrations, `mirl eval` on the imported test pairs.
    let run = tmp.path().join("run");
    ok(&mirl(&[
        "train",
        "--scenario",
        "scenarios/paper-rq3-real.toml",
        "--data",
        s(&imported),
        "--method",
        "masked-oracle",
        "--epochs",
        "2",
        "--out",
        s(&run),
    ]));
    let metrics = read(&run.join("metrics.json"));
    assert!(
        metrics.contains("zero_shot") && !metrics.contains("finetuned"),
        "{metrics}"
    );
    let stdout = ok(&mirl(&["eval", "--model", s(&run), "--data", s(&imported)]));
    assert!(stdout.contains("test_prefs"), "{stdout}");
    // The committed RQ3 scenario's split is the release's file.
    let split: serde_json::Value =
        serde_json::from_str(&read(&reference.join("splits/real_preference_split.json"))).unwrap();
    let keys = |name: &str| -> Vec<String> {
        split[name]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| {
                t.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join("_")
            })
            .collect()
    };
    let scenario = read(Path::new("scenarios/paper-rq3-real.toml"));
    let listed = |name: &str| -> Vec<String> {
        let start = scenario.find(&format!("{name} = [")).unwrap();
        let end = start + scenario[start..].find(']').unwrap();
        scenario[start..end]
            .split('"')
            .skip(1)
            .step_by(2)
            .map(str::to_string)
            .collect()
    };
    assert_eq!(listed("train_preference_keys"), keys("train_thetas"));
    assert_eq!(listed("test_preference_keys"), keys("test_thetas"));
    // A small zero-shot sweep imported from the reference data.
    let scenario = zero_shot_scenario(
        tmp.path(),
        "layout = \"real-robot\"\ndir = \"$MIRL_REFERENCE_DATA/real-robot\"",
        "\"0_0_0_0_-1\", \"0_0_1_0_0\"",
        "\"0_0_0_1_0\", \"1_0_0_0_0\"",
    );
    let out = tmp.path().join("out");
    ok(&mirl(&[
        "sweep",
        "--scenario",
        s(&scenario),
        "--out",
        s(&out),
    ]));
    check_zero_shot(&out);
}

/// A changed or truncated file of the release's real-robot data is an error naming it, from the
/// repository's copy or from `MIRL_REFERENCE_DATA`'s, and nothing is written.
#[test]
fn a_changed_real_robot_file_is_named_and_nothing_is_imported() {
    let tmp = tempfile::tempdir().unwrap();
    let copy = tmp.path().join("reference/real-robot");
    std::fs::create_dir_all(&copy).unwrap();
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/real-robot");
    for entry in std::fs::read_dir(&source).unwrap() {
        let p = entry.unwrap().path();
        std::fs::copy(&p, copy.join(p.file_name().unwrap())).unwrap();
    }
    let dict = copy.join("filtered_data_dict.json");
    let bytes = std::fs::read(&dict).unwrap();
    std::fs::write(&dict, &bytes[..bytes.len() - 10]).unwrap();
    let out = tmp.path().join("out");
    let args = [
        "import",
        "--layout",
        "real-robot",
        s(&copy),
        "--out",
        s(&out),
    ];
    let run = mirl_with_reference(&args, Some(&tmp.path().join("reference")));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "a truncated file imported");
    assert!(
        stderr.contains("filtered_data_dict.json") && stderr.contains("changed"),
        "{stderr}"
    );
    assert!(!out.exists(), "a failed import wrote {}", out.display());
    // A scenario's `[import] dir = "$MIRL_REFERENCE_DATA/real-robot"` reads the same copy.
    let scenario = zero_shot_scenario(
        tmp.path(),
        "layout = \"real-robot\"\ndir = \"$MIRL_REFERENCE_DATA/real-robot\"",
        "\"0_0_0_0_-1\"",
        "\"0_0_0_1_0\"",
    );
    let swept = tmp.path().join("swept");
    let run = mirl_with_reference(
        &["sweep", "--scenario", s(&scenario), "--out", s(&swept)],
        Some(&tmp.path().join("reference")),
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success() && stderr.contains("filtered_data_dict.json"),
        "{stderr}"
    );
}
