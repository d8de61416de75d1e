//! The reward model and the training loop: gradients against finite differences, masking
//! behaviour, determinism, checkpoints, and learning on a small dataset.

use dfdx::prelude::*;
use mirl_lang::encoder::HashEncoder;
use mirl_learn::method::{MaskLossForm, MaskRole, Method, MethodSettings};
use mirl_learn::model::RewardModel;
use mirl_learn::phase::{EvalPhase, TrainingPhase};
use mirl_learn::protocol::{
    CurvePoint, Learner, LogEvent, Observer, PreferenceSplit, TrainSettings,
};
use mirl_learn::trainer::{ContrastPlan, Demo, Instruction, SeededDraws, Trainer};
use mirl_sim::dataset::{Dataset, DatasetSpec};
use mirl_sim::preferences::Preference;
use mirl_sim::robot::PandaModel;
use std::sync::OnceLock;

/// The smoke scenario's dataset sizes (scenarios/smoke.toml).
fn smoke_dataset() -> &'static Dataset {
    static DATA: OnceLock<Dataset> = OnceLock::new();
    DATA.get_or_init(|| {
        let spec = DatasetSpec {
            configs: 8,
            pairs_per_config: 10,
            test_configs: 2,
            test_pairs_per_config: 10,
            ..DatasetSpec::default()
        };
        Dataset::generate(&PandaModel::new().unwrap(), &spec, 7, &|_| {}).unwrap()
    })
}

struct Recorder(Vec<LogEvent>);
impl Observer for Recorder {
    fn log(&mut self, event: &LogEvent) -> mirl_learn::Result<()> {
        self.0.push(event.clone());
        Ok(())
    }
}

fn settings(epochs: usize) -> TrainSettings {
    TrainSettings {
        epochs,
        finetune_epochs: epochs / 6,
        demos_per_preference: 10,
        seed: 3,
        ..TrainSettings::default()
    }
}

fn batch(model: &RewardModel, n: usize) -> (Vec<f32>, Vec<f32>) {
    let data = smoke_dataset();
    let states = data.train.states.data[..n * 21 * 19].to_vec();
    let emb: Vec<f32> = (0..n)
        .flat_map(|i| {
            use mirl_lang::encoder::LanguageEncoder;
            HashEncoder.encode(&format!("instruction {i}")).unwrap()
        })
        .collect();
    let _ = model;
    (states, emb)
}

/// Adds `delta` to entry `k` of one of the checked parameter tensors.
fn nudge(model: &mut RewardModel, which: usize, k: usize, delta: f32) {
    fn bump<S: Shape>(t: &mut Tensor<S, f32, Cpu>, k: usize, delta: f32) {
        let mut v = t.as_vec();
        v[k] += delta;
        t.copy_from(&v);
    }
    match which {
        0 => bump(&mut model.net.0.weight, k, delta),
        1 => bump(&mut model.net.1.weight, k, delta),
        2 => bump(&mut model.net.2.bias, k, delta),
        3 => bump(&mut model.net.3.0.0.weight, k, delta),
        _ => bump(&mut model.net.3.2.0.weight, k, delta),
    }
}

