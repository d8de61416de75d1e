//! The golden step (`release-trainer-step/`) through the code training runs
//! ([`Trainer::loss_and_gradients`], [`Trainer::train`]): costs, loss terms, every parameter's
//! gradient at lambda = 10 and 0, and the 20-step Adam curves.
//!
//! Needs `MIRL_REFERENCE_DATA` (the fixture is not committed): `#[ignore = "needs ..."]`, run by
//! `.ci/run`; a failure naming what is missing when it is unset or lacks a file.
//!
//! [`Trainer::loss_and_gradients`]: mirl_learn::trainer::Trainer::loss_and_gradients
//! [`Trainer::train`]: mirl_learn::trainer::Trainer::train
use dfdx::prelude::*;
use mirl_learn::method::{Copies, IrlEstimator, IrlForm, MaskLossForm, Method};
use mirl_learn::model::RewardModel;
use mirl_learn::trainer::{Demo, Draws, EpochLoss, Instruction, Trainer};
use mirl_sim::preferences::Preference;
use std::path::{Path, PathBuf};

mod support;
use support::*;

/// The error of a parameter's gradient: relative L2, except for the output bias, whose exact
/// gradient is zero (the loss is invariant to a constant added to every state cost: L_IRL's
/// weights sum to zero and the masking term is antisymmetric; the reference gives 0 and
/// 1.8e-15): there the gradient is compared with the f32 resolution of the sum it is, its size
/// divided by 1e-2 * sum |d loss / d state cost| (so that <= 1e-4 means <= 1e-6 of that sum).
fn gradient_error(name: &str, got: &[f32], want: &[f32], state_grad: &[f32]) -> f64 {
    if name == "out.bias" {
        assert!(
            want[0].abs() < 1e-12,
            "the reference's out.bias gradient is {}",
            want[0]
        );
        let scale: f64 = state_grad.iter().map(|g| g.abs() as f64).sum();
        return (got[0] as f64).abs() / (1e-2 * scale);
    }
    relative_l2(got, want)
}

