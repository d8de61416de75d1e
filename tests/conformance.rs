//! `mirl conformance`: results/CONFORMANCE.md is what the committed real-robot conformance runs
//! (results/rq3-conformance) and the reference's over-seeds fixture say; regenerated here, so it
//! cannot go stale, and a broken fixture is named.

mod common;
use common::{fails, mirl, ok, s};
use std::path::{Path, PathBuf};

fn fixture() -> PathBuf {
    PathBuf::from(std::env::var_os("MIRL_REFERENCE_DATA").expect("MIRL_REFERENCE_DATA is set"))
        .join("release-trainer-real-seeds")
}

#[test]
#[ignore = "needs MIRL_REFERENCE_DATA (release-trainer-real-seeds/)"]
fn the_committed_conformance_table_is_regenerated_from_the_runs_and_the_fixture() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("CONFORMANCE.md");
    ok(&mirl(&[
        "conformance",
        "--results",
        s(&root.join("results/rq3-conformance")),
        "--fixture",
        s(&fixture()),
        "--out",
        s(&out),
    ]));
    let fresh = std::fs::read_to_string(&out).unwrap();
    let committed = std::fs::read_to_string(root.join("results/CONFORMANCE.md")).unwrap();
    assert!(
        fresh == committed,
        "results/CONFORMANCE.md is stale: run `mirl conformance` and commit it. Fresh:\n{fresh}"
    );
    // Every checkpoint of the fixture, for both methods, with the reference's seed counts.
    for epoch in [25, 50, 75, 100] {
        assert!(
            fresh.contains(&format!("| {epoch} | train preferences' win rate |")),
            "{fresh}"
        );
    }
    assert!(
        fresh.contains("13 seeds") && fresh.contains("6 seeds"),
        "{fresh}"
    );
}

#[test]
#[ignore = "needs MIRL_REFERENCE_DATA (release-trainer-real-seeds/)"]
fn a_broken_fixture_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture().join("runs.json")).unwrap();
    // One run loses its last checkpoint's train win rate.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["runs"][0]["train_win"].as_array_mut().unwrap().pop();
    std::fs::write(tmp.path().join("runs.json"), v.to_string()).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let e = fails(&mirl(&[
        "conformance",
        "--results",
        s(&root.join("results/rq3-conformance")),
        "--fixture",
        s(tmp.path()),
        "--out",
        s(&tmp.path().join("C.md")),
    ]));
    assert!(
        e.contains("runs.json") && e.contains("train preferences' win rate at epoch 100"),
        "{e}"
    );
    assert!(
        !tmp.path().join("C.md").exists(),
        "a failed comparison wrote its output"
    );
}

/// The equivalence the committed runs must keep (issue #37): this learner's Masked IRL (Oracle)
/// and LC-RL, 20 seeds each, against the reference's own trainer class over seeds, by two
/// one-sided tests at the margins fixed before the runs (±0.02 on the train preferences, ±0.04
/// zero-shot): equivalent at epochs 50, 75 and 100 on both win rates. Epoch 25 is reported, not
/// required (docs/conformance.md names its tail's cause).
#[test]
#[ignore = "needs MIRL_REFERENCE_DATA (release-trainer-real-seeds/)"]
fn the_learner_is_equivalent_to_the_reference_class_from_epoch_50() {
    use masked_irl::analysis::conformance::{Equivalence, Quantity, compare};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let comparisons = compare(&root.join("results/rq3-conformance"), &fixture()).unwrap();
    for method in ["masked-oracle", "lcrl"] {
        for quantity in [Quantity::TrainWin, Quantity::ZeroShotWin] {
            for epoch in [25, 50, 75, 100] {
                let c = comparisons
                    .iter()
                    .find(|c| c.method == method && c.quantity == quantity && c.epoch == epoch)
                    .unwrap_or_else(|| panic!("{method} {quantity:?} {epoch}: not compared"));
                assert!(
                    c.ours.n >= 20,
                    "{method} at epoch {epoch}: {} seeds",
                    c.ours.n
                );
                if epoch >= 50 {
                    assert_eq!(
                        c.equivalence,
                        Some(Equivalence::Equivalent),
                        "{method}, {}, epoch {epoch}: {:?} at ±{:?}",
                        quantity.name(),
                        c.difference,
                        quantity.margin()
                    );
                }
            }
        }
    }
}
