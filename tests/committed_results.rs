//! Every committed results directory follows from its own run files: `mirl report` on a copy of
//! its plan and runs rewrites its tables, summary and figures byte for byte. A directory without
//! run files fails, unless it is listed below with its reason.

mod common;
use common::{mirl, ok, s};
use masked_irl::records::load_results;
use mirl_learn::phase::TrainingPhase;
use mirl_learn::protocol::CurvePoint;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Committed directories of `results/` that have no run files, and why.
const WITHOUT_RUN_FILES: [(&str, &str); 3] = [
    // Not a sweep: `mirl table1 --data D` writes it from the recorded LLM files
    // (tests/language.rs checks that command).
    ("table1", "written by mirl table1, not a sweep"),
    // `mirl compare` of an added method against the paper's, from the run files of two other
    // directories (every_committed_comparison_regenerates_from_its_run_files).
    ("compare", "written by mirl compare, not a sweep"),
    // Runs of a committed directory's sweep under way (results/pending/README.md); each is
    // planned by its scenario (tests/plan_ids.rs).
    (
        "pending",
        "runs of sweeps under way, not a results directory",
    ),
];

/// The files under `dir`, relative to it, skipping those under the relative paths `skip`.
fn files(dir: &Path, skip: &[PathBuf]) -> BTreeSet<PathBuf> {
    fn walk(root: &Path, dir: &Path, skip: &[PathBuf], out: &mut BTreeSet<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let rel = path.strip_prefix(root).unwrap().to_path_buf();
            if skip.iter().any(|s| rel.starts_with(s)) {
                continue;
            }
            if path.is_dir() {
                walk(root, &path, skip, out);
            } else {
                out.insert(rel);
            }
        }
    }
    let mut out = BTreeSet::new();
    walk(dir, dir, skip, &mut out);
    out
}

/// The inputs of `mirl report` under a committed results directory, relative to it: the plan,
/// the runs and (the gate's) baseline; for a directory of worlds, `worlds.json` and each world's
/// plan and runs. The datasets (`data/`, ignored) are listed too, as no output.
fn report_inputs(dir: &Path) -> Vec<PathBuf> {
    let mut roots = vec![PathBuf::new()];
    let worlds = dir.join("worlds.json");
    let mut inputs = Vec::new();
    if worlds.is_file() {
        inputs.push(PathBuf::from("worlds.json"));
        let listing: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&worlds).unwrap()).unwrap();
        for w in listing["worlds"].as_array().unwrap() {
            roots.push(PathBuf::from(w[1].as_str().unwrap()));
        }
    }
    for root in roots {
        for name in ["plan.json", "runs", "baseline.json", "data"] {
            inputs.push(root.join(name));
        }
    }
    inputs
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_dir(&path, &target);
        } else {
            std::fs::copy(&path, &target).unwrap();
        }
    }
}

#[test]
fn every_committed_results_directory_regenerates_from_its_run_files() {
    let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("results");
    let tmp = tempfile::tempdir().unwrap();
    let mut checked = Vec::new();
    for entry in std::fs::read_dir(&results).unwrap() {
        let dir = entry.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        let name = dir.file_name().unwrap().to_str().unwrap().to_string();
        let listed = WITHOUT_RUN_FILES.iter().any(|(n, _)| *n == name);
        if !dir.join("runs").is_dir() && !dir.join("worlds.json").is_file() {
            assert!(
                listed,
                "results/{name} has no run files (runs/): commit them, or list it in \
                 WITHOUT_RUN_FILES with its reason"
            );
            continue;
        }
        assert!(
            !listed,
            "results/{name} has run files: take it off WITHOUT_RUN_FILES"
        );
        let inputs = report_inputs(&dir);
        let copy = tmp.path().join(&name);
        std::fs::create_dir_all(&copy).unwrap();
        for input in inputs.iter().filter(|i| !i.ends_with("data")) {
            let from = dir.join(input);
            let to = copy.join(input);
            if from.is_dir() {
                copy_dir(&from, &to);
            } else if from.is_file() {
                std::fs::create_dir_all(to.parent().unwrap()).unwrap();
                std::fs::copy(&from, &to).unwrap();
            }
        }
        ok(&mirl(&["report", s(&copy)]));
        let committed = files(&dir, &inputs);
        let regenerated = files(&copy, &inputs);
        // The gate's baseline keeps the summary and its table only (`mirl check --rewrite`).
        let expected: BTreeSet<PathBuf> = if dir.join("baseline.json").is_file() {
            ["summary.md", "tables/summary.csv"]
                .iter()
                .map(PathBuf::from)
                .collect()
        } else {
            regenerated.clone()
        };
        let missing: Vec<_> = expected.difference(&committed).collect();
        assert!(
            missing.is_empty(),
            "results/{name}: `mirl report` writes {missing:?}, which are not committed: run \
             `mirl report results/{name}` and commit"
        );
        let extra: Vec<_> = committed.difference(&expected).collect();
        assert!(
            extra.is_empty(),
            "results/{name}: {extra:?} committed but not written by `mirl report`"
        );
        for file in &expected {
            let a = std::fs::read(dir.join(file)).unwrap();
            let b = std::fs::read(copy.join(file)).unwrap();
            assert!(
                a == b,
                "results/{name}/{} differs from what its run files give: run `mirl report \
                 results/{name}` and commit",
                file.display()
            );
        }
        checked.push(name);
    }
    checked.sort();
    println!("regenerated byte for byte: {}", checked.join(", "));
    assert!(
        checked.len() >= 3,
        "only {checked:?} have run files: results/ is not where this test looks"
    );
}

