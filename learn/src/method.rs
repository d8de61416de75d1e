//! Methods are data: a [`Method`] says which loss terms are used and where masks come from;
//! one training loop runs them all. The paper's five algorithms are named presets.

use crate::error::{LearnError, Result};
use crate::masks::{MaskCorrection, MaskSource};
use crate::model::Conditioning;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// How the partition function of L_IRL is estimated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IrlEstimator {
    /// The release's estimator: one importance-sampled partition pooled over all instructions.
    #[default]
    Pooled,
    /// One partition per instruction, from the batch members that carry it (labelled alternative).
    PerInstruction,
}

/// Which reading of the reference's L_IRL line is computed (see [`crate::loss::irl_loss`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IrlForm {
    /// What the reference trainer executes: `exp(-c)/q` broadcasts a (B, 1) column against a
    /// (B,) vector, so the partition term is `mean_i e^{-c_i} * mean_j 1/q_j` per set and each
    /// member's gradient is weighted by e^{-c_i}. The default.
    #[default]
    Executed,
    /// The elementwise reading of the reference's code, `mean(e^{-c}/q)`: every member the
    /// same gradient weight (labelled alternative; its L_IRL value climbs into the hundreds).
    Elementwise,
}

fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// Form of the implicit masking loss.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaskLossForm {
    /// The paper's equation: per state, one irrelevant dimension at a time, U(0,1) noise,
    /// |r(s^(j)) - r(s)| summed over the irrelevant dimensions (one sampled per state and
    /// repeat, scaled by their number: an unbiased estimate).
    Paper,
    /// The release's form: N(0,1) noise on all irrelevant dimensions at once,
    /// |c(perturbed trajectory) - c(trajectory)|. The default: on the smoke scenario the paper's
    /// form at lambda = 10 drove the model to a constant reward.
    #[default]
    Release,
}

/// How a method uses its masks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MaskUse {
    /// No mask information (LC-RL).
    None,
    /// States multiplied by the mask, in training and in evaluation.
    Explicit {
        /// Where the masks come from.
        source: MaskSource,
    },
    /// The implicit masking loss, weighted by `lambda`.
    Implicit {
        /// Where the masks come from.
        source: MaskSource,
        /// Weight of the masking loss.
        lambda: f32,
        /// Its form.
        form: MaskLossForm,
        /// Perturbations per demonstration.
        repeats: usize,
    },
}

/// A reward-learning method.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Method {
    /// The preset it was built from, as logs and tables name it.
    pub name: MethodId,
    /// Estimator of L_IRL.
    #[serde(default)]
    pub irl: IrlEstimator,
    /// Executed or elementwise L_IRL (omitted from records when the default).
    #[serde(default, skip_serializing_if = "is_default")]
    pub irl_form: IrlForm,
    /// Mask usage.
    pub masks: MaskUse,
    /// Whether the instruction conditions the reward (omitted from records when it does, so
    /// every language-conditioned run keeps its id).
    #[serde(default, skip_serializing_if = "is_default")]
    pub conditioning: Conditioning,
}

/// How a method sees masks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskRole {
    /// No mask information (LC-RL).
    None,
    /// States multiplied by the mask.
    Explicit,
    /// The implicit masking loss, weighted by lambda.
    Implicit,
}

/// Where a method's masks come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskOrigin {
    /// No masks.
    None,
    /// The oracle masks of the preferences (corruptible by a mask-noise sweep).
    Oracle,
    /// Recorded LLM masks (a mask file).
    Llm,
}

/// A registered method: its id (scenario files, run records, the tables' `method` column), the
/// name figures and tables show, how it uses masks and where they come from, and its colour.
/// Every consumer (sweep planning, tables, figures, the gate) decides by these fields, never by
/// the id's spelling. Adding a method is one entry of [`REGISTRY`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Preset {
    /// Id, e.g. `masked-oracle`.
    pub id: &'static str,
    /// The paper's name, e.g. `Masked IRL (Oracle)`.
    pub paper_name: &'static str,
    /// How masks are used.
    pub role: MaskRole,
    /// Where masks come from.
    pub origin: MaskOrigin,
    /// Line and bar colour (RGB) in every figure.
    pub color: (u8, u8, u8),
    /// Language-conditioned (FiLM) or the release's no-language ablation.
    pub conditioning: Conditioning,
}

