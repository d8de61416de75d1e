//! The multi-batch replay (`release-trainer-multibatch/`): two Masked IRL epochs of two
//! mini-batches each, every draw recorded, replayed through [`Trainer::train`]: the loss terms
//! before each of the four steps and the parameters after each epoch.
//!
//! Needs `MIRL_REFERENCE_DATA` (the fixture is not committed): `#[ignore = "needs ..."]`, run by
//! `.ci/run`; a failure naming what is missing when it is unset or lacks a file.
//!
//! [`Trainer::train`]: mirl_learn::trainer::Trainer::train
use mirl_learn::method::{Copies, MaskLossForm, Method};
use mirl_learn::model::RewardModel;
use mirl_learn::trainer::{Demo, EpochLoss, Instruction, StepTerms, Trainer};
use mirl_sim::preferences::Preference;
use std::path::Path;

mod support;
use support::*;

/// One replay of the multi-batch fixture through [`Trainer::train`]: the terms of every step,
/// and every parameter's relative L2 error against `after-epoch<e>/` after each epoch.
struct MultiBatchReplay {
    steps: Vec<StepTerms>,
    batches: usize,
    batch_size: usize,
    drifts: Vec<Vec<(&'static str, f64)>>,
    /// Relative L2 error of all parameters together, after each epoch.
    whole: Vec<f64>,
}

/// The inputs of a fixture in the layout of `release-trainer-real/` (or a run recorded in it):
/// pool states, preferences, instructions (their masks the oracle's), demonstrations, the
/// Masked IRL method at the fixture's lambda, and its batch size, epochs and learning rate.
struct Recording {
    states: Vec<f32>,
    prefs: Vec<Preference>,
    instructions: Vec<Instruction>,
    demos: Vec<Demo>,
    method: Method,
    batch_size: usize,
    epochs: usize,
    lr: f64,
}

fn load_recording(dir: &Path) -> Recording {
    let e = json(&dir.join("expected.json"));
    let states = f32s(&dir.join("inputs/pool_states.npy"));
    let masks = f64s(&dir.join("inputs/masks.npy"));
    let prefs = fixture_preferences(&e);
    let instructions =
        fixture_instructions(&e, dir, |k| mask_of(&masks.data[k * 19..(k + 1) * 19]));
    // The fixture's masks are the oracle's.
    for (p, i) in prefs.iter().zip(&instructions) {
        assert_eq!(i.mask, p.oracle_mask(), "{}: fixture mask", p.key());
    }
    let demos = pair_demos(&i64s(&dir.join("inputs/demos.npy")).data, &prefs);
    let lambda = e["lambda"].as_f64().unwrap() as f32;
    let method = Method::preset("masked-oracle", None, lambda).unwrap();
    assert_eq!(
        method.objective.batch().copies,
        Some(Copies {
            form: MaskLossForm::Release,
            repeats: e["mask_repeats"].as_u64().unwrap() as usize
        })
    );
    Recording {
        batch_size: e["batch_size"].as_u64().unwrap() as usize,
        epochs: e["epochs"].as_u64().unwrap() as usize,
        lr: e["lr"].as_f64().unwrap(),
        states,
        prefs,
        instructions,
        demos,
        method,
    }
}

impl Recording {
    fn trainer(&self) -> Trainer<'_> {
        Trainer {
            states: &self.states,
            instructions: &self.instructions,
            method: &self.method,
            batch_size: self.batch_size,
        }
    }

    /// Draws that replay the recording's own.
    fn recorded_draws(&self, dir: &Path, reverse_samples: bool) -> RecordedDraws {
        let mut draws = RecordedDraws::of_fixture(
            dir,
            self.demos.len().div_ceil(self.batch_size),
            self.prefs.clone(),
        );
        draws.reverse_samples = reverse_samples;
        draws
    }
}

