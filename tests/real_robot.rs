//! The real robot against the reference's own trainer (`release-trainer-real/`: its `MaskedRL`
//! class, two epochs of two mini-batches, every draw recorded), through the path a RQ3 sweep
//! takes: `scenarios/paper-rq3-real.toml` planned, its dataset imported from
//! `$MIRL_REFERENCE_DATA/real-robot`, the Masked IRL (oracle) run's parts assembled as
//! `mirl sweep` assembles them ([`RunParts`]). Its inputs are checked against the fixture's,
//! the recorded draws replayed through [`Trainer::train`], and the project's evaluation of the
//! parameters after epoch 2 against the fixture's per-preference win rates.
//!
//! Needs `MIRL_REFERENCE_DATA` (the fixture is not committed): `#[ignore = "needs ..."]`, run by
//! `.ci/run`; a failure naming what is missing when it is unset or lacks a file.
//!
//! [`Trainer::train`]: mirl_learn::trainer::Trainer::train

#[path = "../learn/tests/support/mod.rs"]
mod support;

use masked_irl::run::RunParts;
use masked_irl::run::{dataset_for, plan};
use masked_irl::scenario::Scenario;
use mirl_learn::model::RewardModel;
use mirl_learn::phase::EvalPhase;
use mirl_learn::trainer::{Demo, EpochLoss, StepTerms};
use mirl_sim::preferences::Preference;
use std::path::Path;
use support::{
    RecordedDraws, TRAJ, drift_text, f32s, f64s, fixture_preferences, i64s, json, load_model,
    parameter_drift, relative,
};

const SCENARIO: &str = "scenarios/paper-rq3-real.toml";

/// The largest absolute difference of two equally long arrays.
fn max_abs(got: &[f32], want: &[f64]) -> f64 {
    assert_eq!(got.len(), want.len());
    got.iter()
        .zip(want)
        .map(|(a, b)| (*a as f64 - b).abs())
        .fold(0.0, f64::max)
}

