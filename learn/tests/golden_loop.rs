//! The golden loop (`release-trainer-loop/`): 50 LC-RL epochs replayed through
//! [`Trainer::train`] with the reference's recorded demonstration orders and contrast samples.
//!
//! Needs `MIRL_REFERENCE_DATA` (the fixture is not committed): `#[ignore = "needs ..."]`, run by
//! `.ci/run`; a failure naming what is missing when it is unset or lacks a file.
//!
//! [`Trainer::train`]: mirl_learn::trainer::Trainer::train
use mirl_learn::method::{MaskLossForm, Method};
use mirl_learn::model::RewardModel;
use mirl_learn::trainer::{Demo, Draws, EpochLoss, Trainer};
use mirl_sim::npy;
use mirl_sim::preferences::Preference;

mod support;
use support::*;

/// The golden loop's draws: recorded demonstration orders and contrast samples per epoch.
struct RecordedLoop {
    epoch: usize,
    orders: npy::NdArray<i64>,
    samples: npy::NdArray<i64>,
    prefs: Vec<Preference>,
}

impl Draws for RecordedLoop {
    fn begin_epoch(&mut self, demos: usize) -> Vec<usize> {
        let n = self.orders.shape[1];
        assert_eq!(n, demos);
        let order = self.orders.data[self.epoch * n..(self.epoch + 1) * n]
            .iter()
            .map(|i| *i as usize)
            .collect();
        self.epoch += 1;
        order
    }
    fn contrast(&mut self, batch: usize, _demos: usize) -> Vec<Demo> {
        assert_eq!(batch, 0, "the loop fixture has one batch per epoch");
        let n = self.samples.shape[1];
        let e = self.epoch - 1;
        pair_demos(&self.samples.data[e * n * 2..(e + 1) * n * 2], &self.prefs)
    }
    fn perturb(&mut self, _: MaskLossForm, _: usize, _: usize, _: &[usize], _: &mut [f32]) {
        panic!("LC-RL has no masking noise");
    }
}

#[test]
#[ignore = "needs MIRL_REFERENCE_DATA"]
fn golden_loop_replays_fifty_lcrl_epochs() {
    let dir = reference("release-trainer-loop");
    let e = json(&dir.join("expected.json"));
    let states = f32s(&dir.join("inputs/pool_states.npy"));
    let prefs = fixture_preferences(&e);
    let instructions = fixture_instructions(&e, &dir, |_| [1; 19]);
    let demos = pair_demos(&i64s(&dir.join("inputs/demos.npy")).data, &prefs);
    let method = Method::preset("lcrl", None, 0.0).unwrap();
    let trainer = Trainer {
        states: &states,
        instructions: &instructions,
        method: &method,
        batch_size: 512,
    };
    let mut draws = RecordedLoop {
        epoch: 0,
        orders: i64s(&dir.join("draws/demo_order.npy")),
        samples: i64s(&dir.join("draws/samples.npy")),
        prefs,
    };
    let epochs = e["epochs"].as_u64().unwrap() as usize;
    let lr = e["lr"].as_f64().unwrap();
    let mut model = load_model(&dir.join("init"));
    let mut losses = Vec::new();
    let mut record = |_: usize, _: &RewardModel, l: &EpochLoss| {
        losses.push(l.loss as f64);
        Ok(())
    };
    trainer
        .train(&mut model, &demos, epochs, lr, &mut draws, &mut record)
        .unwrap();
    let want = numbers(&e, "loss_per_epoch");
    let errors: Vec<f64> = losses
        .iter()
        .zip(&want)
        .map(|(a, b)| relative(*a, *b))
        .collect();
    for k in [0, 4, 9, 14, 19, 24, 29, 39, 49] {
        println!(
            "golden loop epoch {:2}: {:.6} vs {:.6} (relative {:.1e})",
            k + 1,
            losses[k],
            want[k],
            errors[k]
        );
    }
    let drift: Vec<String> = PARAMS
        .iter()
        .map(|name| {
            let w = f32s(&dir.join("after").join(format!("{name}.npy")));
            format!("{name} {:.1e}", relative_l2(&param(&model, name), &w))
        })
        .collect();
    println!(
        "parameters after {epochs} epochs vs after/: {}",
        drift.join(", ")
    );
    assert_eq!(losses.len(), epochs);
    // Measured here: <= 3.3e-5 through epoch 15, 9.8e-5 at epoch 20, then f32 rounding grows
    // about tenfold every 5 epochs (1e-3 at 30, 3e-2 at 40): 1e-4 for 15 epochs, 3e-4 to 20.
    for (k, r) in errors.iter().take(20).enumerate() {
        let tol = if k < 15 { 1e-4 } else { 3e-4 };
        assert!(
            *r <= tol,
            "epoch {}: {} vs {} ({r:.2e})",
            k + 1,
            losses[k],
            want[k]
        );
    }
}
