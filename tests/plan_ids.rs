//! Run ids are stable: every committed run file's spec is planned, with the same id, by the
//! committed scenario of its name (`scenarios/*.toml`), so that a refactor of the scenario, the
//! planner or the run spec that changed an id (and so made a sweep redo a committed run) fails
//! here. Needs the reference data the scenarios read (the repository's `reference/` by default).

use masked_irl::records::{RunSpec, load_results};
use masked_irl::run::plan;
use masked_irl::scenario::Scenario;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The committed scenarios by name.
fn scenarios() -> BTreeMap<String, Scenario> {
    let mut out = BTreeMap::new();
    for entry in std::fs::read_dir(root().join("scenarios")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let s = Scenario::from_file(&path).unwrap();
            out.insert(s.name.clone(), s);
        }
    }
    out
}

/// Every directory under `results/` holding run files.
fn run_dirs(dir: &Path, out: &mut Vec<PathBuf>) {
    if dir.join("runs").is_dir() {
        out.push(dir.to_path_buf());
    }
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() && path.file_name().is_some_and(|n| n != "runs" && n != "data") {
            run_dirs(&path, out);
        }
    }
}

#[test]
fn every_committed_run_is_planned_with_its_id_by_its_scenario() {
    let scenarios = scenarios();
    let mut dirs = Vec::new();
    run_dirs(&root().join("results"), &mut dirs);
    let mut checked = 0;
    let mut planned: BTreeMap<(String, u64), BTreeMap<String, RunSpec>> = BTreeMap::new();
    for dir in &dirs {
        let (runs, unreadable) = load_results(dir).unwrap();
        assert!(unreadable.is_empty(), "{}: {unreadable:?}", dir.display());
        for run in runs {
            let name = run.spec.scenario.clone();
            let scenario = scenarios
                .get(&name)
                .unwrap_or_else(|| panic!("{}: no scenario named {name:?}", dir.display()));
            let key = (name.clone(), run.spec.dataset_seed);
            let plan = planned.entry(key).or_insert_with(|| {
                let (world, _) = scenario
                    .worlds()
                    .into_iter()
                    .find(|(w, _)| w.seed == run.spec.dataset_seed)
                    .unwrap_or_else(|| {
                        panic!("{name}: no world of seed {}", run.spec.dataset_seed)
                    });
                plan(&world)
                    .unwrap()
                    .into_iter()
                    .map(|r| (r.id, r.spec))
                    .collect()
            });
            match plan.get(&run.id) {
                Some(spec) => assert_eq!(*spec, run.spec, "{}: run {}", dir.display(), run.id),
                None => panic!(
                    "{}: run {} ({}) is not planned by scenario {name} as it is now",
                    dir.display(),
                    run.id,
                    run.spec.describe()
                ),
            }
            checked += 1;
        }
    }
    // Every committed directory of runs was read (a path change would silently check nothing).
    let names: BTreeSet<String> = dirs
        .iter()
        .map(|d| d.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.contains("rq1-protocol") && names.contains("ci-baseline"),
        "{names:?}"
    );
    assert!(checked >= 300, "{checked} runs checked");
}
