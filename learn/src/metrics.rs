//! Evaluation metrics, as the release defines them: win rate on test pairs, regret over the test
//! trajectories, and reward variance under noise on the irrelevant dimensions; summaries per
//! reward density.

use mirl_sim::preferences::{Density, Preference};
use serde::{Deserialize, Serialize};

/// Metrics of one preference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PreferenceMetrics {
    /// The preference key.
    pub preference: String,
    /// Its density class.
    pub density: Density,
    /// Fraction of test pairs where the learned cost picks the ground truth's better trajectory.
    pub win_rate: f64,
    /// GT reward of the best test trajectory minus GT reward of the one the learned reward picks.
    pub regret: f64,
    /// Mean over test trajectories of the variance of the normalised learned reward across noise
    /// repeats on the irrelevant dimensions (None when not computed).
    pub reward_variance: Option<f64>,
    /// Standard deviation of the learned trajectory costs over the test trajectories: near 0
    /// means a near-constant reward (`None`: not recorded, in files written before it was).
    #[serde(default)]
    pub cost_spread: Option<f64>,
}

/// Means of the metrics over a group of preferences.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricSummary {
    /// Number of preferences in the group.
    pub preferences: usize,
    /// Mean win rate.
    pub win_rate: f64,
    /// Mean regret.
    pub regret: f64,
    /// Mean reward variance, where computed.
    pub reward_variance: Option<f64>,
    /// Mean cost spread (see [`PreferenceMetrics::cost_spread`]; `None` unless every
    /// preference has one).
    #[serde(default)]
    pub cost_spread: Option<f64>,
}

/// Win rate of one preference: `gt` and `learned` are costs of the test trajectories, pairs
/// stored consecutively (2k, 2k+1).
pub fn win_rate(gt: &[f64], learned: &[f32]) -> f64 {
    let pairs = gt.len() / 2;
    if pairs == 0 {
        return 0.0;
    }
    let wins = (0..pairs)
        .filter(|k| {
            let (a, b) = (2 * k, 2 * k + 1);
            (gt[a] <= gt[b]) == (learned[a] <= learned[b])
        })
        .count();
    wins as f64 / pairs as f64
}

/// Regret of one preference over all test trajectories (costs; reward = -cost).
pub fn regret(gt: &[f64], learned: &[f32]) -> f64 {
    let best = gt.iter().cloned().fold(f64::INFINITY, f64::min);
    let chosen = learned
        .iter()
        .enumerate()
        .fold(
            (0, f32::INFINITY),
            |acc, (i, c)| if *c < acc.1 { (i, *c) } else { acc },
        )
        .0;
    gt[chosen] - best
}

/// Standard deviation of `learned` costs (0 for fewer than two).
pub fn cost_spread(learned: &[f32]) -> f64 {
    let n = learned.len() as f64;
    if learned.len() < 2 {
        return 0.0;
    }
    let mean = learned.iter().map(|c| *c as f64).sum::<f64>() / n;
    (learned
        .iter()
        .map(|c| (*c as f64 - mean).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
}

/// Reward variance: `noisy[p][r][t]` are learned rewards of trajectory t under preference p at
/// noise repeat r. Rewards are min-max normalised over everything given, then the variance across
/// repeats is averaged over trajectories, per preference.
pub fn reward_variance(noisy: &[Vec<Vec<f32>>]) -> Vec<f64> {
    let all = noisy.iter().flatten().flatten();
    let lo = all.clone().cloned().fold(f32::INFINITY, f32::min) as f64;
    let hi = all.cloned().fold(f32::NEG_INFINITY, f32::max) as f64;
    let span = if hi > lo { hi - lo } else { 1.0 };
    noisy
        .iter()
        .map(|repeats| {
            let r = repeats.len() as f64;
            let n = repeats.first().map_or(0, |v| v.len());
            if n == 0 || r == 0.0 {
                return 0.0;
            }
            (0..n)
                .map(|t| {
                    let vals: Vec<f64> =
                        repeats.iter().map(|v| (v[t] as f64 - lo) / span).collect();
                    let mean = vals.iter().sum::<f64>() / r;
                    vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / r
                })
                .sum::<f64>()
                / n as f64
        })
        .collect()
}

/// Metrics of one preference from its ground-truth and learned test costs.
pub fn preference_metrics(
    pref: &Preference,
    gt: &[f64],
    learned: &[f32],
    variance: Option<f64>,
) -> PreferenceMetrics {
    PreferenceMetrics {
        preference: pref.key(),
        density: pref.density(),
        win_rate: win_rate(gt, learned),
        regret: regret(gt, learned),
        reward_variance: variance,
        cost_spread: Some(cost_spread(learned)),
    }
}

/// Means over `metrics` restricted to `density` (all when `None`).
pub fn summarize(metrics: &[PreferenceMetrics], density: Option<Density>) -> MetricSummary {
    let group: Vec<&PreferenceMetrics> = metrics
        .iter()
        .filter(|m| density.is_none_or(|d| m.density == d))
        .collect();
    let n = group.len();
    let mean = |f: &dyn Fn(&PreferenceMetrics) -> f64| {
        if n == 0 {
            f64::NAN
        } else {
            group.iter().map(|m| f(m)).sum::<f64>() / n as f64
        }
    };
    let variance = if n > 0 && group.iter().all(|m| m.reward_variance.is_some()) {
        Some(mean(&|m| m.reward_variance.unwrap_or(0.0)))
    } else {
        None
    };
    let spread = (n > 0 && group.iter().all(|m| m.cost_spread.is_some()))
        .then(|| mean(&|m| m.cost_spread.unwrap_or(0.0)));
    MetricSummary {
        preferences: n,
        win_rate: mean(&|m| m.win_rate),
        regret: mean(&|m| m.regret),
        reward_variance: variance,
        cost_spread: spread,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn win_rate_regret_and_variance_on_tiny_cases() {
        let gt = [1.0, 2.0, 5.0, 3.0];
        assert_eq!(win_rate(&gt, &[0.0, 1.0, 2.0, 1.0]), 1.0);
        assert_eq!(win_rate(&gt, &[1.0, 0.0, 2.0, 1.0]), 0.5);
        assert_eq!(regret(&gt, &[0.0, 1.0, 2.0, 1.0]), 0.0);
        assert_eq!(regret(&gt, &[3.0, 1.0, -2.0, 1.0]), 4.0);
        // Two repeats, one trajectory: values 0 and 1 after normalisation: variance 0.25.
        let v = reward_variance(&[vec![vec![2.0], vec![4.0]], vec![vec![3.0], vec![3.0]]]);
        assert!((v[0] - 0.25).abs() < 1e-12 && v[1].abs() < 1e-12);
        assert!((cost_spread(&[1.0, 3.0]) - 1.0).abs() < 1e-12);
        assert_eq!(cost_spread(&[2.0; 4]), 0.0);
    }
}
