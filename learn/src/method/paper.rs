//! The paper's methods and the release's no-language ablations, as implementations of
//! [`RewardMethod`]: [`MaxEntIrl`] (LC-RL, and Explicit Mask, whose masks act on the states
//! rather than on the loss) and [`MaskedIrl`] (L_IRL plus lambda times the implicit masking
//! loss on perturbed copies). Both keep the hand-derived loss of [`crate::loss::batch_loss`],
//! put on the tape by [`crate::loss::loss_op`], so that their numbers are those of every
//! committed run. Their settings are the scenario's `[training]` keys (lambda, mask_loss,
//! mask_repeats, irl, irl_form); they take no settings table of their own.

use super::info::{MaskOrigin, MaskRole, MethodFamily, MethodInfo, MethodSettings};
use super::objective::{BatchInfo, BatchNeeds, Copies, LossTerms, MethodLoss, RewardMethod};
use crate::costs::BatchCosts;
use crate::error::{LearnError, Result};
use crate::loss::{IrlEstimator, IrlForm, IrlSpec, MaskLossForm, MaskTerm, batch_loss, loss_op};
use crate::model::Conditioning;
use std::sync::Arc;

/// MaxEnt IRL with an importance-sampled partition function (the release's estimator and
/// reading unless the settings say otherwise).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaxEntIrl {
    /// Estimator of the partition function.
    pub estimator: IrlEstimator,
    /// Executed or elementwise reading of the reference's L_IRL.
    pub form: IrlForm,
}

/// Masked IRL: [`MaxEntIrl`] plus `lambda` times the implicit masking loss, which compares each
/// demonstration's cost with the costs of `repeats` copies perturbed on its irrelevant
/// dimensions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaskedIrl {
    /// L_IRL.
    pub irl: MaxEntIrl,
    /// Weight of the masking loss.
    pub lambda: f32,
    /// Its form.
    pub form: MaskLossForm,
    /// Perturbed copies per demonstration.
    pub repeats: usize,
}

/// The loss of the paper's methods: `batch_loss` on the state costs, on the tape as one
/// accumulating operation.
fn paper_loss(
    costs: &BatchCosts,
    batch: &BatchInfo<'_>,
    irl: MaxEntIrl,
    mask: MaskTerm<'_>,
) -> Result<MethodLoss> {
    let spec = IrlSpec {
        estimator: irl.estimator,
        form: irl.form,
        demo_groups: batch.demo_instructions,
        sample_groups: batch.sample_instructions,
    };
    let loss = batch_loss(
        costs.state_values(),
        costs.demo_count(),
        costs.sample_count(),
        &spec,
        &mask,
        batch.proposal,
    );
    let states = costs.state_costs();
    let dev = states.device().clone();
    let terms = LossTerms {
        total: loss.total,
        irl: loss.irl,
        mask: loss.mask,
    };
    let scalar = loss_op(states, &loss, &dev);
    Ok(MethodLoss {
        loss: scalar,
        terms,
        proposal: Some(loss.proposal),
    })
}

impl RewardMethod for MaxEntIrl {
    fn batch(&self) -> BatchNeeds {
        BatchNeeds {
            contrast: true,
            copies: None,
            alternatives: 0,
        }
    }

    // L_IRL's demo mean and log-partition shift by opposite amounts with q detached.
    fn shift_invariant(&self) -> bool {
        true
    }

    fn loss(&self, costs: &BatchCosts, batch: &BatchInfo<'_>) -> Result<MethodLoss> {
        paper_loss(costs, batch, *self, MaskTerm::None)
    }
}

impl RewardMethod for MaskedIrl {
    fn batch(&self) -> BatchNeeds {
        BatchNeeds {
            contrast: true,
            copies: Some(Copies {
                form: self.form,
                repeats: self.repeats,
            }),
            alternatives: 0,
        }
    }

    // L_IRL as above; the masking loss compares costs of the same number of states.
    fn shift_invariant(&self) -> bool {
        true
    }

    fn loss(&self, costs: &BatchCosts, batch: &BatchInfo<'_>) -> Result<MethodLoss> {
        let mask = MaskTerm::Implicit {
            lambda: self.lambda,
            form: self.form,
            repeats: self.repeats,
            irrelevant_dims: batch.irrelevant_dims,
        };
        paper_loss(costs, batch, self.irl, mask)
    }
}

