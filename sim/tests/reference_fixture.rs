//! Conformance with the authors' release: features of the PyBullet fixture, computed with the
//! `release_fixed` human position and the release's scaling, equal the release's features.
//! Needs `MIRL_REFERENCE_DATA` (the fixture is not committed): ignored by default, run by
//! `.ci/run`.

use mirl_sim::features::{FeatureParams, FeatureScaling, HumanFeature, trajectory_features};
use mirl_sim::npy;
use std::path::PathBuf;

fn reference_dir() -> PathBuf {
    std::env::var_os("MIRL_REFERENCE_DATA")
        .map(PathBuf::from)
        .expect("needs MIRL_REFERENCE_DATA (pybullet-fixture/)")
}

#[test]
#[ignore = "needs MIRL_REFERENCE_DATA"]
fn release_fixed_features_match_the_pybullet_fixture() {
    let dir = reference_dir();
    let fixture = dir.join("pybullet-fixture");
    let states =
        npy::read_shaped::<f64>(&fixture.join("states.npy"), &[None, Some(21), Some(19)]).unwrap();
    let n = states.shape[0];
    let expected =
        npy::read_shaped::<f64>(&fixture.join("features.npy"), &[Some(n), Some(5)]).unwrap();
    let scaling_path = fixture.join("scaling.json");
    let text = std::fs::read_to_string(&scaling_path).unwrap();
    let scaling = FeatureScaling::from_release_json(&text, &scaling_path).unwrap();
    let params = FeatureParams::simulation(HumanFeature::ReleaseFixed);
    let mut worst = 0.0f64;
    for i in 0..n {
        let raw = trajectory_features(&states.data[i * 21 * 19..(i + 1) * 21 * 19], &params);
        let got = scaling.normalize(&raw);
        for (g, e) in got.iter().zip(&expected.data[i * 5..(i + 1) * 5]) {
            worst = worst.max((g - e).abs());
        }
    }
    println!("{n} fixture trajectories, worst feature error {worst:e}");
    assert!(worst <= 1e-9, "worst feature error {worst:e}");

    // The scene-based human feature differs on this fixture (its human is not at the fixed spot).
    let scene = FeatureParams::simulation(HumanFeature::Scene);
    let raw = trajectory_features(&states.data[..21 * 19], &scene);
    assert!((scaling.normalize(&raw)[1] - expected.data[1]).abs() > 1e-6);
}
