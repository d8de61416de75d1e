//! The per-preference results of a results directory (`tables/runs_long.csv`), and the
//! per-seed means the claims pair: which runs and preferences a value averages ([`Cell`]).

use crate::analysis::report::{number_column, string_column};
use anyhow::{Context, Result};
use mirl_learn::phase::EvalPhase;
use polars::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// One row of a `runs_long.csv`: a run's result on one preference in one phase.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct LongRow {
    pub(super) method: String,
    pub(super) mask_source: String,
    pub(super) instructions: String,
    pub(super) seed: u64,
    pub(super) demos: usize,
    pub(super) phase: EvalPhase,
    pub(super) density: String,
    pub(super) win_rate: f64,
    pub(super) regret: f64,
    pub(super) reward_variance: Option<f64>,
}

/// The per-preference results of one results directory (`tables/runs_long.csv`).
#[derive(Clone, Debug, Default)]
pub struct LongTable {
    pub(super) rows: Vec<LongRow>,
}

/// A metric of a run, averaged over a cell's preferences.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Metric {
    WinRate,
    Regret,
    RewardVariance,
}

/// Which runs and preferences a per-seed value averages.
#[derive(Clone, Copy, Debug)]
pub(super) struct Cell<'a> {
    pub(super) method: &'a str,
    pub(super) instructions: &'a str,
    pub(super) demos: usize,
    pub(super) phase: EvalPhase,
    /// A density class, or every preference of the phase.
    pub(super) density: Option<&'a str>,
    /// Runs whose LLM masks carry the scenario's corrections (`llm_corrected`) instead of
    /// plain masks.
    pub(super) corrected: bool,
}

impl<'a> Cell<'a> {
    pub(super) fn new(method: &'a str, demos: usize, phase: EvalPhase) -> Self {
        Cell {
            method,
            instructions: "clear",
            demos,
            phase,
            density: None,
            corrected: false,
        }
    }
}

impl LongTable {
    /// Reads `DIR/tables/runs_long.csv`; `None` when the file does not exist.
    pub fn read(dir: &Path) -> Result<Option<LongTable>> {
        let path = dir.join("tables/runs_long.csv");
        if !path.is_file() {
            return Ok(None);
        }
        let df = CsvReadOptions::default()
            .with_has_header(true)
            .try_into_reader_with_file_path(Some(path.clone()))
            .and_then(|r| r.finish())
            .with_context(|| format!("reading {}", path.display()))?;
        let strings = |name: &str| {
            string_column(&df, name).with_context(|| format!("reading {}", path.display()))
        };
        let numbers = |name: &str| {
            number_column(&df, name).with_context(|| format!("reading {}", path.display()))
        };
        let (method, mask_source, instructions) = (
            strings("method")?,
            strings("mask_source")?,
            strings("instructions")?,
        );
        let (phase, density) = (strings("phase")?, strings("density")?);
        let (seed, demos, win, regret, variance) = (
            numbers("seed")?,
            numbers("demos")?,
            numbers("win_rate")?,
            numbers("regret")?,
            numbers("reward_variance")?,
        );
        let mut rows = Vec::with_capacity(df.height());
        for i in 0..df.height() {
            let need = |v: Option<f64>, name: &str| {
                v.filter(|x| x.is_finite()).with_context(|| {
                    format!(
                        "{} row {}: {name} is missing or not a number",
                        path.display(),
                        i + 1
                    )
                })
            };
            rows.push(LongRow {
                method: method[i].clone(),
                mask_source: mask_source[i].clone(),
                instructions: instructions[i].clone(),
                seed: need(seed[i], "seed")? as u64,
                demos: need(demos[i], "demos")? as usize,
                phase: EvalPhase::parse(&phase[i]).with_context(|| {
                    format!(
                        "{} row {}: unknown phase {:?}",
                        path.display(),
                        i + 1,
                        phase[i]
                    )
                })?,
                density: density[i].clone(),
                win_rate: need(win[i], "win_rate")?,
                regret: need(regret[i], "regret")?,
                reward_variance: variance[i],
            });
        }
        Ok(Some(LongTable { rows }))
    }

    /// Per seed, the mean of `metric` over the cell's preferences (runs with plain masks only:
    /// no mask noise, no corrections).
    pub(super) fn per_seed(&self, cell: Cell<'_>, metric: Metric) -> BTreeMap<u64, f64> {
        let mut sums: BTreeMap<u64, (f64, usize)> = BTreeMap::new();
        for r in self.rows.iter().filter(|r| {
            r.method == cell.method
                && if cell.corrected {
                    r.mask_source == crate::records::CORRECTED_LLM_MASKS
                } else {
                    matches!(r.mask_source.as_str(), "none" | "oracle" | "llm")
                }
                && r.instructions == cell.instructions
                && r.demos == cell.demos
                && r.phase == cell.phase
                && cell.density.is_none_or(|d| r.density == d)
        }) {
            let v = match metric {
                Metric::WinRate => Some(r.win_rate),
                Metric::Regret => Some(r.regret),
                Metric::RewardVariance => r.reward_variance,
            };
            if let Some(v) = v {
                let e = sums.entry(r.seed).or_default();
                e.0 += v;
                e.1 += 1;
            }
        }
        sums.into_iter()
            .map(|(s, (sum, n))| (s, sum / n as f64))
            .collect()
    }

    /// The demonstration counts `method` ran at (plain masks, clear instructions), ascending.
    pub(crate) fn demo_counts(&self, method: &str) -> Vec<usize> {
        let mut counts: Vec<usize> = self
            .rows
            .iter()
            .filter(|r| r.method == method && r.instructions == "clear")
            .map(|r| r.demos)
            .collect();
        counts.sort_unstable();
        counts.dedup();
        counts
    }

    /// The two cells' per-seed values on their common seeds.
    pub(super) fn paired(&self, a: Cell<'_>, b: Cell<'_>, metric: Metric) -> (Vec<f64>, Vec<f64>) {
        paired(&self.per_seed(a, metric), &self.per_seed(b, metric))
    }

    /// Per common seed, the value of `a` minus the value of `b`.
    pub(super) fn difference(
        &self,
        a: Cell<'_>,
        b: Cell<'_>,
        metric: Metric,
    ) -> BTreeMap<u64, f64> {
        let b = self.per_seed(b, metric);
        self.per_seed(a, metric)
            .into_iter()
            .filter_map(|(s, x)| b.get(&s).map(|y| (s, x - y)))
            .collect()
    }
}

/// Per seed, the mean win rate of `method`'s runs (plain masks, clear instructions) at `demos`
/// in `phase`, over the preferences of `density` (every preference when `None`).
pub(crate) fn per_seed_win_rate(
    t: &LongTable,
    method: &str,
    demos: usize,
    phase: EvalPhase,
    density: Option<&str>,
) -> BTreeMap<u64, f64> {
    t.per_seed(
        Cell {
            density,
            ..Cell::new(method, demos, phase)
        },
        Metric::WinRate,
    )
}

/// The values of two per-seed maps on their common seeds.
pub(super) fn paired(a: &BTreeMap<u64, f64>, b: &BTreeMap<u64, f64>) -> (Vec<f64>, Vec<f64>) {
    a.iter()
        .filter_map(|(s, x)| b.get(s).map(|y| (*x, *y)))
        .unzip()
}
