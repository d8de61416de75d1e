//! Real-robot conformance as a distribution (issue #37): this learner's RQ3 runs (a results
//! directory of `scenarios/paper-rq3-conformance.toml`) against the reference trainer's own runs
//! over seeds (`release-trainer-real-seeds/runs.json`), at every checkpoint the fixture records.
//! Win rates by two one-sided tests (TOST) against margins fixed before the runs, their spread,
//! and the loss terms and mean costs without a verdict, so that a difference shows where it
//! starts. `mirl conformance` writes the comparison (`results/CONFORMANCE.md`).

use crate::analysis::stats::COVERAGE;
use crate::analysis::stats::{mean, std_dev, t_quantile};
use crate::records::{RunResult, load_results};
use anyhow::{Context, Result, bail};
use mirl_learn::phase::TrainingPhase;
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::Path;

/// The equivalence margin of the train preferences' win rate (set before the runs, issue #37).
pub const TRAIN_MARGIN: f64 = 0.02;
/// The equivalence margin of the zero-shot (test preferences') win rate.
pub const ZERO_SHOT_MARGIN: f64 = 0.04;

/// The fixture's methods and this harness's presets for them.
pub const METHODS: [(&str, &str); 2] = [("masked", "masked-oracle"), ("lcrl", "lcrl")];

/// One run of the fixture (the fields this comparison reads).
#[derive(Debug, Deserialize)]
struct FixtureRun {
    method: String,
    seed: u64,
    epochs: Vec<usize>,
    train_win: Vec<f64>,
    zero_shot_win: Vec<f64>,
    l_irl: Vec<f64>,
    masking_loss: Vec<f64>,
    mean_demo_cost: Vec<f64>,
    mean_pool_cost: Vec<f64>,
}

#[derive(Debug, Deserialize)]
struct Fixture {
    runs: Vec<FixtureRun>,
}

/// What is compared at a checkpoint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// Mean win rate over the train preferences.
    TrainWin,
    /// Mean win rate over the test preferences, zero-shot.
    ZeroShotWin,
    /// L_IRL on every demonstration and the pool samples, in the elementwise reading of the
    /// release's line: the fixture's `l_irl` is that reading (measured with the transcription,
    /// `scripts/release-trainer.py real --probe-every`, which computes both on one model).
    Irl,
    /// L_IRL in the executed form this learner and the release train by (this learner only:
    /// the fixture does not record it).
    IrlExecuted,
    /// The masking loss (Masked IRL only: this learner has none for LC-RL).
    Mask,
    /// Mean trajectory cost of the demonstrations.
    DemoCost,
    /// Mean trajectory cost of the pool samples.
    PoolCost,
}

impl Quantity {
    /// Every quantity, in the order of the tables.
    pub const ALL: [Quantity; 7] = [
        Quantity::TrainWin,
        Quantity::ZeroShotWin,
        Quantity::Irl,
        Quantity::IrlExecuted,
        Quantity::Mask,
        Quantity::DemoCost,
        Quantity::PoolCost,
    ];

    /// Its name in the tables.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::TrainWin => "train preferences' win rate",
            Quantity::ZeroShotWin => "zero-shot win rate",
            Quantity::Irl => "L_IRL (elementwise reading, the fixture's)",
            Quantity::IrlExecuted => "L_IRL (executed form, as trained)",
            Quantity::Mask => "masking loss",
            Quantity::DemoCost => "mean demonstration cost",
            Quantity::PoolCost => "mean pool cost",
        }
    }

    /// The equivalence margin (win rates only).
    pub fn margin(self) -> Option<f64> {
        match self {
            Quantity::TrainWin => Some(TRAIN_MARGIN),
            Quantity::ZeroShotWin => Some(ZERO_SHOT_MARGIN),
            _ => None,
        }
    }

    /// Whether the fixture records it.
    fn in_fixture(self) -> bool {
        self != Quantity::IrlExecuted
    }

    fn of_fixture(self, r: &FixtureRun, k: usize) -> Option<f64> {
        let v = match self {
            Quantity::IrlExecuted => return None,
            Quantity::TrainWin => &r.train_win,
            Quantity::ZeroShotWin => &r.zero_shot_win,
            Quantity::Irl => &r.l_irl,
            Quantity::Mask => &r.masking_loss,
            Quantity::DemoCost => &r.mean_demo_cost,
            Quantity::PoolCost => &r.mean_pool_cost,
        };
        v.get(k).copied()
    }

    /// This run's value after `epoch` pretraining epochs (from its curve points).
    fn of_run(self, r: &RunResult, epoch: usize) -> Option<f64> {
        let point = |prefs: &str| {
            r.curves.as_ref()?.iter().find(|c| {
                c.phase == TrainingPhase::Pretrain && c.epoch == epoch && c.preferences == prefs
            })
        };
        match self {
            Quantity::TrainWin => point("train").map(|c| c.win_rate),
            Quantity::ZeroShotWin => point("test").map(|c| c.win_rate),
            Quantity::Irl => point("train")?.losses.map(|l| l.irl_elementwise),
            Quantity::IrlExecuted => point("train")?.losses.map(|l| l.irl),
            Quantity::Mask => point("train")?.losses.map(|l| l.mask),
            Quantity::DemoCost => point("train")?.losses.map(|l| l.mean_demo_cost),
            Quantity::PoolCost => point("train")?.losses.map(|l| l.mean_pool_cost),
        }
    }
}

