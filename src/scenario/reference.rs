//! The release's data files (recorded LLM outputs, preference splits, real-robot
//! demonstrations): where they are read from and the checksum each must have. The directory is
//! `MIRL_REFERENCE_DATA` when set, else the repository's own `reference/`; every file of the
//! release's list (`reference/SHA256SUMS`, compiled in) is checked against its SHA-256 when it is
//! resolved, so a changed or truncated file is an error that names it, never a quiet fallback to
//! another source. Files outside the list (the conformance fixtures) are not checked here.

use anyhow::{Context, Result, bail};
use mirl_sim::dataset::sha256_hex;
use std::path::{Path, PathBuf};

/// The release's files and their SHA-256, as `sha256sum` writes them (`reference/SHA256SUMS`).
const CHECKSUMS: &str = include_str!("../../reference/SHA256SUMS");

/// SHA-256 of a file's bytes, as hex.
pub fn file_sha256(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(sha256_hex(&bytes))
}

/// The repository's copy of the release's files.
pub fn repository_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference")
}

/// The directory the release's files are read from: `MIRL_REFERENCE_DATA` when set, else the
/// repository's `reference/` when it exists (`None` otherwise: an installed binary without its
/// repository).
pub fn reference_dir() -> Option<PathBuf> {
    match std::env::var_os("MIRL_REFERENCE_DATA") {
        Some(d) => Some(PathBuf::from(d)),
        None => Some(repository_dir()).filter(|d| d.is_dir()),
    }
}

/// Where the directory came from, for messages.
fn source() -> &'static str {
    if std::env::var_os("MIRL_REFERENCE_DATA").is_some() {
        "MIRL_REFERENCE_DATA"
    } else {
        "the repository's reference/"
    }
}

/// The SHA-256 the release's file `relative` (e.g. `llm/gpt4o_masks_clear.json`) must have,
/// `None` for a file outside the list.
pub fn expected_sha256(relative: &str) -> Option<&'static str> {
    CHECKSUMS.lines().find_map(|line| {
        let (sum, name) = line.split_once("  ")?;
        (name == relative).then_some(sum)
    })
}

/// Checks `path` against the checksum of the release's file `relative`: an error naming the
/// file when it is missing, changed or truncated.
pub fn verify(path: &Path, relative: &str) -> Result<()> {
    let Some(want) = expected_sha256(relative) else {
        return Ok(());
    };
    if !path.is_file() {
        bail!(
            "{} not found: the release's {relative} is expected there ({})",
            path.display(),
            source()
        );
    }
    let got = file_sha256(path)?;
    if got != want {
        bail!(
            "{} has changed: its SHA-256 is {got}, the release's {relative} has {want} \
             (reference/SHA256SUMS); restore the file or point MIRL_REFERENCE_DATA at an \
             unchanged copy",
            path.display()
        );
    }
    Ok(())
}

/// The release's file `relative` under [`reference_dir`], checked; `None` without a
/// directory.
pub fn reference_file(relative: &str) -> Result<Option<PathBuf>> {
    let Some(dir) = reference_dir() else {
        return Ok(None);
    };
    let path = dir.join(relative);
    verify(&path, relative)?;
    Ok(Some(path))
}

/// Checks every listed file under the release's folder `folder` (e.g. `real-robot`) in `dir`.
pub fn verify_folder(dir: &Path, folder: &str) -> Result<()> {
    let prefix = format!("{folder}/");
    for line in CHECKSUMS.lines() {
        if let Some((_, name)) = line.split_once("  ")
            && let Some(rest) = name.strip_prefix(&prefix)
        {
            verify(&dir.join(rest), name)?;
        }
    }
    Ok(())
}

/// When `dir` is the release's folder of one of the reference directories (the repository's
/// copy or `MIRL_REFERENCE_DATA`'s), checks its listed files; any other directory (a user's own
/// data) is left alone.
pub fn verify_if_reference(dir: &Path) -> Result<()> {
    let Ok(dir) = dir.canonicalize() else {
        return Ok(());
    };
    let roots = [Some(repository_dir()), reference_dir()];
    for root in roots.into_iter().flatten() {
        let Ok(root) = root.canonicalize() else {
            continue;
        };
        if let Ok(rel) = dir.strip_prefix(&root)
            && let Some(folder) = rel.to_str()
            && !folder.is_empty()
        {
            return verify_folder(&dir, folder);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_compiled_list_matches_the_repository_files() {
        let dir = repository_dir();
        let mut n = 0;
        for line in CHECKSUMS.lines() {
            let (_, name) = line.split_once("  ").expect("sha256sum format");
            verify(&dir.join(name), name).unwrap();
            n += 1;
        }
        assert_eq!(n, 13);
        assert!(expected_sha256("llm/gpt4o_masks_clear.json").is_some());
        assert_eq!(expected_sha256("release-trainer-step/README.md"), None);
    }

    #[test]
    fn a_changed_or_truncated_file_is_named() {
        let tmp = tempfile::tempdir().unwrap();
        let name = "splits/real_preference_split.json";
        let original = std::fs::read(repository_dir().join(name)).unwrap();
        let copy = tmp.path().join("real_preference_split.json");
        std::fs::write(&copy, &original[..original.len() - 1]).unwrap();
        let e = verify(&copy, name).unwrap_err().to_string();
        assert!(
            e.contains("real_preference_split.json") && e.contains("changed"),
            "{e}"
        );
        let mut changed = original.clone();
        changed[10] ^= 1;
        std::fs::write(&copy, &changed).unwrap();
        assert!(verify(&copy, name).is_err());
        std::fs::write(&copy, &original).unwrap();
        verify(&copy, name).unwrap();
        let e = verify(&tmp.path().join("absent.json"), name)
            .unwrap_err()
            .to_string();
        assert!(e.contains("absent.json") && e.contains("not found"), "{e}");
        // A folder's every listed file, and nothing else.
        let real = tmp.path().join("real-robot");
        std::fs::create_dir(&real).unwrap();
        let e = verify_folder(&real, "real-robot").unwrap_err().to_string();
        assert!(e.contains("real-robot"), "{e}");
        verify_folder(&repository_dir().join("real-robot"), "real-robot").unwrap();
    }
}
