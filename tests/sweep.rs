//! End-to-end tests of `mirl sweep` and `mirl report`: tables, figures, skipped methods (a mask
//! file that is not there), resuming after a kill, corrupt result files, bad input.

mod common;
use common::{TINY_DATASET, fails, mirl, ok, read, s, sweep};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// A tiny sweep: 2 methods x 2 seeds x 2 demo counts that run, and one LLM method skipped for
/// want of its mask file.
fn tiny_scenario(dir: &Path, epochs: usize) -> std::path::PathBuf {
    let path = dir.join("tiny.toml");
    std::fs::write(
        &path,
        format!(
            r#"name = "tiny"
seed = 5

{TINY_DATASET}
[training]
encoder = "hash"
preference_split = "seeded"
train_preferences = 4
test_preferences = 2
mask_repeats = 2
lambda = 0.01
irl = "per_instruction"
llm_masks = "no-such-masks.json"

[training.settings]
epochs = {epochs}
finetune_epochs = 3
variance_repeats = 2

[sweep]
methods = ["lcrl", "masked-oracle", "masked-llm"]
seeds = [1, 2]
demos = [2, 4]
"#
        ),
    )
    .unwrap();
    path
}

#[test]
fn sweep_writes_tables_figures_and_reuses_finished_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tiny_scenario(tmp.path(), 8);
    let out = tmp.path().join("results");
    let output = mirl(&["sweep", "--scenario", s(&scenario), "--out", s(&out)]);
    let stdout = ok(&output);
    assert!(
        stdout.contains("8 runs run, 0 reused, 4 skipped"),
        "{stdout}"
    );
    // stderr is a pipe here, not a terminal: progress comes as plain lines, one per finished
    // run with what remains, and a closing line.
    let stderr = String::from_utf8_lossy(&output.stderr);
    let run_lines: Vec<&str> = stderr.lines().filter(|l| l.starts_with("run ")).collect();
    assert_eq!(run_lines.len(), 8, "{stderr}");
    for i in 1..=8 {
        assert!(
            run_lines
                .iter()
                .any(|l| l.starts_with(&format!("run {i}/8 done: "))),
            "{stderr}"
        );
    }
    assert!(
        run_lines
            .iter()
            .any(|l| l.contains("lcrl seed 1 demos 2 in ")),
        "{stderr}"
    );
    // The first run's line estimates what remains (seven more runs at its pace, well over the
    // second below which no estimate is printed).
    assert!(
        run_lines
            .iter()
            .find(|l| l.starts_with("run 1/8 done: "))
            .is_some_and(|l| l.contains(", about ") && l.ends_with(" left")),
        "{stderr}"
    );
    assert!(
        stderr.contains("generating tiny: ") && stderr.contains("sweep tiny: 8 of 8 runs done in"),
        "{stderr}"
    );
    assert!(!stderr.contains('\r'), "no bar drawn into a pipe: {stderr}");
    for f in [
        "plan.json",
        "summary.md",
        "tables/runs_long.csv",
        "tables/runs_long.parquet",
        "tables/summary.csv",
        "tables/summary.parquet",
        "figures/fig3a-train-pretrain.png",
        "figures/fig3a-train-pretrain.svg",
        "figures/fig3b-test-finetuned.png",
        "figures/fig3b-test-finetuned.svg",
        "figures/demos.png",
        "figures/demos.svg",
        "figures/demos-train-pretrain.png",
        "figures/demos-test-finetuned.svg",
        "data/manifest.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let long = read(&out.join("tables/runs_long.csv"));
    let header = long.lines().next().unwrap();
    assert_eq!(
        header,
        "run_id,method,mask_source,instructions,lambda,false_positive,false_negative,seed,demos,phase,preference,density,win_rate,regret,reward_variance"
    );
    // 8 runs x (4 train prefs pretrain + 2 zero-shot + 2 fine-tuned) rows.
    assert_eq!(long.lines().count() - 1, 8 * (4 + 2 + 2));
    let summary = read(&out.join("tables/summary.csv"));
    assert!(
        summary.lines().next().unwrap().contains("win_rate_se"),
        "{summary}"
    );
    let md = read(&out.join("summary.md"));
    assert!(md.contains("## Skipped"), "{md}");
    assert!(
        md.contains("masked-llm: 4 runs skipped") && md.contains("no-such-masks.json"),
        "{md}"
    );
    assert!(!md.contains("## Missing"), "{md}");
    assert!(
        md.contains("| LC-RL | 2 |") && md.contains("| Masked IRL (Oracle) | 4 |"),
        "{md}"
    );

    // A rerun reuses everything and rebuilds identical tables.
    let stdout = ok(&mirl(&[
        "sweep",
        "--scenario",
        s(&scenario),
        "--out",
        s(&out),
    ]));
    assert!(
        stdout.contains("0 runs run, 8 reused, 4 skipped"),
        "{stdout}"
    );
    assert_eq!(read(&out.join("tables/runs_long.csv")), long);

    // A corrupt result file is reported and its run redone, giving the same table.
    let runs: Vec<_> = std::fs::read_dir(out.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    std::fs::write(&runs[0], "{ not json").unwrap();
    let o = mirl(&["sweep", "--scenario", s(&scenario), "--out", s(&out)]);
    let stdout = ok(&o);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains(runs[0].file_name().unwrap().to_str().unwrap()),
        "{stderr}"
    );
    assert!(stdout.contains("1 runs run, 7 reused"), "{stdout}");
    assert_eq!(read(&out.join("tables/runs_long.csv")), long);

    // `report` rebuilds from the result files alone and lists missing runs.
    std::fs::remove_dir_all(out.join("tables")).unwrap();
    std::fs::remove_file(&runs[1]).unwrap();
    let stdout = ok(&mirl(&["report", s(&out)]));
    assert!(
        stdout.contains("7 runs in the tables, 1 planned runs missing"),
        "{stdout}"
    );
    let md = read(&out.join("summary.md"));
    assert!(md.contains("## Missing"), "{md}");
}

