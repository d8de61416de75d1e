//! End-to-end tests of `mirl train` and `mirl eval`.

mod common;
use common::{TINY_DATASET, fails, mirl, ok, s, smoke_data};
use mirl_lang::encoder::{EmbeddingTable, LanguageEncoder};
use std::path::Path;

/// `mirl eval --model RUN --data DATA --out OUT` through `command`: its stdout and the reports
/// it wrote.
fn evaluate(
    command: &dyn Fn(&[&str]) -> std::process::Output,
    run: &Path,
    data: &Path,
    out: &Path,
) -> (String, serde_json::Value) {
    let stdout = ok(&command(&[
        "eval",
        "--model",
        s(run),
        "--data",
        s(data),
        "--out",
        s(out),
    ]));
    let reports = serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap();
    (stdout, reports)
}

#[test]
fn train_then_eval_through_the_cli() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    smoke_data(&data);
    let run = tmp.path().join("run");
    let args = [
        "train",
        "--scenario",
        "scenarios/smoke.toml",
        "--data",
        s(&data),
        "--method",
        "masked-oracle",
        "--demos",
        "4",
        "--seed",
        "11",
        "--epochs",
        "4",
        "--finetune-epochs",
        "2",
        "--out",
        s(&run),
    ];
    let stdout = ok(&mirl(&args));
    assert!(
        stdout.contains("pretrain") && stdout.contains("zero_shot") && stdout.contains("finetuned"),
        "{stdout}"
    );
    for f in [
        "run.json",
        "log.jsonl",
        "metrics.json",
        "model.safetensors",
        "pretrained.safetensors",
    ] {
        assert!(run.join(f).exists(), "{f} missing");
    }
    let log = std::fs::read_to_string(run.join("log.jsonl")).unwrap();
    let epochs = log
        .lines()
        .filter(|l| l.contains("\"event\":\"epoch\""))
        .count();
    assert_eq!(epochs, 6);
    for line in log.lines() {
        serde_json::from_str::<serde_json::Value>(line).unwrap();
    }
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(record["settings"]["seed"], 11);
    assert_eq!(record["settings"]["demos_per_preference"], 4);
    assert_eq!(record["train_preferences"].as_array().unwrap().len(), 10);

    // Evaluating the saved model reproduces the run's fine-tuned test metrics.
    let (stdout, eval) = evaluate(&mirl, &run, &data, &tmp.path().join("eval.json"));
    assert!(stdout.contains("test_prefs"), "{stdout}");
    let trained: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(eval[1]["preferences"], trained[2]["preferences"]);

    // The same command and seed give the same log.
    let again = tmp.path().join("again");
    let mut args2 = args;
    args2[args2.len() - 1] = s(&again);
    ok(&mirl(&args2));
    assert_eq!(
        log,
        std::fs::read_to_string(again.join("log.jsonl")).unwrap()
    );
}

#[test]
fn bad_training_input_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    smoke_data(&data);
    let run = tmp.path().join("run");
    let base = |method: &str| {
        vec![
            "train".to_string(),
            "--scenario".into(),
            "scenarios/smoke.toml".into(),
            "--data".into(),
            s(&data).into(),
            "--method".into(),
            method.into(),
            "--epochs".into(),
            "1".into(),
            "--finetune-epochs".into(),
            "1".into(),
            "--out".into(),
            s(&run).into(),
        ]
    };
    let run_args = |args: Vec<String>| mirl(&args.iter().map(String::as_str).collect::<Vec<_>>());

    let err = fails(&run_args(base("lc-rl")));
    assert!(
        err.contains("lc-rl") && err.contains("masked-oracle"),
        "{err}"
    );

    let masks = tmp.path().join("masks.json");
    std::fs::write(&masks, "{\"1_0_0_0_0\": [1, 0, 1]}").unwrap();
    let mut args = base("explicit-llm");
    args.extend(["--llm-masks".to_string(), s(&masks).to_string()]);
    let err = fails(&run_args(args));
    assert!(
        err.contains("masks.json") && err.contains("1_0_0_0_0") && err.contains("3 values"),
        "{err}"
    );

    let mut args = base("lcrl");
    args.extend(["--demos".to_string(), "0".to_string()]);
    let err = fails(&run_args(args));
    assert!(err.contains("demos_per_preference"), "{err}");

    let mut args = base("lcrl");
    args[4] = s(&tmp.path().join("nodata")).to_string();
    let err = fails(&run_args(args));
    assert!(err.contains("nodata"), "{err}");
    assert!(!run.exists(), "a failed run left its directory");

    let err = fails(&mirl(&[
        "eval",
        "--model",
        s(&tmp.path().join("norun")),
        "--data",
        s(&data),
    ]));
    assert!(err.contains("norun"), "{err}");
}