/// One replay of the fixture's draws: the terms of every step and, after each epoch, every
/// parameter's relative L2 error and that of all together; the model after the last epoch.
struct Replay {
    steps: Vec<StepTerms>,
    drifts: Vec<(Vec<(&'static str, f64)>, f64)>,
    model: RewardModel,
}

#[test]
#[ignore = "needs MIRL_REFERENCE_DATA"]
fn the_real_robot_run_replays_the_reference_trainer() {
    let fixture = support::reference("release-trainer-real");
    let expected = json(&fixture.join("expected.json"));
    let scenario_file = Path::new(SCENARIO);
    let scenario = Scenario::from_file(scenario_file).unwrap();
    let runs = plan(&scenario).unwrap();
    let spec = &runs
        .iter()
        .find(|r| r.spec.method == "masked-oracle" && r.spec.seed() == 12345)
        .expect("the RQ3 scenario plans Masked IRL (oracle), seed 12345")
        .spec;
    assert_eq!(
        spec.training.lambda,
        expected["lambda"].as_f64().unwrap() as f32
    );
    let s = spec.training.settings;
    assert_eq!(
        s.batch_size as u64,
        expected["batch_size"].as_u64().unwrap()
    );
    assert_eq!(s.lr, expected["lr"].as_f64().unwrap());
    let tmp = tempfile::tempdir().unwrap();
    let dataset = dataset_for(&scenario, &tmp.path().join("data")).unwrap();
    let parts = RunParts::new(spec, &scenario, &dataset).unwrap();
    let learner = parts.learner(&dataset).unwrap();

    // The inputs. Preferences: the fixture's thetas are the split's train preferences in order.
    let thetas: Vec<Preference> = fixture_preferences(&expected);
    assert_eq!(thetas, parts.split.train, "train preferences");
    // The pool: the release's 802 train-split trajectories, in its order.
    let pool = dataset.split.train.clone();
    let pool_states = f64s(&fixture.join("inputs/pool_states.npy"));
    assert_eq!(pool_states.shape, vec![pool.len(), 21, 19], "pool");
    let ours: Vec<f32> = pool
        .iter()
        .flat_map(|i| dataset.train.states.data[i * TRAJ..(i + 1) * TRAJ].to_vec())
        .collect();
    let d = max_abs(&ours, &pool_states.data);
    println!(
        "pool states: {} trajectories, largest difference {d:.1e}",
        pool.len()
    );
    // The import reads float32 states computed from the same quaternions in float64.
    assert!(d <= 1e-6, "pool states differ by {d:.2e}");
    // Each train preference's instruction: one per preference, its text, embedding and mask.
    let demos = learner.demonstrations(&parts.split.train);
    let mut instruction_of = Vec::new();
    let embeddings = f32s(&fixture.join("inputs/instruction_embeddings.npy"));
    let masks = f64s(&fixture.join("inputs/masks.npy"));
    for (k, p) in thetas.iter().enumerate() {
        let ids: Vec<usize> = demos
            .iter()
            .filter(|d| d.preference == *p)
            .map(|d| d.instruction)
            .collect();
        assert!(
            !ids.is_empty() && ids.iter().all(|i| *i == ids[0]),
            "{}: one instruction",
            p.key()
        );
        let instruction = learner.instruction(ids[0]);
        assert_eq!(
            instruction.text,
            expected["instructions"][k].as_str().unwrap(),
            "{}: instruction",
            p.key()
        );
        assert_eq!(
            instruction.embedding,
            embeddings[k * 384..(k + 1) * 384],
            "{}: embedding",
            p.key()
        );
        let mask: Vec<f64> = instruction.mask.iter().map(|m| *m as f64).collect();
        assert_eq!(mask, masks.data[k * 19..(k + 1) * 19], "{}: mask", p.key());
        instruction_of.push(ids[0]);
    }
    // The demonstrations, in the fixture's order: (pool position, preference index).
    let want: Vec<Demo> = i64s(&fixture.join("inputs/demos.npy"))
        .data
        .chunks_exact(2)
        .map(|p| Demo {
            trajectory: pool[p[0] as usize],
            preference: thetas[p[1] as usize],
            instruction: instruction_of[p[1] as usize],
        })
        .collect();
    assert_eq!(demos, want, "demonstrations");
    // The test pairs and their scaled features.
    let test_states = f64s(&fixture.join("inputs/test_states.npy"));
    let d = max_abs(&dataset.test.states.data, &test_states.data);
    println!("test states: largest difference {d:.1e}");
    assert!(d <= 1e-6, "test states differ by {d:.2e}");
    let test_features = f64s(&fixture.join("inputs/test_features.npy"));
    let ours: Vec<f64> = dataset
        .normalized_test_features()
        .iter()
        .flat_map(|f| f.iter().copied())
        .collect();
    let d = ours
        .iter()
        .zip(&test_features.data)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!("scaled test features: largest difference {d:.1e}");
    assert!(
        ours.len() == test_features.data.len() && d <= 1e-6,
        "scaled test features differ by {d:.2e}"
    );

    // The replay, with the recorded contrast samples in order and reversed (the same loss in
    // exact arithmetic): the second is the f32 floor the tolerances below come from.
    let epochs = expected["epochs"].as_u64().unwrap() as usize;
    let batches = demos.len().div_ceil(s.batch_size);
    let replay = |reverse: bool| -> Replay {
        let (pool, thetas, ids) = (pool.clone(), thetas.clone(), instruction_of.clone());
        let mut draws = RecordedDraws::new(&fixture, batches, move |t, p| Demo {
            trajectory: pool[t as usize],
            preference: thetas[p as usize],
            instruction: ids[p as usize],
        });
        draws.reverse_samples = reverse;
        let mut model = load_model(&fixture.join("init"));
        let (mut steps, mut drifts) = (Vec::new(), Vec::new());
        let mut record = |epoch: usize, m: &RewardModel, l: &EpochLoss| {
            steps.extend(l.steps.iter().copied());
            drifts.push(parameter_drift(
                m,
                &fixture.join(format!("after-epoch{}", epoch - 1)),
            ));
            Ok(())
        };
        learner
            .trainer()
            .train(&mut model, &demos, epochs, s.lr, &mut draws, &mut record)
            .unwrap();
        Replay {
            steps,
            drifts,
            model,
        }
    };
    let want_steps = expected["steps"].as_array().unwrap();
    let runs = [replay(false), replay(true)];
    for (run, order) in runs.iter().zip(["recorded order", "samples reversed"]) {
        assert_eq!(run.steps.len(), want_steps.len(), "{order}: steps");
        for (k, (got, w)) in run.steps.iter().zip(want_steps).enumerate() {
            assert_eq!(got.demos as u64, w["demos"].as_u64().unwrap(), "step {k}");
            assert_eq!(got.samples, s.batch_size, "step {k}: contrast samples");
            println!(
                "real robot ({order}) step {k}: L_IRL {:.9} vs {:.9} ({:.1e}), masking loss \
                 {:.9} vs {:.9} ({:.1e})",
                got.irl,
                w["maxent_loss"].as_f64().unwrap(),
                relative(got.irl, w["maxent_loss"].as_f64().unwrap()),
                got.mask,
                w["masked_loss"].as_f64().unwrap(),
                relative(got.mask, w["masked_loss"].as_f64().unwrap()),
            );
            // Measured here: L_IRL within 1.6e-8 at every step, in both orders. The masking
            // loss is a mean of |c(perturbed) - c(demo)|, differences of two costs, falling from
            // 0.033 to 0.004 in two epochs, so its relative error grows as it falls: 2.4e-7,
            // 6.4e-6, 1.0e-5, 4.4e-5 at steps 0-3 (reversed: 2.4e-7, 6.1e-6, 1.1e-5, 4.6e-5).
            // The f32 floor: the reference's own arithmetic in float32
            // (`scripts/release-trainer.py check --float32`, cost reductions float64) misses it
            // by 5.0e-8, 2.8e-4, 4.0e-4, 1.8e-4 and L_IRL by up to 2.6e-8. Tolerances: L_IRL
            // 1e-6; the masking loss 1e-6 at step 0 (no update yet) and 1e-3 after.
            let (irl_tol, mask_tol) = (1e-6, if k == 0 { 1e-6 } else { 1e-3 });
            assert!(
                relative(got.irl, w["maxent_loss"].as_f64().unwrap()) <= irl_tol,
                "{order}, step {k}: L_IRL {} vs {}",
                got.irl,
                w["maxent_loss"]
            );
            assert!(
                relative(got.mask, w["masked_loss"].as_f64().unwrap()) <= mask_tol,
                "{order}, step {k}: masking loss {} vs {}",
                got.mask,
                w["masked_loss"]
            );
        }
        for (epoch, (drift, all)) in run.drifts.iter().enumerate() {
            println!(
                "real robot ({order}): parameters after epoch {}: all {all:.1e}; {}",
                epoch + 1,
                drift_text(drift)
            );
            // Measured (both orders): all 3.1e-5, the largest single one fc3.bias 1.4e-4 (a
            // hidden bias whose gradient terms largely cancel). The reference's arithmetic in
            // float32 (`check --float32`): cond.weight 6.6e-5, fc2.bias 2.7e-2, fc3.bias 7.3e-2.
            // Held to the multi-batch replay's bounds: all 1e-4, each 5e-4.
            assert!(*all <= 1e-4, "{order}, epoch {}: all {all:.2e}", epoch + 1);
            for (name, r) in drift {
                assert!(*r <= 5e-4, "{order}, epoch {}: {name} {r:.2e}", epoch + 1);
            }
        }
    }

    // The project's evaluation of the replayed parameters against the reference's `evaluate`:
    // per preference, the share of the 165 test pairs ordered as theta . phi orders them.
    let win = &expected["win_rate_after_last_epoch"];
    for (set, prefs) in [
        ("train_preferences", &parts.split.train),
        ("test_preferences", &parts.split.test),
    ] {
        let want: Vec<f64> = win[set]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(want.len(), prefs.len(), "{set}");
        for (run, order) in runs.iter().zip(["recorded order", "samples reversed"]) {
            let report = learner
                .evaluate(&run.model, EvalPhase::Pretrain, prefs)
                .unwrap();
            let got: Vec<f64> = report.preferences.iter().map(|m| m.win_rate).collect();
            let pairs = dataset.test.states.shape[0] / 2;
            let flips: Vec<String> = got
                .iter()
                .zip(&want)
                .enumerate()
                .filter(|(_, (g, w))| (*g - *w).abs() > 1e-12)
                .map(|(k, (g, w))| format!("{} {g:.4} vs {w:.4}", prefs[k].key()))
                .collect();
            println!(
                "real robot ({order}): {set} win rates {} of {} equal, mean {:.4} vs {:.4}{}",
                got.len() - flips.len(),
                got.len(),
                got.iter().sum::<f64>() / got.len() as f64,
                want.iter().sum::<f64>() / want.len() as f64,
                if flips.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", flips.join(", "))
                }
            );
            // A pair's order flips at a near-tie of its two costs. Measured here: one pair
            // each in 2 train and 3 test preferences of 43 (recorded order; reversed, 3 and 3).
            // The f32 floor: the reference's float32 condition layer summed in another order
            // flips one pair in 2 test preferences (`scripts/release-trainer.py check
            // --float32-condition --reverse-condition-rows`), its arithmetic in float32 one
            // (`check --float32`). So each preference is held to one pair.
            for (k, (g, w)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (g - w).abs() * pairs as f64 <= 1.0 + 1e-9,
                    "{order}: {set} {}: win rate {g} vs {w}",
                    prefs[k].key()
                );
            }
        }
    }
}
