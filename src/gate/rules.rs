//! The gate's rules: its statistical settings ([`GateRule`]), the one-sided drop test with its
//! critical values, and [`evaluate`], which judges a sweep against the baseline.

use crate::analysis::stats;
use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The gate's statistical settings, recorded in the baseline.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateRule {
    /// Family-wise false-alarm rate: the probability that a learner as good as the baseline's,
    /// run with fresh noise (a numerics change, another CPU kind), fails any cell or ordering
    /// test.
    pub false_alarm_rate: f64,
    /// Probability with which a drop of the minimum detectable size fails its test.
    pub power: f64,
    /// Near-constant reward: a run's median cost spread below this fraction of the smallest
    /// median cost spread of the baseline's seeds of the same cell.
    pub near_constant_fraction: f64,
}

impl Default for GateRule {
    fn default() -> Self {
        GateRule {
            false_alarm_rate: 0.05,
            power: 0.8,
            near_constant_fraction: 0.1,
        }
    }
}

impl GateRule {
    pub(super) fn validate(&self) -> Result<()> {
        for (key, v, lo, hi) in [
            ("false_alarm_rate", self.false_alarm_rate, 0.0, 0.5),
            ("power", self.power, 0.5, 1.0),
            (
                "near_constant_fraction",
                self.near_constant_fraction,
                0.0,
                1.0,
            ),
        ] {
            if !(v.is_finite() && v > lo && v < hi) {
                bail!("rule.{key} must be in ({lo}, {hi}), got {v}");
            }
        }
        Ok(())
    }
}

/// The critical values of the gate's one-sided tests at a per-test false-alarm rate and a
/// power, computed once per degrees of freedom.
pub struct CriticalValues {
    per_test: f64,
    power: f64,
    by_df: BTreeMap<u64, (f64, f64)>,
}

impl CriticalValues {
    /// Critical values at `per_test` and `power`.
    pub fn new(per_test: f64, power: f64) -> Self {
        CriticalValues {
            per_test,
            power,
            by_df: BTreeMap::new(),
        }
    }

    /// (t(1 - per_test), t(power)) with `df` (a whole number) degrees of freedom.
    pub fn get(&mut self, df: f64) -> (f64, f64) {
        let (per_test, power) = (self.per_test, self.power);
        *self.by_df.entry(df as u64).or_insert_with(|| {
            (
                stats::t_quantile(1.0 - per_test, df),
                stats::t_quantile(power, df),
            )
        })
    }
}

/// One-sided test of `now` against `base` (seeds as samples): (difference of means, its SE,
/// the threshold a fall must exceed to fail, the minimum detectable drop).
pub fn drop_test(base: &[f64], now: &[f64], critical: &mut CriticalValues) -> (f64, f64, f64, f64) {
    let diff = stats::mean(now) - stats::mean(base);
    let (se, df) = stats::pooled_diff_se(base, now);
    if df < 1.0 {
        return (diff, se, f64::NAN, f64::NAN);
    }
    let (t_alarm, t_power) = critical.get(df);
    (diff, se, t_alarm * se, (t_alarm + t_power) * se)
}