impl Preset {
    /// The registered method with this id.
    pub fn named(id: &str) -> Option<&'static Preset> {
        REGISTRY.iter().find(|p| p.id == id)
    }

    /// Its place in [`REGISTRY`] (the paper's order of methods).
    pub fn rank(&self) -> usize {
        REGISTRY
            .iter()
            .position(|p| p == self)
            .unwrap_or(REGISTRY.len())
    }

    /// True for the implicit masking loss (the methods a sweep's lambdas vary).
    pub fn has_lambda(&self) -> bool {
        self.role == MaskRole::Implicit
    }

    /// True when the method reads recorded LLM masks.
    pub fn reads_llm_masks(&self) -> bool {
        self.origin == MaskOrigin::Llm
    }

    /// True when the method uses the oracle masks (the methods a mask-noise sweep corrupts).
    pub fn uses_oracle_masks(&self) -> bool {
        self.origin == MaskOrigin::Oracle
    }

    /// True for the method without masks (LC-RL), the paper's baseline.
    pub fn is_unmasked(&self) -> bool {
        self.role == MaskRole::None
    }
}

/// Every method the harness runs, in the paper's order.
pub const REGISTRY: [Preset; 8] = [
    Preset {
        id: "lcrl",
        paper_name: "LC-RL",
        role: MaskRole::None,
        origin: MaskOrigin::None,
        color: (110, 110, 110),
        conditioning: Conditioning::Language,
    },
    Preset {
        id: "explicit-oracle",
        paper_name: "Explicit Mask (Oracle)",
        role: MaskRole::Explicit,
        origin: MaskOrigin::Oracle,
        color: (230, 140, 30),
        conditioning: Conditioning::Language,
    },
    Preset {
        id: "explicit-llm",
        paper_name: "Explicit Mask (LLM)",
        role: MaskRole::Explicit,
        origin: MaskOrigin::Llm,
        color: (240, 200, 60),
        conditioning: Conditioning::Language,
    },
    Preset {
        id: "masked-oracle",
        paper_name: "Masked IRL (Oracle)",
        role: MaskRole::Implicit,
        origin: MaskOrigin::Oracle,
        color: (30, 90, 200),
        conditioning: Conditioning::Language,
    },
    Preset {
        id: "masked-llm",
        paper_name: "Masked IRL (LLM)",
        role: MaskRole::Implicit,
        origin: MaskOrigin::Llm,
        color: (90, 180, 230),
        conditioning: Conditioning::Language,
    },
    // The release's no-language ablations (`*_no_lang`): the same networks without FiLM, the
    // reward reading the states alone; Explicit Mask still multiplies the states by the
    // preference's mask and Masked IRL still applies the masking loss with it.
    Preset {
        id: "meirl_no_lang",
        paper_name: "LC-RL without language",
        role: MaskRole::None,
        origin: MaskOrigin::None,
        color: (170, 170, 170),
        conditioning: Conditioning::None,
    },
    Preset {
        id: "explicitmask_no_lang",
        paper_name: "Explicit Mask (Oracle) without language",
        role: MaskRole::Explicit,
        origin: MaskOrigin::Oracle,
        color: (200, 110, 90),
        conditioning: Conditioning::None,
    },
    Preset {
        id: "maskedrl_no_lang",
        paper_name: "Masked IRL (Oracle) without language",
        role: MaskRole::Implicit,
        origin: MaskOrigin::Oracle,
        color: (120, 80, 170),
        conditioning: Conditioning::None,
    },
];

/// The ids of [`REGISTRY`], in order.
pub fn preset_ids() -> Vec<&'static str> {
    REGISTRY.iter().map(|p| p.id).collect()
}

/// The release's recorded GPT-4o masks for clear instructions, relative to the reference data.
pub const GPT4O_CLEAR_MASKS: &str = "llm/gpt4o_masks_clear.json";

/// A method's id: a preset of [`REGISTRY`] (`masked-oracle`), as run specs, tables and the gate
/// name it; serialised as the plain string. A method's name in figures and tables (the paper's,
/// with its lambda or mask noise where they vary) is a display label, a `String` made from it.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct MethodId(String);

impl MethodId {
    /// The id as a string.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::ops::Deref for MethodId {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for MethodId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl From<&str> for MethodId {
    fn from(id: &str) -> Self {
        MethodId(id.to_string())
    }
}

impl From<String> for MethodId {
    fn from(id: String) -> Self {
        MethodId(id)
    }
}

impl PartialEq<&str> for MethodId {
    fn eq(&self, other: &&str) -> bool {
        self.0 == *other
    }
}

/// Everything a method takes besides its preset: the recorded LLM masks, the masking loss's
/// weight, form and perturbations, the estimator and reading of L_IRL, the corrections of LLM
/// masks and a corruption of the oracle's. [`Default`] is the paper's simulation setting (lambda
/// 10, 10 perturbations, the executed L_IRL) without LLM masks.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodSettings {
    /// The recorded LLM masks the `-llm` presets read.
    pub llm_masks: Option<PathBuf>,
    /// Weight of the implicit masking loss.
    pub lambda: f32,
    /// Form of the implicit masking loss.
    pub mask_loss: MaskLossForm,
    /// Perturbations per demonstration in the masking loss.
    pub mask_repeats: usize,
    /// Estimator of L_IRL.
    pub irl: IrlEstimator,
    /// Reading of L_IRL.
    pub irl_form: IrlForm,
    /// Corrections applied to the LLM masks after reading them (only presets reading them).
    pub llm_mask_corrections: Vec<MaskCorrection>,
    /// A corruption of the oracle masks (only presets using them; any other is an error).
    pub oracle_noise: Option<OracleNoise>,
}

