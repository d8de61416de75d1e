//! Preferences (theta in {-1,0,1}^5 without zero), their reward density, their language
//! (clear and ambiguous instructions) and their oracle state masks, all as data in one place.

use crate::features::{Feature, NUM_FEATURES};
use crate::state::StateLayout;
use serde::{Deserialize, Serialize};

/// A ground-truth preference: one weight in {-1, 0, 1} per feature, not all zero.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Preference {
    /// Weights in [`Feature::ALL`] order.
    pub theta: [i8; NUM_FEATURES],
}

/// How many features a preference uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Density {
    /// One or two non-zero weights.
    Sparse,
    /// Three non-zero weights.
    Medium,
    /// Four or five non-zero weights.
    Dense,
}

impl Density {
    /// All classes, sparse first.
    pub const ALL: [Density; 3] = [Density::Sparse, Density::Medium, Density::Dense];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Density::Sparse => "sparse",
            Density::Medium => "medium",
            Density::Dense => "dense",
        }
    }
}

/// How an instruction is phrased.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InstructionStyle {
    /// Relation and referent, e.g. "Stay away from the laptop."
    Clear,
    /// The referent left out, e.g. "Stay away."
    OmitReferent,
    /// The relation left out, e.g. "laptop."
    OmitExpression,
}

/// The language of one feature at one sign.
struct Phrase {
    clear: &'static str,
    omit_referent: &'static str,
    omit_expression: &'static str,
}

/// Phrases per feature, for theta = -1 and theta = +1 (the release's sentences).
const PHRASES: [[Phrase; 2]; NUM_FEATURES] = [
    [
        Phrase {
            clear: "Stay away from the table surface.",
            omit_referent: "Stay away.",
            omit_expression: "table.",
        },
        Phrase {
            clear: "Stay close to the table surface.",
            omit_referent: "Stay close.",
            omit_expression: "table.",
        },
    ],
    [
        Phrase {
            clear: "Stay close to the human.",
            omit_referent: "Stay close.",
            omit_expression: "human.",
        },
        Phrase {
            clear: "Stay away from the human.",
            omit_referent: "Stay away.",
            omit_expression: "human.",
        },
    ],
    [
        Phrase {
            clear: "Stay close to the laptop.",
            omit_referent: "Stay close.",
            omit_expression: "laptop.",
        },
        Phrase {
            clear: "Stay away from the laptop.",
            omit_referent: "Stay away.",
            omit_expression: "laptop.",
        },
    ],
    [
        Phrase {
            clear: "Stay close to the human face.",
            omit_referent: "Stay close.",
            omit_expression: "human face.",
        },
        Phrase {
            clear: "Stay away from the human face.",
            omit_referent: "Stay away.",
            omit_expression: "human face.",
        },
    ],
    [
        Phrase {
            clear: "Keep the cup upside down.",
            omit_referent: "Keep it upside down.",
            omit_expression: "coffee.",
        },
        Phrase {
            clear: "Keep the cup upright.",
            omit_referent: "Keep it upright.",
            omit_expression: "coffee.",
        },
    ],
];

/// State dimensions each feature depends on (the oracle mask of a single feature).
pub fn feature_dims(feature: Feature) -> &'static [usize] {
    const TABLE: [usize; 2] = [StateLayout::EEF_Z, StateLayout::TABLE];
    const HUMAN: [usize; 4] = [
        StateLayout::EEF_X,
        StateLayout::EEF_Y,
        StateLayout::HUMAN_X,
        StateLayout::HUMAN_Y,
    ];
    const LAPTOP: [usize; 4] = [
        StateLayout::EEF_X,
        StateLayout::EEF_Y,
        StateLayout::LAPTOP_X,
        StateLayout::LAPTOP_Y,
    ];
    const COFFEE: [usize; 1] = [StateLayout::rotation(2, 0)];
    match feature {
        Feature::Table => &TABLE,
        Feature::Human | Feature::Proxemics => &HUMAN,
        Feature::Laptop => &LAPTOP,
        Feature::Coffee => &COFFEE,
    }
}

/// A binary relevance mask over the 19 state dimensions (1 = relevant).
pub type StateMask = [u8; StateLayout::DIM];

impl Preference {
    /// All 242 preferences, in lexicographic order of theta over (-1, 0, 1).
    pub fn all() -> Vec<Preference> {
        let mut out = Vec::with_capacity(242);
        for code in 0..3usize.pow(NUM_FEATURES as u32) {
            let mut c = code;
            let mut theta = [0i8; NUM_FEATURES];
            for k in (0..NUM_FEATURES).rev() {
                theta[k] = (c % 3) as i8 - 1;
                c /= 3;
            }
            if theta.iter().any(|t| *t != 0) {
                out.push(Preference { theta });
            }
        }
        out
    }