/// Every parameter's [`gradient_error`] against the reference gradients in `dir`, printed.
fn gradient_report(
    dir: &Path,
    grads: &Gradients<f32, Cpu>,
    model: &RewardModel,
    state_grad: &[f32],
    lambda: f32,
) -> Vec<(&'static str, f64)> {
    let report: Vec<(&'static str, f64)> = PARAMS
        .iter()
        .map(|name| {
            let want = f32s(&dir.join(format!("{name}.npy")));
            (
                *name,
                gradient_error(
                    name,
                    &model.gradient(grads, name).unwrap(),
                    &want,
                    state_grad,
                ),
            )
        })
        .collect();
    println!(
        "golden step gradients (lambda = {lambda}): {}",
        report
            .iter()
            .map(|(n, r)| format!("{n} {r:.1e}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    report
}

/// The golden step's draws: the recorded masking noise (repeat r of demonstration d adds
/// `noise[r, d]` on the irrelevant dimensions), the identity demonstration order and the fixed
/// contrast samples of the batch.
struct RecordedStep {
    noise: Vec<f32>,
    demos: usize,
    samples: Vec<Demo>,
}

impl Draws for RecordedStep {
    fn begin_epoch(&mut self, demos: usize) -> Vec<usize> {
        (0..demos).collect()
    }
    fn contrast(&mut self, _batch: usize, _demos: usize) -> Vec<Demo> {
        self.samples.clone()
    }
    fn perturb(
        &mut self,
        form: MaskLossForm,
        demo: usize,
        repeat: usize,
        irrelevant: &[usize],
        states: &mut [f32],
    ) {
        assert_eq!(form, MaskLossForm::Release);
        add_recorded_noise(&self.noise, self.demos, demo, repeat, irrelevant, states);
    }
}

struct StepFixture {
    dir: PathBuf,
    expected: serde_json::Value,
    states: Vec<f32>,
    instructions: Vec<Instruction>,
    demos: Vec<Demo>,
    samples: Vec<Demo>,
    noise: Vec<f32>,
}

fn step_fixture() -> StepFixture {
    let dir = reference("release-trainer-step");
    let input = |n: &str| dir.join("inputs").join(n);
    let demo_states = f32s(&input("demo_states.npy"));
    let sample_states = f32s(&input("sample_states.npy"));
    let (nd, ns) = (demo_states.len() / TRAJ, sample_states.len() / TRAJ);
    let demo_emb = f32s(&input("demo_embeddings.npy"));
    let sample_emb = f32s(&input("sample_embeddings.npy"));
    let masks = f64s(&input("demo_masks.npy"));
    let pref = Preference::from_key("1_0_0_0_0").unwrap();
    let mut instructions = Vec::new();
    for d in 0..nd {
        instructions.push(Instruction {
            text: format!("demo {d}"),
            embedding: demo_emb[d * 384..(d + 1) * 384].to_vec(),
            mask: mask_of(&masks.data[d * 19..(d + 1) * 19]),
        });
    }
    for s in 0..ns {
        instructions.push(Instruction {
            text: format!("sample {s}"),
            embedding: sample_emb[s * 384..(s + 1) * 384].to_vec(),
            mask: [1; 19],
        });
    }
    let demo = |i: usize| Demo {
        trajectory: i,
        preference: pref,
        instruction: i,
    };
    StepFixture {
        expected: json(&dir.join("expected.json")),
        states: [demo_states, sample_states].concat(),
        instructions,
        demos: (0..nd).map(demo).collect(),
        samples: (nd..nd + ns).map(demo).collect(),
        noise: f32s(&input("noise.npy")),
        dir,
    }
}

impl StepFixture {
    fn draws(&self) -> RecordedStep {
        RecordedStep {
            noise: self.noise.clone(),
            demos: self.demos.len(),
            samples: self.samples.clone(),
        }
    }
}

/// The reference's step at lambda = 10 (Masked IRL, release form, 10 repeats, oracle masks) and
/// at lambda = 0 (LC-RL).
fn golden_methods(lambda: f32) -> Method {
    let name = if lambda > 0.0 {
        "masked-oracle"
    } else {
        "lcrl"
    };
    let m = Method::preset(name, None, lambda).unwrap();
    // The release's estimator in its executed reading.
    let objective = format!("{:?}", m.objective);
    let (pooled, executed) = (
        format!("{:?}", IrlEstimator::Pooled),
        format!("{:?}", IrlForm::Executed),
    );
    assert!(
        objective.contains(&format!("estimator: {pooled}"))
            && objective.contains(&format!("form: {executed}")),
        "{objective}"
    );
    m
}

#[test]
#[ignore = "needs MIRL_REFERENCE_DATA"]
fn golden_step_matches_the_reference_costs_losses_and_gradients() {
    let fx = step_fixture();
    let e = &fx.expected;
    let lambda = e["lambda"].as_f64().unwrap() as f32;
    let repeats = e["repeats"].as_u64().unwrap() as usize;
    let method = golden_methods(lambda);
    assert_eq!(
        method.objective.batch().copies,
        Some(Copies {
            form: MaskLossForm::Release,
            repeats
        })
    );
    let trainer = Trainer {
        states: &fx.states,
        instructions: &fx.instructions,
        method: &method,
        batch_size: 512,
    };
    let model = load_model(&fx.dir.join("init"));
    let (step, grads) = trainer
        .loss_and_gradients(
            &model,
            model.net.alloc_grads(),
            &fx.demos,
            &fx.samples,
            &mut fx.draws(),
        )
        .unwrap();
    let (nd, ns) = (fx.demos.len(), fx.samples.len());
    let mut worst = 0f64;
    for (k, want) in numbers(e, "demo_costs").iter().enumerate() {
        worst = worst.max(relative(step.costs[k] as f64, *want));
    }
    for (k, want) in numbers(e, "sample_costs").iter().enumerate() {
        worst = worst.max(relative(step.costs[nd + k] as f64, *want));
    }
    // The reference lists perturbed costs repeat-major (r * nd + d); ours are demo-major.
    for (k, want) in numbers(e, "perturbed_costs").iter().enumerate() {
        let (r, d) = (k / nd, k % nd);
        worst = worst.max(relative(
            step.costs[nd + ns + d * repeats + r] as f64,
            *want,
        ));
    }
    println!("golden step: worst relative cost error {worst:.2e}");
    assert!(worst <= 1e-5, "costs off by {worst:.2e}");
    for (got, key) in [
        (step.loss.irl, "maxent_loss"),
        (step.loss.mask, "masked_loss"),
        (step.loss.total, "loss"),
    ] {
        let want = e[key].as_f64().unwrap();
        let r = relative(got, want);
        println!("golden step: {key} {got:.9} vs {want:.9} (relative {r:.2e})");
        assert!(r <= 1e-5, "{key}: {got} vs {want}");
    }
    let lambda10 = gradient_report(&fx.dir.join("grads"), &grads, &model, &step.grad, lambda);

    // L_IRL alone: the LC-RL step.
    let lcrl = golden_methods(0.0);
    let trainer = Trainer {
        method: &lcrl,
        ..trainer
    };
    let (step, grads) = trainer
        .loss_and_gradients(
            &model,
            model.net.alloc_grads(),
            &fx.demos,
            &fx.samples,
            &mut fx.draws(),
        )
        .unwrap();
    assert!(relative(step.loss.total, e["maxent_loss"].as_f64().unwrap()) <= 1e-5);
    let report = gradient_report(&fx.dir.join("grads-irl"), &grads, &model, &step.grad, 0.0);
    for (name, r) in lambda10 {
        assert!(
            r <= 1e-4,
            "d loss / d {name} (lambda = {lambda}): relative L2 error {r:.2e}"
        );
    }
    for (name, r) in report {
        assert!(r <= 1e-4, "d L_IRL / d {name}: relative L2 error {r:.2e}");
    }
}

/// The losses before each of `steps` Adam steps on the fixture's batch, through the training
/// phase code (one batch per epoch), and the final model.
fn adam_curve(fx: &StepFixture, method: &Method, steps: usize, lr: f64) -> (Vec<f64>, RewardModel) {
    let trainer = Trainer {
        states: &fx.states,
        instructions: &fx.instructions,
        method,
        batch_size: 512,
    };
    let mut model = load_model(&fx.dir.join("init"));
    let mut losses = Vec::new();
    let mut record = |_: usize, _: &RewardModel, l: &EpochLoss| {
        losses.push(l.loss as f64);
        Ok(())
    };
    trainer
        .train(
            &mut model,
            &fx.demos,
            steps,
            lr,
            &mut fx.draws(),
            &mut record,
        )
        .unwrap();
    (losses, model)
}

#[test]
#[ignore = "needs MIRL_REFERENCE_DATA"]
fn golden_step_adam_curves_track_the_reference() {
    let fx = step_fixture();
    let e = &fx.expected;
    let steps = e["adam_steps"].as_u64().unwrap() as usize;
    let lr = e["lr"].as_f64().unwrap();
    // lambda = 0: 1e-4 for the first 18 steps, then 5e-4: f32 rounding of the per-trajectory
    // loss gradient alone puts ~8e-5 into the bias gradients (whose per-row terms cancel: the
    // L_IRL weights sum to zero; the same in a NumPy f32 emulation, 8.5e-7 with f64 weights),
    // and Adam's per-entry normalisation amplifies it to 2.2e-4 at step 18 (README).
    // lambda = 10: 1e-4 for 12 steps, then 2e-2 (the L1 kink).
    for (lambda, key, after, strict_steps, loose) in [
        (
            0.0f32,
            "loss_before_each_adam_step_irl",
            "after20-irl",
            18,
            5e-4,
        ),
        (10.0, "loss_before_each_adam_step", "after20", 12, 2e-2),
    ] {
        let method = golden_methods(lambda);
        let (losses, model) = adam_curve(&fx, &method, steps, lr);
        let want = numbers(e, key);
        assert_eq!(losses.len(), want.len());
        let errors: Vec<f64> = losses
            .iter()
            .zip(&want)
            .map(|(a, b)| relative(*a, *b))
            .collect();
        println!(
            "Adam curve lambda = {lambda}: relative errors {}",
            errors
                .iter()
                .map(|r| format!("{r:.1e}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
        let drift: Vec<String> = PARAMS
            .iter()
            .map(|name| {
                let w = f32s(&fx.dir.join(after).join(format!("{name}.npy")));
                format!("{name} {:.1e}", relative_l2(&param(&model, name), &w))
            })
            .collect();
        println!(
            "parameters after {steps} steps vs {after}/: {}",
            drift.join(", ")
        );
        for (k, r) in errors.iter().enumerate() {
            let tol = if k < strict_steps { 1e-4 } else { loose };
            assert!(
                *r <= tol,
                "lambda = {lambda}, step {k}: {} vs {} ({r:.2e})",
                losses[k],
                want[k]
            );
        }
    }
}