/// A corruption of the oracle masks ([`MaskSource::NoisyOracle`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OracleNoise {
    /// Probability that an irrelevant dimension is marked relevant.
    pub false_positive: f64,
    /// Probability that a relevant dimension is marked irrelevant.
    pub false_negative: f64,
    /// Seed of the corruption.
    pub seed: u64,
}

impl Default for MethodSettings {
    fn default() -> Self {
        MethodSettings {
            llm_masks: None,
            lambda: 10.0,
            mask_loss: MaskLossForm::default(),
            mask_repeats: 10,
            irl: IrlEstimator::default(),
            irl_form: IrlForm::default(),
            llm_mask_corrections: Vec::new(),
            oracle_noise: None,
        }
    }
}

impl Method {
    /// A preset by name with the default settings but for the LLM masks (typically
    /// `$MIRL_REFERENCE_DATA/llm/gpt4o_masks_clear.json`) and `lambda`.
    pub fn preset(name: &str, llm_masks: Option<&Path>, lambda: f32) -> Result<Method> {
        Method::with_settings(
            name,
            &MethodSettings {
                llm_masks: llm_masks.map(Path::to_path_buf),
                lambda,
                ..MethodSettings::default()
            },
        )
    }

    /// The preset `name` with `settings`: its masks where the preset says, the LLM masks
    /// corrected and the oracle's corrupted as the settings say.
    pub fn with_settings(name: &str, settings: &MethodSettings) -> Result<Method> {
        let Some(preset) = Preset::named(name) else {
            return Err(LearnError::invalid(
                "method",
                format!(
                    "unknown method {name:?}; presets are {}",
                    preset_ids().join(", ")
                ),
            ));
        };
        let source = match preset.origin {
            MaskOrigin::None => None,
            MaskOrigin::Oracle => Some(match settings.oracle_noise {
                None => MaskSource::Oracle,
                Some(n) => MaskSource::NoisyOracle {
                    false_positive: n.false_positive,
                    false_negative: n.false_negative,
                    seed: n.seed,
                },
            }),
            MaskOrigin::Llm => {
                let path = settings.llm_masks.clone().ok_or_else(|| {
                    LearnError::invalid(
                        "method",
                        format!("{name} needs recorded LLM masks: set MIRL_REFERENCE_DATA or give a mask file"),
                    )
                })?;
                let file = MaskSource::File { path };
                Some(if settings.llm_mask_corrections.is_empty() {
                    file
                } else {
                    MaskSource::Corrected {
                        base: Box::new(file),
                        corrections: settings.llm_mask_corrections.clone(),
                    }
                })
            }
        };
        if settings.oracle_noise.is_some() && preset.origin != MaskOrigin::Oracle {
            return Err(LearnError::invalid(
                "mask_noise",
                format!("mask noise applies to oracle-mask methods, not {name}"),
            ));
        }
        let masks = match (preset.role, source) {
            (MaskRole::Explicit, Some(source)) => MaskUse::Explicit { source },
            (MaskRole::Implicit, Some(source)) => MaskUse::Implicit {
                source,
                lambda: settings.lambda,
                form: settings.mask_loss,
                repeats: settings.mask_repeats,
            },
            _ => MaskUse::None,
        };
        Ok(Method {
            name: name.into(),
            irl: settings.irl,
            irl_form: settings.irl_form,
            masks,
            conditioning: preset.conditioning,
        })
    }

    /// The mask source, if the method uses masks.
    pub fn mask_source(&self) -> Option<&MaskSource> {
        match &self.masks {
            MaskUse::None => None,
            MaskUse::Explicit { source } | MaskUse::Implicit { source, .. } => Some(source),
        }
    }

    /// True when states are multiplied by the mask.
    pub fn is_explicit(&self) -> bool {
        matches!(self.masks, MaskUse::Explicit { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_resolve_and_unknown_names_fail() {
        for name in ["lcrl", "explicit-oracle", "masked-oracle"] {
            assert_eq!(Method::preset(name, None, 10.0).unwrap().name, name);
        }
        let e = Method::preset("masked-llm", None, 10.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("MIRL_REFERENCE_DATA"), "{e}");
        let m = Method::preset("explicit-llm", Some(Path::new("m.json")), 1.0).unwrap();
        assert!(m.is_explicit());
        let e = Method::preset("lc-rl", None, 1.0).unwrap_err().to_string();
        assert!(e.contains("lc-rl") && e.contains("masked-oracle"), "{e}");
    }
}
