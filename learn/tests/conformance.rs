//! Conformance of the learner with the reference trainer, through the code training runs
//! ([`Trainer::loss_and_gradients`], [`Trainer::train`], draws injected through [`Draws`]):
//!
//! - the golden step (`release-trainer-step/`): costs, loss terms, every parameter's gradient at
//!   lambda = 10 and 0, and the 20-step Adam curves;
//! - the golden loop (`release-trainer-loop/`): 50 LC-RL epochs replayed with the reference's
//!   recorded demonstration orders and contrast samples;
//! - the multi-batch replay (`release-trainer-multibatch/`): two Masked IRL epochs of two
//!   mini-batches each (256 and 144 demonstrations, 256 contrast samples each), every draw
//!   recorded: the loss terms before each of the four steps and the parameters after each epoch;
//! - finite differences of the whole step for every preset, both masking-loss forms, both
//!   estimators and both L_IRL forms (no reference data needed).
//!
//! The reference tests need `MIRL_REFERENCE_DATA`: skipped with a message when it is unset; a
//! missing file when it is set is a failure.

use dfdx::prelude::*;
use mirl_learn::method::{IrlEstimator, IrlForm, MaskLossForm, MaskUse, Method};
use mirl_learn::model::RewardModel;
use mirl_learn::trainer::{
    ContrastPlan, Demo, Draws, EpochLoss, Instruction, SeededDraws, StepTerms, Trainer,
};
use mirl_sim::npy;
use mirl_sim::preferences::{Preference, StateMask};
use std::path::{Path, PathBuf};

mod support;
use support::{
    RecordedDraws, TRAJ, add_recorded_noise, drift_text, f32s, f64s, fixture_preferences, i64s,
    json, load_model, pair_demos, param, parameter_drift, reference, relative_l2, set_param,
};

/// The reference parameters' names (PyTorch layout, weight (out, in), as dfdx's).
const PARAMS: [&str; 14] = mirl_learn::model::PARAMETER_NAMES;

fn grad(grads: &Gradients<f32, Cpu>, model: &RewardModel, name: &str) -> Vec<f32> {
    model.gradient(grads, name).unwrap()
}

