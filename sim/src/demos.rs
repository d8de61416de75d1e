//! Boltzmann-rational demonstrations: per preference, trajectories drawn with replacement from
//! the training pool with probability proportional to exp(-beta * theta . phi(tau)).

use crate::features::{FeatureVector, cost};
use crate::preferences::Preference;
use rand::Rng;

/// The paper's rationality coefficient.
pub const DEFAULT_BETA: f64 = 20.0;

/// Selection probabilities of every pool trajectory under `preference` (normalised features).
pub fn boltzmann_probabilities(
    preference: &Preference,
    pool_features: &[FeatureVector],
    beta: f64,
) -> Vec<f64> {
    let logits: Vec<f64> = pool_features
        .iter()
        .map(|f| -beta * cost(&preference.theta, f))
        .collect();
    let top = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let weights: Vec<f64> = logits.iter().map(|l| (l - top).exp()).collect();
    let total: f64 = weights.iter().sum();
    weights.into_iter().map(|w| w / total).collect()
}

/// Draws `count` pool indices with replacement from the Boltzmann distribution of `preference`.
pub fn sample_demonstrations<R: Rng>(
    preference: &Preference,
    pool_features: &[FeatureVector],
    beta: f64,
    count: usize,
    rng: &mut R,
) -> Vec<usize> {
    let probs = boltzmann_probabilities(preference, pool_features, beta);
    let mut cumulative = Vec::with_capacity(probs.len());
    let mut acc = 0.0;
    for p in &probs {
        acc += p;
        cumulative.push(acc);
    }
    (0..count)
        .map(|_| {
            let u: f64 = rng.random::<f64>() * acc;
            cumulative.partition_point(|c| *c <= u).min(probs.len() - 1)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn frequencies_follow_boltzmann_weights() {
        let pref = Preference::from_key("1_0_0_0_0").unwrap();
        // Three trajectories with table feature 0.0, 0.05, 0.5: weights 1, e^-1, e^-10.
        let pool = vec![
            [0.0, 0.3, 0.2, 0.1, 0.9],
            [0.05, 0.0, 0.0, 0.0, 0.0],
            [0.5, 1.0, 1.0, 1.0, 1.0],
        ];
        let probs = boltzmann_probabilities(&pref, &pool, 20.0);
        let z = 1.0 + (-1.0f64).exp() + (-10.0f64).exp();
        assert!((probs[0] - 1.0 / z).abs() < 1e-12);
        assert!((probs[1] - (-1.0f64).exp() / z).abs() < 1e-12);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let draws = sample_demonstrations(&pref, &pool, 20.0, 20000, &mut rng);
        let freq0 = draws.iter().filter(|d| **d == 0).count() as f64 / 20000.0;
        assert!((freq0 - probs[0]).abs() < 0.015, "{freq0} vs {}", probs[0]);
        assert!(draws.iter().all(|d| *d < 3));
        let again =
            sample_demonstrations(&pref, &pool, 20.0, 20000, &mut ChaCha8Rng::seed_from_u64(5));
        assert_eq!(draws, again);
    }
}
