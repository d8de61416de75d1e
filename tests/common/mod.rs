//! Helpers shared by the end-to-end tests: run `mirl` and check its outcome.

#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// The `[dataset]` sections of the tiny test scenarios: 4 configurations of 5 pairs of 5
/// trajectories, 2 test configurations, 2 demonstrations per preference.
pub const TINY_DATASET: &str = "[dataset]
configs = 4
pairs_per_config = 5
trajectories_per_pair = 5
validation_fraction = 0.2
test_configs = 2
test_pairs_per_config = 5

[dataset.demonstrations]
per_preference = 2
";

/// Runs the `mirl` binary from the repository root.
pub fn mirl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mirl"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("mirl runs")
}

/// Runs the `mirl` binary from the repository root with `MIRL_REFERENCE_DATA` set to `reference`,
/// or unset (the repository's `reference/`) for `None`.
#[allow(dead_code)]
pub fn mirl_with_reference(args: &[&str], reference: Option<&Path>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mirl"));
    cmd.args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("MIRL_REFERENCE_DATA");
    if let Some(r) = reference {
        cmd.env("MIRL_REFERENCE_DATA", r);
    }
    cmd.output().expect("mirl runs")
}

/// `mirl sweep --scenario SCENARIO --out OUT`.
pub fn sweep(scenario: &Path, out: &Path) -> Output {
    mirl(&["sweep", "--scenario", s(scenario), "--out", s(out)])
}

/// Asserts success and returns stdout.
pub fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "mirl failed:\nstdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// Asserts failure and returns stderr.
pub fn fails(out: &Output) -> String {
    assert!(!out.status.success(), "mirl unexpectedly succeeded");
    String::from_utf8_lossy(&out.stderr).to_string()
}

/// A path as `&str`.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Generates the smoke scenario's dataset into `dir`.
pub fn smoke_data(dir: &Path) {
    ok(&mirl(&[
        "generate",
        "--scenario",
        "scenarios/smoke.toml",
        "--out",
        s(dir),
    ]));
}

/// A file's text; panics naming the file.
pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}
