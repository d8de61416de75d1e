//! The phases a run goes through, as types: the two training phases and what an evaluation
//! reports on. Serialised as the names run files and tables carry.

use serde::{Deserialize, Serialize};

/// The two training phases of the protocol, serialised as `pretrain` and `finetune`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrainingPhase {
    /// Training on the train preferences at `lr`.
    Pretrain,
    /// Training on the test preferences at `lr * finetune_lr_factor`.
    Finetune,
}

impl TrainingPhase {
    /// The phase's name in logs, run files and tables.
    pub fn name(self) -> &'static str {
        match self {
            TrainingPhase::Pretrain => "pretrain",
            TrainingPhase::Finetune => "finetune",
        }
    }
}

impl std::fmt::Display for TrainingPhase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What an evaluation reports on, serialised as its name: after pretraining on the train
/// preferences (`pretrain`), the pretrained model on the test preferences (`zero_shot`), the
/// fine-tuned one on them (`finetuned`), and for a saved model evaluated on its own (`mirl
/// eval`) the train or test preferences (`train_prefs`, `test_prefs`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EvalPhase {
    /// After pretraining, on the train preferences.
    #[serde(rename = "pretrain")]
    Pretrain,
    /// After pretraining, on the test preferences.
    #[serde(rename = "zero_shot")]
    ZeroShot,
    /// After fine-tuning, on the test preferences.
    #[serde(rename = "finetuned")]
    Finetuned,
    /// A saved model on the train preferences.
    #[serde(rename = "train_prefs")]
    TrainPreferences,
    /// A saved model on the test preferences.
    #[serde(rename = "test_prefs")]
    TestPreferences,
}

impl EvalPhase {
    /// The protocol's three evaluations, in the order a run reports them.
    pub const PROTOCOL: [EvalPhase; 3] = [
        EvalPhase::Pretrain,
        EvalPhase::ZeroShot,
        EvalPhase::Finetuned,
    ];

    /// The phase's name in run files and tables.
    pub fn name(self) -> &'static str {
        match self {
            EvalPhase::Pretrain => "pretrain",
            EvalPhase::ZeroShot => "zero_shot",
            EvalPhase::Finetuned => "finetuned",
            EvalPhase::TrainPreferences => "train_prefs",
            EvalPhase::TestPreferences => "test_prefs",
        }
    }

    /// The phase named `name` (a table's or file's), if any.
    pub fn parse(name: &str) -> Option<EvalPhase> {
        [
            EvalPhase::Pretrain,
            EvalPhase::ZeroShot,
            EvalPhase::Finetuned,
            EvalPhase::TrainPreferences,
            EvalPhase::TestPreferences,
        ]
        .into_iter()
        .find(|p| p.name() == name)
    }
}

impl std::fmt::Display for EvalPhase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

// Both phases order by name, as their strings did before they were types: maps keyed by a phase
// (the gate's cells, the summary tables) keep the order of every committed file. Protocol order
// is [`EvalPhase::PROTOCOL`].
impl Ord for TrainingPhase {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.name().cmp(other.name())
    }
}

impl PartialOrd for TrainingPhase {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for EvalPhase {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.name().cmp(other.name())
    }
}

impl PartialOrd for EvalPhase {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_serialise_as_their_names_and_order_by_them() {
        for p in [
            EvalPhase::Pretrain,
            EvalPhase::ZeroShot,
            EvalPhase::Finetuned,
            EvalPhase::TrainPreferences,
            EvalPhase::TestPreferences,
        ] {
            let json = serde_json::to_string(&p).unwrap();
            assert_eq!(json, format!("\"{}\"", p.name()));
            assert_eq!(serde_json::from_str::<EvalPhase>(&json).unwrap(), p);
            assert_eq!(EvalPhase::parse(p.name()), Some(p));
        }
        assert_eq!(EvalPhase::parse("pretraining"), None);
        for p in [TrainingPhase::Pretrain, TrainingPhase::Finetune] {
            assert_eq!(serde_json::to_string(&p).unwrap(), format!("\"{p}\""));
        }
        assert!(EvalPhase::Finetuned < EvalPhase::Pretrain);
        assert!(EvalPhase::Pretrain < EvalPhase::ZeroShot);
        assert!(TrainingPhase::Finetune < TrainingPhase::Pretrain);
    }
}
