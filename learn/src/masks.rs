//! Where a method's state masks come from: the oracle, a mask file in the release's JSON format
//! (e.g. the recorded GPT-4o masks), or the oracle corrupted with false positives and negatives.

use crate::error::{LearnError, Result};
use mirl_sim::preferences::{Preference, StateMask};
use mirl_sim::state::StateLayout;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A source of state masks, as configured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MaskSource {
    /// The oracle mask of each preference.
    Oracle,
    /// Masks read from a JSON file `{"t1_t2_t3_t4_t5": [19 ints in {0,1}], ...}`.
    File {
        /// The file.
        path: PathBuf,
    },
    /// Masks predicted from ambiguous instructions, read from a file in the release's
    /// `gpt4o_masks_ambiguous.json` format (`{key: {omit_referent|omit_expression:
    /// {pred_state_mask}}}`), for one ambiguity style.
    AmbiguousFile {
        /// The file.
        path: PathBuf,
        /// `omit_referent` or `omit_expression`.
        style: mirl_sim::preferences::InstructionStyle,
    },
    /// The oracle with each irrelevant dimension turned on with probability `false_positive`
    /// and each relevant one turned off with probability `false_negative` (seeded, per preference).
    NoisyOracle {
        /// Probability that an irrelevant dimension is marked relevant.
        false_positive: f64,
        /// Probability that a relevant dimension is marked irrelevant.
        false_negative: f64,
        /// Seed of the corruption.
        seed: u64,
    },
}

/// Masks resolved for a set of preferences.
#[derive(Clone, Debug, PartialEq)]
pub struct MaskTable {
    masks: HashMap<Preference, StateMask>,
}

/// Reads a mask file in the release's format.
pub fn read_mask_file(path: &Path) -> Result<HashMap<Preference, StateMask>> {
    let text = std::fs::read_to_string(path).map_err(|e| LearnError::io(path, e))?;
    let bad = |message: String| LearnError::File {
        path: path.to_path_buf(),
        message,
    };
    let map: HashMap<String, serde_json::Value> =
        serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let mut out = HashMap::new();
    for (key, value) in map {
        let pref = Preference::from_key(&key).ok_or_else(|| {
            bad(format!(
                "key {key:?} is not a preference (t1_t2_t3_t4_t5 in {{-1,0,1}})"
            ))
        })?;
        let list = value.as_array().ok_or_else(|| {
            bad(format!(
                "key {key:?}: expected an array of {} values",
                StateLayout::DIM
            ))
        })?;
        if list.len() != StateLayout::DIM {
            return Err(bad(format!(
                "key {key:?}: {} values, expected {}",
                list.len(),
                StateLayout::DIM
            )));
        }
        let mut mask = [0u8; StateLayout::DIM];
        for (i, v) in list.iter().enumerate() {
            mask[i] = match v.as_u64() {
                Some(0) => 0,
                Some(1) => 1,
                _ => return Err(bad(format!("key {key:?} index {i}: {v} is not 0 or 1"))),
            };
        }
        out.insert(pref, mask);
    }
    Ok(out)
}

impl MaskSource {
    /// Resolves the masks of `preferences`; a preference missing from a mask file is an error.
    pub fn resolve(&self, preferences: &[Preference]) -> Result<MaskTable> {
        let mut masks = HashMap::new();
        match self {
            MaskSource::Oracle => {
                for p in preferences {
                    masks.insert(*p, p.oracle_mask());
                }
            }
            MaskSource::File { path } => {
                let all = read_mask_file(path)?;
                for p in preferences {
                    let m = all.get(p).ok_or_else(|| LearnError::File {
                        path: path.clone(),
                        message: format!("no mask for preference {}", p.key()),
                    })?;
                    masks.insert(*p, *m);
                }
            }
            MaskSource::AmbiguousFile { path, style } => {
                let all = mirl_lang::recorded::read_ambiguous_masks(path)?;
                for p in preferences {
                    let m = all
                        .iter()
                        .find(|m| m.preference == *p && m.style == *style)
                        .ok_or_else(|| LearnError::File {
                            path: path.clone(),
                            message: format!("no {style:?} mask for preference {}", p.key()),
                        })?;
                    masks.insert(*p, m.mask);
                }
            }
            MaskSource::NoisyOracle {
                false_positive,
                false_negative,
                seed,
            } => {
                for (key, v) in [
                    ("false_positive", false_positive),
                    ("false_negative", false_negative),
                ] {
                    if !(0.0..=1.0).contains(v) {
                        return Err(LearnError::invalid(
                            key,
                            format!("must be in [0, 1], got {v}"),
                        ));
                    }
                }
                for p in preferences {
                    // One stream per preference, so a preference's mask does not depend on the others.
                    let mut rng = mirl_sim::rng::stream(*seed, p.code() as u64);
                    let mut m = p.oracle_mask();
                    for v in m.iter_mut() {
                        let flip = if *v == 1 {
                            *false_negative
                        } else {
                            *false_positive
                        };
                        if rng.random::<f64>() < flip {
                            *v = 1 - *v;
                        }
                    }
                    masks.insert(*p, m);
                }
            }
        }
        Ok(MaskTable { masks })
    }
}

