//! Where a method's state masks come from: the oracle, a mask file in the release's JSON format
//! (e.g. the recorded GPT-4o masks), or the oracle corrupted with false positives and negatives;
//! corrections a user applies to a source ([`MaskCorrection`]); and how a source's masks differ
//! from the oracle's ([`MaskScores`] overall, [`MaskErrors`] per feature and state dimension).

use crate::error::{LearnError, Result};
use mirl_sim::features::Feature;
use mirl_sim::preferences::{Preference, StateMask, feature_dims};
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
    /// Another source's masks with corrections applied (in order) after resolving them.
    Corrected {
        /// The source corrected.
        base: Box<MaskSource>,
        /// The corrections.
        corrections: Vec<MaskCorrection>,
    },
}

/// A correction of a mask source: wherever `feature` is weighted (non-zero in the preference),
/// the state dimensions `relevant` are marked relevant. E.g. the release's GPT-4o masks leave
/// out the cup's orientation (`R20`, dimension 9) for most preferences that weight the cup
/// feature; `{feature = "coffee", relevant = [9]}` restores it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaskCorrection {
    /// The feature whose preferences are corrected.
    pub feature: Feature,
    /// State dimensions (indices into the 19-d state, or names such as `"R20"`) to mark relevant.
    #[serde(deserialize_with = "state_dims")]
    pub relevant: Vec<usize>,
}

/// A state dimension as a scenario may write it: an index or a name of [`StateLayout::NAMES`].
#[derive(Deserialize)]
#[serde(untagged)]
enum StateDim {
    Index(i64),
    Name(String),
}

fn state_dims<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Vec<usize>, D::Error> {
    let dims = Vec::<StateDim>::deserialize(d)?;
    dims.into_iter()
        .map(|dim| match dim {
            StateDim::Index(i) => usize::try_from(i)
                .ok()
                .filter(|i| *i < StateLayout::DIM)
                .ok_or_else(|| {
                    serde::de::Error::custom(format!(
                        "state dimension {i} is out of range (0 to {}: {})",
                        StateLayout::DIM - 1,
                        dim_list()
                    ))
                }),
            StateDim::Name(n) => StateLayout::NAMES
                .iter()
                .position(|x| x.eq_ignore_ascii_case(&n))
                .ok_or_else(|| {
                    serde::de::Error::custom(format!(
                        "{n:?} is not a state dimension ({})",
                        dim_list()
                    ))
                }),
        })
        .collect()
}

