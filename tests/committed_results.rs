//! Every committed results directory follows from its own run files: `mirl report` on a copy of
//! its plan and runs rewrites its tables, summary and figures byte for byte. A directory without
//! run files fails, unless it is listed below with its reason.

mod common;
use common::{mirl, ok, s};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Committed directories of `results/` that have no run files, and why.
const WITHOUT_RUN_FILES: [(&str, &str); 2] = [
    // Not a sweep: `mirl table1 --data D` writes it from the recorded LLM files
    // (tests/language.rs checks that command).
    ("table1", "written by mirl table1, not a sweep"),
    // Made before the output-bias fix and before run files were committed (README, "Results
    // after the output-bias fix"); to be rerun (issue #29, item 1).
    ("rq2", "predates committed run files; rerun pending"),
];

/// The files under `dir`, relative to it, skipping `skip` (top-level names).
fn files(dir: &Path, skip: &[&str]) -> BTreeSet<PathBuf> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeSet<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(root, &path, out);
            } else {
                out.insert(path.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    let mut out = BTreeSet::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        if skip.contains(&name.as_str()) {
            continue;
        }
        if path.is_dir() {
            walk(dir, &path, &mut out);
        } else {
            out.insert(PathBuf::from(name));
        }
    }
    out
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
        if !dir.join("runs").is_dir() {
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
        // The inputs of `mirl report`: the plan, the runs and (the gate's) baseline; the dataset
        // (data/, ignored) is not one.
        let inputs = ["plan.json", "runs", "baseline.json", "data"];
        let copy = tmp.path().join(&name);
        std::fs::create_dir_all(&copy).unwrap();
        for input in &inputs[..3] {
            let from = dir.join(input);
            if from.is_dir() {
                copy_dir(&from, &copy.join(input));
            } else if from.is_file() {
                std::fs::copy(&from, copy.join(input)).unwrap();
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