/// A sample's size, mean and SD.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Seeds.
    pub n: usize,
    /// Mean over seeds.
    pub mean: f64,
    /// SD over seeds.
    pub sd: f64,
}

impl Sample {
    fn of(v: &[f64]) -> Sample {
        Sample {
            n: v.len(),
            mean: mean(v),
            sd: std_dev(v),
        }
    }
}

/// Welch's difference of means `a - b` with its two-sided [`COVERAGE`] interval; `None` with
/// fewer than 2 values on a side.
pub fn welch(a: &[f64], b: &[f64]) -> Option<(f64, (f64, f64))> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (va, vb) = (std_dev(a).powi(2) / na, std_dev(b).powi(2) / nb);
    let d = mean(a) - mean(b);
    let se = (va + vb).sqrt();
    if se == 0.0 {
        return Some((d, (d, d)));
    }
    let df = (va + vb).powi(2) / (va * va / (na - 1.0) + vb * vb / (nb - 1.0));
    let half = t_quantile(0.5 + COVERAGE / 2.0, df.max(1.0)) * se;
    Some((d, (d - half, d + half)))
}

/// The spread's comparison (Brown-Forsythe): Welch's difference of the mean absolute deviations
/// from each sample's median, `a` minus `b`.
pub fn spread_difference(a: &[f64], b: &[f64]) -> Option<(f64, (f64, f64))> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let deviations = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let m = s.len();
        let median = if m % 2 == 1 {
            s[m / 2]
        } else {
            (s[m / 2 - 1] + s[m / 2]) / 2.0
        };
        v.iter().map(|x| (x - median).abs()).collect::<Vec<f64>>()
    };
    welch(&deviations(a), &deviations(b))
}

/// The TOST verdict at `margin`: the [`COVERAGE`] interval inside (-margin, margin) is
/// equivalence at 5% on each side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Equivalence {
    /// The interval lies inside the margins.
    Equivalent,
    /// It reaches a margin: equivalence is not shown.
    NotShown,
}

/// One quantity of one method at one checkpoint.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// The preset id.
    pub method: &'static str,
    /// Pretraining epochs.
    pub epoch: usize,
    /// What is compared.
    pub quantity: Quantity,
    /// This learner's runs.
    pub ours: Sample,
    /// The reference's runs.
    pub reference: Sample,
    /// Learner minus reference, with its Welch interval.
    pub difference: Option<(f64, (f64, f64))>,
    /// Spread: learner minus reference mean absolute deviation, with its Welch interval.
    pub spread: Option<(f64, (f64, f64))>,
    /// TOST at the quantity's margin (win rates).
    pub equivalence: Option<Equivalence>,
}

