//! Records the commit the harness is built from (`MIRL_BUILD_COMMIT`), so that each run file can
//! name the learner version that made it. `+dirty` marks a build whose code (the crates' sources,
//! manifests and lock file) differed from that commit. Outside a git checkout, or without git,
//! the variable is empty and runs record no commit.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    const CODE: [&str; 7] = [
        "src",
        "sim",
        "lang",
        "learn",
        "build.rs",
        "Cargo.toml",
        "Cargo.lock",
    ];
    for path in CODE {
        println!("cargo:rerun-if-changed={path}");
    }
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        for f in ["HEAD", "index"] {
            println!("cargo:rerun-if-changed={dir}/{f}");
        }
    }
    let commit = git(&["rev-parse", "HEAD"]).map(|hash| {
        let mut args = vec!["status", "--porcelain", "--untracked-files=no", "--"];
        args.extend(CODE);
        match git(&args) {
            Some(changes) if changes.is_empty() => hash,
            _ => format!("{hash}+dirty"),
        }
    });
    println!(
        "cargo:rustc-env=MIRL_BUILD_COMMIT={}",
        commit.unwrap_or_default()
    );
}