    /// Base-3 code of theta (digits theta + 1, first feature most significant), in 1..243.
    pub fn code(&self) -> u32 {
        self.theta
            .iter()
            .fold(0, |acc, t| acc * 3 + (*t + 1) as u32)
    }

    /// The release's key, e.g. `-1_0_1_0_0`.
    pub fn key(&self) -> String {
        self.theta
            .iter()
            .map(|t| t.to_string())
            .collect::<Vec<_>>()
            .join("_")
    }

    /// Parses a key such as `-1_0_1_0_0`; `None` unless 5 weights in {-1,0,1}, not all zero.
    pub fn from_key(key: &str) -> Option<Preference> {
        let parts: Vec<&str> = key.split('_').collect();
        if parts.len() != NUM_FEATURES {
            return None;
        }
        let mut theta = [0i8; NUM_FEATURES];
        for (t, p) in theta.iter_mut().zip(parts) {
            *t = p.parse().ok().filter(|v: &i8| (-1..=1).contains(v))?;
        }
        Preference::from_theta(theta)
    }

    /// A preference from weights; `None` for the zero vector or weights outside {-1,0,1}.
    pub fn from_theta(theta: [i8; NUM_FEATURES]) -> Option<Preference> {
        (theta.iter().all(|t| (-1..=1).contains(t)) && theta.iter().any(|t| *t != 0))
            .then_some(Preference { theta })
    }

    /// Features with a non-zero weight, in feature order.
    pub fn active_features(&self) -> impl Iterator<Item = (Feature, i8)> + '_ {
        Feature::ALL
            .iter()
            .zip(self.theta)
            .filter(|(_, t)| *t != 0)
            .map(|(f, t)| (*f, t))
    }

    /// Reward density class.
    pub fn density(&self) -> Density {
        match self.theta.iter().filter(|t| **t != 0).count() {
            1 | 2 => Density::Sparse,
            3 => Density::Medium,
            _ => Density::Dense,
        }
    }

    /// The instruction in `style`: the active features' sentences joined in feature order.
    pub fn instruction(&self, style: InstructionStyle) -> String {
        self.active_features()
            .map(|(f, t)| {
                let p = &PHRASES[f as usize][usize::from(t > 0)];
                match style {
                    InstructionStyle::Clear => p.clear,
                    InstructionStyle::OmitReferent => p.omit_referent,
                    InstructionStyle::OmitExpression => p.omit_expression,
                }
            })
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The oracle mask: union of the active features' state dimensions.
    pub fn oracle_mask(&self) -> StateMask {
        let mut m = [0u8; StateLayout::DIM];
        for (f, _) in self.active_features() {
            for d in feature_dims(f) {
                m[*d] = 1;
            }
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn there_are_242_distinct_preferences_with_expected_densities() {
        let all = Preference::all();
        assert_eq!(all.len(), 242);
        let unique: std::collections::HashSet<_> = all.iter().collect();
        assert_eq!(unique.len(), 242);
        let count = |d| all.iter().filter(|p| p.density() == d).count();
        // 1-2 active: 5*2 + 10*4 = 50; 3 active: 10*8 = 80; 4-5 active: 5*16 + 32 = 112.
        assert_eq!(count(Density::Sparse), 50);
        assert_eq!(count(Density::Medium), 80);
        assert_eq!(count(Density::Dense), 112);
        for p in &all {
            assert_eq!(Preference::from_key(&p.key()), Some(*p));
        }
        assert_eq!(Preference::from_key("0_0_0_0_0"), None);
        assert_eq!(Preference::from_key("2_0_0_0_0"), None);
    }

    #[test]
    fn instructions_and_masks_follow_the_release() {
        let p = Preference::from_key("-1_0_1_0_1").unwrap();
        assert_eq!(
            p.instruction(InstructionStyle::Clear),
            "Stay away from the table surface. Stay away from the laptop. Keep the cup upright."
        );
        assert_eq!(
            p.instruction(InstructionStyle::OmitReferent),
            "Stay away. Stay away. Keep it upright."
        );
        assert_eq!(
            p.instruction(InstructionStyle::OmitExpression),
            "table. laptop. coffee."
        );
        let mut expect = [0u8; 19];
        for d in [0, 1, 2, 9, 15, 16, 18] {
            expect[d] = 1;
        }
        assert_eq!(p.oracle_mask(), expect);
        let human = Preference::from_key("0_1_0_0_0").unwrap();
        let face = Preference::from_key("0_0_0_-1_0").unwrap();
        assert_eq!(human.oracle_mask(), face.oracle_mask());
        assert_eq!(
            face.instruction(InstructionStyle::Clear),
            "Stay close to the human face."
        );
    }
}
