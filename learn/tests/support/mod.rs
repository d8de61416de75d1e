//! What the conformance tests share (one file per fixture: `golden_step.rs`, `golden_loop.rs`,
//! `multi_batch.rs`, `finite_differences.rs`): reading the reference fixtures
//! (`MIRL_REFERENCE_DATA`: the tests that read them are `#[ignore = "needs MIRL_REFERENCE_DATA"]`
//! and `.ci/run` runs them; a failure, naming what is missing, when it is unset or lacks a file), parameters by the reference's names, and [`RecordedDraws`], the reference's
//! recorded mini-batch draws replayed through the trainer. Also included, through a `#[path]`
//! module, by the root package's real-robot replay (`tests/real_robot.rs`).

#![allow(dead_code)]

use mirl_learn::method::MaskLossForm;
use mirl_learn::model::{PARAMETER_NAMES, RewardModel};
use mirl_learn::trainer::{Demo, Draws, Instruction};
use mirl_sim::npy;
use mirl_sim::preferences::{Preference, StateMask};
use std::path::{Path, PathBuf};

/// Values in one trajectory's states (21 x 19).
pub const TRAJ: usize = 21 * 19;

/// The reference data's fixture directory `sub`; a failure naming it when `MIRL_REFERENCE_DATA`
/// is unset or lacks it (the tests that call this are ignored by default).
pub fn reference(sub: &str) -> PathBuf {
    let dir = std::env::var_os("MIRL_REFERENCE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| panic!("needs MIRL_REFERENCE_DATA (the fixture {sub}/)"));
    let dir = dir.join(sub);
    assert!(
        dir.is_dir(),
        "MIRL_REFERENCE_DATA is set but {} is missing",
        dir.display()
    );
    dir
}

pub fn f64s(path: &Path) -> npy::NdArray<f64> {
    npy::read::<f64>(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub fn f32s(path: &Path) -> Vec<f32> {
    f64s(path).data.iter().map(|v| *v as f32).collect()
}

pub fn i64s(path: &Path) -> npy::NdArray<i64> {
    npy::read::<i64>(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Parameter `name` of `model`.
pub fn param(model: &RewardModel, name: &str) -> Vec<f32> {
    model.parameter(name).unwrap()
}

/// Sets parameter `name` of `model`.
pub fn set_param(model: &mut RewardModel, name: &str, v: &[f32]) {
    model.set_parameter(name, v).unwrap()
}

/// A model holding the reference parameters of `dir` (`init/`, `after20/`, ...).
pub fn load_model(dir: &Path) -> RewardModel {
    let mut model = RewardModel::new(0);
    for name in PARAMETER_NAMES {
        set_param(&mut model, name, &f32s(&dir.join(format!("{name}.npy"))));
    }
    model
}

pub fn relative_l2(got: &[f32], want: &[f32]) -> f64 {
    let num: f64 = got
        .iter()
        .zip(want)
        .map(|(a, b)| (*a as f64 - *b as f64).powi(2))
        .sum();
    let den: f64 = want.iter().map(|b| (*b as f64).powi(2)).sum();
    (num / den.max(1e-300)).sqrt()
}

/// Every parameter's relative L2 error against the reference's `dir/<name>.npy`, and that of
/// all parameters together.
pub fn parameter_drift(model: &RewardModel, dir: &Path) -> (Vec<(&'static str, f64)>, f64) {
    let (mut all_got, mut all_want) = (Vec::new(), Vec::new());
    let drift = PARAMETER_NAMES
        .iter()
        .map(|name| {
            let want = f32s(&dir.join(format!("{name}.npy")));
            let got = param(model, name);
            let r = relative_l2(&got, &want);
            all_got.extend(got);
            all_want.extend(want);
            (*name, r)
        })
        .collect();
    (drift, relative_l2(&all_got, &all_want))
}

/// "name 1.2e-5, ..." of a [`parameter_drift`].
pub fn drift_text(drift: &[(&str, f64)]) -> String {
    drift
        .iter()
        .map(|(n, r)| format!("{n} {r:.1e}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Adds the reference's recorded masking noise (repeat-major: copy `repeat` of demonstration
/// `demo` of a batch of `demos` is `noise[repeat * demos + demo]`) on the irrelevant dimensions.
pub fn add_recorded_noise(
    noise: &[f32],
    demos: usize,
    demo: usize,
    repeat: usize,
    irrelevant: &[usize],
    states: &mut [f32],
) {
    let base = (repeat * demos + demo) * TRAJ;
    for (k, v) in states.iter_mut().enumerate() {
        if irrelevant.contains(&(k % 19)) {
            *v += noise[base + k];
        }
    }
}

/// The preferences of a fixture's `expected.json` `thetas`.
pub fn fixture_preferences(e: &serde_json::Value) -> Vec<Preference> {
    e["thetas"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            let v: Vec<i8> = t
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_i64().unwrap() as i8)
                .collect();
            Preference::from_theta([v[0], v[1], v[2], v[3], v[4]]).unwrap()
        })
        .collect()
}

/// Demonstrations (or contrast samples) of flat (trajectory, preference index) pairs, the
/// trajectory indexing the fixture's pool and the preference `prefs` (its instruction the same
/// index).
pub fn pair_demos(pairs: &[i64], prefs: &[Preference]) -> Vec<Demo> {
    pairs
        .chunks_exact(2)
        .map(|p| Demo {
            trajectory: p[0] as usize,
            preference: prefs[p[1] as usize],
            instruction: p[1] as usize,
        })
        .collect()
}

/// The recorded draws of a fixture in the layout of `release-trainer-multibatch/` and
/// `release-trainer-real/` (`draws/e<e>b<b>/`): per epoch, the demonstrations of each
/// mini-batch (their concatenation is the epoch's order), its contrast samples and its masking
/// noise (repeat r of the mini-batch's demonstration j adds `noise[r, j]` on the irrelevant
/// dimensions).
pub struct RecordedDraws {
    dir: PathBuf,
    batches: usize,
    epoch: Option<usize>,
    noise: Vec<f32>,
    noise_demos: usize,
    /// The trainer's demonstration of a recorded (pool trajectory, preference index) pair.
    pair: Box<dyn Fn(i64, i64) -> Demo>,
    /// Hands each mini-batch's contrast samples over in reverse order: the same loss in exact
    /// arithmetic, another order of f32 sums (the f32 floor of the comparison).
    pub reverse_samples: bool,
}

impl RecordedDraws {
    /// The draws of `dir`, `batches` mini-batches an epoch, their pairs given to the trainer as
    /// `pair` says.
    pub fn new(dir: &Path, batches: usize, pair: impl Fn(i64, i64) -> Demo + 'static) -> Self {
        RecordedDraws {
            dir: dir.to_path_buf(),
            batches,
            epoch: None,
            noise: Vec::new(),
            noise_demos: 0,
            pair: Box::new(pair),
            reverse_samples: false,
        }
    }

    /// The draws of `dir` with pairs as [`pair_demos`] reads them.
    pub fn of_fixture(dir: &Path, batches: usize, prefs: Vec<Preference>) -> Self {
        Self::new(dir, batches, move |t, p| Demo {
            trajectory: t as usize,
            preference: prefs[p as usize],
            instruction: p as usize,
        })
    }

    fn draw(&self, epoch: usize, batch: usize, file: &str) -> PathBuf {
        self.dir.join(format!("draws/e{epoch}b{batch}")).join(file)
    }
}

impl Draws for RecordedDraws {
    fn begin_epoch(&mut self, demos: usize) -> Vec<usize> {
        let e = self.epoch.map_or(0, |e| e + 1);
        self.epoch = Some(e);
        let order: Vec<usize> = (0..self.batches)
            .flat_map(|b| i64s(&self.draw(e, b, "demos.npy")).data)
            .map(|i| i as usize)
            .collect();
        assert_eq!(order.len(), demos, "epoch {e}: recorded order");
        order
    }

    fn contrast(&mut self, batch: usize, demos: usize) -> Vec<Demo> {
        let e = self.epoch.unwrap();
        let noise = npy::read::<f32>(&self.draw(e, batch, "noise.npy")).unwrap();
        assert_eq!(
            noise.shape[1], demos,
            "e{e}b{batch}: noise for {demos} demos"
        );
        self.noise_demos = demos;
        self.noise = noise.data;
        let mut samples: Vec<Demo> = i64s(&self.draw(e, batch, "samples.npy"))
            .data
            .chunks_exact(2)
            .map(|p| (self.pair)(p[0], p[1]))
            .collect();
        if self.reverse_samples {
            samples.reverse();
        }
        samples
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
        add_recorded_noise(
            &self.noise,
            self.noise_demos,
            demo,
            repeat,
            irrelevant,
            states,
        );
    }
}

/// The reference parameters' names (PyTorch layout, weight (out, in), as dfdx's).
pub const PARAMS: [&str; 14] = PARAMETER_NAMES;

/// The numbers of array `key` of a fixture's `expected.json`.
pub fn numbers(v: &serde_json::Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("expected.json has no array {key}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// |got - want| / |want|.
pub fn relative(got: f64, want: f64) -> f64 {
    (got - want).abs() / want.abs().max(1e-12)
}

/// A state mask from a fixture's 0/1 values.
pub fn mask_of(values: &[f64]) -> StateMask {
    let mut m = [0u8; 19];
    for (a, b) in m.iter_mut().zip(values) {
        *a = if *b > 0.5 { 1 } else { 0 };
    }
    m
}

/// A fixture's instructions: `expected.json`'s texts, the embeddings of
/// `inputs/instruction_embeddings.npy` and `mask(k)` for instruction k.
pub fn fixture_instructions(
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