/// A demonstration grid with per-method counts: the plan follows `demos_by_method`, `report`
/// prints every data factor (a number or a bound) and area, and the figures carry the paper's
/// method names on a log axis ticked at the measured counts.
#[test]
fn a_demonstration_grid_reports_data_factors_and_draws_the_demo_curves() {
    let tmp = tempfile::tempdir().unwrap();
    let base = read(&tiny_scenario(tmp.path(), 6));
    let (head, _) = base.split_once("[sweep]").unwrap();
    let scenario = tmp.path().join("grid.toml");
    std::fs::write(
        &scenario,
        format!(
            "{head}[sweep]\nmethods = [\"lcrl\", \"explicit-oracle\", \"masked-oracle\"]\n\
             seeds = [1, 2]\ndemos = [1, 3, 5, 10]\n\n[sweep.demos_by_method]\n\
             explicit-oracle = [1, 5, 10]\n"
        ),
    )
    .unwrap();
    let out = tmp.path().join("results");
    let stdout = ok(&mirl(&[
        "sweep",
        "--scenario",
        s(&scenario),
        "--out",
        s(&out),
    ]));
    // (4 + 3 + 4) counts x 2 seeds.
    assert!(
        stdout.contains("22 runs run, 0 reused, 0 skipped"),
        "{stdout}"
    );
    let md = read(&out.join("summary.md"));
    assert!(md.contains("## Sample efficiency"), "{md}");
    for phase in [
        "train, after pretraining",
        "test, zero-shot",
        "test, fine-tuned",
    ] {
        for method in ["LC-RL", "Explicit Mask (Oracle)"] {
            let row = md
                .lines()
                .find(|l| l.starts_with(&format!("| {phase} | {method} | Masked IRL (Oracle) |")))
                .unwrap_or_else(|| panic!("no data factor of {method} in {phase}:\n{md}"));
            // A factor is a number or a stated bound, with an interval of two such ends.
            let cells: Vec<&str> = row.split('|').map(str::trim).collect();
            let factor = |c: &str| {
                let c = c.trim_start_matches("<= ").trim_start_matches("> ");
                c.strip_suffix('x')
                    .is_some_and(|v| v.parse::<f64>().is_ok())
            };
            assert!(factor(cells[5]), "{row}");
            let (lo, hi) = cells[6]
                .trim_matches(|c| c == '[' || c == ']')
                .split_once(", ")
                .unwrap();
            assert!(factor(lo) && factor(hi), "{row}");
            assert_eq!(cells[7], "2", "{row}");
        }
        assert!(
            md.lines()
                .any(|l| l.starts_with(&format!("| {phase} | Masked IRL (Oracle) | 1-10 |"))),
            "no area of Masked IRL in {phase}:\n{md}"
        );
    }
    let stdout = ok(&mirl(&["report", s(&out)]));
    assert!(
        stdout.contains("## Sample efficiency")
            && stdout.contains("| LC-RL | Masked IRL (Oracle) |"),
        "{stdout}"
    );
    let svg = read(&out.join("figures/demos.svg"));
    for text in [
        "LC-RL",
        "Explicit Mask (Oracle)",
        "Masked IRL (Oracle)",
        "Test, zero-shot",
    ] {
        assert!(svg.contains(text), "{text} not in demos.svg");
    }
    assert!(!svg.contains("masked-oracle"), "a preset id in the legend");
    // Ticks at the measured counts only: 3 is labelled, 2 and 9 (log minor ticks) are not.
    let labels: Vec<&str> = svg
        .split("<text")
        .filter_map(|t| t.split_once('>').map(|(_, rest)| rest))
        .filter_map(|t| t.split_once("</text>").map(|(v, _)| v.trim()))
        .collect();
    assert!(
        labels.contains(&"3") && labels.contains(&"10"),
        "{labels:?}"
    );
    assert!(
        !labels.contains(&"2") && !labels.contains(&"9"),
        "{labels:?}"
    );
    let fig3 = read(&out.join("figures/fig3a-train-pretrain.svg"));
    assert!(
        fig3.contains("10 demonstrations per preference") && fig3.contains("Sparse"),
        "Fig. 3 not at 10 demonstrations per density"
    );
}