#[test]
fn model_gradients_match_finite_differences() {
    let mut model = RewardModel::new(5);
    let (states, emb) = batch(&model, 3);
    let loss_of = |m: &RewardModel| -> f64 {
        m.trajectory_costs(&m.states(states.clone()), m.embeddings(emb.clone()))
            .iter()
            .map(|c| *c as f64)
            .sum()
    };
    let g = model.net.alloc_grads();
    let costs = model.state_costs(
        &model.states(states.clone()),
        model.embeddings(emb.clone()).traced(g),
    );
    let grads = costs.sum::<(), Axes2<0, 1>>().backward();
    let analytic = [
        grads.get(&model.net.0.weight).as_vec(),
        grads.get(&model.net.1.weight).as_vec(),
        grads.get(&model.net.2.bias).as_vec(),
        grads.get(&model.net.3.0.0.weight).as_vec(),
        grads.get(&model.net.3.2.0.weight).as_vec(),
    ];
    let h = 1e-2f32;
    let mut checked = 0;
    for (which, grad) in analytic.iter().enumerate() {
        // The entries with the largest analytic gradient of each parameter tensor.
        let mut idx: Vec<usize> = (0..grad.len()).collect();
        idx.sort_by(|a, b| grad[*b].abs().total_cmp(&grad[*a].abs()));
        for &k in idx.iter().take(3) {
            let mut numeric = 0.0;
            for sign in [1.0f32, -1.0] {
                nudge(&mut model, which, k, sign * h);
                numeric += sign as f64 * loss_of(&model);
                nudge(&mut model, which, k, -sign * h);
            }
            numeric /= 2.0 * h as f64;
            let a = grad[k] as f64;
            assert!(
                (a - numeric).abs() <= 2e-2 * a.abs().max(numeric.abs()) + 2e-3,
                "parameter set {which} entry {k}: analytic {a}, finite differences {numeric}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 15);
}

#[test]
fn frozen_forward_matches_dfdx() {
    let model = RewardModel::new(6);
    let data = smoke_dataset();
    let states = data.test.states.data.clone();
    let n = data.test.len();
    use mirl_lang::encoder::LanguageEncoder;
    let e = HashEncoder.encode("Stay away from the laptop.").unwrap();
    let emb: Vec<f32> = (0..n).flat_map(|_| e.clone()).collect();
    let dfdx_costs = model.trajectory_costs(&model.states(states.clone()), model.embeddings(emb));
    let fast = mirl_learn::frozen::FrozenModel::new(&model).trajectory_costs(&states, &e);
    assert_eq!(fast.len(), n);
    for (a, b) in dfdx_costs.iter().zip(&fast) {
        assert!((a - b).abs() <= 1e-4 * a.abs().max(1.0), "{a} vs {b}");
    }
}

#[test]
fn checkpoints_round_trip_exactly() {
    let model = RewardModel::new(9);
    let (states, emb) = batch(&model, 4);
    let before =
        model.trajectory_costs(&model.states(states.clone()), model.embeddings(emb.clone()));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    model.save(&path).unwrap();
    let loaded = RewardModel::load(&path).unwrap();
    let after = loaded.trajectory_costs(&loaded.states(states), loaded.embeddings(emb));
    assert_eq!(before, after);
    std::fs::write(&path, b"junk").unwrap();
    assert!(
        RewardModel::load(&path)
            .unwrap_err()
            .to_string()
            .contains("m.safetensors")
    );
}

#[test]
fn explicit_masks_hide_masked_dimensions_in_evaluation() {
    let data = smoke_dataset();
    let split = PreferenceSplit::seeded(3, 2, 1).unwrap();
    let pref = split.train[0];
    let mask = pref.oracle_mask();
    let model = RewardModel::new(2);
    let states = data.test.states.data.clone();
    let mut shifted = states.clone();
    for (k, v) in shifted.iter_mut().enumerate() {
        if mask[k % 19] == 0 {
            *v += 0.7;
        }
    }
    let explicit = Method::preset("explicit-oracle", None, 1.0).unwrap();
    let learner = Learner::new(data, &explicit, &HashEncoder, &split, settings(6)).unwrap();
    assert_eq!(
        learner
            .learned_costs(&model, &pref, states.clone())
            .unwrap(),
        learner
            .learned_costs(&model, &pref, shifted.clone())
            .unwrap()
    );
    let lcrl = Method::preset("lcrl", None, 1.0).unwrap();
    let learner = Learner::new(data, &lcrl, &HashEncoder, &split, settings(6)).unwrap();
    assert_ne!(
        learner.learned_costs(&model, &pref, states).unwrap(),
        learner.learned_costs(&model, &pref, shifted).unwrap()
    );
}

#[test]
fn implicit_mask_loss_vanishes_for_a_model_that_ignores_masked_dimensions() {
    let mut model = RewardModel::new(4);
    let pref = Preference::from_key("1_0_0_0_0").unwrap();
    let mask = pref.oracle_mask();
    // Zero the first MLP layer's columns of the masked dimensions: the model ignores them.
    let mut w = model.net.3.0.0.weight.as_vec();
    for (k, v) in w.iter_mut().enumerate() {
        if mask[k % 19] == 0 {
            *v = 0.0;
        }
    }
    model.net.3.0.0.weight.copy_from(&w);
    let data = smoke_dataset();
    let (_, emb) = batch(&model, 1);
    let instructions = [Instruction {
        text: "Stay close to the table surface.".into(),
        embedding: emb,
        mask,
    }];
    for form in [MaskLossForm::Release, MaskLossForm::Paper] {
        let method = Method::with_settings(
            "masked-oracle",
            &MethodSettings {
                mask_loss: form,
                ..MethodSettings::default()
            },
        )
        .unwrap();
        let trainer = Trainer {
            states: &data.train.states.data,
            instructions: &instructions,
            method: &method,
            batch_size: 512,
        };
        let demo = |t| Demo {
            trajectory: t,
            preference: pref,
            instruction: 0,
        };
        let mut draws = SeededDraws::new(
            SeededDraws::stream(1, 2),
            (0..20).collect(),
            vec![(pref, 0)],
            ContrastPlan::Uniform,
        )
        .unwrap();
        let (step, _) = trainer
            .loss_and_gradients(
                &model,
                model.net.alloc_grads(),
                &[demo(0), demo(1)],
                &[demo(2), demo(3)],
                &mut draws,
            )
            .unwrap();
        assert!(step.loss.mask.abs() < 1e-4, "{form:?}: {}", step.loss.mask);
        // The perturbations did change the inputs: with the columns restored the loss is not 0.
        let fresh = RewardModel::new(4);
        let (step, _) = trainer
            .loss_and_gradients(
                &fresh,
                fresh.net.alloc_grads(),
                &[demo(0), demo(1)],
                &[demo(2), demo(3)],
                &mut draws,
            )
            .unwrap();
        assert!(step.loss.mask > 1e-3, "{form:?}: {}", step.loss.mask);
    }
}

#[test]
fn same_seed_gives_identical_runs() {
    let data = smoke_dataset();
    let split = PreferenceSplit::seeded(3, 2, 1).unwrap();
    let method = Method::preset("masked-oracle", None, 1.0).unwrap();
    let run = || {
        let learner = Learner::new(data, &method, &HashEncoder, &split, settings(6)).unwrap();
        let mut rec = Recorder(vec![]);
        let out = learner.run(&mut rec).unwrap();
        (rec.0, out.reports)
    };
    let (a, ra) = run();
    let (b, rb) = run();
    assert_eq!(a, b);
    assert_eq!(ra, rb);
    assert_eq!(ra.len(), 3);
    assert_eq!(
        a.iter()
            .filter(|e| matches!(e, LogEvent::Epoch { .. }))
            .count(),
        6 + 1
    );
}

#[test]
fn fused_mlp_gradients_match_the_dfdx_layers() {
    let model = RewardModel::new(8);
    let data = smoke_dataset();
    let n = 5000;
    let rows: Vec<f32> = data.train.states.data[..n * 19]
        .iter()
        .map(|v| v * 0.7 + 0.1)
        .collect();
    let weights: Vec<f32> = (0..n)
        .map(|i| ((i * 7919) % 13) as f32 / 13.0 - 0.4)
        .collect();
    let run = |fused: bool| {
        let x0 = model.dev.tensor_from_vec(rows.clone(), (n, Const::<19>));
        let w = model.dev.tensor_from_vec(weights.clone(), (n, Const::<1>));
        let x = x0.clone().traced(Gradients::leaky());
        let y = if fused {
            mirl_learn::fused::mlp_costs(&model.net, &model.dev, x.with_empty_tape())
        } else {
            model.net.3.forward(x.with_empty_tape())
        };
        let value = y.as_vec();
        let loss = (y * w).sum::<(), Axes2<0, 1>>() + x.sum::<(), Axes2<0, 1>>() * 0.0;
        let g = loss.backward();
        let m = &model.net.3;
        let grads = vec![
            g.get(&x0).as_vec(),
            g.get(&m.0.0.weight).as_vec(),
            g.get(&m.0.0.bias).as_vec(),
            g.get(&m.1.0.weight).as_vec(),
            g.get(&m.1.0.bias).as_vec(),
            g.get(&m.2.0.weight).as_vec(),
            g.get(&m.2.0.bias).as_vec(),
            g.get(&m.3.weight).as_vec(),
            g.get(&m.3.bias).as_vec(),
        ];
        (value, grads)
    };
    let (y_ref, g_ref) = run(false);
    let (y_fused, g_fused) = run(true);
    let rel = |a: &[f32], b: &[f32]| {
        let diff: f32 = a
            .iter()
            .zip(b)
            .map(|(p, q)| (p - q) * (p - q))
            .sum::<f32>()
            .sqrt();
        let norm: f32 = a.iter().map(|p| p * p).sum::<f32>().sqrt();
        diff / norm.max(1e-12)
    };
    assert!(
        rel(&y_ref, &y_fused) < 1e-5,
        "outputs differ: {}",
        rel(&y_ref, &y_fused)
    );
    for (k, (a, b)) in g_ref.iter().zip(&g_fused).enumerate() {
        let r = rel(a, b);
        assert!(r < 1e-4, "gradient {k}: relative difference {r}");
    }
}

#[test]
fn a_non_finite_loss_stops_the_run_naming_the_epoch() {
    let data = smoke_dataset();
    let split = PreferenceSplit::seeded(3, 0, 1).unwrap();
    let method = Method::preset("lcrl", None, 1.0).unwrap();
    let mut s = settings(20);
    s.lr = 1e300;
    let learner = Learner::new(data, &method, &HashEncoder, &split, s).unwrap();
    let err = learner
        .run(&mut Recorder(vec![]))
        .err()
        .expect("training diverges")
        .to_string();
    assert!(
        err.contains("pretrain") && err.contains("non-finite") && err.contains("epoch"),
        "{err}"
    );
}

/// A disambiguator that always answers with the same candidates.
struct Always(Vec<Preference>);
impl mirl_learn::instructions::Disambiguator for Always {
    fn candidates(
        &self,
        _: &Preference,
        _: mirl_sim::preferences::InstructionStyle,
        _: usize,
    ) -> mirl_learn::Result<Vec<Preference>> {
        Ok(self.0.clone())
    }
}

#[test]
fn demonstrations_carry_ambiguous_or_disambiguated_instructions_with_their_masks() {
    use mirl_learn::instructions::Labelling;
    let data = smoke_dataset();
    let key = |k: &str| Preference::from_key(k).unwrap();
    let (table_away, laptop_away) = (key("-1_0_0_0_0"), key("0_0_1_0_0"));
    let split = PreferenceSplit {
        train: vec![table_away],
        test: vec![laptop_away],
    };
    let method = Method::preset("explicit-oracle", None, 1.0).unwrap();
    let s = settings(6);
    let clear = Learner::new(data, &method, &HashEncoder, &split, s).unwrap();
    let amb = Labelling::Ambiguous { llm_masks: None };
    let ambiguous = Learner::with_labelling(data, &method, &HashEncoder, &split, s, &amb).unwrap();
    let dis = Labelling::Disambiguated(Box::new(Always(vec![table_away, laptop_away])));
    let disambiguated =
        Learner::with_labelling(data, &method, &HashEncoder, &split, s, &dis).unwrap();

    let c = clear.demonstrations(&split.train);
    let a = ambiguous.demonstrations(&split.train);
    let d = disambiguated.demonstrations(&split.train);
    assert_eq!(c.len(), 10);
    assert_eq!(a.len(), 20, "both ambiguous forms of each demonstration");
    assert_eq!(d.len(), 40, "two candidates for each of two forms");
    // The same trajectories, in the same order, under every labelling.
    let trajs = |v: &[mirl_learn::protocol::Demo], k: usize| -> Vec<usize> {
        v.iter().step_by(k).map(|d| d.trajectory).collect()
    };
    assert_eq!(trajs(&c, 1), trajs(&a, 2));
    assert_eq!(trajs(&c, 1), trajs(&d, 4));
    let texts = |l: &Learner, v: &[mirl_learn::protocol::Demo]| -> Vec<String> {
        v.iter()
            .take(4)
            .map(|d| l.instruction(d.instruction).text.clone())
            .collect()
    };
    assert_eq!(texts(&ambiguous, &a)[..2], ["Stay away.", "table."]);
    assert_eq!(
        texts(&disambiguated, &d),
        [
            "Stay away from the table surface.",
            "Stay away from the laptop.",
            "Stay away from the table surface.",
            "Stay away from the laptop."
        ]
    );
    // Oracle masks read from the instruction: the union of every meaning of "Stay away.", the
    // candidate's own mask for a disambiguated one.
    let stay_away = ambiguous.instruction(a[0].instruction).mask;
    assert_eq!(
        stay_away,
        mirl_lang::disambiguate::ambiguous_template_mask("Stay away.").unwrap()
    );
    assert_eq!(
        disambiguated.instruction(d[1].instruction).mask,
        laptop_away.oracle_mask()
    );
    assert_eq!(
        clear.instruction(c[0].instruction).mask,
        table_away.oracle_mask()
    );
    // Training and evaluation run under each labelling; the metrics of a preference evaluated
    // under several instructions stay in range.
    for learner in [&clear, &ambiguous, &disambiguated] {
        let outcome = learner.run(&mut Recorder(Vec::new())).unwrap();
        for r in &outcome.reports {
            for p in &r.preferences {
                assert!((0.0..=1.0).contains(&p.win_rate), "{p:?}");
                assert!(p.regret >= 0.0 && p.reward_variance.is_some(), "{p:?}");
            }
        }
    }
    // A preference outside the split is an error, not a panic.
    let model = RewardModel::new(1);
    let e = clear
        .evaluate(&model, EvalPhase::Pretrain, &[key("0_1_0_0_0")])
        .unwrap_err()
        .to_string();
    assert!(e.contains("0_1_0_0_0"), "{e}");
}

/// The reference's contrast set: pretraining draws `batch_size` distinct pool pairs per step
/// (a fresh permutation each epoch), fine-tuning as many as the demonstrations, with the TRAIN
/// preferences' instructions; `demo_instructions` draws the trained demonstrations' own.
#[test]
fn contrast_sets_are_drawn_as_the_reference_draws_them() {
    use mirl_learn::protocol::ContrastSet;
    use mirl_learn::trainer::Draws;
    let data = smoke_dataset();
    let split = PreferenceSplit::seeded(4, 2, 1).unwrap();
    let method = Method::preset("lcrl", None, 0.0).unwrap();
    let learner = Learner::new(data, &method, &HashEncoder, &split, settings(6)).unwrap();
    let train_demos = learner.demonstrations(&split.train);
    let test_demos = learner.demonstrations(&split.test);
    let instructions_of = |demos: &[Demo]| {
        let mut v: Vec<usize> = demos.iter().map(|d| d.instruction).collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    let (train_ids, test_ids) = (instructions_of(&train_demos), instructions_of(&test_demos));
    assert!(train_ids.iter().all(|i| !test_ids.contains(i)));
    let mut pre = learner.phase_draws(TrainingPhase::Pretrain).unwrap();
    let mut seen_epochs = Vec::new();
    for _ in 0..2 {
        let order = pre.begin_epoch(train_demos.len());
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..train_demos.len()).collect::<Vec<_>>());
        let s = pre.contrast(0, train_demos.len());
        assert_eq!(s.len(), 512, "pretraining: batch_size samples per step");
        let mut pairs: Vec<(usize, usize)> =
            s.iter().map(|d| (d.trajectory, d.instruction)).collect();
        pairs.sort_unstable();
        pairs.dedup();
        assert_eq!(pairs.len(), 512, "a slice of a permutation: no pair twice");
        assert!(s.iter().all(|d| train_ids.contains(&d.instruction)));
        assert!(s.iter().all(|d| data.split.train.contains(&d.trajectory)));
        seen_epochs.push(pairs);
    }
    assert_ne!(
        seen_epochs[0], seen_epochs[1],
        "a fresh permutation each epoch"
    );
    let mut fine = learner.phase_draws(TrainingPhase::Finetune).unwrap();
    fine.begin_epoch(test_demos.len());
    let s = fine.contrast(0, test_demos.len());
    assert_eq!(s.len(), test_demos.len());
    assert!(
        s.iter().all(|d| train_ids.contains(&d.instruction)),
        "fine-tuning contrasts with the train instructions"
    );
    let mut alt = settings(6);
    alt.contrast = ContrastSet::DemoInstructions;
    let learner = Learner::new(data, &method, &HashEncoder, &split, alt).unwrap();
    let mut pre = learner.phase_draws(TrainingPhase::Pretrain).unwrap();
    pre.begin_epoch(train_demos.len());
    assert_eq!(pre.contrast(0, train_demos.len()).len(), train_demos.len());
    let mut fine = learner.phase_draws(TrainingPhase::Finetune).unwrap();
    fine.begin_epoch(test_demos.len());
    let s = fine.contrast(0, test_demos.len());
    assert!(s.iter().all(|d| test_ids.contains(&d.instruction)));
}

/// `eval_every` logs learning-curve points of the train and test preferences during
/// pretraining and of the test preferences during fine-tuning, at the right epochs.
#[test]
fn eval_every_logs_learning_curves() {
    let data = smoke_dataset();
    let split = PreferenceSplit::seeded(3, 2, 1).unwrap();
    let method = Method::preset("masked-oracle", None, 10.0).unwrap();
    let mut s = settings(6);
    s.eval_every = 2;
    s.finetune_epochs = 3;
    let learner = Learner::new(data, &method, &HashEncoder, &split, s).unwrap();
    let mut rec = Recorder(vec![]);
    let out = learner.run(&mut rec).unwrap();
    let curves: Vec<(TrainingPhase, usize, String, f64, f64)> = rec
        .0
        .iter()
        .filter_map(|e| match e {
            LogEvent::Curve(c) => Some((
                c.phase,
                c.epoch,
                c.preferences.clone(),
                c.win_rate,
                c.cost_spread,
            )),
            _ => None,
        })
        .collect();
    let keys: Vec<(&str, usize, &str)> = curves
        .iter()
        .map(|(p, e, s, _, _)| (p.name(), *e, s.as_str()))
        .collect();
    assert_eq!(
        keys,
        vec![
            ("pretrain", 2, "train"),
            ("pretrain", 2, "test"),
            ("pretrain", 4, "train"),
            ("pretrain", 4, "test"),
            ("pretrain", 6, "train"),
            ("pretrain", 6, "test"),
            ("finetune", 2, "test"),
        ]
    );
    assert!(
        curves
            .iter()
            .all(|c| (0.0..=1.0).contains(&c.3) && c.4 >= 0.0)
    );
    // The last pretraining point is the pretrain evaluation's win rate (same model, same pairs).
    assert!((curves[4].3 - out.reports[0].overall.win_rate).abs() < 1e-12);
    let spread = out.reports[0].overall.cost_spread.expect("a cost spread");
    assert!((curves[4].4 - spread).abs() < 1e-12);
    // Measuring the curve changes nothing of the run: without it the reports are the same, to
    // the bit (so a scenario may add `eval_every` without changing its numbers).
    s.eval_every = 0;
    let plain = Learner::new(data, &method, &HashEncoder, &split, s)
        .unwrap()
        .run(&mut Recorder(vec![]))
        .unwrap();
    assert_eq!(format!("{:?}", plain.reports), format!("{:?}", out.reports));
}

/// `curve_losses`: the loss terms at each pretraining point on the train preferences, from a
/// stream of their own, so that the run's reports and its other curve values are unchanged to
/// the bit; the demonstrations' mean cost sits below the pool's once the reward has learnt.
#[test]
fn curve_losses_probe_the_loss_terms_without_changing_training() {
    let data = smoke_dataset();
    let split = PreferenceSplit::seeded(3, 2, 1).unwrap();
    let curves_of = |method: &Method, losses: bool| {
        let mut s = settings(6);
        s.eval_every = 3;
        s.finetune_epochs = 0;
        s.curve_losses = losses;
        let mut rec = Recorder(vec![]);
        let out = Learner::new(data, method, &HashEncoder, &split, s)
            .unwrap()
            .run(&mut rec)
            .unwrap();
        let curves: Vec<CurvePoint> = rec
            .0
            .into_iter()
            .filter_map(|e| match e {
                LogEvent::Curve(c) => Some(c),
                _ => None,
            })
            .collect();
        (out, curves)
    };
    for (id, has_mask) in [("masked-oracle", true), ("lcrl", false)] {
        let method = Method::preset(id, None, 10.0).unwrap();
        let (plain, plain_curves) = curves_of(&method, false);
        let (probed, curves) = curves_of(&method, true);
        assert_eq!(
            format!("{:?}", plain.reports),
            format!("{:?}", probed.reports),
            "{id}"
        );
        assert_eq!(curves.len(), plain_curves.len());
        for (c, p) in curves.iter().zip(&plain_curves) {
            assert_eq!(
                (c.win_rate, c.regret, c.cost_spread),
                (p.win_rate, p.regret, p.cost_spread)
            );
            assert!(p.losses.is_none());
            match (c.preferences.as_str(), &c.losses) {
                ("train", Some(l)) => {
                    assert!(l.irl.is_finite() && l.mean_demo_cost.is_finite(), "{l:?}");
                    // The elementwise reading is at most the executed one (Cauchy-Schwarz:
                    // mean e^{-c} * mean e^{c} >= 1 on each side), strictly once costs differ.
                    assert!(l.irl_elementwise < l.irl, "{id}: {l:?}");
                    assert_eq!(l.mask > 0.0, has_mask, "{id}: {l:?}");
                }
                ("test", None) => {}
                other => panic!("{id}: unexpected {other:?}"),
            }
        }
        let last = curves.iter().rev().find_map(|c| c.losses).unwrap();
        assert!(last.mean_demo_cost < last.mean_pool_cost, "{id}: {last:?}");
    }
    // Without learning-curve points there is nothing to probe: named.
    let mut s = settings(2);
    s.curve_losses = true;
    let e = s.validate("training.settings").unwrap_err().to_string();
    assert!(e.contains("training.settings.curve_losses"), "{e}");
}

/// A longer run begins as the shorter one: nothing in the first epochs depends on how many
/// follow, so the 1000-epoch protocol runs' points at 300 epochs are the 300-epoch runs'
/// results (README, "RQ1 at the paper's protocol"). Here a 6-epoch run's curve at 4 epochs is
/// a 4-epoch run's pretraining and zero-shot evaluation, bit for bit.
#[test]
fn a_longer_run_passes_through_the_shorter_runs_result() {
    let data = smoke_dataset();
    let split = PreferenceSplit::seeded(3, 2, 1).unwrap();
    let method = Method::preset("masked-oracle", None, 10.0).unwrap();
    let mut long = settings(6);
    long.eval_every = 2;
    long.finetune_epochs = 0;
    let mut rec = Recorder(vec![]);
    Learner::new(data, &method, &HashEncoder, &split, long)
        .unwrap()
        .run(&mut rec)
        .unwrap();
    let at4 = |prefs: &str| {
        rec.0
            .iter()
            .find_map(|e| match e {
                LogEvent::Curve(c) if c.epoch == 4 && c.preferences == prefs => Some(c.win_rate),
                _ => None,
            })
            .unwrap()
    };
    let mut short = long;
    short.epochs = 4;
    let out = Learner::new(data, &method, &HashEncoder, &split, short)
        .unwrap()
        .run(&mut Recorder(vec![]))
        .unwrap();
    assert_eq!(at4("train"), out.reports[0].overall.win_rate);
    assert_eq!(at4("test"), out.reports[1].overall.win_rate);
}

/// The release's no-language ablations: the costs read the states alone (any instruction gives
/// the same costs, in the dfdx forward and the frozen one), the MLP's gradients match finite
/// differences, training leaves the condition and FiLM parameters as drawn, and each preset
/// keeps its masks (Explicit Mask multiplies by them, Masked IRL applies the masking loss).
#[test]
fn no_language_presets_read_the_states_alone_and_keep_their_masks() {
    use mirl_learn::method::registered;
    use mirl_learn::model::Conditioning;
    let model = RewardModel::new(5).with_conditioning(Conditioning::None);
    let (states, emb) = batch(&model, 3);
    let costs =
        |e: Vec<f32>| model.trajectory_costs(&model.states(states.clone()), model.embeddings(e));
    let other: Vec<f32> = emb.iter().map(|x| -x + 0.3).collect();
    assert_eq!(costs(emb.clone()), costs(other.clone()));
    let language = RewardModel::new(5);
    assert_ne!(
        language.trajectory_costs(
            &language.states(states.clone()),
            language.embeddings(emb.clone())
        ),
        language.trajectory_costs(&language.states(states.clone()), language.embeddings(other))
    );
    let per_trajectory = states.len() / 3;
    let frozen = mirl_learn::frozen::FrozenModel::new(&model);
    for (k, c) in costs(emb.clone()).iter().enumerate() {
        let f = frozen.trajectory_costs(
            &states[k * per_trajectory..(k + 1) * per_trajectory],
            &emb[k * mirl_lang::encoder::EMBED_DIM..(k + 1) * mirl_lang::encoder::EMBED_DIM],
        )[0];
        assert!((c - f).abs() <= 1e-4 * c.abs().max(1.0), "{c} vs {f}");
    }
    // Gradients: none into the condition or FiLM, the MLP's against finite differences.
    let g = model.net.alloc_grads();
    let grads = model
        .state_costs(
            &model.states(states.clone()),
            model.embeddings(emb.clone()).traced(g),
        )
        .sum::<(), Axes2<0, 1>>()
        .backward();
    assert!(
        grads
            .get(&model.net.0.weight)
            .as_vec()
            .iter()
            .all(|x| *x == 0.0)
    );
    assert!(
        grads
            .get(&model.net.1.weight)
            .as_vec()
            .iter()
            .all(|x| *x == 0.0)
    );
    let analytic = grads.get(&model.net.3.0.0.weight).as_vec();
    let k = (0..analytic.len())
        .max_by(|a, b| analytic[*a].abs().total_cmp(&analytic[*b].abs()))
        .unwrap();
    let total = |m: &RewardModel| -> f64 {
        m.trajectory_costs(&m.states(states.clone()), m.embeddings(emb.clone()))
            .iter()
            .map(|c| *c as f64)
            .sum()
    };
    let (mut up, mut down) = (model.clone(), model.clone());
    nudge(&mut up, 3, k, 1e-2);
    nudge(&mut down, 3, k, -1e-2);
    let numeric = (total(&up) - total(&down)) / 2e-2;
    let a = analytic[k] as f64;
    assert!(
        (a - numeric).abs() <= 2e-2 * a.abs().max(numeric.abs()) + 2e-3,
        "analytic {a}, finite differences {numeric}"
    );
    // The presets: as the release names them, masks kept, language off.
    let ids: Vec<&str> = registered()
        .iter()
        .filter(|p| p.info().conditioning == Conditioning::None)
        .map(|p| p.as_str())
        .collect();
    assert_eq!(
        ids,
        ["meirl_no_lang", "explicitmask_no_lang", "maskedrl_no_lang"]
    );
    let m = |id| Method::preset(id, None, 1.0).unwrap();
    let role = |id| m(id).id.info().role;
    assert_eq!(role("meirl_no_lang"), MaskRole::None);
    assert!(m("meirl_no_lang").masks.is_none());
    assert_eq!(role("explicitmask_no_lang"), MaskRole::Explicit);
    assert!(m("explicitmask_no_lang").is_explicit());
    assert_eq!(role("maskedrl_no_lang"), MaskRole::Implicit);
    assert!(m("maskedrl_no_lang").objective.batch().copies.is_some());
    assert_eq!(m("maskedrl_no_lang").conditioning(), Conditioning::None);
    assert_eq!(m("masked-oracle").conditioning(), Conditioning::Language);
    // Training moves the MLP and leaves the condition and FiLM parameters as drawn.
    let data = smoke_dataset();
    let split = PreferenceSplit::seeded(3, 2, 1).unwrap();
    let method = m("maskedrl_no_lang");
    let learner = Learner::new(data, &method, &HashEncoder, &split, settings(6)).unwrap();
    let out = learner.run(&mut Recorder(vec![])).unwrap();
    let drawn = RewardModel::new(3);
    let trained = &out.finetuned;
    assert_eq!(trained.conditioning, Conditioning::None);
    assert_eq!(trained.net.0.weight.as_vec(), drawn.net.0.weight.as_vec());
    assert_eq!(trained.net.2.bias.as_vec(), drawn.net.2.bias.as_vec());
    assert_ne!(
        trained.net.3.0.0.weight.as_vec(),
        drawn.net.3.0.0.weight.as_vec()
    );
}
