//! What the harness knows of a registered method without training it ([`MethodInfo`]: its id,
//! name, colour, family, how it uses masks and where they come from, its conditioning and its
//! constructor), and the settings every method is built with ([`MethodSettings`]: the
//! scenario's `[training]` keys and the mask source's corrections and corruption).

use super::objective::RewardMethod;
use crate::error::Result;
use crate::loss::{IrlEstimator, IrlForm, MaskLossForm};
use crate::masks::MaskCorrection;
use crate::model::Conditioning;
use std::path::PathBuf;
use std::sync::Arc;

/// How a method sees masks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskRole {
    /// No mask information (LC-RL).
    None,
    /// States multiplied by the mask, in training and in evaluation.
    Explicit,
    /// The mask enters the loss through perturbed copies of the demonstrations (Masked IRL's
    /// masking loss, weighted by lambda).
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

/// Where a method comes from: the comparisons and the gate tell the paper's methods from the
/// others by it, never by an id's spelling.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MethodFamily {
    /// One of the paper's five methods (Fig. 3).
    Paper,
    /// One of the release's no-language ablations (`*_no_lang`).
    ReleaseAblation,
    /// A method added to the harness (from the literature, or a user's), benchmarked against
    /// the paper's.
    Added,
}

/// A method's constructor: its loss configured by the common settings and by its own settings
/// table (`[methods.<id>]` of a scenario, as JSON; `None` when the scenario has none).
pub type Builder = fn(&MethodSettings, Option<&serde_json::Value>) -> Result<Arc<dyn RewardMethod>>;

/// A registered method: its id (scenario files, run records, the tables' `method` column), the
/// name figures and tables show, where it comes from, how it uses masks and where they come
/// from, its conditioning, its colour and its constructor. Every consumer (sweep planning,
/// tables, figures, the gate, the claims) decides by these fields, never by the id's spelling.
#[derive(Clone, Debug)]
pub struct MethodInfo {
    /// Id, e.g. `masked-oracle`.
    pub id: &'static str,
    /// The name figures and tables show, e.g. `Masked IRL (Oracle)`.
    pub name: &'static str,
    /// The paper's, the release's ablations, or added.
    pub family: MethodFamily,
    /// How masks are used.
    pub role: MaskRole,
    /// Where masks come from.
    pub origin: MaskOrigin,
    /// Language-conditioned (FiLM) or not.
    pub conditioning: Conditioning,
    /// Line and bar colour (RGB) in every figure.
    pub color: (u8, u8, u8),
    /// Builds the method's loss.
    pub build: Builder,
}

impl MethodInfo {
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

    /// True for the unmasked baseline the tables, figures and the gate measure masks against:
    /// LC-RL, or the release's ablation of it (never an added method, masked or not).
    pub fn is_unmasked_baseline(&self) -> bool {
        self.family != MethodFamily::Added && self.role == MaskRole::None
    }

    /// True for one of the paper's five methods.
    pub fn is_paper(&self) -> bool {
        self.family == MethodFamily::Paper
    }
}

/// Everything a method is built with besides its own settings table: the recorded LLM masks,
/// the masking loss's weight, form and perturbations, the estimator and reading of L_IRL (the
/// scenario's `[training]` keys), the corrections of LLM masks and a corruption of the
/// oracle's. [`Default`] is the paper's simulation setting (lambda 10, 10 perturbations, the
/// executed L_IRL) without LLM masks.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodSettings {
    /// The recorded LLM masks the `-llm` methods read.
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
    /// Corrections applied to the LLM masks after reading them (only methods reading them).
    pub llm_mask_corrections: Vec<MaskCorrection>,
    /// A corruption of the oracle masks (only methods using them; any other is an error).
    pub oracle_noise: Option<OracleNoise>,
}

/// The paper's weight of the masking loss in simulation.
pub const DEFAULT_LAMBDA: f32 = 10.0;
/// The release's perturbations per demonstration in the masking loss.
pub const DEFAULT_MASK_REPEATS: usize = 10;

/// A corruption of the oracle masks ([`crate::masks::MaskSource::NoisyOracle`]).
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
            lambda: DEFAULT_LAMBDA,
            mask_loss: MaskLossForm::default(),
            mask_repeats: DEFAULT_MASK_REPEATS,
            irl: IrlEstimator::default(),
            irl_form: IrlForm::default(),
            llm_mask_corrections: Vec::new(),
            oracle_noise: None,
        }
    }
}