/// Every method of the registry reaches the tables and figures under its paper name and
/// colour, so a method added to the registry (`mirl_learn::method::registry::BUILT_IN`) is run,
/// tabled and drawn with no other change (the LLM-mask methods read the release's recorded
/// masks from reference/).
#[test]
fn every_registered_method_reaches_the_tables_and_figures() {
    use mirl_learn::method::registered;
    let tmp = tempfile::tempdir().unwrap();
    let base = read(&tiny_scenario(tmp.path(), 3));
    let (head, _) = base.split_once("[sweep]").unwrap();
    let head = head.replace("llm_masks = \"no-such-masks.json\"\n", "");
    let ids: Vec<String> = registered()
        .iter()
        .map(|p| format!("{:?}", p.as_str()))
        .collect();
    let scenario = tmp.path().join("all.toml");
    std::fs::write(
        &scenario,
        format!(
            "{head}[sweep]\nmethods = [{}]\nseeds = [1, 2]\ndemos = [2, 4]\n",
            ids.join(", ")
        ),
    )
    .unwrap();
    let out = tmp.path().join("results");
    ok(&sweep(&scenario, &out));
    let md = read(&out.join("summary.md"));
    let svg = read(&out.join("figures/demos.svg"));
    // Every method runs: the LLM presets read the release's masks from reference/.
    assert!(!md.contains("runs skipped"), "{md}");
    for p in registered().iter().map(|m| m.info()) {
        assert!(
            md.contains(&format!("| {} | 2 |", p.name)),
            "{} not in the summary:\n{md}",
            p.name
        );
        let colour = format!("#{:02X}{:02X}{:02X}", p.color.0, p.color.1, p.color.2);
        assert!(
            svg.contains(p.name) && svg.contains(&colour),
            "{} or its colour {colour} not in demos.svg",
            p.name
        );
    }
}