/// The paper's methods take their settings from `[training]`: a settings table is an error.
fn no_table(table: Option<&serde_json::Value>) -> Result<()> {
    match table {
        None => Ok(()),
        Some(_) => Err(LearnError::invalid(
            "methods",
            "this method has no settings table: its settings are [training]'s (lambda, \
             mask_loss, mask_repeats, irl, irl_form)",
        )),
    }
}

fn build_maxent(
    s: &MethodSettings,
    table: Option<&serde_json::Value>,
) -> Result<Arc<dyn RewardMethod>> {
    no_table(table)?;
    Ok(Arc::new(MaxEntIrl {
        estimator: s.irl,
        form: s.irl_form,
    }))
}

fn build_masked(
    s: &MethodSettings,
    table: Option<&serde_json::Value>,
) -> Result<Arc<dyn RewardMethod>> {
    no_table(table)?;
    Ok(Arc::new(MaskedIrl {
        irl: MaxEntIrl {
            estimator: s.irl,
            form: s.irl_form,
        },
        lambda: s.lambda,
        form: s.mask_loss,
        repeats: s.mask_repeats,
    }))
}

/// A paper or release method's registration.
const fn paper(
    id: &'static str,
    name: &'static str,
    family: MethodFamily,
    (role, origin): (MaskRole, MaskOrigin),
    conditioning: Conditioning,
    color: (u8, u8, u8),
) -> MethodInfo {
    MethodInfo {
        id,
        name,
        family,
        role,
        origin,
        conditioning,
        color,
        build: match role {
            MaskRole::Implicit => build_masked,
            _ => build_maxent,
        },
    }
}

use Conditioning::{Language, None as NoLanguage};
use MethodFamily::{Paper, ReleaseAblation};

/// LC-RL: MaxEnt IRL conditioned on the instruction, no masks.
pub const LCRL: MethodInfo = paper(
    "lcrl",
    "LC-RL",
    Paper,
    (MaskRole::None, MaskOrigin::None),
    Language,
    (110, 110, 110),
);
/// Explicit Mask with the oracle's masks.
pub const EXPLICIT_ORACLE: MethodInfo = paper(
    "explicit-oracle",
    "Explicit Mask (Oracle)",
    Paper,
    (MaskRole::Explicit, MaskOrigin::Oracle),
    Language,
    (230, 140, 30),
);
/// Explicit Mask with the recorded LLM masks.
pub const EXPLICIT_LLM: MethodInfo = paper(
    "explicit-llm",
    "Explicit Mask (LLM)",
    Paper,
    (MaskRole::Explicit, MaskOrigin::Llm),
    Language,
    (240, 200, 60),
);
/// Masked IRL with the oracle's masks.
pub const MASKED_ORACLE: MethodInfo = paper(
    "masked-oracle",
    "Masked IRL (Oracle)",
    Paper,
    (MaskRole::Implicit, MaskOrigin::Oracle),
    Language,
    (30, 90, 200),
);
/// Masked IRL with the recorded LLM masks.
pub const MASKED_LLM: MethodInfo = paper(
    "masked-llm",
    "Masked IRL (LLM)",
    Paper,
    (MaskRole::Implicit, MaskOrigin::Llm),
    Language,
    (90, 180, 230),
);
// The release's no-language ablations (`*_no_lang`, the release's spelling kept so that their
// run ids do not change): the same networks without FiLM, the reward reading the states alone;
// Explicit Mask still multiplies the states by the preference's mask and Masked IRL still
// applies the masking loss with it.
/// LC-RL without language.
pub const MEIRL_NO_LANG: MethodInfo = paper(
    "meirl_no_lang",
    "LC-RL without language",
    ReleaseAblation,
    (MaskRole::None, MaskOrigin::None),
    NoLanguage,
    (170, 170, 170),
);
/// Explicit Mask (Oracle) without language.
pub const EXPLICITMASK_NO_LANG: MethodInfo = paper(
    "explicitmask_no_lang",
    "Explicit Mask (Oracle) without language",
    ReleaseAblation,
    (MaskRole::Explicit, MaskOrigin::Oracle),
    NoLanguage,
    (200, 110, 90),
);
/// Masked IRL (Oracle) without language.
pub const MASKEDRL_NO_LANG: MethodInfo = paper(
    "maskedrl_no_lang",
    "Masked IRL (Oracle) without language",
    ReleaseAblation,
    (MaskRole::Implicit, MaskOrigin::Oracle),
    NoLanguage,
    (120, 80, 170),
);