impl MaskTable {
    /// The mask of `preference` (all ones when it was not resolved).
    pub fn get(&self, preference: &Preference) -> StateMask {
        self.masks
            .get(preference)
            .copied()
            .unwrap_or([1; StateLayout::DIM])
    }
}

/// Precision, recall and F1 of `predicted` against `truth` over the relevant (1) dimensions.
pub fn mask_scores(predicted: &StateMask, truth: &StateMask) -> (f64, f64, f64) {
    let tp = predicted
        .iter()
        .zip(truth)
        .filter(|(p, t)| **p == 1 && **t == 1)
        .count() as f64;
    let fp = predicted
        .iter()
        .zip(truth)
        .filter(|(p, t)| **p == 1 && **t == 0)
        .count() as f64;
    let fn_ = predicted
        .iter()
        .zip(truth)
        .filter(|(p, t)| **p == 0 && **t == 1)
        .count() as f64;
    let precision = if tp + fp > 0.0 { tp / (tp + fp) } else { 0.0 };
    let recall = if tp + fn_ > 0.0 { tp / (tp + fn_) } else { 0.0 };
    let f1 = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    };
    (precision, recall, f1)
}

/// Precision, recall and F1 of a set of predicted masks against the truth, as the release
/// computes them: precision and recall averaged over the masks, F1 the harmonic mean of the two
/// averages.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaskScores {
    /// Mean precision.
    pub precision: f64,
    /// Mean recall.
    pub recall: f64,
    /// Harmonic mean of the mean precision and recall.
    pub f1: f64,
    /// Masks scored.
    pub masks: usize,
}

impl MaskScores {
    /// Scores `(predicted, truth)` pairs; `None` when there are none.
    pub fn of(pairs: &[(StateMask, StateMask)]) -> Option<MaskScores> {
        if pairs.is_empty() {
            return None;
        }
        let n = pairs.len() as f64;
        let (p, r) = pairs.iter().fold((0.0, 0.0), |(p, r), (pred, truth)| {
            let (pi, ri, _) = mask_scores(pred, truth);
            (p + pi, r + ri)
        });
        let (precision, recall) = (p / n, r / n);
        let f1 = if precision + recall > 0.0 {
            2.0 * precision * recall / (precision + recall)
        } else {
            0.0
        };
        Some(MaskScores {
            precision,
            recall,
            f1,
            masks: pairs.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mask_files_are_validated_by_key_and_index() {
        let dir = tempfile::tempdir().unwrap();
        let write = |text: &str| {
            let p = dir.path().join("m.json");
            std::fs::write(&p, text).unwrap();
            p
        };
        let ones = format!("[{}]", vec!["1"; 19].join(","));
        let p = write(&format!("{{\"1_0_0_0_0\": {ones}}}"));
        let prefs = [Preference::from_key("1_0_0_0_0").unwrap()];
        let table = MaskSource::File { path: p.clone() }
            .resolve(&prefs)
            .unwrap();
        assert_eq!(table.get(&prefs[0]), [1; 19]);
        let missing = [Preference::from_key("0_1_0_0_0").unwrap()];
        let e = MaskSource::File { path: p }
            .resolve(&missing)
            .unwrap_err()
            .to_string();
        assert!(e.contains("0_1_0_0_0"), "{e}");
        let e = read_mask_file(&write("{\"1_0_0_0_0\": [1, 0]}"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("2 values"), "{e}");
        let e = read_mask_file(&write(&format!(
            "{{\"1_0_0_0_0\": [{}2]}}",
            "0,".repeat(18)
        )))
        .unwrap_err()
        .to_string();
        assert!(e.contains("index 18"), "{e}");
        let e = read_mask_file(&write(&format!("{{\"1_0_9_0_0\": {ones}}}")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("1_0_9_0_0"), "{e}");
    }

    #[test]
    fn noisy_oracle_flips_at_the_requested_rates() {
        let prefs = Preference::all();
        let src = MaskSource::NoisyOracle {
            false_positive: 0.2,
            false_negative: 0.0,
            seed: 3,
        };
        let table = src.resolve(&prefs).unwrap();
        let (mut fp, mut neg) = (0usize, 0usize);
        for p in &prefs {
            let (m, o) = (table.get(p), p.oracle_mask());
            for (a, b) in m.iter().zip(&o) {
                assert!(
                    !(*b == 1 && *a == 0),
                    "false_negative = 0 must keep relevant dims"
                );
                if *b == 0 {
                    neg += 1;
                    fp += (*a == 1) as usize;
                }
            }
        }
        let rate = fp as f64 / neg as f64;
        assert!((rate - 0.2).abs() < 0.03, "{rate}");
        assert_eq!(src.resolve(&prefs).unwrap(), table);
        let (p, r, f) = mask_scores(&[1; 19], &prefs[0].oracle_mask());
        assert!(r == 1.0 && p < 1.0 && f > 0.0);
    }
}