#[test]
fn a_mask_noise_sweep_corrupts_the_oracle_masks_and_draws_its_figure() {
    let tmp = tempfile::tempdir().unwrap();
    let base = read(&tiny_scenario(tmp.path(), 6));
    let (head, _) = base.split_once("[sweep]").unwrap();
    let scenario = tmp.path().join("noise.toml");
    std::fs::write(
        &scenario,
        format!(
            "{head}[sweep]\nmethods = [\"lcrl\", \"explicit-oracle\", \"masked-oracle\"]\n\
             seeds = [1, 2]\ndemos = [2]\nmask_noise = [\n\
             {{ false_positive = 0.0, false_negative = 0.0 }},\n\
             {{ false_positive = 0.6, false_negative = 0.0 }},\n\
             {{ false_positive = 0.0, false_negative = 0.6 }},\n]\n"
        ),
    )
    .unwrap();
    let out = tmp.path().join("results");
    let stdout = ok(&mirl(&[
        "sweep",
        "--scenario",
        s(&scenario),
        "--out",
        s(&out),
    ]));
    assert!(
        stdout.contains("14 runs run, 0 reused, 0 skipped"),
        "{stdout}"
    );
    for f in [
        "figures/fig-mask-noise-demos2.png",
        "figures/fig-mask-noise-demos2.svg",
        "figures/fig3a-train-pretrain.png",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let md = read(&out.join("summary.md"));
    for label in [
        "| Explicit Mask (Oracle) | 2 |",
        "| Explicit Mask (Oracle) (FP 0.6, FN 0) | 2 |",
        "| Masked IRL (Oracle) (FP 0, FN 0.6) | 2 |",
    ] {
        assert!(md.contains(label), "{label} not in\n{md}");
    }
    // The corrupted explicit masks change what the model sees, hence its rewards and win rates.
    let long = read(&out.join("tables/runs_long.csv"));
    let rows = |source: &str, fp: &str| -> Vec<String> {
        long.lines()
            .filter(|l| {
                let c: Vec<&str> = l.split(',').collect();
                c[1] == "explicit-oracle" && c[2] == source && c[5] == fp && c[7] == "1"
            })
            .map(|l| l.split(',').skip(8).collect::<Vec<_>>().join(","))
            .collect()
    };
    let (clean, corrupted) = (rows("oracle", ""), rows("noisy_oracle", "0.6"));
    assert_eq!(clean.len(), corrupted.len());
    assert!(!clean.is_empty());
    assert_ne!(
        clean, corrupted,
        "corrupted masks gave the oracle's numbers"
    );
    let svg = read(&out.join("figures/fig-mask-noise-demos2.svg"));
    assert!(svg.contains("false-positive rate") && svg.contains("LC-RL (no masks)"));
}

/// The README's main command in small: LLM methods read the release's recorded masks from the
/// repository's `reference/` with no variable set, or from the directory `MIRL_REFERENCE_DATA`
/// names; a changed or missing file there is an error that names it, never a fallback.
#[test]
fn llm_methods_read_the_repository_masks_and_a_changed_file_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let base = read(&tiny_scenario(tmp.path(), 4));
    let (head, _) = base.split_once("[sweep]").unwrap();
    let head = head.replace("llm_masks = \"no-such-masks.json\"\n", "");
    let scenario = tmp.path().join("default.toml");
    std::fs::write(
        &scenario,
        format!(
            "{head}[sweep]\nmethods = [\"lcrl\", \"explicit-llm\"]\nseeds = [1]\ndemos = [2]\n"
        ),
    )
    .unwrap();
    let command = |out: &Path, reference: Option<&Path>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_mirl"));
        cmd.args(["sweep", "--scenario", s(&scenario), "--out", s(out)])
            .env_remove("MIRL_REFERENCE_DATA");
        if let Some(r) = reference {
            cmd.env("MIRL_REFERENCE_DATA", r);
        }
        cmd.output().unwrap()
    };
    let repository = tmp.path().join("repository");
    let stdout = ok(&command(&repository, None));
    assert!(
        stdout.contains("2 runs run, 0 reused, 0 skipped"),
        "{stdout}"
    );
    let md = read(&repository.join("summary.md"));
    assert!(
        md.contains("| Explicit Mask (LLM) | 2 |") && !md.contains("## Skipped"),
        "{md}"
    );
    assert!(read(&repository.join("tables/runs_long.csv")).contains(",explicit-llm,llm,"));

    // A copy elsewhere, unchanged: the same runs, the same numbers.
    let copy = tmp.path().join("reference");
    for dir in ["llm", "splits"] {
        std::fs::create_dir_all(copy.join(dir)).unwrap();
        for entry in std::fs::read_dir(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("reference")
                .join(dir),
        )
        .unwrap()
        {
            let p = entry.unwrap().path();
            std::fs::copy(&p, copy.join(dir).join(p.file_name().unwrap())).unwrap();
        }
    }
    let elsewhere = tmp.path().join("elsewhere");
    ok(&command(&elsewhere, Some(&copy)));
    assert_eq!(
        read(&elsewhere.join("tables/runs_long.csv")),
        read(&repository.join("tables/runs_long.csv"))
    );

    // One byte changed: an error naming the file, and nothing written.
    let masks = copy.join("llm/gpt4o_masks_clear.json");
    let mut bytes = std::fs::read(&masks).unwrap();
    let k = bytes.iter().position(|b| *b == b'1').unwrap();
    bytes[k] = b'0';
    std::fs::write(&masks, &bytes).unwrap();
    let changed = tmp.path().join("changed");
    let out = command(&changed, Some(&copy));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a changed mask file ran");
    assert!(
        stderr.contains("gpt4o_masks_clear.json") && stderr.contains("changed"),
        "{stderr}"
    );
    assert!(
        !changed.join("runs").exists()
            || std::fs::read_dir(changed.join("runs"))
                .unwrap()
                .next()
                .is_none()
    );
    // Missing: named too.
    std::fs::remove_file(&masks).unwrap();
    let out = command(&tmp.path().join("missing"), Some(&copy));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && stderr.contains("gpt4o_masks_clear.json")
            && stderr.contains("not found"),
        "{stderr}"
    );
}

