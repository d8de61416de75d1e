//! Finite differences of the whole training step for every preset, both masking-loss forms,
//! both estimators and both L_IRL forms, and the invariance of every loss to the output bias (no
//! reference data needed).
use dfdx::prelude::*;
use mirl_learn::method::{IrlEstimator, IrlForm, MaskLossForm, Method, MethodSettings};
use mirl_learn::model::RewardModel;
use mirl_learn::trainer::{Demo, Draws, Instruction, Trainer};
use mirl_sim::preferences::Preference;
use std::path::Path;

mod support;
use support::*;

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
                    let method = Method::with_settings(
                        preset,
                        &MethodSettings {
                            llm_masks: Some(masks_path.to_path_buf()),
                            lambda: 1.0,
                            irl: estimator,
                            irl_form,
                            mask_loss: *form,
                            mask_repeats: 2,
                            ..MethodSettings::default()
                        },
                    )
                    .unwrap();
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
                    let q = base.proposal.clone().expect("MaxEnt IRL has a proposal");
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
                        let g = model.gradient(&grads, name).unwrap();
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
                    let method = Method::with_settings(
                        preset,
                        &MethodSettings {
                            lambda: 1.0,
                            irl: estimator,
                            irl_form,
                            mask_loss: form,
                            ..MethodSettings::default()
                        },
                    )
                    .unwrap();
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
                    assert_eq!(model.gradient(&grads, "out.bias").unwrap(), vec![0.0]);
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

/// Bradley-Terry pairs' loss is written on the taped trajectory costs (no hand-written
/// gradient): the tape's parameter gradients match central differences of the loss, with 2
/// alternatives per demonstration drawn from the contrast samples under each demonstration's
/// instruction, and a demonstration's row used by several pairs.
#[test]
fn bradley_terry_gradients_through_the_tape_match_finite_differences() {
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
    let (demos, samples) = synthetic_batch(&prefs, nd, ns, 2);
    let id = mirl_learn::method::MethodId::parse("bradley-terry").unwrap();
    for (alternatives, scale) in [(2, 1.0), (5, 0.5)] {
        let table = serde_json::json!({ "alternatives": alternatives, "scale": scale });
        let method = Method::build(id, &MethodSettings::default(), Some(&table)).unwrap();
        let trainer = Trainer {
            states: &states,
            instructions: &instructions,
            method: &method,
            batch_size: 512,
        };
        let mut model = RewardModel::new(13);
        let step = |m: &RewardModel| {
            trainer
                .loss_and_gradients(m, m.net.alloc_grads(), &demos, &samples, &mut FixedNoise)
                .unwrap()
        };
        let (base, grads) = step(&model);
        // Demonstrations, samples and the alternatives' rows.
        assert_eq!(base.costs.len(), nd + ns + nd * alternatives);
        assert!(base.proposal.is_none() && base.loss.mask == 0.0);
        let mut cases = 0;
        for name in ["cond.weight", "film_shift.bias", "fc1.weight", "fc3.weight"] {
            let g = model.gradient(&grads, name).unwrap();
            let mut idx: Vec<usize> = (0..g.len()).collect();
            idx.sort_by(|a, b| g[*b].abs().total_cmp(&g[*a].abs()));
            for &k in idx.iter().take(3) {
                let original = param(&model, name);
                let h = 1e-2f32 * original[k].abs().max(0.1);
                let mut at = |delta: f32| {
                    let mut v = original.clone();
                    v[k] += delta;
                    set_param(&mut model, name, &v);
                    step(&model).0.loss.total
                };
                let (up, down) = (at(h), at(-h));
                set_param(&mut model, name, &original);
                let numeric = (up - down) / (2.0 * h as f64);
                let a = g[k] as f64;
                assert!(
                    (a - numeric).abs() <= 3e-2 * a.abs().max(numeric.abs()) + 2e-3,
                    "alternatives {alternatives}: d loss / d {name}[{k}] analytic {a}, finite \
                     differences {numeric}"
                );
                cases += 1;
            }
        }
        assert_eq!(cases, 12);
        // Shift-invariant: the output bias's gradient is exactly 0.
        assert_eq!(model.gradient(&grads, "out.bias").unwrap(), vec![0.0]);
    }
    // Its settings table: an unknown key and a bad value are named.
    for (table, key) in [
        (serde_json::json!({ "pairs": 3 }), "pairs"),
        (
            serde_json::json!({ "alternatives": 0 }),
            "methods.bradley-terry.alternatives",
        ),
        (
            serde_json::json!({ "scale": -1.0 }),
            "methods.bradley-terry.scale",
        ),
    ] {
        let e = Method::build(id, &MethodSettings::default(), Some(&table))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(key) && e.contains("methods.bradley-terry"),
            "{e}"
        );
    }
}