/// The runs of `results/DIR/runs` at `demos` demonstrations, by (method, seed): their pretraining
/// learning-curve points.
fn pretraining_curves(dir: &Path, demos: usize) -> BTreeMap<(String, u64), Vec<CurvePoint>> {
    let (runs, bad) = load_results(dir).unwrap();
    assert!(bad.is_empty(), "{}: unreadable runs {bad:?}", dir.display());
    runs.into_iter()
        .filter(|r| r.spec.demos() == demos)
        .map(|r| {
            let points = r
                .curves
                .unwrap_or_else(|| panic!("{}: no learning curve", r.id))
                .into_iter()
                .filter(|p| p.phase == TrainingPhase::Pretrain)
                .collect();
            ((r.spec.method.as_str().to_string(), r.spec.seed()), points)
        })
        .collect()
}

/// The committed world of `results/worlds` (dataset seed 12345) is the dataset every other
/// `paper-*` scenario generates: its 300-epoch runs retrace, bit for bit, the first 300 epochs of
/// the same methods and seeds in `results/rq1-protocol` (1000 epochs, learning curves every 25).
/// A change to dataset generation, to the seed a world's sweep hands on, or to the learner that
/// the commits of both directories share would break it.
#[test]
fn the_committed_world_retraces_rq1_protocol_to_epoch_300() {
    let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("results");
    let world = pretraining_curves(&results.join("worlds/dataset-12345"), 10);
    let protocol = pretraining_curves(&results.join("rq1-protocol"), 10);
    assert_eq!(world.len(), 9, "3 methods x 3 seeds in the committed world");
    for (key, points) in &world {
        let long = protocol
            .get(key)
            .unwrap_or_else(|| panic!("{key:?}: not in results/rq1-protocol"));
        assert_eq!(
            points.len(),
            24,
            "{key:?}: 12 curve points x 2 preference sets"
        );
        for p in points {
            let same = long
                .iter()
                .find(|q| q.epoch == p.epoch && q.preferences == p.preferences)
                .unwrap_or_else(|| panic!("{key:?}: rq1-protocol has no point {p:?}"));
            assert_eq!(p, same, "{key:?}: the world's curve point differs");
        }
    }
}

/// Every committed comparison (`results/compare/<method>/`, written by `mirl compare`) follows
/// from the run files it names in its `compare.json`: the command again gives the same files
/// byte for byte, and every cell of every paper method has a verdict.
#[test]
fn every_committed_comparison_regenerates_from_its_run_files() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for entry in std::fs::read_dir(root.join("results/compare")).unwrap() {
        let dir = entry.unwrap().path();
        let record: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("compare.json")).unwrap())
                .unwrap();
        let out = tmp.path().join(dir.file_name().unwrap());
        let mut args = vec![
            "compare".to_string(),
            "--method".into(),
            record["method"].as_str().unwrap().into(),
            "--runs".into(),
            record["runs"].as_str().unwrap().into(),
            "--baseline".into(),
            record["baseline"].as_str().unwrap().into(),
            "--out".into(),
            s(&out).into(),
        ];
        if let Some(m) = record["margin"].as_f64() {
            args.extend(["--margin".into(), m.to_string()]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        ok(&mirl(&args));
        let committed = files(&dir, &[]);
        assert_eq!(committed, files(&out, &[]), "{}", dir.display());
        for file in &committed {
            assert!(
                std::fs::read(dir.join(file)).unwrap() == std::fs::read(out.join(file)).unwrap(),
                "{}/{} differs from what `mirl compare` gives",
                dir.display(),
                file.display()
            );
        }
        // Every paper method x every cell (2 phases x all and 3 densities), each with a verdict.
        let csv = std::fs::read_to_string(dir.join("compare.csv")).unwrap();
        assert_eq!(csv.lines().count(), 1 + 5 * 2 * 4, "{}", dir.display());
        assert!(
            csv.lines()
                .skip(1)
                .all(|l| ["above", "below", "inconclusive"]
                    .iter()
                    .any(|v| l.contains(&format!(",{v},")))),
            "{csv}"
        );
        checked += 1;
    }
    assert!(
        checked >= 1,
        "no committed comparison under results/compare"
    );
}