/// A mask file that misses the cup's orientation (the oracle without R20, like the release's
/// GPT-4o masks for most cup preferences), corrected by `training.llm_mask_corrections`: the
/// corrected Explicit Mask (LLM) runs are the Explicit Mask (Oracle) runs, number for number.
#[test]
fn corrected_llm_masks_train_as_the_oracle_when_they_restore_what_it_marks() {
    use mirl_sim::preferences::Preference;
    let tmp = tempfile::tempdir().unwrap();
    let masks: serde_json::Map<String, serde_json::Value> = Preference::all()
        .iter()
        .map(|p| {
            let mut m = p.oracle_mask();
            m[9] = 0;
            (p.key(), serde_json::json!(m.to_vec()))
        })
        .collect();
    std::fs::write(
        tmp.path().join("no-cup.json"),
        serde_json::to_string(&masks).unwrap(),
    )
    .unwrap();
    let base = read(&tiny_scenario(tmp.path(), 4));
    let (head, _) = base.split_once("[sweep]").unwrap();
    let head = head.replace("no-such-masks.json", "no-cup.json");
    let (training, settings) = head.split_once("[training.settings]").unwrap();
    let fix = "[[training.llm_mask_corrections]]\nfeature = \"coffee\"\nrelevant = [\"R20\"]\n\n";
    let sweep_table =
        "[sweep]\nmethods = [\"explicit-oracle\", \"explicit-llm\"]\nseeds = [1]\ndemos = [2]\n";
    let rows = |corrected: bool| {
        let scenario = tmp.path().join(format!("fix-{corrected}.toml"));
        let fix = if corrected { fix } else { "" };
        std::fs::write(
            &scenario,
            format!("{training}{fix}[training.settings]{settings}{sweep_table}"),
        )
        .unwrap();
        let out = tmp.path().join(format!("out-{corrected}"));
        ok(&sweep(&scenario, &out));
        let long = read(&out.join("tables/runs_long.csv"));
        let md = read(&out.join("summary.md"));
        // Per method: the rows from the seed on (phase, preference, numbers).
        let by_method = |method: &str| -> Vec<String> {
            long.lines()
                .filter(|l| l.split(',').nth(1) == Some(method))
                .map(|l| {
                    let cells: Vec<&str> = l.split(',').collect();
                    assert_eq!(
                        cells[2],
                        match (method, corrected) {
                            ("explicit-oracle", _) => "oracle",
                            (_, true) => "llm_corrected",
                            _ => "llm",
                        }
                    );
                    cells[7..].join(",")
                })
                .collect()
        };
        (by_method("explicit-oracle"), by_method("explicit-llm"), md)
    };
    let (oracle, corrected, md) = rows(true);
    assert!(!oracle.is_empty());
    assert_eq!(
        corrected, oracle,
        "the corrected masks are not the oracle's"
    );
    assert!(
        md.contains("Explicit Mask (LLM) (corrected masks)"),
        "the summary does not name the correction:\n{md}"
    );
    let (oracle_again, uncorrected, md) = rows(false);
    assert_eq!(oracle_again, oracle);
    assert_ne!(
        uncorrected, oracle,
        "masks without R20 trained as the oracle's"
    );
    assert!(!md.contains("corrected masks"), "{md}");
}

#[test]
fn a_killed_sweep_resumes_to_the_same_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tiny_scenario(tmp.path(), 60);
    let killed = tmp.path().join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_mirl"))
        .args(["sweep", "--scenario", s(&scenario), "--out", s(&killed)])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let runs = killed.join("runs");
    let start = Instant::now();
    let finished = |dir: &Path| {
        std::fs::read_dir(dir).map_or(0, |d| {
            d.filter(|e| {
                let name = e.as_ref().unwrap().file_name();
                let name = name.to_string_lossy();
                name.ends_with(".json") && !name.starts_with('.')
            })
            .count()
        })
    };
    while finished(&runs) < 2 {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no run finished"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the sweep ended before it was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let kept = finished(&runs);
    assert!(kept < 8, "the sweep finished before it was killed");
    // Every result file left behind is complete.
    for e in std::fs::read_dir(&runs).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if !name.starts_with('.') {
            serde_json::from_str::<serde_json::Value>(&read(&p)).unwrap();
        }
    }
    let stdout = ok(&mirl(&[
        "sweep",
        "--scenario",
        s(&scenario),
        "--out",
        s(&killed),
    ]));
    assert!(
        stdout.contains(&format!("{} runs run, {kept} reused", 8 - kept)),
        "{stdout}"
    );
    let whole = tmp.path().join("whole");
    ok(&mirl(&[
        "sweep",
        "--scenario",
        s(&scenario),
        "--out",
        s(&whole),
    ]));
    for t in ["tables/runs_long.csv", "tables/summary.csv"] {
        assert_eq!(read(&killed.join(t)), read(&whole.join(t)), "{t} differs");
    }
}

#[test]
fn bad_sweeps_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tiny_scenario(tmp.path(), 2);
    let text = read(&scenario).replace("\"lcrl\", ", "\"lcrl\", \"maskd-oracle\", ");
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, text).unwrap();
    let err = fails(&mirl(&[
        "sweep",
        "--scenario",
        s(&bad),
        "--out",
        s(&tmp.path().join("r")),
    ]));
    assert!(
        err.contains("sweep.methods[1]") && err.contains("maskd-oracle"),
        "{err}"
    );
    let file = tmp.path().join("file");
    std::fs::write(&file, "").unwrap();
    let err = fails(&mirl(&[
        "sweep",
        "--scenario",
        s(&scenario),
        "--out",
        s(&file.join("r")),
    ]));
    assert!(
        err.contains("results directory") && err.contains("file"),
        "{err}"
    );
    let err = fails(&mirl(&["report", s(&tmp.path().join("nowhere"))]));
    assert!(err.contains("nowhere"), "{err}");
    // A results directory whose dataset came from another scenario.
    let out = tmp.path().join("r2");
    ok(&sweep(&scenario, &out));
    let other = tmp.path().join("other.toml");
    std::fs::write(&other, read(&scenario).replace("seed = 5", "seed = 6")).unwrap();
    let err = fails(&mirl(&["sweep", "--scenario", s(&other), "--out", s(&out)]));
    assert!(err.contains("different dataset"), "{err}");
}