#[test]
fn embed_writes_and_extends_a_table() {
    let tmp = tempfile::tempdir().unwrap();
    let stem = tmp.path().join("table");
    let out = ok(&mirl(&["embed", "--encoder", "hash", "--table", s(&stem)]));
    assert!(out.contains("instructions embedded"), "{out}");
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(stem.with_extension("json")).unwrap())
            .unwrap();
    let texts = index["texts"].as_array().unwrap();
    assert!(texts.iter().any(|t| t == "Stay away from the laptop."));
    assert!(texts.iter().any(|t| t == "Stay away."));
    let n = texts.len();
    ok(&mirl(&[
        "embed",
        "--encoder",
        "hash",
        "--table",
        s(&stem),
        "--add",
        "Hand me the mug.",
    ]));
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(stem.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(index["texts"].as_array().unwrap().len(), n + 1);
    let err = fails(&mirl(&["embed", "--encoder", "bert", "--table", s(&stem)]));
    assert!(err.contains("bert"), "{err}");
}

#[test]
fn the_committed_minilm_table_holds_every_scenario_instruction() {
    let stem = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/embeddings/minilm-l6-v2");
    let table = EmbeddingTable::load(&stem).unwrap();
    assert_eq!(table.index().encoder, "minilm-l6-v2");
    assert_eq!(table.index().model_sha256.len(), 64);
    for text in masked_irl::commands::scenario_instructions() {
        let e = table.encode(&text).unwrap_or_else(|e| panic!("{e}"));
        let norm = e.iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-5, "{text:?} has norm {norm}");
    }
    // A table written by one encoder is not extended by another.
    let tmp = tempfile::tempdir().unwrap();
    let copy = tmp.path().join("copy");
    table.save(&copy).unwrap();
    let err = fails(&mirl(&[
        "embed",
        "--encoder",
        "hash",
        "--table",
        s(&copy),
        "--add",
        "x.",
    ]));
    assert!(err.contains("cannot be extended"), "{err}");
}

/// Issue #3's acceptance check: on `scenarios/smoke.toml` every preset learns its train
/// preferences (pretraining win rate above 0.6). The LLM presets read the release's recorded
/// GPT-4o masks (the repository's reference/).
#[test]
fn every_preset_beats_0_6_on_the_smoke_train_preferences() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    smoke_data(&data);
    for method in [
        "lcrl",
        "explicit-oracle",
        "explicit-llm",
        "masked-oracle",
        "masked-llm",
    ] {
        let run = tmp.path().join(method);
        let args = [
            "train",
            "--scenario",
            "scenarios/smoke.toml",
            "--data",
            s(&data),
            "--method",
            method,
            "--finetune-epochs",
            "1",
            "--out",
            s(&run),
        ];
        ok(&mirl(&args));
        let metrics: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("metrics.json")).unwrap())
                .unwrap();
        let pretrain = &metrics[0];
        assert_eq!(pretrain["phase"], "pretrain");
        let win = pretrain["overall"]["win_rate"].as_f64().unwrap();
        println!("{method}: pretraining win rate {win:.3}");
        assert!(
            win > 0.6,
            "{method}: win rate {win} on the train preferences"
        );
    }
}

/// `mirl embed --encoder minilm` (feature `minilm`, model in `MIRL_MINILM_MODEL`) writes a new
/// table whose rows are the committed table's.
#[cfg(feature = "minilm")]
#[test]
#[ignore = "needs MIRL_MINILM_MODEL"]
fn embed_with_minilm_reproduces_the_committed_table() {
    let model = std::env::var_os("MIRL_MINILM_MODEL").expect("MIRL_MINILM_MODEL is set");
    let tmp = tempfile::tempdir().unwrap();
    let stem = tmp.path().join("t");
    let out = ok(&mirl(&[
        "embed",
        "--encoder",
        "minilm",
        "--model",
        model.to_str().unwrap(),
        "--table",
        s(&stem),
        "--add",
        "Hand me the mug.",
    ]));
    assert!(
        out.contains("366 instructions embedded with minilm-l6-v2"),
        "{out}"
    );
    let fresh = EmbeddingTable::load(&stem).unwrap();
    let committed = EmbeddingTable::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/embeddings/minilm-l6-v2"),
    )
    .unwrap();
    assert_eq!(fresh.index().model_sha256, committed.index().model_sha256);
    for text in ["Stay away from the laptop.", "table. laptop. coffee."] {
        assert_eq!(
            fresh.encode(text).unwrap(),
            committed.encode(text).unwrap(),
            "{text}"
        );
    }
}

