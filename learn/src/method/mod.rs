//! Methods: the learner's one extension point ([`RewardMethod`], a method's loss on the
//! autodiff tape, in `objective.rs`), what the harness knows of each registered method
//! ([`MethodInfo`], in `info.rs`), the registry and its handles ([`MethodId`], in
//! `registry.rs`), the paper's methods (`paper.rs`), and [`Method`], a method as one run
//! trains it: its handle, its masks' source and its built loss. One training loop runs them all.
//!
//! A new method is one file in this folder (its [`RewardMethod`] and its [`MethodInfo`]), its
//! `mod` line here and one line of [`registry::BUILT_IN`] (docs/extending.md).

mod bradley_terry;
mod info;
mod objective;
mod paper;
pub mod registry;

pub use crate::loss::{IrlEstimator, IrlForm, MaskLossForm};
pub use info::{
    Builder, DEFAULT_LAMBDA, DEFAULT_MASK_REPEATS, MaskOrigin, MaskRole, MethodFamily, MethodInfo,
    MethodSettings, OracleNoise,
};
pub use objective::{BatchInfo, BatchNeeds, Copies, LossTerms, MethodLoss, RewardMethod};
pub use paper::{MaskedIrl, MaxEntIrl};
pub use registry::{MethodId, UnknownMethod, register, registered, registered_ids};

use crate::error::{LearnError, Result};
use crate::masks::MaskSource;
use crate::model::Conditioning;
use std::path::Path;
use std::sync::Arc;

/// The release's recorded GPT-4o masks for clear instructions, relative to the reference data.
pub const GPT4O_CLEAR_MASKS: &str = "llm/gpt4o_masks_clear.json";

/// A method as one run trains it: the registered method, where its masks come from (resolved
/// from its [`MaskOrigin`] and the settings), and its loss built from the settings.
#[derive(Clone, Debug)]
pub struct Method {
    /// The registered method.
    pub id: MethodId,
    /// Where its masks come from; `None` without masks.
    pub masks: Option<MaskSource>,
    /// Its loss.
    pub objective: Arc<dyn RewardMethod>,
}

impl Method {
    /// The registered method `name` with the default settings but for the LLM masks
    /// (typically `reference/llm/gpt4o_masks_clear.json`) and `lambda`.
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

    /// The registered method `name` with `settings` and no settings table.
    pub fn with_settings(name: &str, settings: &MethodSettings) -> Result<Method> {
        let id = MethodId::parse(name).map_err(|e| LearnError::invalid("method", e.to_string()))?;
        Method::build(id, settings, None)
    }

    /// `id` built with `settings` and its own settings table `table`: its masks where its
    /// origin says (the LLM masks corrected and the oracle's corrupted as the settings say),
    /// its loss by its constructor. A loss whose batch needs disagree with the method's mask
    /// role is an error.
    pub fn build(
        id: MethodId,
        settings: &MethodSettings,
        table: Option<&serde_json::Value>,
    ) -> Result<Method> {
        let info = id.info();
        let masks = match info.origin {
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
                        format!("{id} needs recorded LLM masks: give a mask file (reference/ has the release's)"),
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
        if settings.oracle_noise.is_some() && info.origin != MaskOrigin::Oracle {
            return Err(LearnError::invalid(
                "mask_noise",
                format!("mask noise applies to oracle-mask methods, not {id}"),
            ));
        }
        let objective = (info.build)(settings, table).map_err(|e| match e {
            // The constructor names its keys under `methods`; the error names them under its id.
            LearnError::InvalidConfig { key, message } if key.starts_with("methods") => {
                LearnError::invalid(format!("methods.{id}{}", &key["methods".len()..]), message)
            }
            other => other,
        })?;
        let copies = objective.batch().copies.is_some();
        if copies != (info.role == MaskRole::Implicit) {
            return Err(LearnError::invalid(
                "method",
                format!(
                    "{id}: its loss {} perturbed copies but its mask role is {:?}",
                    if copies { "asks for" } else { "has no" },
                    info.role
                ),
            ));
        }
        Ok(Method {
            id,
            masks,
            objective,
        })
    }

    /// The mask source, if the method uses masks.
    pub fn mask_source(&self) -> Option<&MaskSource> {
        self.masks.as_ref()
    }

    /// True when states are multiplied by the mask (in training and in evaluation).
    pub fn is_explicit(&self) -> bool {
        self.id.info().role == MaskRole::Explicit
    }

    /// Whether the instruction conditions the reward.
    pub fn conditioning(&self) -> Conditioning {
        self.id.info().conditioning
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn methods_resolve_and_unknown_names_fail() {
        for name in ["lcrl", "explicit-oracle", "masked-oracle"] {
            assert_eq!(Method::preset(name, None, 10.0).unwrap().id, name);
        }
        let e = Method::preset("masked-llm", None, 10.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("LLM masks"), "{e}");
        let m = Method::preset("explicit-llm", Some(Path::new("m.json")), 1.0).unwrap();
        assert!(m.is_explicit());
        let e = Method::preset("lc-rl", None, 1.0).unwrap_err().to_string();
        assert!(e.contains("lc-rl") && e.contains("masked-oracle"), "{e}");
        // Every registered id is listed, the no-language ablations among them.
        assert!(e.contains("maskedrl_no_lang"), "{e}");
    }

    #[test]
    fn every_paper_loss_agrees_with_its_mask_role() {
        for id in registered() {
            let s = MethodSettings {
                llm_masks: Some("m.json".into()),
                ..MethodSettings::default()
            };
            let m = Method::build(id, &s, None).unwrap();
            assert_eq!(
                m.objective.batch().copies.is_some(),
                id.info().has_lambda(),
                "{id}"
            );
            assert!(m.objective.shift_invariant(), "{id}");
        }
        // The paper's methods take no settings table; the error names the table.
        let lcrl = MethodId::parse("lcrl").unwrap();
        let e = Method::build(
            lcrl,
            &MethodSettings::default(),
            Some(&serde_json::json!({})),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("methods.lcrl") && e.contains("[training]"),
            "{e}"
        );
    }

    #[test]
    fn the_registry_grows_and_keeps_its_ids_unique() {
        use crate::method::registry::{RegisterError, is_conventional};
        let mut info = paper::LCRL;
        info.id = "lcrl";
        assert_eq!(
            register(info.clone()).unwrap_err(),
            RegisterError::Taken("lcrl".into())
        );
        info.id = "Test_Method";
        assert!(matches!(
            register(info.clone()),
            Err(RegisterError::Spelling(_))
        ));
        info.id = "unit-test-method";
        info.family = MethodFamily::Added;
        let id = register(info).unwrap();
        assert_eq!(MethodId::parse("unit-test-method").unwrap(), id);
        assert_eq!(id.rank(), registered().len() - 1);
        assert!(registered_ids().contains(&"unit-test-method"));
        assert!(is_conventional("pairwise-bt") && !is_conventional("a--b"));
        // A handle serialises as its id and reads back through the registry.
        let json = serde_json::to_string(&id).unwrap();
        assert_eq!(json, "\"unit-test-method\"");
        assert_eq!(serde_json::from_str::<MethodId>(&json).unwrap(), id);
        let e = serde_json::from_str::<MethodId>("\"nope\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope") && e.contains("registered: lcrl"), "{e}");
    }
}