fn replay_multi_batch(dir: &Path, reverse_samples: bool) -> MultiBatchReplay {
    let rec = load_recording(dir);
    let (trainer, demos, batch_size) = (rec.trainer(), &rec.demos, rec.batch_size);
    let batches = demos.len().div_ceil(batch_size);
    let mut draws = rec.recorded_draws(dir, reverse_samples);
    let mut model = load_model(&dir.join("init"));
    let (mut steps, mut drifts, mut whole) = (Vec::new(), Vec::new(), Vec::new());
    let mut record = |epoch: usize, m: &RewardModel, l: &EpochLoss| {
        steps.extend(l.steps.iter().copied());
        let after = dir.join(format!("after-epoch{}", epoch - 1));
        if !after.is_dir() {
            return Ok(());
        }
        let (drift, all) = parameter_drift(m, &after);
        drifts.push(drift);
        whole.push(all);
        Ok(())
    };
    trainer
        .train(
            &mut model,
            demos,
            rec.epochs,
            rec.lr,
            &mut draws,
            &mut record,
        )
        .unwrap();
    MultiBatchReplay {
        steps,
        batches,
        batch_size,
        drifts,
        whole,
    }
}

/// Hidden-layer biases: their gradients are sums over every row whose terms largely cancel
/// (L_IRL's weights sum to zero), so f32 rounding of the rows reaches them amplified (golden
/// step: 8e-5 and 5e-5 relative, every other gradient <= 7e-6), and Adam's per-entry
/// normalisation amplifies it again. Measured here after epoch 2: fc3.bias 1.6e-4 with the
/// recorded sample order and 8.3e-5 with the same samples reversed (the same loss in exact
/// arithmetic), so 1e-4 is the f32 floor for these two, not a bound on the method.
const CANCELLING_BIASES: [&str; 2] = ["fc2.bias", "fc3.bias"];

#[test]
#[ignore = "needs MIRL_REFERENCE_DATA"]
fn multi_batch_epochs_replay_the_reference_masked_irl_loop() {
    let dir = reference("release-trainer-multibatch");
    let e = json(&dir.join("expected.json"));
    let want = e["steps"].as_array().unwrap();
    for reverse in [false, true] {
        let order = if reverse {
            "contrast samples reversed"
        } else {
            "recorded order"
        };
        let run = replay_multi_batch(&dir, reverse);
        assert_eq!(run.steps.len(), want.len(), "{order}: steps");
        for (k, (got, w)) in run.steps.iter().zip(want).enumerate() {
            assert_eq!(got.demos as u64, w["demos"].as_u64().unwrap(), "step {k}");
            assert_eq!(got.samples, run.batch_size, "step {k}: contrast samples");
            for (value, key) in [
                (got.irl, "maxent_loss"),
                (got.mask, "masked_loss"),
                (got.loss, "loss"),
            ] {
                let w = w[key].as_f64().unwrap();
                let r = relative(value, w);
                println!(
                    "multi-batch ({order}) step {k} (epoch {}, batch {}, {} demos): {key} \
                     {value:.9} vs {w:.9} (relative {r:.1e})",
                    k / run.batches + 1,
                    k % run.batches + 1,
                    got.demos
                );
                assert!(
                    r <= 1e-5,
                    "{order}, step {k}: {key} {value} vs {w} ({r:.2e})"
                );
            }
        }
        for (epoch, (drift, whole)) in run.drifts.iter().zip(&run.whole).enumerate() {
            println!(
                "multi-batch ({order}): parameters after epoch {}: all {whole:.1e}; {}",
                epoch + 1,
                drift_text(drift)
            );
            assert!(
                *whole <= 1e-4,
                "{order}, after epoch {}: all parameters off by {whole:.2e}",
                epoch + 1
            );
            for (name, r) in drift {
                let tol = if CANCELLING_BIASES.contains(name) {
                    5e-4
                } else {
                    1e-4
                };
                assert!(
                    *r <= tol,
                    "{order}, after epoch {}: {name} off by {r:.2e}",
                    epoch + 1
                );
            }
        }
    }
}
