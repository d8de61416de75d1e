//! Names of phases and methods: the identity labels the CI gate and the summary tables key on
//! (`masked-oracle (lambda 10) AI`), and the paper's names figures and tables show
//! (`Masked IRL (Oracle)`).

use mirl_learn::method::{MethodId, registered_ids};
use mirl_learn::phase::EvalPhase;
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;

/// The density classes of preferences (1-2, 3, 4-5 weighted features), in table order.
pub const DENSITIES: [&str; 3] = ["sparse", "medium", "dense"];

/// A phase as figures and tables describe it (`train, after pretraining`).
pub fn phase_description(phase: EvalPhase) -> &'static str {
    match phase {
        EvalPhase::Pretrain => "train, after pretraining",
        EvalPhase::ZeroShot => "test, zero-shot",
        EvalPhase::Finetuned => "test, fine-tuned",
        EvalPhase::TrainPreferences => "train preferences",
        EvalPhase::TestPreferences => "test preferences",
    }
}

/// A run's lambda as the tables hold it: through the decimal form, so that 0.01 (f32) is 0.01,
/// not 0.0099999998.
pub fn lambda_value(l: f32) -> f64 {
    l.to_string().parse::<f64>().unwrap_or(f64::from(l))
}

/// A method's label with its lambda (`masked-oracle (lambda 10)`).
pub fn method_label(method: &str, lambda: Option<f64>) -> String {
    match lambda {
        Some(l) => format!("{method} (lambda {l})"),
        None => method.to_string(),
    }
}

/// The label of a method x lambda x mask noise x mask corrections x instructions, as the
/// summary and the CI gate name it (`lcrl AI`, `masked-oracle (lambda 10) (FP 0.1, FN 0)`,
/// `masked-llm (lambda 10) (corrected masks)`).
pub fn label(
    method: &str,
    lambda: Option<f64>,
    mask_noise: Option<(f64, f64)>,
    corrected_masks: bool,
    instructions: &str,
) -> String {
    method_label(method, lambda) + &variant(mask_noise, corrected_masks, instructions)
}

/// The `mask_source` column's value of LLM masks with the scenario's corrections applied.
pub const CORRECTED_LLM_MASKS: &str = "llm_corrected";

/// What follows a method's name in every label: the mask noise, corrected masks, then AI or DI.
fn variant(mask_noise: Option<(f64, f64)>, corrected_masks: bool, instructions: &str) -> String {
    let mut s = String::new();
    if let Some((fp, fn_)) = mask_noise {
        let _ = write!(s, " (FP {fp}, FN {fn_})");
    }
    if corrected_masks {
        s.push_str(" (corrected masks)");
    }
    match instructions {
        "ambiguous" => s.push_str(" AI"),
        "disambiguated" => s.push_str(" DI"),
        _ => {}
    }
    s
}

/// The paper's name of a method (`LC-RL`, `Masked IRL (Oracle)`, from the registry); other
/// names as given.
pub fn paper_name(method: &str) -> &str {
    MethodId::parse(method).map_or(method, |m| m.info().name)
}

/// A method's place in the registry (the paper's order: LC-RL, explicit, Masked IRL; oracle
/// before LLM); unregistered names after them.
pub fn method_rank(method: &str) -> usize {
    MethodId::parse(method).map_or_else(|_| registered_ids().len(), |m| m.rank())
}

/// Method names as figures and tables show them: the paper's name, its lambda only where the
/// results hold more than one lambda for that method, then mask noise and AI/DI. (The CI gate
/// and the tables' `method` column keep the preset ids.)
#[derive(Clone, Debug, Default)]
pub struct DisplayNames {
    varied_lambda: HashSet<String>,
}

impl DisplayNames {
    /// The names for a results set holding these (preset, lambda) pairs.
    pub fn new<'a>(methods: impl IntoIterator<Item = (&'a str, Option<f64>)>) -> Self {
        let mut lambdas: BTreeMap<&str, Vec<Option<f64>>> = BTreeMap::new();
        for (m, l) in methods {
            let seen = lambdas.entry(m).or_default();
            if !seen.contains(&l) {
                seen.push(l);
            }
        }
        DisplayNames {
            varied_lambda: lambdas
                .into_iter()
                .filter(|(_, l)| l.len() > 1)
                .map(|(m, _)| m.to_string())
                .collect(),
        }
    }

    /// The name of a method with its lambda (when varied), without mask noise or instructions.
    pub fn method(&self, method: &str, lambda: Option<f64>) -> String {
        match lambda {
            Some(l) if self.varied_lambda.contains(method) => {
                format!("{} (λ = {l})", paper_name(method))
            }
            _ => paper_name(method).to_string(),
        }
    }

    /// The full name of a method x lambda x mask noise x mask corrections x instructions
    /// (AI/DI).
    pub fn full(
        &self,
        method: &str,
        lambda: Option<f64>,
        mask_noise: Option<(f64, f64)>,
        corrected_masks: bool,
        instructions: &str,
    ) -> String {
        self.method(method, lambda) + &variant(mask_noise, corrected_masks, instructions)
    }
}

/// The demonstration count the paper's Fig. 3 is drawn at (and the reporting that reads one
/// count per method).
pub const FIG3_DEMOS: usize = 10;

/// The phases the paper's Fig. 3 shows: after pretraining (train preferences) and fine-tuned
/// (test preferences).
pub const FIG3_PHASES: [EvalPhase; 2] = [EvalPhase::Pretrain, EvalPhase::Finetuned];