/// The RQ2 sweep: ambiguous and disambiguated instructions on listed single-feature preferences.
fn rq2_scenario(dir: &Path, disambiguator: &str, methods: &str) -> std::path::PathBuf {
    let base = read(&tiny_scenario(dir, 4));
    let (head, _) = base.split_once("[training]").unwrap();
    let path = dir.join(format!("rq2-{disambiguator}.toml"));
    std::fs::write(
        &path,
        format!(
            r#"{head}[training]
encoder = "hash"
preference_split = "listed"
train_preference_keys = ["-1_0_0_0_0", "0_0_1_0_0"]
test_preference_keys = ["0_-1_0_0_0"]
mask_repeats = 2
lambda = 0.01
disambiguator = "{disambiguator}"

[training.settings]
epochs = 4
finetune_epochs = 2
variance_repeats = 2

[sweep]
methods = [{methods}]
seeds = [1, 2]
demos = [2]
instructions = ["ambiguous", "disambiguated"]
"#
        ),
    )
    .unwrap();
    path
}

#[test]
fn an_rq2_sweep_trains_on_ambiguous_and_disambiguated_instructions_and_draws_fig4() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = rq2_scenario(
        tmp.path(),
        "geometric",
        r#""lcrl", "masked-oracle", "explicit-llm""#,
    );
    let out = tmp.path().join("out");
    let stdout = ok(&Command::new(env!("CARGO_BIN_EXE_mirl"))
        .args(["sweep", "--scenario", s(&scenario), "--out", s(&out)])
        .env_remove("MIRL_REFERENCE_DATA")
        .output()
        .unwrap());
    // 3 methods x 2 kinds x 2 seeds, explicit-llm with the repository's recorded masks.
    assert!(
        stdout.contains("12 runs run, 0 reused, 0 skipped"),
        "{stdout}"
    );
    let long = read(&out.join("tables/runs_long.csv"));
    for row in [
        ",lcrl,none,ambiguous,",
        ",lcrl,none,disambiguated,",
        ",masked-oracle,oracle,ambiguous,",
        ",masked-oracle,oracle,disambiguated,",
        ",explicit-llm,llm,ambiguous,",
        ",explicit-llm,llm,disambiguated,",
    ] {
        assert!(long.contains(row), "{row} missing:\n{long}");
    }
    assert!(!long.contains(",clear,"), "{long}");
    let md = read(&out.join("summary.md"));
    assert!(
        md.contains("| LC-RL AI | 2 |") && md.contains("| LC-RL DI | 2 |"),
        "{md}"
    );
    let figures = out.join("figures");
    assert!(figures.join("fig4-ambiguity-demos2.png").is_file());
    assert!(figures.join("fig4-ambiguity-demos2.svg").is_file());
    assert!(
        !figures.join("fig3a-train-pretrain.png").exists(),
        "an empty Fig. 3 was drawn"
    );
    // The disambiguated runs record their disambiguator; a rerun reuses every run.
    let runs: Vec<String> = std::fs::read_dir(out.join("runs"))
        .unwrap()
        .map(|e| read(&e.unwrap().path()))
        .collect();
    assert_eq!(
        runs.iter()
            .filter(|r| r.contains("\"disambiguator\": \"geometric\""))
            .count(),
        6
    );
    let again = ok(&Command::new(env!("CARGO_BIN_EXE_mirl"))
        .args(["sweep", "--scenario", s(&scenario), "--out", s(&out)])
        .env_remove("MIRL_REFERENCE_DATA")
        .output()
        .unwrap());
    assert!(again.contains("0 runs run, 12 reused"), "{again}");

    // The recorded GPT-4o masks and GPT-5 disambiguations of the release (reference/).
    let scenario = rq2_scenario(tmp.path(), "recorded", r#""explicit-llm", "masked-llm""#);
    let out = tmp.path().join("recorded");
    let stdout = ok(&Command::new(env!("CARGO_BIN_EXE_mirl"))
        .args(["sweep", "--scenario", s(&scenario), "--out", s(&out)])
        .env_remove("MIRL_REFERENCE_DATA")
        .output()
        .unwrap());
    assert!(
        stdout.contains("8 runs run, 0 reused, 0 skipped"),
        "{stdout}"
    );
    let long = read(&out.join("tables/runs_long.csv"));
    assert!(long.contains(",masked-llm,llm,disambiguated,"), "{long}");
    assert!(long.contains(",explicit-llm,llm,ambiguous,"), "{long}");
    let md = read(&out.join("summary.md"));
    assert!(md.contains("| Masked IRL (LLM) DI | 2 |"), "{md}");
}