/// `mirl train` assembles its run as `mirl sweep` does: with ambiguous instructions, or with
/// corrupted oracle masks, chosen on the command line it trains the sweep's run, with the
/// sweep's id and the sweep's metrics, to the bit; `mirl eval` of it reproduces them.
#[test]
fn train_trains_exactly_the_run_the_sweep_trains() {
    let tmp = tempfile::tempdir().unwrap();
    let no_reference = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_mirl"))
            .args(args)
            .env_remove("MIRL_REFERENCE_DATA")
            .output()
            .unwrap()
    };
    for (name, sweep, choice) in [
        (
            "ambiguous",
            "instructions = [\"clear\", \"ambiguous\"]",
            ["--instructions", "ambiguous"],
        ),
        (
            "noise",
            "mask_noise = [{ false_positive = 0.0, false_negative = 0.0 }, { false_positive = 0.2, false_negative = 0.0 }]",
            ["--mask-noise", "0.2,0"],
        ),
    ] {
        let scenario = tmp.path().join(format!("{name}.toml"));
        std::fs::write(
            &scenario,
            format!(
                r#"name = "{name}"
seed = 5

{TINY_DATASET}
[training]
encoder = "hash"
preference_split = "listed"
train_preference_keys = ["-1_0_0_0_0", "0_0_1_0_0"]
test_preference_keys = ["0_-1_0_0_0"]
mask_repeats = 2
lambda = 0.01

[training.settings]
epochs = 3
finetune_epochs = 2
variance_repeats = 2

[sweep]
methods = ["masked-oracle"]
seeds = [1]
demos = [2]
{sweep}
"#
            ),
        )
        .unwrap();
        let out = tmp.path().join(format!("{name}-out"));
        ok(&no_reference(&[
            "sweep",
            "--scenario",
            s(&scenario),
            "--out",
            s(&out),
        ]));
        // The sweep's two runs: the clear, uncorrupted one and the chosen one.
        let runs: Vec<serde_json::Value> = std::fs::read_dir(out.join("runs"))
            .unwrap()
            .map(|e| {
                serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap()
            })
            .collect();
        assert_eq!(runs.len(), 2, "{name}");
        let data = out.join("data");
        let train = |extra: &[&str], dir: &str| {
            let mut args = vec![
                "train",
                "--scenario",
                s(&scenario),
                "--data",
                s(&data),
                "--method",
                "masked-oracle",
                "--seed",
                "1",
                "--demos",
                "2",
            ];
            args.extend_from_slice(extra);
            let run = tmp.path().join(format!("{name}-{dir}"));
            args.extend(["--out", s(&run)]);
            let stdout = ok(&no_reference(&args));
            let record: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap())
                    .unwrap();
            let metrics: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(run.join("metrics.json")).unwrap())
                    .unwrap();
            let id = record["run_id"].as_str().unwrap().to_string();
            assert!(stdout.contains(&format!("run {id} written")), "{stdout}");
            // `mirl eval` reassembles the run (its instructions included) and reproduces its
            // fine-tuned test metrics.
            let eval_out = tmp.path().join(format!("{name}-{dir}-eval.json"));
            let (_, eval) = evaluate(&no_reference, &run, &data, &eval_out);
            assert_eq!(
                eval[1]["preferences"], metrics[2]["preferences"],
                "{name} {dir}: mirl eval differs from the run's fine-tuned metrics"
            );
            (id, metrics)
        };
        for (extra, dir) in [(&choice[..], "chosen"), (&[][..], "default")] {
            let (id, metrics) = train(extra, dir);
            let swept = runs
                .iter()
                .find(|r| r["id"].as_str() == Some(&id))
                .unwrap_or_else(|| panic!("{name} {dir}: run {id} is not one of the sweep's"));
            assert_eq!(
                metrics, swept["reports"],
                "{name} {dir}: metrics differ from the sweep's"
            );
        }
    }
    let e = fails(&no_reference(&[
        "train",
        "--scenario",
        "scenarios/smoke.toml",
        "--data",
        "nowhere",
        "--method",
        "masked-oracle",
        "--mask-noise",
        "0.2",
        "--out",
        s(&tmp.path().join("bad")),
    ]));
    assert!(e.contains("--mask-noise \"0.2\""), "{e}");
}
