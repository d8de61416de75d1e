//! The structure the code promises (ARCHITECTURE.md): within each crate, no import cycle between
//! its top-level modules (a file `x.rs` or a folder `x/`), and in the root package the stages
//! `run/` (assembling and executing runs) and `analysis/` (reading run files, running nothing)
//! import nothing of each other. An import is a `crate::x` path outside comments and
//! `#[cfg(test)]` code (unit tests may use anything).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Per top-level module of the crate rooted at `src`, the other top-level modules it names.
fn imports(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    fn walk(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    let mut files = Vec::new();
    walk(src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for file in files {
        let rel = file.strip_prefix(src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_string();
        if top == "lib" || top == "main" {
            continue;
        }
        let text = std::fs::read_to_string(&file).unwrap();
        let code = text.split("#[cfg(test)]").next().unwrap_or("");
        let refs = graph.entry(top.clone()).or_default();
        for line in code.lines() {
            let line = line.split("//").next().unwrap_or("");
            let mut rest = line;
            while let Some(at) = rest.find("crate::") {
                let before = rest[..at].chars().next_back();
                rest = &rest[at + "crate::".len()..];
                if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                    continue;
                }
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '_')
                    .collect();
                if !name.is_empty() && name != top {
                    refs.insert(name);
                }
            }
        }
    }
    let modules: BTreeSet<String> = graph.keys().cloned().collect();
    for refs in graph.values_mut() {
        refs.retain(|r| modules.contains(r));
    }
    graph
}

/// A cycle of `graph`, if any, as the modules along it.
fn cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    // Depth-first search; a back edge to a module on the current path closes a cycle.
    fn visit(
        v: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|p| p == v) {
            let mut c = path[at..].to_vec();
            c.push(v.to_string());
            return Some(c);
        }
        if done.contains(v) {
            return None;
        }
        path.push(v.to_string());
        for w in &graph[v] {
            if let Some(c) = visit(w, graph, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(v.to_string());
        None
    }
    let mut done = BTreeSet::new();
    for v in graph.keys() {
        if let Some(c) = visit(v, graph, &mut Vec::new(), &mut done) {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_crate_has_an_import_cycle_between_its_modules() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for src in ["sim/src", "lang/src", "learn/src", "src"] {
        let graph = imports(&root.join(src));
        assert!(
            graph.len() >= 5,
            "{src}: only {} modules found",
            graph.len()
        );
        if let Some(c) = cycle(&graph) {
            panic!("{src}: import cycle {}", c.join(" -> "));
        }
    }
}

#[test]
fn run_and_analysis_do_not_import_each_other() {
    let src = imports(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    for (from, to) in [("run", "analysis"), ("analysis", "run")] {
        assert!(
            !src[from].contains(to),
            "src/{from}/ imports crate::{to}: the stages must not import each other \
             (the commands call both)"
        );
    }
    // The stages the layout names are there.
    for stage in [
        "scenario", "records", "run", "analysis", "gate", "language", "commands",
    ] {
        assert!(src.contains_key(stage), "no src/{stage}: {:?}", src.keys());
    }
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    let graph: BTreeMap<String, BTreeSet<String>> = [
        ("a", vec!["b"]),
        ("b", vec!["c"]),
        ("c", vec!["a"]),
        ("d", vec![]),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.into_iter().map(String::from).collect()))
    .collect();
    assert_eq!(
        cycle(&graph),
        Some(vec!["a".into(), "b".into(), "c".into(), "a".into()])
    );
    let mut acyclic = graph.clone();
    acyclic.get_mut("c").unwrap().clear();
    assert_eq!(cycle(&acyclic), None);
    // This repository's gate imports both stages; the reverse would close a cycle.
    let src = imports(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    assert!(
        src["gate"].contains("run") && src["gate"].contains("analysis"),
        "{:?}",
        src["gate"]
    );
}