/// Learning curves live in the run files: every `eval_every` point of both phases is kept, the
/// report writes them as `tables/curves.csv` and a figure per demonstration count, reads how far
/// a curve moved after 300 epochs and over its last 100 (paired over seeds, t interval), and
/// names run files written before curves were recorded.
#[test]
fn learning_curves_are_kept_in_the_run_files_and_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tiny_scenario(tmp.path(), 6);
    let text = read(&scenario).replace("[training]\n", "[training]\neval_every = 2\n");
    std::fs::write(&scenario, text).unwrap();
    let out = tmp.path().join("results");
    ok(&sweep(&scenario, &out));
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(out.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 8);
    let mut runs: Vec<serde_json::Value> = files
        .iter()
        .map(|f| serde_json::from_str(&read(f)).unwrap())
        .collect();
    for run in &runs {
        // Pretraining: epochs 2, 4, 6 on the train and the test preferences; fine-tuning:
        // epoch 2 on the test preferences.
        let points: Vec<(String, u64, String)> = run["curves"]
            .as_array()
            .expect("curves in the run file")
            .iter()
            .map(|p| {
                (
                    p["phase"].as_str().unwrap().to_string(),
                    p["epoch"].as_u64().unwrap(),
                    p["preferences"].as_str().unwrap().to_string(),
                )
            })
            .collect();
        let expected: Vec<(String, u64, String)> = [
            ("pretrain", 2, "train"),
            ("pretrain", 2, "test"),
            ("pretrain", 4, "train"),
            ("pretrain", 4, "test"),
            ("pretrain", 6, "train"),
            ("pretrain", 6, "test"),
            ("finetune", 2, "test"),
        ]
        .iter()
        .map(|(a, e, p)| (a.to_string(), *e, p.to_string()))
        .collect();
        assert_eq!(points, expected);
        // The commit the binary was built from, when it was built in a checkout.
        if let Some(c) = run.get("commit") {
            let c = c.as_str().unwrap();
            let hash = c.strip_suffix("+dirty").unwrap_or(c);
            assert!(
                hash.len() == 40 && hash.chars().all(|x| x.is_ascii_hexdigit()),
                "{c}"
            );
        }
    }
    // The table holds every point of every run, as the run files give them.
    let csv = read(&out.join("tables/curves.csv"));
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "run_id,method,label,seed,demos,phase,epoch,preferences,win_rate,regret,cost_spread"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 8 * 7);
    for run in &runs {
        let id = run["id"].as_str().unwrap();
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == id).collect();
        assert_eq!(mine.len(), 7);
        for (row, point) in mine.iter().zip(run["curves"].as_array().unwrap()) {
            assert_eq!(
                row[6].parse::<u64>().unwrap(),
                point["epoch"].as_u64().unwrap()
            );
            let win: f64 = row[8].parse().unwrap();
            assert_eq!(win, point["win_rate"].as_f64().unwrap());
        }
    }
    for f in ["figures/curves-demos2.png", "figures/curves-demos4.svg"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let md = read(&out.join("summary.md"));
    assert!(
        md.contains("8 of 8 runs carry learning-curve points"),
        "{md}"
    );
    // 6 epochs: nothing measured past 300 or over a last 100 epochs, so no convergence table.
    assert!(!md.contains("| at 300 |"), "{md}");

    // The two LC-RL runs at 2 demonstrations, given curves to 500 epochs: the convergence
    // table pairs their seeds.
    let lcrl: Vec<usize> = (0..8)
        .filter(|&i| runs[i]["spec"]["method"] == "lcrl" && runs[i]["spec"]["demos"] == 2)
        .collect();
    assert_eq!(lcrl.len(), 2);
    // (epoch, train win rate) per seed: changes 500 - 300 of +0.10 and +0.06, 500 - 400 of
    // +0.01 and +0.02.
    let curves = [
        [(300, 0.60), (400, 0.69), (500, 0.70)],
        [(300, 0.62), (400, 0.66), (500, 0.68)],
    ];
    for (&i, points) in lcrl.iter().zip(curves) {
        runs[i]["curves"] = points
            .iter()
            .map(|&(epoch, win)| {
                serde_json::json!({"phase": "pretrain", "epoch": epoch, "preferences": "train",
                    "win_rate": win, "regret": 0.1, "cost_spread": 1.0})
            })
            .collect();
        std::fs::write(&files[i], serde_json::to_string_pretty(&runs[i]).unwrap()).unwrap();
    }
    // A run file from before curves were recorded (no `curves`, no `commit`) still reads;
    // the table then holds the 5 untouched runs, the 2 rewritten ones and none of it.
    let old = (0..8)
        .find(|&i| runs[i]["spec"]["method"] == "masked-oracle")
        .unwrap();
    let obj = runs[old].as_object_mut().unwrap();
    obj.remove("curves");
    obj.remove("commit");
    std::fs::write(
        &files[old],
        serde_json::to_string_pretty(&runs[old]).unwrap(),
    )
    .unwrap();
    let stdout = ok(&mirl(&["report", s(&out)]));
    assert!(stdout.contains("8 runs in the tables"), "{stdout}");
    let md = read(&out.join("summary.md"));
    assert!(
        md.contains("7 of 8 runs carry learning-curve points")
            && md.contains(
                "1 run files were written before curves were recorded and have none (masked-oracle 1)"
            ),
        "{md}"
    );
    // Mean change +0.08, sd 0.028284, t(0.95, 1) = 6.313752: half-width 0.126275.
    assert!(
        md.contains(
            "| LC-RL | 2 | train | 500 | 0.610 | +0.080 [-0.046, +0.206] | 0.690 | +0.015 [-0.017, +0.047] | 2 (0.028) |"
        ),
        "{md}"
    );
    assert_eq!(
        read(&out.join("tables/curves.csv")).lines().count(),
        1 + 5 * 7 + 2 * 3
    );
}