fn numbers(v: &serde_json::Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("expected.json has no array {key}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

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
                gradient_error(name, &grad(grads, model, name), &want, state_grad),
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

fn relative(got: f64, want: f64) -> f64 {
    (got - want).abs() / want.abs().max(1e-12)
}

fn mask_of(values: &[f64]) -> StateMask {
    let mut m = [0u8; 19];
    for (a, b) in m.iter_mut().zip(values) {
        *a = if *b > 0.5 { 1 } else { 0 };
    }
    m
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

fn step_fixture() -> Option<StepFixture> {
    let dir = reference("release-trainer-step")?;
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
    Some(StepFixture {
        expected: json(&dir.join("expected.json")),
        states: [demo_states, sample_states].concat(),
        instructions,
        demos: (0..nd).map(demo).collect(),
        samples: (nd..nd + ns).map(demo).collect(),
        noise: f32s(&input("noise.npy")),
        dir,
    })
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
    assert_eq!(m.irl, IrlEstimator::Pooled);
    assert_eq!(m.irl_form, IrlForm::Executed);
    m
}

#[test]
fn golden_step_matches_the_reference_costs_losses_and_gradients() {
    let Some(fx) = step_fixture() else { return };
    let e = &fx.expected;
    let lambda = e["lambda"].as_f64().unwrap() as f32;
    let repeats = e["repeats"].as_u64().unwrap() as usize;
    let method = golden_methods(lambda);
    if let MaskUse::Implicit {
        repeats: r, form, ..
    } = &method.masks
    {
        assert_eq!((*r, *form), (repeats, MaskLossForm::Release));
    }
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
    let lambda10 = gradient_report(
        &fx.dir.join("grads"),
        &grads,
        &model,
        &step.loss.grad,
        lambda,
    );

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
    let report = gradient_report(
        &fx.dir.join("grads-irl"),
        &grads,
        &model,
        &step.loss.grad,
        0.0,
    );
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
fn golden_step_adam_curves_track_the_reference() {
    let Some(fx) = step_fixture() else { return };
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

/// A fixture's instructions: `expected.json`'s texts, the embeddings of
/// `inputs/instruction_embeddings.npy` and `mask(k)` for instruction k.
fn fixture_instructions(
    e: &serde_json::Value,
    dir: &Path,
    mask: impl Fn(usize) -> StateMask,
) -> Vec<Instruction> {
    let emb = f32s(&dir.join("inputs/instruction_embeddings.npy"));
    let texts = e["instructions"].as_array().unwrap();
    (0..texts.len())
        .map(|k| Instruction {
            text: texts[k].as_str().unwrap().to_string(),
            embedding: emb[k * 384..(k + 1) * 384].to_vec(),
            mask: mask(k),
        })
        .collect()
}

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
fn golden_loop_replays_fifty_lcrl_epochs() {
    let Some(dir) = reference("release-trainer-loop") else {
        return;
    };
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

/// Deterministic masking noise for finite differences: a fixed value per (demo, repeat, entry).
struct FixedNoise;

impl Draws for FixedNoise {
    fn begin_epoch(&mut self, demos: usize) -> Vec<usize> {
        (0..demos).collect()
    }
    fn contrast(&mut self, _: usize, _: usize) -> Vec<Demo> {
        Vec::new()
    }
    fn perturb(
        &mut self,
        form: MaskLossForm,
        demo: usize,
        repeat: usize,
        irrelevant: &[usize],
        states: &mut [f32],
    ) {
        for (w, row) in states.chunks_exact_mut(19).enumerate() {
            let h = |j: usize| {
                ((demo * 7919 + repeat * 104_729 + w * 31 + j * 17) % 1000) as f32 / 1000.0
            };
            match form {
                MaskLossForm::Release => {
                    for j in irrelevant {
                        row[*j] += 2.0 * h(*j) - 1.0;
                    }
                }
                // Away from 0, so that no per-state cost difference sits at the |x| kink.
                MaskLossForm::Paper => {
                    let j = irrelevant[(demo + repeat + w) % irrelevant.len()];
                    row[j] += 1.0 + h(j);
                }
            }
        }
    }
}

/// Synthetic states in the dataset's ranges (positions, a rotation-like block, objects).
fn synthetic_states(n: usize) -> Vec<f32> {
    (0..n * TRAJ)
        .map(|k| {
            let x = ((k * 2_654_435_761usize) % 10_007) as f32 / 10_007.0;
            2.0 * x - 1.0
        })
        .collect()
}

/// A synthetic batch over `synthetic_states(nd + ns)`: demonstration i is trajectory i under
/// instruction i (preference i), contrast sample j trajectory nd + j under instruction
/// j % `groups`.
fn synthetic_batch(
    prefs: &[Preference],
    nd: usize,
    ns: usize,
    groups: usize,
) -> (Vec<Demo>, Vec<Demo>) {
    let demo = |trajectory: usize, i: usize| Demo {
        trajectory,
        preference: prefs[i],
        instruction: i,
    };
    (
        (0..nd).map(|i| demo(i, i)).collect(),
        (0..ns).map(|j| demo(nd + j, j % groups)).collect(),
    )
}

#[test]
fn whole_step_gradients_match_finite_differences_for_every_method() {
    let (nd, ns) = (3, 4);
    let states = synthetic_states(nd + ns);
    let prefs = [
        Preference::from_key("1_0_0_0_0").unwrap(),
        Preference::from_key("0_-1_1_0_0").unwrap(),
        Preference::from_key("0_0_0_1_-1").unwrap(),
    ];
    let embedding = |seed: usize| -> Vec<f32> {
        let v: Vec<f32> = (0..384)
            .map(|k| (((k + 1) * (seed + 3) * 7 % 23) as f32 - 11.0) / 11.0)
            .collect();
        let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        v.iter().map(|x| x / norm).collect()
    };
    let checked = [
        ("cond.weight", 2),
        ("film_scale.weight", 2),
        ("film_shift.bias", 2),
        ("fc1.weight", 2),
        ("fc3.weight", 2),
        ("out.bias", 1),
    ];
    let (mut cases, mut kinks) = (0, 0);
    for preset in [
        "lcrl",
        "explicit-oracle",
        "explicit-llm",
        "masked-oracle",
        "masked-llm",
    ] {
        // The -llm presets read masks that differ from the oracle's (here: one extra relevant
        // dimension); the trainer sees the mask each instruction carries.
        let llm = preset.ends_with("-llm");
        let instructions: Vec<Instruction> = prefs
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let mut mask = p.oracle_mask();
                if llm {
                    mask[(5 + k) % 19] = 1;
                }
                Instruction {
                    text: p.instruction(mirl_sim::preferences::InstructionStyle::Clear),
                    embedding: embedding(k),
                    mask,
                }
            })
            .collect();
        let (demos, samples) = synthetic_batch(&prefs, nd, ns, 2);
        let masks_path = Path::new("unused-by-the-trainer.json");
        let forms: &[MaskLossForm] = if preset.starts_with("masked") {
            &[MaskLossForm::Release, MaskLossForm::Paper]
        } else {
            &[MaskLossForm::Release]
        };
        for form in forms {
            for estimator in [IrlEstimator::Pooled, IrlEstimator::PerInstruction] {
                for irl_form in [IrlForm::Executed, IrlForm::Elementwise] {
                    let mut method = Method::preset(preset, Some(masks_path), 1.0).unwrap();
                    method.irl = estimator;
                    method.irl_form = irl_form;
                    if let MaskUse::Implicit {
                        form: f, repeats, ..
                    } = &mut method.masks
                    {
                        *f = *form;
                        *repeats = 2;
                    }
                    let trainer = Trainer {
                        states: &states,
                        instructions: &instructions,
                        method: &method,
                        batch_size: 512,
                    };
                    let mut model = RewardModel::new(11);
                    let (base, grads) = trainer
                        .loss_and_gradients(
                            &model,
                            model.net.alloc_grads(),
                            &demos,
                            &samples,
                            &mut FixedNoise,
                        )
                        .unwrap();
                    // The reference detaches L_IRL's proposal q: the step's gradient is the
                    // derivative of the loss with q held at the base point's values.
                    let q = base.loss.proposal.clone();
                    let loss_at = |m: &RewardModel| -> f64 {
                        trainer
                            .loss_with_proposal(
                                m,
                                m.net.alloc_grads(),
                                &demos,
                                &samples,
                                &mut FixedNoise,
                                Some(&q),
                            )
                            .unwrap()
                            .0
                            .loss
                            .total
                    };
                    for (name, take) in checked {
                        let g = grad(&grads, &model, name);
                        let mut idx: Vec<usize> = (0..g.len()).collect();
                        idx.sort_by(|a, b| g[*b].abs().total_cmp(&g[*a].abs()));
                        let mut taken = 0;
                        for &k in &idx {
                            if taken == take {
                                break;
                            }
                            let original = param(&model, name);
                            let h = 1e-2f32 * original[k].abs().max(0.1);
                            let mut at = |delta: f32| {
                                let mut v = original.clone();
                                v[k] += delta;
                                set_param(&mut model, name, &v);
                                loss_at(&model)
                            };
                            let (up, mid, down) = (at(h), at(0.0), at(-h));
                            set_param(&mut model, name, &original);
                            let (forward, backward) =
                                ((up - mid) / h as f64, (mid - down) / h as f64);
                            // An |x| kink of the masking loss inside [-h, h] makes the one-sided
                            // differences disagree: such an entry is not a test of the
                            // gradient; the next largest is taken instead (counted).
                            if (forward - backward).abs()
                                > 0.02 * forward.abs().max(backward.abs()) + 1e-3
                            {
                                kinks += 1;
                                continue;
                            }
                            let numeric = (up - down) / (2.0 * h as f64);
                            let a = g[k] as f64;
                            // f32 network, central differences with a 1% step: 3% plus an
                            // absolute floor of 2e-3 (the loss is O(1)).
                            assert!(
                                (a - numeric).abs() <= 3e-2 * a.abs().max(numeric.abs()) + 2e-3,
                                "{preset} {form:?} {estimator:?} {irl_form:?}: d loss / d {name}[{k}] \
                                 analytic {a}, finite differences {numeric}"
                            );
                            cases += 1;
                            taken += 1;
                        }
                    }
                }
            }
        }
    }
    println!("{cases} finite-difference checks ({kinks} entries skipped at a kink)");
    // Kinks: ReLU and |x| of the masking loss; a fifth of the entries at most.
    assert!(kinks <= cases / 5, "{kinks} kinks in {cases} checks");
    assert_eq!(cases, (4 * 3 + 4 * 2 * 2) * 11);
}

/// One replay of the multi-batch fixture through [`Trainer::train`]: the terms of every step,
/// and every parameter's relative L2 error against `after-epoch<e>/` after each epoch.
struct MultiBatchReplay {
    steps: Vec<StepTerms>,
    batches: usize,
    batch_size: usize,
    drifts: Vec<Vec<(&'static str, f64)>>,
    /// Relative L2 error of all parameters together, after each epoch.
    whole: Vec<f64>,
    /// The parameters after the last epoch.
    model: RewardModel,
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
    match &method.masks {
        MaskUse::Implicit { repeats, form, .. } => {
            assert_eq!(*repeats as u64, e["mask_repeats"].as_u64().unwrap());
            assert_eq!(*form, MaskLossForm::Release);
        }
        other => panic!("masked-oracle uses masks {other:?}"),
    }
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
        model,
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
fn multi_batch_epochs_replay_the_reference_masked_irl_loop() {
    let Some(dir) = reference("release-trainer-multibatch") else {
        return;
    };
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

/// The premise of the trainer's zero output-bias gradient: every method's loss is unchanged when
/// a constant is added to every state cost (here: the output bias moved by 0.5), and the step
/// hands Adam exactly 0 for it.
#[test]
fn every_loss_is_invariant_to_the_output_bias() {
    let (nd, ns) = (3, 4);
    let states = synthetic_states(nd + ns);
    let prefs = [
        Preference::from_key("1_0_0_0_0").unwrap(),
        Preference::from_key("0_-1_1_0_0").unwrap(),
        Preference::from_key("0_0_0_1_-1").unwrap(),
    ];
    let instructions: Vec<Instruction> = prefs
        .iter()
        .enumerate()
        .map(|(k, p)| Instruction {
            text: format!("instruction {k}"),
            embedding: (0..384)
                .map(|j| ((j * (k + 2)) % 7) as f32 / 7.0 - 0.4)
                .collect(),
            mask: p.oracle_mask(),
        })
        .collect();
    let (demos, samples) = synthetic_batch(&prefs, nd, ns, 3);
    for preset in ["lcrl", "explicit-oracle", "masked-oracle"] {
        for form in [MaskLossForm::Release, MaskLossForm::Paper] {
            for estimator in [IrlEstimator::Pooled, IrlEstimator::PerInstruction] {
                for irl_form in [IrlForm::Executed, IrlForm::Elementwise] {
                    let mut method = Method::preset(preset, None, 1.0).unwrap();
                    method.irl = estimator;
                    method.irl_form = irl_form;
                    if let MaskUse::Implicit { form: f, .. } = &mut method.masks {
                        *f = form;
                    }
                    let trainer = Trainer {
                        states: &states,
                        instructions: &instructions,
                        method: &method,
                        batch_size: 512,
                    };
                    let mut model = RewardModel::new(5);
                    let loss = |m: &RewardModel| {
                        trainer
                            .loss_and_gradients(
                                m,
                                m.net.alloc_grads(),
                                &demos,
                                &samples,
                                &mut FixedNoise,
                            )
                            .unwrap()
                    };
                    let (base, grads) = loss(&model);
                    assert_eq!(grad(&grads, &model, "out.bias"), vec![0.0]);
                    let b = param(&model, "out.bias")[0];
                    set_param(&mut model, "out.bias", &[b + 0.5]);
                    let (shifted, _) = loss(&model);
                    let r = relative(shifted.loss.total, base.loss.total);
                    assert!(
                        r <= 1e-6,
                        "{preset} {form:?} {estimator:?} {irl_form:?}: loss {} -> {} when the \
                         output bias moves",
                        base.loss.total,
                        shifted.loss.total
                    );
                }
            }
        }
    }
}

/// Win rate per preference of `model` on a fixture's test pairs (`inputs/test_states.npy`,
/// `inputs/test_features.npy`): the share of consecutive pairs whose learned cost order agrees
/// with theta . phi, each preference under its instruction (the reference's `evaluate`).
fn fixture_win_rates(
    dir: &Path,
    model: &RewardModel,
    prefs: &[Preference],
    emb: &[f32],
) -> Vec<f64> {
    let states = f32s(&dir.join("inputs/test_states.npy"));
    let features = f64s(&dir.join("inputs/test_features.npy"));
    let n = features.shape[0];
    prefs
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let e: Vec<f32> = (0..n)
                .flat_map(|_| emb[k * 384..(k + 1) * 384].to_vec())
                .collect();
            let costs = model.trajectory_costs(&model.states(states.clone()), model.embeddings(e));
            let gt: Vec<f64> = (0..n)
                .map(|i| {
                    (0..5)
                        .map(|f| features.data[i * 5 + f] * p.theta[f] as f64)
                        .sum()
                })
                .collect();
            let agree = (0..n / 2)
                .filter(|&j| (gt[2 * j] > gt[2 * j + 1]) == (costs[2 * j] > costs[2 * j + 1]))
                .count();
            agree as f64 / (n / 2) as f64
        })
        .collect()
}

/// A diagnostic, not a check: replays a run recorded by `scripts/release-trainer.py real
/// --record DIR` (`MIRL_RECORDED_RUN=DIR`) through [`Trainer::train`] and prints, per step, the
/// loss terms against the recording's and, per recorded epoch, the parameters' drift; then the
/// replayed model's win rate on the train preferences against the recording's.
#[test]
#[ignore]
fn replay_a_recorded_run() {
    let Ok(dir) = std::env::var("MIRL_RECORDED_RUN") else {
        return;
    };
    let dir = PathBuf::from(dir);
    let e = json(&dir.join("expected.json"));
    let run = replay_multi_batch(&dir, false);
    let want = e["steps"].as_array().unwrap();
    for (k, (got, w)) in run.steps.iter().zip(want).enumerate() {
        if k % 4 == 0 || k + 1 == want.len() {
            println!(
                "step {k}: L_IRL {:.6} vs {:.6}, masking {:.6e} vs {:.6e}",
                got.irl,
                w["maxent_loss"].as_f64().unwrap(),
                got.mask,
                w["masked_loss"].as_f64().unwrap()
            );
        }
    }
    for (epoch, whole) in run.whole.iter().enumerate() {
        println!(
            "after epoch {}: all parameters off by {whole:.2e}",
            epoch + 1
        );
    }
    let prefs = fixture_preferences(&e);
    let emb = f32s(&dir.join("inputs/instruction_embeddings.npy"));
    let win = fixture_win_rates(&dir, &run.model, &prefs, &emb);
    let mean = win.iter().sum::<f64>() / win.len() as f64;
    let recorded: Vec<f64> = e["win_rate_after_last_epoch"]["train"]
        .as_object()
        .map(|m| m.values().map(|v| v.as_f64().unwrap()).collect())
        .unwrap_or_default();
    println!(
        "train win rate after {} epochs: replay {mean:.4}, recording {:.4}",
        run.steps.len() / run.batches,
        recorded.iter().sum::<f64>() / recorded.len().max(1) as f64
    );
}

/// A diagnostic beside [`replay_a_recorded_run`]: trains on a recording's inputs for its epochs
/// with this learner's own parts swapped in (`MIRL_REPLAY_VARIANT`: `rust-draws` keeps the
/// recording's initial parameters and draws with [`SeededDraws`] of seed `MIRL_REPLAY_SEED`;
/// `rust-init` starts from `RewardModel::new(seed)` and replays the recorded draws), and prints
/// the train win rate against the recording's.
#[test]
#[ignore]
fn train_a_recording_with_this_learners_parts() {
    let (Ok(dir), Ok(variant)) = (
        std::env::var("MIRL_RECORDED_RUN"),
        std::env::var("MIRL_REPLAY_VARIANT"),
    ) else {
        return;
    };
    let seed: u64 = std::env::var("MIRL_REPLAY_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(12345);
    let dir = PathBuf::from(dir);
    let rec = load_recording(&dir);
    let (trainer, epochs, lr, batch_size) = (rec.trainer(), rec.epochs, rec.lr, rec.batch_size);
    let mut ignore = |_: usize, _: &RewardModel, _: &EpochLoss| Ok(());
    let model = match variant.as_str() {
        "rust-draws" | "rust-both" => {
            let mut model = if variant == "rust-both" {
                RewardModel::new(seed)
            } else {
                load_model(&dir.join("init"))
            };
            let pool: Vec<usize> = (0..rec.states.len() / (21 * 19)).collect();
            let carried: Vec<(Preference, usize)> =
                rec.prefs.iter().copied().zip(0..rec.prefs.len()).collect();
            let mut draws = SeededDraws::new(
                SeededDraws::stream(seed, 1 << 20),
                pool,
                carried,
                ContrastPlan::Permutation { size: batch_size },
            )
            .unwrap();
            trainer
                .train(&mut model, &rec.demos, epochs, lr, &mut draws, &mut ignore)
                .unwrap();
            model
        }
        "rust-init" => {
            let mut model = RewardModel::new(seed);
            let mut draws = rec.recorded_draws(&dir, false);
            trainer
                .train(&mut model, &rec.demos, epochs, lr, &mut draws, &mut ignore)
                .unwrap();
            model
        }
        other => panic!("MIRL_REPLAY_VARIANT {other:?}: rust-draws or rust-init"),
    };
    let emb = f32s(&dir.join("inputs/instruction_embeddings.npy"));
    let win = fixture_win_rates(&dir, &model, &rec.prefs, &emb);
    println!(
        "{variant} (seed {seed}): train win rate after {epochs} epochs {:.4}",
        win.iter().sum::<f64>() / win.len() as f64
    );
}
