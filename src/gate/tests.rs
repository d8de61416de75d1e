//! The gate's rates, rules and baseline, on simulated seeds and hand-made sweeps.

use super::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The stated rates hold for normally distributed seeds: with both samples from one
/// distribution a cell fails at the per-test rate; a drop of the minimum detectable size
/// fails with the stated power.
#[test]
fn false_alarm_rate_and_power_are_what_the_rule_states() {
    let rule = GateRule::default();
    let per_test = 0.02; // large enough to estimate in 20,000 trials
    let n = 12;
    let mut critical = CriticalValues::new(per_test, rule.power);
    let crit = critical.get((2 * n - 2) as f64);
    let noise = Normal::new(0.0, 0.02).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let trials = 20_000;
    let (mut alarms, mut caught) = (0, 0);
    for _ in 0..trials {
        let base: Vec<f64> = (0..n).map(|_| 0.7 + noise.sample(&mut rng)).collect();
        let now: Vec<f64> = (0..n).map(|_| 0.7 + noise.sample(&mut rng)).collect();
        let (d, _, thr, _) = drop_test(&base, &now, &mut critical);
        alarms += usize::from(d < -thr);
        // The true minimum detectable drop: (t + t_power) x the true SE of the difference.
        let mdd = (crit.0 + crit.1) * 0.02 * (2.0 / n as f64).sqrt();
        let low: Vec<f64> = now.iter().map(|v| v - mdd).collect();
        let (d, _, thr, _) = drop_test(&base, &low, &mut critical);
        caught += usize::from(d < -thr);
    }
    let alarm_rate = alarms as f64 / trials as f64;
    let power = caught as f64 / trials as f64;
    // Binomial SE at 20,000 trials: 0.001 for 0.02, 0.003 for 0.8.
    assert!(
        (alarm_rate - per_test).abs() < 0.004,
        "false alarms {alarm_rate}"
    );
    assert!((power - rule.power).abs() < 0.015, "power {power}");
}

#[test]
fn a_drop_of_the_detectable_size_fails_and_half_of_it_passes() {
    let mut critical = CriticalValues::new(0.001, GateRule::default().power);
    let base: Vec<f64> = (0..10).map(|i| 0.7 + 0.003 * i as f64).collect();
    let (_, _, thr, mdd) = drop_test(&base, &base, &mut critical);
    assert!(mdd > thr && thr > 0.0);
    for (shift, fails) in [(mdd, true), (mdd / 2.0, false)] {
        let now: Vec<f64> = base.iter().map(|v| v - shift).collect();
        let (d, _, t, _) = drop_test(&base, &now, &mut critical);
        assert_eq!(d < -t, fails, "shift {shift}");
    }
}

#[test]
fn bad_rules_are_named() {
    let mut rule = GateRule {
        false_alarm_rate: f64::NAN,
        ..GateRule::default()
    };
    let e = rule.validate().unwrap_err().to_string();
    assert!(e.contains("rule.false_alarm_rate"), "{e}");
    rule = GateRule {
        power: 1.5,
        ..GateRule::default()
    };
    assert!(
        rule.validate()
            .unwrap_err()
            .to_string()
            .contains("rule.power")
    );
}