/// `sweep.dataset_seeds`: one results directory per world, each world's runs exactly the runs
/// of the scenario at that seed, and a summary across worlds with the dataset as the unit.
#[test]
fn dataset_seeds_sweep_one_directory_per_world_and_judge_across_them() {
    let tmp = tempfile::tempdir().unwrap();
    let base = read(&tiny_scenario(tmp.path(), 4));
    let (head, _) = base.split_once("[sweep]").unwrap();
    let sweep_section = "[sweep]\nmethods = [\"lcrl\", \"explicit-oracle\", \"masked-oracle\"]\n\
                         seeds = [1, 2]\ndemos = [2]\n";
    let worlds = tmp.path().join("worlds.toml");
    std::fs::write(
        &worlds,
        format!("{head}{sweep_section}dataset_seeds = [5, 6, 7]\n"),
    )
    .unwrap();
    let out = tmp.path().join("worlds");
    let stdout = ok(&mirl(&[
        "sweep",
        "--scenario",
        s(&worlds),
        "--out",
        s(&out),
    ]));
    assert!(stdout.contains("18 runs run, 0 reused"), "{stdout}");
    let listing = read(&out.join("worlds.json"));
    assert!(listing.contains("dataset-6"), "{listing}");
    // The world of seed 6 is the plain scenario with seed = 6: the same run ids.
    let plain = tmp.path().join("plain.toml");
    std::fs::write(
        &plain,
        format!("{}{sweep_section}", head.replace("seed = 5", "seed = 6")),
    )
    .unwrap();
    let plain_out = tmp.path().join("plain");
    ok(&mirl(&[
        "sweep",
        "--scenario",
        s(&plain),
        "--out",
        s(&plain_out),
    ]));
    let ids = |dir: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(dir.join("runs"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    };
    assert_eq!(ids(&out.join("dataset-6")), ids(&plain_out));
    assert_ne!(ids(&out.join("dataset-5")), ids(&out.join("dataset-6")));
    // Each world is a results directory of its own; the top has the orderings across worlds.
    assert!(out.join("dataset-7/summary.md").is_file());
    let md = read(&out.join("summary.md"));
    assert!(md.contains("3 worlds (dataset seeds 5, 6, 7)"), "{md}");
    let row = md
        .lines()
        .find(|l| {
            l.starts_with(
                "| Masked IRL (Oracle) above LC-RL: train, after pretraining, all preferences |",
            )
        })
        .unwrap_or_else(|| panic!("no ordering row:\n{md}"));
    assert!(row.contains(", 3 worlds: **"), "{row}");
    let csv = read(&out.join("tables/worlds.csv"));
    // 3 orderings x 2 phases x 4 (all and three densities) x (3 worlds + across).
    assert_eq!(csv.lines().count(), 1 + 3 * 2 * 4 * 4, "{csv}");
    // `mirl report` on the directory rewrites the same files.
    let before = read(&out.join("summary.md"));
    ok(&mirl(&["report", s(&out)]));
    assert_eq!(read(&out.join("summary.md")), before);
    // A repeated dataset seed is named.
    std::fs::write(
        &worlds,
        format!("{head}{sweep_section}dataset_seeds = [5, 6, 5]\n"),
    )
    .unwrap();
    let e = fails(&mirl(&[
        "sweep",
        "--scenario",
        s(&worlds),
        "--out",
        s(&out),
    ]));
    assert!(e.contains("sweep.dataset_seeds[2]"), "{e}");
}