/// `0 eef_x, 1 eef_y, ...`: the state dimensions, for error messages.
fn dim_list() -> String {
    StateLayout::NAMES
        .iter()
        .enumerate()
        .map(|(i, n)| format!("{i} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

impl MaskCorrection {
    /// Checks a list of corrections; `key` names it in errors (e.g.
    /// `training.llm_mask_corrections`): each needs at least one dimension, no dimension twice,
    /// and a feature appears once.
    pub fn validate_all(corrections: &[MaskCorrection], key: &str) -> Result<()> {
        for (i, c) in corrections.iter().enumerate() {
            let here = format!("{key}[{i}].relevant");
            if c.relevant.is_empty() {
                return Err(LearnError::invalid(&here, "names no state dimension"));
            }
            if let Some(d) = c.relevant.iter().find(|d| **d >= StateLayout::DIM) {
                return Err(LearnError::invalid(
                    &here,
                    format!(
                        "state dimension {d} is out of range (0 to {})",
                        StateLayout::DIM - 1
                    ),
                ));
            }
            for (j, d) in c.relevant.iter().enumerate() {
                if c.relevant[..j].contains(d) {
                    return Err(LearnError::invalid(
                        &here,
                        format!(
                            "state dimension {d} ({}) is listed twice",
                            StateLayout::NAMES[*d]
                        ),
                    ));
                }
            }
            if let Some(j) = corrections[..i].iter().position(|o| o.feature == c.feature) {
                return Err(LearnError::invalid(
                    format!("{key}[{i}].feature"),
                    format!(
                        "{} is corrected already by {key}[{j}]; merge the two",
                        c.feature.name()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Applies the correction to the mask of `preference`.
    pub fn apply(&self, preference: &Preference, mask: &mut StateMask) {
        if preference.active_features().any(|(f, _)| f == self.feature) {
            for d in &self.relevant {
                mask[*d] = 1;
            }
        }
    }

    /// `coffee: R20`: the correction as tables name it.
    pub fn describe(&self) -> String {
        let dims: Vec<&str> = self
            .relevant
            .iter()
            .map(|d| StateLayout::NAMES[*d])
            .collect();
        format!("{}: {}", self.feature.name(), dims.join(", "))
    }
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
            MaskSource::Corrected { base, corrections } => {
                MaskCorrection::validate_all(corrections, "corrections")?;
                let mut table = base.resolve(preferences)?;
                for (p, m) in table.masks.iter_mut() {
                    for c in corrections {
                        c.apply(p, m);
                    }
                }
                return Ok(table);
            }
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

/// How one state dimension of a source's masks compares with the oracle's.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DimensionErrors {
    /// The dimension (index into the 19-d state).
    pub dim: usize,
    /// Its name (`R20`).
    pub name: &'static str,
    /// Features whose oracle mask includes it (empty: no feature depends on it).
    pub features: Vec<Feature>,
    /// Masks whose oracle marks it relevant.
    pub relevant: usize,
    /// Masks that mark it relevant.
    pub marked: usize,
    /// Masks that mark it where the oracle does (true positives).
    pub hits: usize,
}

impl DimensionErrors {
    /// Share of the masks marking it that are right (`None` when none marks it).
    pub fn precision(&self) -> Option<f64> {
        (self.marked > 0).then(|| self.hits as f64 / self.marked as f64)
    }

    /// Share of the masks needing it that mark it (`None` when none needs it).
    pub fn recall(&self) -> Option<f64> {
        (self.relevant > 0).then(|| self.hits as f64 / self.relevant as f64)
    }
}

/// How a source's masks treat one feature's state dimensions.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FeatureErrors {
    /// The feature.
    pub feature: Feature,
    /// Its state dimensions ([`feature_dims`]).
    pub dims: Vec<usize>,
    /// Masks of preferences that weight the feature.
    pub weighted: usize,
    /// Of those, masks that mark every one of its dimensions.
    pub complete: usize,
    /// Of those, masks that mark none of its dimensions.
    pub absent: usize,
    /// Per dimension of the feature: masks of preferences weighting it that leave it out.
    pub missed: Vec<usize>,
}

impl FeatureErrors {
    /// Mean share of the feature's dimensions marked, over the masks of preferences weighting
    /// it (`None` when no preference weights it).
    pub fn recall(&self) -> Option<f64> {
        let dims = self.dims.len() * self.weighted;
        (dims > 0).then(|| 1.0 - self.missed.iter().sum::<usize>() as f64 / dims as f64)
    }
}

/// Where a source's masks differ from the oracle's: per feature (which of its dimensions a
/// preference weighting it misses) and per state dimension (added where no weighted feature
/// needs it, or missed).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MaskErrors {
    /// Masks compared.
    pub masks: usize,
    /// One entry per feature, in [`Feature::ALL`] order.
    pub features: Vec<FeatureErrors>,
    /// One entry per state dimension, in order.
    pub dimensions: Vec<DimensionErrors>,
}

impl MaskErrors {
    /// Compares each `(preference, predicted mask)` with the preference's oracle mask.
    pub fn of(masks: &[(Preference, StateMask)]) -> MaskErrors {
        let features = Feature::ALL
            .iter()
            .map(|&feature| {
                let dims = feature_dims(feature).to_vec();
                let mut e = FeatureErrors {
                    feature,
                    missed: vec![0; dims.len()],
                    dims,
                    weighted: 0,
                    complete: 0,
                    absent: 0,
                };
                for (p, m) in masks {
                    if !p.active_features().any(|(f, _)| f == feature) {
                        continue;
                    }
                    e.weighted += 1;
                    let marked = e.dims.iter().filter(|d| m[**d] == 1).count();
                    e.complete += (marked == e.dims.len()) as usize;
                    e.absent += (marked == 0) as usize;
                    for (k, d) in e.dims.iter().enumerate() {
                        e.missed[k] += (m[*d] == 0) as usize;
                    }
                }
                e
            })
            .collect();
        let dimensions = (0..StateLayout::DIM)
            .map(|dim| {
                let mut e = DimensionErrors {
                    dim,
                    name: StateLayout::NAMES[dim],
                    features: Feature::ALL
                        .iter()
                        .copied()
                        .filter(|f| feature_dims(*f).contains(&dim))
                        .collect(),
                    relevant: 0,
                    marked: 0,
                    hits: 0,
                };
                for (p, m) in masks {
                    let truth = p.oracle_mask()[dim] == 1;
                    let marked = m[dim] == 1;
                    e.relevant += truth as usize;
                    e.marked += marked as usize;
                    e.hits += (truth && marked) as usize;
                }
                e
            })
            .collect();
        MaskErrors {
            masks: masks.len(),
            features,
            dimensions,
        }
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
    #[test]
    fn corrections_mark_dimensions_only_where_the_feature_is_weighted() {
        let c: MaskCorrection =
            serde_json::from_str(r#"{"feature": "coffee", "relevant": ["r20", 2]}"#).unwrap();
        assert_eq!(c.relevant, vec![9, 2]);
        assert_eq!(c.describe(), "coffee: R20, eef_z");
        let cup = Preference::from_key("0_0_0_0_1").unwrap();
        let table = Preference::from_key("1_0_0_0_0").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.json");
        let zeros = format!("[{}]", vec!["0"; 19].join(","));
        std::fs::write(
            &path,
            format!("{{\"0_0_0_0_1\": {zeros}, \"1_0_0_0_0\": {zeros}}}"),
        )
        .unwrap();
        let src = MaskSource::Corrected {
            base: Box::new(MaskSource::File { path }),
            corrections: vec![c.clone()],
        };
        let t = src.resolve(&[cup, table]).unwrap();
        let mut want = [0u8; 19];
        want[9] = 1;
        want[2] = 1;
        assert_eq!(t.get(&cup), want);
        assert_eq!(t.get(&table), [0; 19]);
        for (text, needle) in [
            (r#"{"feature": "cup", "relevant": [9]}"#, "cup"),
            (r#"{"feature": "coffee", "relevant": [19]}"#, "out of range"),
            (r#"{"feature": "coffee", "relevant": [-1]}"#, "out of range"),
            (r#"{"feature": "coffee", "relevant": ["R33"]}"#, "R33"),
            (
                r#"{"feature": "coffee", "relevant": [9], "dims": 1}"#,
                "dims",
            ),
        ] {
            let e = serde_json::from_str::<MaskCorrection>(text)
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{text}: {e}");
        }
        let twice = vec![c.clone(), c.clone()];
        let e = MaskCorrection::validate_all(&twice, "k")
            .unwrap_err()
            .to_string();
        assert!(e.contains("k[1].feature"), "{e}");
        let empty = MaskCorrection {
            feature: Feature::Table,
            relevant: vec![],
        };
        let e = MaskCorrection::validate_all(&[empty], "k")
            .unwrap_err()
            .to_string();
        assert!(e.contains("k[0].relevant"), "{e}");
        let dup = MaskCorrection {
            feature: Feature::Table,
            relevant: vec![2, 2],
        };
        let e = MaskCorrection::validate_all(&[dup], "k")
            .unwrap_err()
            .to_string();
        assert!(e.contains("listed twice"), "{e}");
    }

    #[test]
    fn mask_errors_attribute_misses_and_additions_to_features_and_dimensions() {
        let cup_table = Preference::from_key("1_0_0_0_-1").unwrap();
        let laptop = Preference::from_key("0_0_1_0_0").unwrap();
        // The cup's R20 left out; the laptop's mask adds eef_z (the table's) and R00.
        let mut m1 = cup_table.oracle_mask();
        m1[9] = 0;
        let mut m2 = laptop.oracle_mask();
        m2[2] = 1;
        m2[3] = 1;
        let e = MaskErrors::of(&[(cup_table, m1), (laptop, m2)]);
        assert_eq!(e.masks, 2);
        let coffee = &e.features[4];
        assert_eq!((coffee.weighted, coffee.complete, coffee.absent), (1, 0, 1));
        assert_eq!(coffee.missed, vec![1]);
        assert_eq!(coffee.recall(), Some(0.0));
        let table = &e.features[0];
        assert_eq!((table.weighted, table.complete), (1, 1));
        assert_eq!(table.recall(), Some(1.0));
        assert_eq!(e.features[1].recall(), None);
        let r20 = &e.dimensions[9];
        assert_eq!((r20.relevant, r20.marked, r20.hits), (1, 0, 0));
        assert_eq!((r20.precision(), r20.recall()), (None, Some(0.0)));
        assert_eq!(r20.features, vec![Feature::Coffee]);
        let z = &e.dimensions[2];
        assert_eq!((z.relevant, z.marked, z.hits), (1, 2, 1));
        assert_eq!(z.precision(), Some(0.5));
        let r00 = &e.dimensions[3];
        assert!(r00.features.is_empty());
        assert_eq!((r00.relevant, r00.marked), (0, 1));
        assert_eq!(r00.precision(), Some(0.0));
        // The oracle's own masks have no errors.
        let all = Preference::all();
        let o: Vec<_> = all.iter().map(|p| (*p, p.oracle_mask())).collect();
        let e = MaskErrors::of(&o);
        assert!(
            e.features
                .iter()
                .all(|f| f.complete == f.weighted && f.absent == 0)
        );
        assert!(
            e.dimensions
                .iter()
                .all(|d| d.hits == d.marked && d.hits == d.relevant)
        );
    }
}