/// Every comparison of the runs in `results` with the fixture in `fixture_dir`.
pub fn compare(results: &Path, fixture_dir: &Path) -> Result<Vec<Comparison>> {
    let path = fixture_dir.join("runs.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let fixture: Fixture =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let (runs, bad) = load_results(results)?;
    if let Some((p, why)) = bad.first() {
        bail!("{}: {why}", p.display());
    }
    let mut out = Vec::new();
    for (fixture_method, preset) in METHODS {
        let reference: Vec<&FixtureRun> = fixture
            .runs
            .iter()
            .filter(|r| r.method == fixture_method)
            .collect();
        let Some(first) = reference.first() else {
            bail!("{}: no run of method {fixture_method:?}", path.display());
        };
        let ours: Vec<&RunResult> = runs.iter().filter(|r| r.spec.method == preset).collect();
        for (k, &epoch) in first.epochs.iter().enumerate() {
            for quantity in Quantity::ALL {
                if quantity == Quantity::Mask && preset == "lcrl" {
                    continue;
                }
                let theirs: Vec<f64> = reference
                    .iter()
                    .filter(|_| quantity.in_fixture())
                    .map(|r| {
                        quantity.of_fixture(r, k).with_context(|| {
                            format!(
                                "{}: run {} seed {} has no {} at epoch {epoch}",
                                path.display(),
                                r.method,
                                r.seed,
                                quantity.name()
                            )
                        })
                    })
                    .collect::<Result<_>>()?;
                let mine: Vec<f64> = ours
                    .iter()
                    .filter_map(|r| quantity.of_run(r, epoch))
                    .collect();
                let difference = welch(&mine, &theirs);
                let equivalence = quantity.margin().and_then(|m| {
                    difference.map(|(_, (lo, hi))| {
                        if -m < lo && hi < m {
                            Equivalence::Equivalent
                        } else {
                            Equivalence::NotShown
                        }
                    })
                });
                out.push(Comparison {
                    method: preset,
                    epoch,
                    quantity,
                    ours: Sample::of(&mine),
                    reference: Sample::of(&theirs),
                    difference,
                    spread: spread_difference(&mine, &theirs),
                    equivalence,
                });
            }
        }
    }
    Ok(out)
}

fn interval_text(d: Option<(f64, (f64, f64))>) -> String {
    match d {
        Some((d, (lo, hi))) => format!("{d:+.3} [{lo:+.3}, {hi:+.3}]"),
        None => "-".into(),
    }
}

/// The comparison as Markdown (`results/CONFORMANCE.md`).
pub fn markdown(comparisons: &[Comparison], source: &str) -> String {
    let mut md = format!(
        "# Real-robot conformance: this learner against the reference trainer over seeds\n\n\
         Written by `mirl conformance` from `{source}` and the reference's fixture \
         `release-trainer-real-seeds/` (the release's own `MaskedRL`, oracle masks and lambda 1, \
         and `MEIRL_Lang`, each from its seed's own initialisation and draws); a test regenerates \
         it. Seeds differ between the two, so only distributions compare: mean (SD) over seeds; \
         learner minus reference with Welch's 90% interval. Win rates are judged by two one-sided \
         tests at 5% each (TOST) against margins fixed before the runs, ±{TRAIN_MARGIN} on the \
         train preferences and ±{ZERO_SHOT_MARGIN} zero-shot (against the RQ3 orderings of \
         0.03-0.08 that the claims judge): *equivalent* when the interval lies inside them, \
         otherwise *not shown*. Spread: learner minus reference mean absolute deviation from the \
         median (Brown-Forsythe), Welch's 90% interval. The loss terms and mean costs (on every \
         demonstration and 512 pool samples, drawn apart from training) carry no verdict: they \
         show where a difference starts. This learner has no masking loss for LC-RL, so only \
         Masked IRL's is compared. The fixture's `l_irl` is the elementwise reading of the \
         release's L_IRL line, `mean(c_D) + log(sum e^(-c_S) + sum e^(-c_D))`, not the executed \
         form both trainers minimise (its (B, 1) costs broadcast against (B,) weights): on one \
         model the transcription `scripts/release-trainer.py real --probe-every 25` gives the \
         fixture's values in the one and this learner's in the other. So L_IRL is compared in \
         the elementwise reading, and the executed value is shown for this learner alone.\n\n"
    );
    for (_, preset) in METHODS {
        let _ = write!(
            md,
            "## {}\n\n| epoch | quantity | this learner | reference | learner minus reference | TOST | spread (MAD difference) |\n|---|---|---|---|---|---|---|\n",
            crate::records::paper_name(preset)
        );
        for c in comparisons.iter().filter(|c| c.method == preset) {
            let sample = |s: &Sample| {
                if s.n == 0 {
                    "no runs".to_string()
                } else {
                    format!("{:.3} ({:.3}), {} seeds", s.mean, s.sd, s.n)
                }
            };
            let tost = match (c.equivalence, c.quantity.margin()) {
                (Some(Equivalence::Equivalent), Some(m)) => format!("**equivalent** (±{m})"),
                (Some(Equivalence::NotShown), Some(m)) => format!("**not shown** (±{m})"),
                (None, Some(_)) => "too few seeds".into(),
                _ => "-".into(),
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {tost} | {} |",
                c.epoch,
                c.quantity.name(),
                sample(&c.ours),
                if c.quantity.in_fixture() {
                    sample(&c.reference)
                } else {
                    "not recorded".into()
                },
                interval_text(c.difference),
                interval_text(c.spread)
            );
        }
        md.push('\n');
    }
    md
}

/// `mirl conformance`: compares `results` with the fixture and writes the Markdown to `out`
/// (atomically); returns it.
pub fn write(results: &Path, fixture_dir: &Path, out: &Path) -> Result<String> {
    let comparisons = compare(results, fixture_dir)?;
    let source = results.file_name().map_or_else(
        || results.display().to_string(),
        |n| format!("results/{}", n.to_string_lossy()),
    );
    let md = markdown(&comparisons, &source);
    mirl_learn::write_atomically(out, md.as_bytes())?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welch_matches_a_hand_computation() {
        // a: mean 2, var 1 (n 3); b: mean 0, var 4 (n 5). se^2 = 1/3 + 4/5 = 1.1333;
        // df = 1.1333^2 / ((1/3)^2 / 2 + 0.8^2 / 4) = 1.28444 / 0.21556 = 5.9588.
        let a = [1.0, 2.0, 3.0];
        let b = [-2.0, -2.0, 0.0, 2.0, 2.0];
        assert!((std_dev(&b).powi(2) - 4.0).abs() < 1e-12);
        let (d, (lo, hi)) = welch(&a, &b).unwrap();
        let half = t_quantile(0.95, 5.958_762_886_597_938) * (1.0_f64 / 3.0 + 0.8).sqrt();
        assert!((d - 2.0).abs() < 1e-12);
        assert!(
            (hi - d - half).abs() < 1e-9 && (d - lo - half).abs() < 1e-9,
            "{lo} {hi}"
        );
    }

    #[test]
    fn tost_needs_the_whole_interval_inside_the_margin() {
        // A small true difference with little noise is equivalent at +-0.02; the same samples
        // shifted by 0.019 reach the margin.
        let reference: Vec<f64> = (0..13).map(|i| 0.47 + 0.001 * (i % 5) as f64).collect();
        let close: Vec<f64> = (0..20).map(|i| 0.472 + 0.001 * (i % 4) as f64).collect();
        let (_, (lo, hi)) = welch(&close, &reference).unwrap();
        assert!(-TRAIN_MARGIN < lo && hi < TRAIN_MARGIN, "{lo} {hi}");
        let far: Vec<f64> = close.iter().map(|x| x + 0.019).collect();
        let (_, (_, hi)) = welch(&far, &reference).unwrap();
        assert!(hi >= TRAIN_MARGIN, "{hi}");
    }

    #[test]
    fn the_spread_difference_sees_a_wider_sample_with_the_same_mean() {
        let narrow: Vec<f64> = (0..15)
            .map(|i| 0.5 + 0.002 * ((i % 5) as f64 - 2.0))
            .collect();
        let wide: Vec<f64> = (0..15)
            .map(|i| 0.5 + 0.02 * ((i % 5) as f64 - 2.0))
            .collect();
        assert_eq!(spread_difference(&[], &narrow), None);
        assert_eq!(spread_difference(&[0.5], &narrow), None);
        let (d, (lo, _)) = spread_difference(&wide, &narrow).unwrap();
        assert!(d > 0.0 && lo > 0.0, "{d} {lo}");
        let (m, (mlo, mhi)) = welch(&wide, &narrow).unwrap();
        assert!(m.abs() < 1e-12 && mlo < 0.0 && mhi > 0.0);
    }
}
