//! `mirl claims`: every quantitative claim of the paper against the committed results, in one
//! table (`results/CLAIMS.md`): the claim, the paper's statement and number, this harness's value
//! with its uncertainty, a verdict by a stated rule, and the results directory it came from.
//!
//! Rules (also in the file's header and the README), in four levels:
//! - **Orderings** ("A above B"): per seed the difference of the two methods' mean win rates
//!   (seeds matched); the 90% two-sided t interval of the mean difference. *confirmed*: it lies
//!   above 0; *contradicted*: below 0; otherwise *inconclusive*, with the largest difference the
//!   interval rules out (an equivalence bound).
//! - **Numbers** (a relative change, a data factor): a relative change with Fieller's 90%
//!   interval of the ratio of paired means; a data factor with the monotone interval of
//!   [`efficiency::factor_interval`] (censored ends stay censored), from 3 seeds. *confirmed*:
//!   the interval contains the paper's value and meets the kind's [`Precision`] (relative
//!   change: half-width at most 5 points; factor: upper / lower at most 2); *consistent but
//!   imprecise*: contains it, misses the target; *contradicted*: excludes it, with the side.
//! - **Table I F1**: the release's recorded masks are one round, compared with one round's 90%
//!   spread about the paper's mean of 5 rounds ([`table1_bands`]): *confirmed* inside it,
//!   *contradicted* outside.
//! - **Families** (Fig. 3's 12 cells, RQ2's 3 methods): each cell's ordering, its verdict
//!   Holm-adjusted within the family ([`family_claims`]); one family row.
//! - **"Up to"**: the largest cell, with a simultaneous (Bonferroni over Fieller) interval.
//! - Anything whose results are not committed, or have too few matched seeds, is *not
//!   measured*, with what is missing.

use crate::analysis::efficiency::{self, COVERAGE, DataFactor};
use crate::analysis::report::{number_column, string_column};
use crate::analysis::stats::{fieller_ratio, holm, mean, p_above, std_err, t_interval, t_quantile};
use crate::records::labels::{DENSITIES, paper_name, phase_description};
use crate::records::results::{RunResult, load_results};
use anyhow::{Context, Result, bail};
use polars::prelude::*;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

mod power;
mod statements;
pub use statements::{NON_INFERIORITY_MARGIN, wilson};

/// The verdict on one claim, in four levels (and "not measured" where the runs are missing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// A number: the interval contains the paper's value (widened by the paper's SE where it
    /// gives one) and meets the claim kind's [`Precision`]. An ordering: the interval lies on
    /// the claimed side of 0.
    Confirmed,
    /// A number: the interval contains the paper's value but misses the precision target.
    Imprecise,
    /// A number: the effect is reversed (the interval lies beyond no effect, away from the
    /// paper's value). An ordering: the interval lies on the other side of 0.
    Contradicted,
    /// A number farther from no effect than the paper's: the interval excludes the paper's
    /// value on that side.
    Larger,
    /// A number nearer to no effect than the paper's (or, for Table I, below the band).
    Smaller,
    /// An ordering the seeds do not separate (its text states the largest effect they rule out).
    Inconclusive,
    /// Not committed, or too few seeds.
    NotMeasured,
}

impl Verdict {
    /// Every verdict, in the order the summary line counts them.
    pub const ALL: [Verdict; 7] = [
        Verdict::Confirmed,
        Verdict::Imprecise,
        Verdict::Larger,
        Verdict::Smaller,
        Verdict::Contradicted,
        Verdict::Inconclusive,
        Verdict::NotMeasured,
    ];

    /// The verdict as the table writes it.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Confirmed => "confirmed",
            Verdict::Imprecise => "consistent but imprecise",
            Verdict::Contradicted => "contradicted",
            Verdict::Larger => "larger than the paper",
            Verdict::Smaller => "smaller than the paper",
            Verdict::Inconclusive => "inconclusive",
            Verdict::NotMeasured => "not measured at this scale",
        }
    }
}

/// The precision a number's interval must reach for a verdict of [`Verdict::Confirmed`],
/// declared per kind of claim.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Precision {
    /// Half the interval's width at most this (relative changes: 0.05, five points of the
    /// relative change).
    HalfWidth(f64),
    /// Both ends finite and positive, upper / lower at most this (data factors: 2).
    Ratio(f64),
}

impl Precision {
    /// Whether `interval` meets the target.
    pub fn met(self, (lo, hi): (f64, f64)) -> bool {
        match self {
            Precision::HalfWidth(w) => (hi - lo) / 2.0 <= w,
            Precision::Ratio(r) => lo > 0.0 && hi.is_finite() && hi / lo <= r,
        }
    }
}

/// The precision target of a relative change (a half-width of 5 points).
pub const RELATIVE_PRECISION: Precision = Precision::HalfWidth(0.05);
/// The precision target of a data factor (upper / lower at most 2).
pub const FACTOR_PRECISION: Precision = Precision::Ratio(2.0);

/// One claim, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Claim {
    /// The paper's section (RQ1, RQ2, Table I, RQ3).
    pub section: &'static str,
    /// What is claimed, as this harness tests it.
    pub claim: String,
    /// The paper's statement and number.
    pub paper: String,
    /// This harness's value with its uncertainty (or what is missing).
    pub value: String,
    /// The verdict.
    pub verdict: Verdict,
    /// The results directory (relative to the results root).
    pub source: String,
    /// For an ordering-type row (an ordering, a family cell, a family), the two-sided p-value of
    /// its test in the direction it decides (for an undecided row, the smaller of the two),
    /// unadjusted for a cell or single ordering and the family's adjusted one for a family row:
    /// the input of the table-wide Benjamini-Hochberg line. `None` for numbers and Table I.
    pub p_value: Option<f64>,
}

/// One row of a `runs_long.csv`: a run's result on one preference in one phase.
#[derive(Clone, Debug, PartialEq)]
struct LongRow {
    method: String,
    mask_source: String,
    instructions: String,
    seed: u64,
    demos: u64,
    phase: String,
    density: String,
    win_rate: f64,
    regret: f64,
    reward_variance: Option<f64>,
}

/// The per-preference results of one results directory (`tables/runs_long.csv`).
#[derive(Clone, Debug, Default)]
pub struct LongTable {
    rows: Vec<LongRow>,
}

/// A metric of a run, averaged over a cell's preferences.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Metric {
    WinRate,
    Regret,
    RewardVariance,
}

/// Which runs and preferences a per-seed value averages.
#[derive(Clone, Copy, Debug)]
struct Cell<'a> {
    method: &'a str,
    instructions: &'a str,
    demos: u64,
    phase: &'a str,
    /// A density class, or every preference of the phase.
    density: Option<&'a str>,
    /// Runs whose LLM masks carry the scenario's corrections (`llm_corrected`) instead of
    /// plain masks.
    corrected: bool,
}

impl<'a> Cell<'a> {
    fn new(method: &'a str, demos: u64, phase: &'a str) -> Self {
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
                demos: need(demos[i], "demos")? as u64,
                phase: phase[i].clone(),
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
    fn per_seed(&self, cell: Cell<'_>, metric: Metric) -> BTreeMap<u64, f64> {
        let mut sums: BTreeMap<u64, (f64, usize)> = BTreeMap::new();
        for r in self.rows.iter().filter(|r| {
            r.method == cell.method
                && if cell.corrected {
                    r.mask_source == crate::records::labels::CORRECTED_LLM_MASKS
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
    pub(crate) fn demo_counts(&self, method: &str) -> Vec<u64> {
        let mut counts: Vec<u64> = self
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
    fn paired(&self, a: Cell<'_>, b: Cell<'_>, metric: Metric) -> (Vec<f64>, Vec<f64>) {
        paired(&self.per_seed(a, metric), &self.per_seed(b, metric))
    }

    /// Per common seed, the value of `a` minus the value of `b`.
    fn difference(&self, a: Cell<'_>, b: Cell<'_>, metric: Metric) -> BTreeMap<u64, f64> {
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
    demos: u64,
    phase: &str,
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
fn paired(a: &BTreeMap<u64, f64>, b: &BTreeMap<u64, f64>) -> (Vec<f64>, Vec<f64>) {
    a.iter()
        .filter_map(|(s, x)| b.get(s).map(|y| (*x, *y)))
        .unzip()
}

/// The paired ordering "a above b": mean difference, its 90% t interval, seeds, verdict.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ordering {
    /// Mean over seeds of a - b.
    pub diff: f64,
    /// The 90% two-sided t interval of the mean difference.
    pub interval: (f64, f64),
    /// Matched seeds.
    pub seeds: usize,
    /// Confirmed when the interval lies above 0, contradicted when below, otherwise
    /// inconclusive.
    pub verdict: Verdict,
}

/// The paired one-sided t test at 0.05 of "a above b" (`None` for fewer than 2 matched pairs).
pub fn ordering(a: &[f64], b: &[f64]) -> Option<Ordering> {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len();
    if n < 2 {
        return None;
    }
    let m = mean(&d);
    let half = t_quantile(0.5 + COVERAGE / 2.0, (n - 1) as f64) * std_err(&d);
    let (lo, hi) = (m - half, m + half);
    let verdict = if lo > 0.0 {
        Verdict::Confirmed
    } else if hi < 0.0 {
        Verdict::Contradicted
    } else {
        Verdict::Inconclusive
    };
    Some(Ordering {
        diff: m,
        interval: (lo, hi),
        seeds: n,
        verdict,
    })
}

/// A relative change and its interval (`None`: unbounded).
pub type RelativeChange = (f64, Option<(f64, f64)>);

/// mean(a) / mean(b) - 1 over paired seeds, with Fieller's 90% interval of the ratio (shifted by
/// -1; its coverage at 3 and 5 seeds is simulated in `stats`). `None` for fewer than 2 matched
/// pairs; the interval is `None` (unbounded) when mean(b) is not separated from 0.
pub fn relative_change(a: &[f64], b: &[f64]) -> Option<RelativeChange> {
    let (r, iv) = fieller_ratio(a, b, COVERAGE)?;
    Some((r - 1.0, iv.map(|(lo, hi)| (lo - 1.0, hi - 1.0))))
}

/// A relative change's value, its interval's verdict against `paper` (`None`: no verdict) and
/// text: "+x% [lo, hi], n seeds" (an unbounded interval decides nothing).
fn relative_value(
    change: RelativeChange,
    seeds: usize,
    paper: f64,
    extra: &str,
) -> (String, Verdict) {
    match change {
        (r, Some(iv)) => {
            let (v, side) = judge(iv, paper, RELATIVE_PRECISION);
            (
                format!(
                    "{} [{}, {}], {seeds} seeds{extra}{side}",
                    percent(r),
                    percent(iv.0),
                    percent(iv.1)
                ),
                v,
            )
        }
        (r, None) => (
            format!(
                "{}, {seeds} seeds{extra}; interval unbounded (the baseline is not separated \
                 from 0)",
                percent(r)
            ),
            Verdict::NotMeasured,
        ),
    }
}

/// The seeds an imprecise data factor needs: the baseline's and Masked IRL (Oracle)'s observed
/// per-count means and SDs in pretraining, simulated through the factor procedure.
fn factor_seeds_needed(runs: &[RunResult], baseline: &str, paper: f64) -> String {
    let curves = efficiency::curves(runs);
    let find = |m: &str| {
        curves
            .iter()
            .find(|c| c.method == m && c.phase == "pretrain" && c.instructions == "clear")
    };
    let (Some(base), Some(target)) = (find(baseline), find("masked-oracle")) else {
        return String::new();
    };
    let Some(k5) = target
        .demos
        .iter()
        .position(|d| *d == efficiency::TARGET_DEMOS)
    else {
        return String::new();
    };
    let column = |c: &efficiency::Curve, k: usize| -> (f64, f64) {
        let v: Vec<f64> = c.win.iter().map(|r| r[k]).collect();
        (mean(&v), crate::analysis::stats::std_dev(&v))
    };
    let base_moments: Vec<(f64, f64)> = (0..base.demos.len()).map(|k| column(base, k)).collect();
    let n = power::factor_seeds(
        &base.demos,
        &base_moments,
        column(target, k5),
        paper,
        row_seed(baseline),
    );
    power::text(n)
}

/// The seeds an imprecise "up to" row needs: every cell drawn with its observed pairs' means,
/// SDs and correlation, judged by [`up_to`].
fn up_to_seeds_needed(cells: &[FamilyCell], paper: f64) -> String {
    let models: Vec<(String, power::PairModel)> = cells
        .iter()
        .filter_map(|(c, p)| {
            p.as_ref()
                .map(|(a, b)| (c.clone(), power::PairModel::of(a, b)))
        })
        .collect();
    let n = power::smallest(row_seed("up to"), |n, rng| {
        let sim: Vec<FamilyCell> = models
            .iter()
            .map(|(c, m)| (c.clone(), Some(m.draw(n, rng))))
            .collect();
        up_to_at(&sim, paper, bonferroni(sim.len())).verdict != Verdict::Imprecise
    });
    power::text(n)
}

/// A relative change's value, with the seeds it needs for a decisive verdict when it is
/// imprecise ([`power::relative_seeds`]).
fn with_seeds_needed(
    (value, verdict): (String, Verdict),
    a: &[f64],
    b: &[f64],
    paper: f64,
) -> (String, Verdict) {
    if verdict != Verdict::Imprecise {
        return (value, verdict);
    }
    let n = power::relative_seeds(a, b, paper, RELATIVE_PRECISION, row_seed(&value));
    (format!("{value}{}", power::text(n)), verdict)
}

/// A number's verdict: confirmed when `interval` contains `paper` and meets `precision`,
/// consistent but imprecise when it contains it without. Otherwise the number differs from the
/// paper's: *contradicted* only when the effect is reversed (the interval lies beyond "no
/// effect", 0 for a relative change and 1 for a data factor, on the side away from the paper's
/// value); else *larger* or *smaller than the paper* (farther from or nearer to no effect), a
/// smaller one saying whether its direction is still shown (the interval excludes no effect).
fn judge(interval: (f64, f64), paper: f64, precision: Precision) -> (Verdict, &'static str) {
    if interval.0 <= paper && paper <= interval.1 {
        return if precision.met(interval) {
            (Verdict::Confirmed, "")
        } else {
            (
                Verdict::Imprecise,
                "; the interval misses the precision target",
            )
        };
    }
    let none = match precision {
        Precision::Ratio(_) => 1.0,
        Precision::HalfWidth(_) => 0.0,
    };
    let above = interval.0 > paper;
    // The paper's direction from no effect (a paper value at no effect: the side it lies on).
    let paper_up = paper > none || (paper == none && above);
    if (paper_up && interval.1 < none) || (!paper_up && interval.0 > none) {
        return (
            Verdict::Contradicted,
            "; the effect is reversed (the interval lies beyond no effect)",
        );
    }
    if above == paper_up {
        (
            Verdict::Larger,
            "; farther from no effect than the paper's value",
        )
    } else if interval.0 > none || interval.1 < none {
        (
            Verdict::Smaller,
            "; nearer to no effect than the paper's value, its direction shown",
        )
    } else {
        (
            Verdict::Smaller,
            "; nearer to no effect than the paper's value, its direction not shown",
        )
    }
}

fn signed(x: f64) -> String {
    format!("{x:+.3}")
}

fn percent(x: f64) -> String {
    format!("{:+.1}%", 100.0 * x)
}

fn ordering_text(o: &Ordering) -> String {
    ordering_text_with(o, signed)
}

/// "d [lo, hi], n seeds"; when the seeds do not separate the two, the equivalence bound too:
/// the largest difference either way that the interval rules out.
fn ordering_text_with(o: &Ordering, number: fn(f64) -> String) -> String {
    let bound = if o.verdict == Verdict::Inconclusive {
        let b = o.interval.0.abs().max(o.interval.1.abs());
        format!("; rules out a difference beyond ±{}", &number(b)[1..])
    } else {
        String::new()
    };
    format!(
        "{} [{}, {}], {} seeds{bound}",
        number(o.diff),
        number(o.interval.0),
        number(o.interval.1),
        o.seeds
    )
}

/// Reward variances are small (1e-3 and below): three significant digits.
fn scientific(x: f64) -> String {
    format!("{x:+.2e}")
}

/// An ordering's value and verdict, or what is missing when the pairs are too few.
fn ordering_value(a: &[f64], b: &[f64], what: &str) -> (String, Verdict, Option<f64>) {
    match ordering(a, b) {
        Some(o) => {
            let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
            let neg: Vec<f64> = d.iter().map(|x| -x).collect();
            let (above, below) = (
                p_above(&d).expect("2 or more seeds"),
                p_above(&neg).expect("2 or more seeds"),
            );
            let needed = if o.verdict == Verdict::Inconclusive {
                power::text(power::ordering_seeds(&d, row_seed(what)))
            } else {
                String::new()
            };
            (
                format!("{}{needed}", ordering_text(&o)),
                o.verdict,
                decided_p(o.verdict, above, below),
            )
        }
        None => {
            let (v, verdict) = missing(what);
            (v, verdict, None)
        }
    }
}

/// The two-sided p-value of a decided ordering-type verdict from its one-sided p-values "above"
/// and "below" (adjusted or not): twice the one of the decided direction, and for an undecided
/// one twice the smaller (capped at 1).
pub fn decided_p(verdict: Verdict, above: f64, below: f64) -> Option<f64> {
    let p = match verdict {
        Verdict::Confirmed => above,
        Verdict::Contradicted => below,
        Verdict::Inconclusive => above.min(below),
        _ => return None,
    };
    Some((2.0 * p).min(1.0))
}

/// The family row's one-sided p-values from its cells' adjusted ones: "above" holds only when
/// every cell's does (the largest), "below" when any cell's does (the smallest).
fn family_p(above: &[f64], below: &[f64]) -> (f64, f64) {
    (
        above.iter().copied().fold(0.0, f64::max),
        below.iter().copied().fold(1.0, f64::min),
    )
}

/// A stable seed for a row's simulations: the FNV-1a hash of its claim.
fn row_seed(claim: &str) -> u64 {
    claim.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Where a method's runs are missing.
fn missing(what: &str) -> (String, Verdict) {
    (format!("not committed: {what}"), Verdict::NotMeasured)
}

/// Every claim, checked against the results under `root` (`results/`).
pub fn claims(root: &Path) -> Result<Vec<Claim>> {
    let mut out = Vec::new();
    let table = |name: &str| LongTable::read(&root.join(name));
    // Fig. 3 and the data factors at the paper's protocol (1000 pretraining epochs, 5 seeds);
    // the 300-epoch demonstration grid for the data factors as a demonstration-count picture
    // and for the GPT-4o-mask methods from 1 to 50 demonstrations.
    rq1_orderings(table(PROTOCOL)?.as_ref(), &mut out);
    rq1_factors(&root.join(PROTOCOL), PROTOCOL, &mut out)?;
    rq1_factors(&root.join(GRID), GRID, &mut out)?;
    rq1_llm_gap(table(GRID)?.as_ref(), &mut out);
    rq2(table(RQ2)?.as_ref(), &mut out);
    let table1_rows = read_table1(&root.join("table1/table1.json"))?;
    table1(table1_rows.as_ref(), &mut out);
    let rq3_family = rq3(table("rq3")?.as_ref(), &mut out);
    // The results section's statements without digits (after the numbered rows, which keep
    // their numbers).
    let factor_row = out
        .iter()
        .position(|c| c.claim.starts_with("Data factor of LC-RL") && c.source == PROTOCOL);
    statements::rq1(table(PROTOCOL)?.as_ref(), table(GRID)?.as_ref(), &mut out);
    statements::rq2(table(RQ2)?.as_ref(), RQ2, &mut out);
    statements::table1_scores(table1_rows.as_ref(), &mut out);
    statements::rq3(table("rq3")?.as_ref(), &mut out);
    let conclusion =
        statements::conclusion(factor_row.map(|i| &out[i]), factor_row.map_or(0, |i| i + 1));
    out.push(conclusion);
    // RQ3's sentence as one family (after every numbered row, which keep their numbers).
    out.push(rq3_family);
    Ok(out)
}

/// `table1.json`, parsed; `None` when it is not committed.
fn read_table1(path: &Path) -> Result<Option<serde_json::Value>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(Some(
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?,
    ))
}

/// The results directory of RQ1 at the paper's protocol: Fig. 3 and the data-factor points at
/// 1000 pretraining epochs and 5 seeds.
const PROTOCOL: &str = "rq1-protocol";
/// The demonstration grid at 300 pretraining epochs and 3 seeds (1 to 50 demonstrations).
const GRID: &str = "rq1-demos";
/// The results directory RQ2's rows read.
const RQ2: &str = "rq2";
/// Demonstrations per preference on the real robot (the recorded set).
const RQ3_DEMOS: u64 = 24;

const RQ1_DEMOS: u64 = 10;
const FIG3_PHASES: [&str; 2] = ["pretrain", "finetuned"];

/// A cell of a family claim: its claim and, when measured on 2 or more matched seeds, the paired
/// per-seed values (the method, its baseline).
type FamilyCell = (String, Option<(Vec<f64>, Vec<f64>)>);

/// Significance of each cell of a family, one-sided, before Holm's adjustment.
const FAMILY_ALPHA: f64 = 0.05;

/// The 12 cells of Fig. 3's family: per Masked IRL method, phase and density, the claim and,
/// when measured on 2 or more matched seeds, the paired per-seed win rates (it, LC-RL).
fn fig3_cells(t: Option<&LongTable>) -> Vec<FamilyCell> {
    let mut cells: Vec<FamilyCell> = Vec::new();
    for masked in ["masked-oracle", "masked-llm"] {
        for phase in FIG3_PHASES {
            for density in DENSITIES {
                let claim = format!(
                    "{} above LC-RL: {}, {density} preferences, {RQ1_DEMOS} demonstrations",
                    paper_name(masked),
                    phase_description(phase)
                );
                let pair = t.and_then(|t| {
                    let cell = |m| Cell {
                        density: Some(density),
                        ..Cell::new(m, RQ1_DEMOS, phase)
                    };
                    let (a, b) = t.paired(cell(masked), cell("lcrl"), Metric::WinRate);
                    (a.len() >= 2).then_some((a, b))
                });
                cells.push((claim, pair));
            }
        }
    }
    cells
}

/// Fig. 3 as the paper states it: one family, "Masked IRL above LC-RL at every density, train
/// and test, oracle and LLM masks" ([`family_claims`]), then "up to 15%": the largest cell's
/// relative change.
fn rq1_orderings(t: Option<&LongTable>, out: &mut Vec<Claim>) {
    let cells = fig3_cells(t);
    out.extend(family_claims(
        &cells,
        Family {
            section: "RQ1",
            paper: "Fig. 3: Masked IRL above LC-RL at every density, train and test, oracle and LLM masks",
            source: PROTOCOL,
            claim: "The family: Masked IRL above LC-RL in every one of the cells above",
        },
    ));
    out.push(up_to(&cells, 0.15));
}

/// A claim the paper states of several cells at once ("for all methods", "at every density").
struct Family {
    /// The paper's section.
    section: &'static str,
    /// The paper's words, shown on every row.
    paper: &'static str,
    /// The results directory its cells are read from.
    source: &'static str,
    /// The family row's claim.
    claim: &'static str,
}

/// Per cell of a family the one-sided p-values of "above 0" and "below 0" of its paired
/// differences (2 or more each), before any adjustment.
fn one_sided_ps(diffs: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let p = |sign: f64| -> Vec<f64> {
        diffs
            .iter()
            .map(|d| {
                let d: Vec<f64> = d.iter().map(|x| sign * x).collect();
                p_above(&d).expect("2 or more seeds")
            })
            .collect()
    };
    (p(1.0), p(-1.0))
}

/// A family cell's verdict from its Holm-adjusted one-sided p-values.
fn holm_verdict(above: f64, below: f64) -> Verdict {
    if above <= FAMILY_ALPHA {
        Verdict::Confirmed
    } else if below <= FAMILY_ALPHA {
        Verdict::Contradicted
    } else {
        Verdict::Inconclusive
    }
}

/// Per cell of a family, an interval at the level its Holm verdict used: the lower end one-sided
/// at FAMILY_ALPHA / r, where r is the number of hypotheses left at the cell's step of the
/// "above" family (the step where Holm stopped, for every cell after it), the upper end likewise
/// from the "below" family. So a cell is confirmed exactly when its lower end is above 0 and
/// contradicted exactly when its upper end is below 0. `diffs` are the cells' paired
/// differences (2 or more each).
pub fn holm_step_intervals(diffs: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let m = diffs.len();
    // For one direction: per cell the hypotheses left at its (or the stopping) step.
    let (p_up, p_down) = one_sided_ps(diffs);
    let left_at_step = |p: &[f64]| -> Vec<usize> {
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|a, b| p[*a].total_cmp(&p[*b]));
        let stop = order
            .iter()
            .enumerate()
            .find(|(k, i)| p[**i] > FAMILY_ALPHA / (m - k) as f64)
            .map_or(m, |(k, _)| k);
        let mut left = vec![0; m];
        for (k, i) in order.iter().enumerate() {
            left[*i] = m - k.min(stop);
        }
        left
    };
    let (up, down) = (left_at_step(&p_up), left_at_step(&p_down));
    diffs
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let df = (d.len() - 1) as f64;
            let (mu, se) = (mean(d), std_err(d));
            let q = |r: usize| t_quantile(1.0 - FAMILY_ALPHA / r as f64, df);
            (mu - q(up[i]) * se, mu + q(down[i]) * se)
        })
        .collect()
}

/// A family claim judged as the paper states it: each cell is a paired ordering whose verdict
/// is Holm-adjusted within the family (one-sided at 0.05 each way: confirmed when "above"
/// survives, contradicted when "below" does), then one family row, confirmed when every cell
/// is and contradicted when one is. No cell is judged until every cell is measured.
fn family_claims(cells: &[FamilyCell], family: Family) -> Vec<Claim> {
    let mut out = Vec::new();
    let measured = cells.iter().all(|(_, p)| p.is_some());
    let diffs: Vec<Vec<f64>> = cells
        .iter()
        .map(|(_, p)| {
            p.as_ref()
                .map(|(a, b)| a.iter().zip(b).map(|(x, y)| x - y).collect())
                .unwrap_or_default()
        })
        .collect();
    // One-sided p-values per cell, raw (the table-wide line's) and Holm-adjusted (the verdict's).
    let (raw_above, raw_below) = if measured {
        one_sided_ps(&diffs)
    } else {
        (Vec::new(), Vec::new())
    };
    let (above, below) = (holm(&raw_above), holm(&raw_below));
    let steps = if measured {
        holm_step_intervals(&diffs)
    } else {
        Vec::new()
    };
    let (cell_seeds, row_seeds) = if measured {
        power::family_seeds(&diffs, 0.0, row_seed(family.claim))
    } else {
        (Vec::new(), None)
    };
    let m = cells.len();
    let mut verdicts = Vec::new();
    for (k, (claim, pair)) in cells.iter().enumerate() {
        let (value, verdict) = match pair {
            None => missing(&format!("{}: this cell on 2 matched seeds", family.source)),
            Some(_) if !measured => (
                "not judged until every cell of the family is measured".into(),
                Verdict::NotMeasured,
            ),
            Some((a, b)) => {
                let (lo, hi) = steps[k];
                let o = Ordering {
                    interval: (lo, hi),
                    ..ordering(a, b).expect("2 or more seeds")
                };
                let verdict = holm_verdict(above[k], below[k]);
                let o = Ordering { verdict, ..o };
                let needed = if verdict == Verdict::Inconclusive {
                    power::text(cell_seeds[k])
                } else {
                    String::new()
                };
                (
                    format!(
                        "{} (interval at its Holm step, one-sided {FAMILY_ALPHA} / hypotheses left, each end); Holm-adjusted one-sided p {:.3} above, {:.3} below (family of {m}){needed}",
                        ordering_text(&o),
                        above[k],
                        below[k]
                    ),
                    verdict,
                )
            }
        };
        verdicts.push(verdict);
        let p_value = if measured && pair.is_some() {
            decided_p(verdict, raw_above[k], raw_below[k])
        } else {
            None
        };
        out.push(Claim {
            section: family.section,
            claim: claim.clone(),
            paper: family.paper.into(),
            value,
            verdict,
            source: family.source.into(),
            p_value,
        });
    }
    let count = |v: Verdict| verdicts.iter().filter(|x| **x == v).count();
    let (value, verdict) = if !measured {
        missing(&format!(
            "{}: {} of the {m} cells",
            family.source,
            cells.iter().filter(|(_, p)| p.is_none()).count()
        ))
    } else {
        let verdict = if count(Verdict::Contradicted) > 0 {
            Verdict::Contradicted
        } else if count(Verdict::Confirmed) == m {
            Verdict::Confirmed
        } else {
            Verdict::Inconclusive
        };
        let needed = if verdict == Verdict::Inconclusive {
            power::text(row_seeds)
        } else {
            String::new()
        };
        (
            format!(
                "{} of {m} cells confirmed, {} contradicted, {} inconclusive (Holm within the family, one-sided {FAMILY_ALPHA} each way){needed}",
                count(Verdict::Confirmed),
                count(Verdict::Contradicted),
                count(Verdict::Inconclusive)
            ),
            verdict,
        )
    };
    let p_value = measured
        .then(|| {
            let (a, b) = family_p(&above, &below);
            decided_p(verdict, a, b)
        })
        .flatten();
    out.push(Claim {
        section: family.section,
        claim: family.claim.into(),
        paper: family.paper.into(),
        value,
        verdict,
        source: family.source.into(),
        p_value,
    });
    out
}

/// "Outperforms ... by up to 15%": the largest of the cells' relative changes (Masked IRL over
/// LC-RL), with an interval for the largest true change that selection does not bias: every
/// cell's Fieller interval at the simultaneous level 1 - 0.10 / cells (Bonferroni), so that all
/// cover together with at least 90%; the maximum then lies between the largest lower end and
/// the largest upper end. "%" read both ways: relative (judged) and in win-rate points.
fn up_to(cells: &[FamilyCell], paper: f64) -> Claim {
    let mut c = up_to_at(cells, paper, bonferroni(cells.len()));
    if c.verdict == Verdict::Imprecise {
        c.value.push_str(&up_to_seeds_needed(cells, paper));
    }
    c
}

/// The simultaneous level of `m` intervals that cover together with at least [`COVERAGE`].
fn bonferroni(m: usize) -> f64 {
    1.0 - (1.0 - COVERAGE) / m as f64
}

/// [`up_to`] with every cell's interval at `level` (the rule is Bonferroni's level; tests show
/// a lower one failing).
fn up_to_at(cells: &[FamilyCell], paper: f64, level: f64) -> Claim {
    let claim = "Largest win-rate advantage of Masked IRL over LC-RL among the Fig. 3 cells above"
        .to_string();
    let paper_text =
        "\"outperforms prior language-conditioned IRL methods by up to 15%\"".to_string();
    let m = cells.len();
    let measured: Vec<(&String, &Vec<f64>, &Vec<f64>)> = cells
        .iter()
        .filter_map(|(c, p)| p.as_ref().map(|(a, b)| (c, a, b)))
        .collect();
    let (value, verdict) = if measured.len() < m {
        missing(&format!(
            "{PROTOCOL}: {} of the {m} cells",
            m - measured.len()
        ))
    } else {
        let rel: Vec<(f64, Option<(f64, f64)>)> = measured
            .iter()
            .map(|(_, a, b)| fieller_ratio(a, b, level).expect("2 or more seeds"))
            .collect();
        let points: Vec<(f64, (f64, f64))> = measured
            .iter()
            .map(|(_, a, b)| {
                let d: Vec<f64> = a.iter().zip(b.iter()).map(|(x, y)| x - y).collect();
                t_interval(&d, level).expect("2 or more seeds")
            })
            .collect();
        let best = (0..m)
            .max_by(|i, j| rel[*i].0.total_cmp(&rel[*j].0))
            .expect("cells");
        let best_points = (0..m)
            .max_by(|i, j| points[*i].0.total_cmp(&points[*j].0))
            .expect("cells");
        let max_of = |f: &dyn Fn(usize) -> f64| (0..m).map(f).fold(f64::NEG_INFINITY, f64::max);
        let lo = max_of(&|i| rel[i].1.map_or(f64::NEG_INFINITY, |iv| iv.0));
        let hi = max_of(&|i| rel[i].1.map_or(f64::INFINITY, |iv| iv.1));
        let (p_lo, p_hi) = (max_of(&|i| points[i].1.0), max_of(&|i| points[i].1.1));
        let (lo, hi) = (lo - 1.0, hi - 1.0);
        let (v, side) = judge((lo, hi), paper, RELATIVE_PRECISION);
        (
            format!(
                "relative (judged): largest {} ({}; that cell's own simultaneous interval {}), interval for the largest true change [{}, {}]; \
                 in win-rate points: largest {:+.1} [{:+.1}, {:+.1}] ({}); \
                 {:.1}% simultaneous intervals over the {m} cells, {} seeds{side}",
                percent(rel[best].0 - 1.0),
                measured[best].0,
                rel[best]
                    .1
                    .map_or("unbounded".to_string(), |(a, b)| format!(
                        "[{}, {}]",
                        percent(a - 1.0),
                        percent(b - 1.0)
                    )),
                percent(lo),
                percent(hi),
                100.0 * points[best_points].0,
                100.0 * p_lo,
                100.0 * p_hi,
                measured[best_points].0,
                100.0 * level,
                measured[best].1.len(),
            ),
            v,
        )
    };
    Claim {
        section: "RQ1",
        claim,
        paper: paper_text,
        value,
        verdict,
        source: PROTOCOL.into(),
        p_value: None,
    }
}

/// A data factor interval's ends as numbers. Censored ends stay censored: "<= x" as a lower end
/// is 0 and "> x" as an upper end unbounded; "> x" as a lower end is x and "<= x" as an upper
/// end x (so "[> 10x, > 10x]" is [10, inf), never everything).
pub fn factor_bounds((lo, hi): (DataFactor, DataFactor)) -> (f64, f64) {
    let lo = match lo {
        DataFactor::AtMost(_) => 0.0,
        DataFactor::Reached(x) | DataFactor::MoreThan(x) => x,
    };
    let hi = match hi {
        DataFactor::MoreThan(_) => f64::INFINITY,
        DataFactor::Reached(x) | DataFactor::AtMost(x) => x,
    };
    (lo, hi)
}

/// The run files of a committed results directory; an unreadable one is an error naming it (a
/// committed directory has none).
fn committed_runs(dir: &Path) -> Result<Vec<RunResult>> {
    let (runs, bad) = load_results(dir)?;
    if let Some((p, why)) = bad.first() {
        bail!("{}: {why}", p.display());
    }
    Ok(runs)
}

/// Seeds a data factor's verdict needs.
const MIN_FACTOR_SEEDS: usize = 3;

/// The two data-factor claims, read from the runs of `dir` (`source` under the results root),
/// labelled with the pretraining epochs those runs trained for.
fn rq1_factors(dir: &Path, source: &str, out: &mut Vec<Claim>) -> Result<()> {
    let runs = if dir.join("runs").is_dir() {
        committed_runs(dir)?
    } else {
        Vec::new()
    };
    let e = efficiency::sample_efficiency(&efficiency::curves(&runs));
    let mut epochs: Vec<usize> = runs
        .iter()
        .map(|r| r.spec.training.settings.epochs)
        .collect();
    epochs.sort_unstable();
    epochs.dedup();
    let epochs = match epochs.as_slice() {
        [] => String::new(),
        [e] => format!(", {e} pretraining epochs"),
        many => format!(
            ", {} pretraining epochs",
            many.iter()
                .map(|e| e.to_string())
                .collect::<Vec<_>>()
                .join(" to ")
        ),
    };
    for (baseline, paper_value, paper) in [
        (
            "lcrl",
            4.7,
            "\"up to 4.7 times more [demonstrations] for LC-RL\" (4.7x)",
        ),
        (
            "explicit-oracle",
            4.0 / 3.0,
            "\"up to 33% more for Explicit Mask\" (1.33x)",
        ),
    ] {
        let row = e.factors.iter().find(|f| {
            f.phase == "pretrain"
                && f.target == paper_name("masked-oracle")
                && f.baseline == paper_name(baseline)
        });
        let (value, verdict) = match row {
            None => missing(&format!(
                "{source}: Masked IRL (Oracle) at {} demonstrations and {} at 3 or more counts",
                efficiency::TARGET_DEMOS,
                paper_name(baseline)
            )),
            // An interval over fewer seeds is no answer (a sweep still running commits its
            // runs as they finish).
            Some(f) if f.seeds < MIN_FACTOR_SEEDS => (
                format!(
                    "{} from {} seed(s) so far; a verdict needs {MIN_FACTOR_SEEDS}",
                    f.factor, f.seeds
                ),
                Verdict::NotMeasured,
            ),
            Some(f) => {
                let (lo, hi) = f.interval;
                let (v, side) = judge(factor_bounds(f.interval), paper_value, FACTOR_PRECISION);
                (
                    format!(
                        "{} [{}, {}], {} seeds{side}{}",
                        f.factor,
                        lo,
                        hi,
                        f.seeds,
                        if v == Verdict::Imprecise {
                            factor_seeds_needed(&runs, baseline, paper_value)
                        } else {
                            String::new()
                        }
                    ),
                    v,
                )
            }
        };
        out.push(Claim {
            section: "RQ1",
            claim: format!(
                "Data factor of {} against Masked IRL (Oracle) at 5 demonstrations, train{epochs}",
                paper_name(baseline)
            ),
            paper: paper.into(),
            value,
            verdict,
            source: source.into(),
            p_value: None,
        });
    }
    Ok(())
}

/// Explicit Mask (LLM) against Masked IRL (LLM) from 1 to 50 demonstrations (the grid).
fn rq1_llm_gap(t: Option<&LongTable>, out: &mut Vec<Claim>) {
    for phase in FIG3_PHASES {
        let (value, verdict, p_value) = match t {
            None => {
                let (v, verdict) = missing(GRID);
                (v, verdict, None)
            }
            Some(t) => {
                // Per seed: (Masked IRL (LLM) - Explicit Mask (LLM)) at 50 minus at 1.
                let gap = |demos| {
                    t.difference(
                        Cell::new("masked-llm", demos, phase),
                        Cell::new("explicit-llm", demos, phase),
                        Metric::WinRate,
                    )
                };
                let (g50, g1) = paired(&gap(50), &gap(1));
                ordering_value(
                    &g50,
                    &g1,
                    "masked-llm and explicit-llm at 1 and 50 demonstrations on 2 matched seeds",
                )
            }
        };
        out.push(Claim {
            section: "RQ1",
            claim: format!(
                "Explicit Mask (LLM) falls further behind Masked IRL (LLM) from 1 to 50 demonstrations ({}): the gap at 50 minus the gap at 1",
                phase_description(phase)
            ),
            paper: "\"Explicit masking with LLM masks performs poorly, especially as the number of demonstrations increases\"".into(),
            value,
            verdict,
            source: GRID.into(),
            p_value,
        });
    }
}

/// RQ2 as the paper states it: "using disambiguated language improves performance for all
/// methods", one family of the three methods' paired DI-minus-AI cells ([`family_claims`]),
/// then the 21.4% of Masked IRL (LLM) with DI over LC-RL with AI.
fn rq2(t: Option<&LongTable>, out: &mut Vec<Claim>) {
    let test = "finetuned";
    let cell = |method, instructions| Cell {
        instructions,
        ..Cell::new(method, RQ1_DEMOS, test)
    };
    let cells: Vec<FamilyCell> = ["lcrl", "explicit-llm", "masked-llm"]
        .into_iter()
        .map(|method| {
            let claim = format!(
                "{}: disambiguated above ambiguous instructions, test after fine-tuning",
                paper_name(method)
            );
            let pair = t.and_then(|t| {
                let (a, b) = t.paired(
                    cell(method, "disambiguated"),
                    cell(method, "ambiguous"),
                    Metric::WinRate,
                );
                (a.len() >= 2).then_some((a, b))
            });
            (claim, pair)
        })
        .collect();
    out.extend(family_claims(
        &cells,
        Family {
            section: "RQ2",
            paper: "\"On test preferences, using disambiguated language improves performance for all methods\"",
            source: RQ2,
            claim: "The family: disambiguated above ambiguous instructions for every method above",
        },
    ));
    let (value, verdict) = match t {
        None => missing(RQ2),
        Some(t) => {
            let (a, b) = t.paired(
                cell("masked-llm", "disambiguated"),
                cell("lcrl", "ambiguous"),
                Metric::WinRate,
            );
            match relative_change(&a, &b) {
                Some(change) => with_seeds_needed(
                    relative_value(
                        change,
                        a.len(),
                        0.214,
                        &format!(" (absolute {})", signed(mean(&a) - mean(&b))),
                    ),
                    &a,
                    &b,
                    0.214,
                ),
                None => missing("masked-llm DI and lcrl AI on 2 matched seeds"),
            }
        }
    };
    out.push(Claim {
        section: "RQ2",
        claim: "Masked IRL (LLM) with disambiguated instructions against LC-RL with ambiguous ones: relative win rate, test after fine-tuning".into(),
        paper: "\"21.4% higher average win rate than LC-RL trained with ambiguous instructions\"".into(),
        value,
        verdict,
        source: RQ2.into(),
        p_value: None,
    });
}

/// The rounds the paper's Table I averages ("standard errors across five runs").
const TABLE1_ROUNDS: usize = 5;

/// The 90% band of one round about the mean of [`TABLE1_ROUNDS`] rounds whose reported ± is `pm`:
/// a prediction interval, t(0.95, n - 1) s sqrt(1 + 1/n) with s the rounds' SD. Reading ± as
/// the SE (the paper's words), s = pm sqrt(n), so the band is t pm sqrt(n + 1); reading it as
/// the SD, t pm sqrt(1 + 1/n). Returns (SE reading, SD reading).
pub fn table1_bands(pm: f64) -> (f64, f64) {
    let n = TABLE1_ROUNDS as f64;
    let t = t_quantile(0.95, n - 1.0);
    (t * pm * (n + 1.0).sqrt(), t * pm * (1.0 + 1.0 / n).sqrt())
}

/// One recorded round's value against the paper's mean of [`TABLE1_ROUNDS`] rounds with ± `pm`,
/// under both readings of ± ([`table1_bands`]): *confirmed* inside both bands, *consistent but
/// imprecise* inside the SE reading's band only (the verdict depends on the reading, and says
/// so), otherwise *larger* or *smaller than the paper*.
pub fn table1_verdict(ours: f64, paper: f64, pm: f64) -> (Verdict, &'static str) {
    let (band_se, band_sd) = table1_bands(pm);
    let off = (ours - paper).abs();
    if off <= band_sd {
        (Verdict::Confirmed, "")
    } else if off <= band_se {
        (
            Verdict::Imprecise,
            "; inside the band reading ± as the SE, outside reading it as the SD: the verdict depends on the reading",
        )
    } else if ours > paper {
        (Verdict::Larger, "; outside both bands")
    } else {
        (Verdict::Smaller, "; outside both bands")
    }
}

fn table1(rows: Option<&serde_json::Value>, out: &mut Vec<Claim>) {
    for (instructions, source, f1, se) in [
        ("clear", "recorded GPT-4o (release)", 0.882, 0.010),
        (
            "disambiguated",
            "recorded GPT-5 + GPT-4o (release)",
            0.783,
            0.009,
        ),
        ("ambiguous", "recorded GPT-4o (release)", 0.670, 0.005),
    ] {
        let want = format!("{instructions}, RQ2 preferences");
        let found = rows.and_then(|v| {
            v["masks"].as_array()?.iter().find(|r| {
                r["source"].as_str() == Some(source) && r["instructions"].as_str() == Some(&want)
            })
        });
        let (value, verdict) = match found.and_then(|r| {
            Some((
                r["f1"].as_f64()?,
                r["precision"].as_f64()?,
                r["recall"].as_f64()?,
                r["masks"].as_u64()?,
            ))
        }) {
            None => missing(&format!("table1 row {source:?}, {want:?}")),
            Some((ours, precision, recall, masks)) => {
                // The same source's masks of every preference, where the table has them (the
                // paper's set is RQ2's preferences; clear instructions exist for all 242).
                let all = rows.and_then(|v| {
                    v["masks"].as_array()?.iter().find_map(|r| {
                        (r["source"].as_str() == Some(source)
                            && r["instructions"].as_str()
                                == Some(&format!("{instructions}, all 242 preferences")))
                        .then(|| r["f1"].as_f64())
                        .flatten()
                    })
                });
                let all = all.map_or(String::new(), |a| format!("; all 242 preferences {a:.3}"));
                let (band_se, band_sd) = table1_bands(se);
                let (verdict, why) = table1_verdict(ours, f1, se);
                (
                    format!(
                        "{ours:.3} (precision {precision:.3}, recall {recall:.3}; {masks} masks, one recorded round; {} from the paper's; \
                         one round's 90% band ±{band_se:.3} reading ± as the SE of {TABLE1_ROUNDS} rounds, ±{band_sd:.3} reading it as their SD{all}){why}",
                        signed(ours - f1)
                    ),
                    verdict,
                )
            }
        };
        out.push(Claim {
            section: "Table I",
            claim: format!(
                "F1 of the LLM's state masks from {instructions} instructions ({source})"
            ),
            paper: format!("{f1:.3} ± {se:.3} ({instructions} row, RQ2's preferences)"),
            value,
            verdict,
            source: "table1".into(),
            p_value: None,
        });
    }
}

/// RQ3's "higher average win rates and lower reward variance than all baselines": per Masked
/// IRL method and metric one row, a family of its three baselines (Holm within the row, as
/// [`statements::family_row`] judges), then the paper's sentence as one family of all twelve.
fn rq3(t: Option<&LongTable>, out: &mut Vec<Claim>) -> Claim {
    let phase = "zero_shot";
    let baselines = ["lcrl", "explicit-oracle", "explicit-llm"];
    let paper = "\"Masked IRL achieves higher average win rates and lower reward variance than all baselines\"";
    let mut sentence: Vec<FamilyCell> = Vec::new();
    for masked in ["masked-oracle", "masked-llm"] {
        for (metric, what, higher) in [
            (Metric::WinRate, "highest win rate", true),
            (Metric::RewardVariance, "lowest reward variance", false),
        ] {
            // Per baseline the pair whose difference is the claimed direction: (it, baseline)
            // for the win rate, (baseline, it) for the variance.
            let cells: Vec<FamilyCell> = baselines
                .iter()
                .map(|b| {
                    let pair = t.and_then(|t| {
                        let mine = t.per_seed(Cell::new(masked, RQ3_DEMOS, phase), metric);
                        let theirs = t.per_seed(Cell::new(b, RQ3_DEMOS, phase), metric);
                        let (a, c) = if higher {
                            paired(&mine, &theirs)
                        } else {
                            paired(&theirs, &mine)
                        };
                        (a.len() >= 2).then_some((a, c))
                    });
                    (format!("vs {}", paper_name(b)), pair)
                })
                .collect();
            sentence.extend(cells.iter().map(|(label, pair)| {
                (
                    format!(
                        "{} {label} ({})",
                        paper_name(masked),
                        if higher { "win rate" } else { "variance" }
                    ),
                    pair.clone(),
                )
            }));
            let claim = format!(
                "{} has the {what} of all methods, real robot, zero-shot on the test preferences{}",
                paper_name(masked),
                if higher { "" } else { " (baseline minus it)" }
            );
            let row = statements::family_row(
                &cells,
                statements::FamilyRow {
                    section: "RQ3",
                    claim,
                    paper: format!("{paper} ({what})"),
                    source: "rq3",
                    margin: 0.0,
                    number: if higher { signed } else { scientific },
                },
            );
            out.push(row);
        }
    }
    let family = statements::family_row(
        &sentence,
        statements::FamilyRow {
            section: "RQ3",
            claim: "The family: both Masked IRL methods above every baseline on win rate and below on reward variance (the four rows above as one family of 12)".into(),
            paper: paper.into(),
            source: "rq3",
            margin: 0.0,
            number: scientific,
        },
    );
    for (masked, paper_value) in [("masked-oracle", -0.594), ("masked-llm", -0.448)] {
        let (value, verdict) = match t {
            None => missing("rq3"),
            Some(t) => {
                let (a, b) = t.paired(
                    Cell::new(masked, RQ3_DEMOS, phase),
                    Cell::new("lcrl", RQ3_DEMOS, phase),
                    Metric::Regret,
                );
                match relative_change(&a, &b) {
                    Some(change) => with_seeds_needed(
                        relative_value(change, a.len(), paper_value, ""),
                        &a,
                        &b,
                        paper_value,
                    ),
                    None => missing(&format!("{masked} and lcrl on 2 matched seeds")),
                }
            }
        };
        out.push(Claim {
            section: "RQ3",
            claim: format!(
                "Regret of {} relative to LC-RL, real robot, zero-shot on the test preferences",
                paper_name(masked)
            ),
            paper: format!(
                "{:.1}% (\"59.4% and 44.8% lower average reward regret\")",
                100.0 * paper_value
            ),
            value,
            verdict,
            source: "rq3".into(),
            p_value: None,
        });
    }
    family
}

/// A measurement beyond the paper's claims, read from the committed results.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    /// What is measured.
    pub finding: String,
    /// The value with its uncertainty (or what is missing).
    pub value: String,
    /// The results directories.
    pub source: String,
}

/// The demonstration counts the corrected-mask runs are compared at.
const CUP_DEMOS: [u64; 4] = [1, 5, 10, 50];

/// How much restoring the cup's R20 in the GPT-4o masks (`results/rq1-cup`) moves the two LLM-mask
/// methods against their uncorrected runs and their oracle-mask counterparts
/// (`results/rq1-demos`), per demonstration count and phase, paired over seeds.
pub fn findings(root: &Path) -> Result<Vec<Finding>> {
    let cup = LongTable::read(&root.join("rq1-cup"))?;
    let grid = LongTable::read(&root.join("rq1-demos"))?;
    let mut out = Vec::new();
    for (llm, oracle) in [
        ("masked-llm", "masked-oracle"),
        ("explicit-llm", "explicit-oracle"),
    ] {
        for demos in CUP_DEMOS {
            for phase in FIG3_PHASES {
                let finding = format!(
                    "{} with R20 restored, {demos} demonstration{}, {}: gain over the uncorrected masks; share of the gap to {} closed",
                    paper_name(llm),
                    if demos == 1 { "" } else { "s" },
                    phase_description(phase),
                    paper_name(oracle)
                );
                let value = match (&cup, &grid) {
                    (Some(cup), Some(grid)) => {
                        let fixed = cup.per_seed(
                            Cell {
                                corrected: true,
                                ..Cell::new(llm, demos, phase)
                            },
                            Metric::WinRate,
                        );
                        let plain = grid.per_seed(Cell::new(llm, demos, phase), Metric::WinRate);
                        let best = grid.per_seed(Cell::new(oracle, demos, phase), Metric::WinRate);
                        let seeds: Vec<u64> = fixed
                            .keys()
                            .filter(|s| plain.contains_key(s) && best.contains_key(s))
                            .copied()
                            .collect();
                        let pick = |m: &BTreeMap<u64, f64>| -> Vec<f64> {
                            seeds.iter().map(|s| m[s]).collect()
                        };
                        let (f, p, o) = (pick(&fixed), pick(&plain), pick(&best));
                        match ordering(&f, &p) {
                            None => format!(
                                "not committed: corrected, uncorrected and oracle runs on 2 matched seeds ({} now)",
                                seeds.len()
                            ),
                            Some(gain) if mean(&o) - mean(&p) < 0.01 => format!(
                                "gain {} ({}); no gap to close (oracle {:.3}, uncorrected {:.3})",
                                ordering_text(&gain),
                                gain.verdict.name(),
                                mean(&o),
                                mean(&p)
                            ),
                            Some(gain) => {
                                // The share closed, (corrected - uncorrected) / (oracle -
                                // uncorrected): a ratio of paired means, Fieller's interval.
                                let gained: Vec<f64> =
                                    f.iter().zip(&p).map(|(x, y)| x - y).collect();
                                let gap: Vec<f64> = o.iter().zip(&p).map(|(x, y)| x - y).collect();
                                let (share, iv) = fieller_ratio(&gained, &gap, COVERAGE)
                                    .expect("2 or more seeds");
                                let interval = match iv {
                                    Some((lo, hi)) => {
                                        format!("[{}, {}]", percent_plain(lo), percent_plain(hi))
                                    }
                                    None => "(interval unbounded)".into(),
                                };
                                format!(
                                    "gain {} ({}); gap closed {} {interval} (uncorrected {:.3}, corrected {:.3}, oracle {:.3})",
                                    ordering_text(&gain),
                                    gain.verdict.name(),
                                    percent_plain(share),
                                    mean(&p),
                                    mean(&f),
                                    mean(&o)
                                )
                            }
                        }
                    }
                    (None, _) => "not committed: rq1-cup".into(),
                    (_, None) => "not committed: rq1-demos".into(),
                };
                out.push(Finding {
                    finding,
                    value,
                    source: "rq1-cup, rq1-demos".into(),
                });
            }
        }
    }
    Ok(out)
}

fn percent_plain(x: f64) -> String {
    format!("{:.0}%", 100.0 * x)
}

/// `results/CLAIMS.md`: the rules and one table of every claim, then the findings beyond them.
pub fn markdown(
    claims: &[Claim],
    findings: &[Finding],
    provenance: &BTreeMap<String, String>,
    cup_misses: Option<(u64, u64)>,
) -> String {
    let mut md = String::from("# The paper's claims, checked\n\n");
    md.push_str(&format!(
        "Written by `mirl claims` from the committed results (`results/`); a test regenerates it and fails when it differs. \
         Values are over seeds, paired where the seeds match (every run of a comparison shares its seeds).\n\n\
         Rules, in four levels (each level's count is in the last line):\n\
         - **Orderings** (\"A above B\"): per seed, the difference of the mean win rates (or the metric named), seeds matched; its 90% two-sided t interval (shown). \
         *confirmed*: the interval lies above 0; *contradicted*: below 0; otherwise *inconclusive*, with the largest difference either way the interval rules out.\n\
         - **Numbers** (relative changes, data factors): relative changes (mean(A) / mean(B) - 1) with Fieller's 90% interval of the ratio of paired means \
         (unbounded, and no verdict, when mean(B) is not separated from 0); data factors from the measured counts alone, assuming only a rising curve: the crossing lies beyond the largest count where a one-sided paired t test at 5% shows the baseline below the target \
         and before the smallest count where one shows it above (no interpolation; ends censored at the smallest or largest count; the estimate always inside), from 3 seeds. \
         Relative changes cover 90% at 3 and 5 seeds on normal data; the factor interval at least 88% on linear, power-law and exponential learning curves over both grids at 3 and 5 seeds (simulated in the tests). \
         *confirmed*: the interval contains the paper's value and meets the precision target (relative change: half-width at most 5 points; data factor: upper / lower at most 2); \
         *consistent but imprecise*: contains it and misses the target. An interval that excludes it is *larger than the paper* (farther from no effect: 0 for a relative change, 1 for a factor) \
         or *smaller than the paper* (nearer to it, saying whether its direction is still shown), and *contradicted* only when the effect is reversed (the interval lies beyond no effect, away from the paper's value).\n\
         - **Table I F1**: the release's recorded masks are one round, compared with one round's 90% spread about the paper's mean of 5 rounds under both readings of its ±: \
         t(0.95, 4) × SE × sqrt(6) reading it as standard errors (its words), t(0.95, 4) × SD × sqrt(1.2) reading it as the rounds' SD. *confirmed* inside both; \
         *consistent but imprecise* inside the first only (the verdict depends on the reading, and the row says so); *larger* or *smaller than the paper* outside both.\n\
         - **Families** (a claim the paper states of several cells: Fig. 3's 12, RQ2's 3 methods, RQ3's 3 baselines per row and its sentence's 12 in the last row): each cell's ordering with its verdict Holm-adjusted \
         within the family (one-sided paired t tests at 0.05, \"above\" and \"below\" each adjusted): *confirmed* when \"above\" survives, *contradicted* \
         when \"below\" does; the family row is confirmed when every cell is, contradicted when one is, otherwise inconclusive. \
         A cell's interval (and its \"rules out\" bound) is at the level its Holm step used: each end one-sided at 0.05 / the hypotheses left at the cell's step \
         (or at the step where Holm stopped), so it lies above 0 exactly when the cell is confirmed and below 0 exactly when contradicted.\n\
         - **Families in one row** (the results section's statements without digits, rows after the numbered claims): the same Holm rule within the row, \
         each cell's mean difference and adjusted p above / below shown in the row. *Non-inferiority* (\"matches or outperforms\"): the cell's difference plus the \
         margin of {NON_INFERIORITY_MARGIN} win rate (fixed before the 10-seed runs) is tested instead: *confirmed* when it is above -{NON_INFERIORITY_MARGIN}, \
         *contradicted* when below. Area under the demonstration curve: per seed the trapezoid area of the win rate against ln(demonstrations), \
         divided by the range (a mean win rate), on the counts both methods ran at.\n\
         - **Table I beyond F1**: precision and recall by the F1 band rule; the relative F1 of disambiguated over ambiguous with the two F1 bands combined on the log scale; \
         instruction accuracy with its 90% Wilson interval over the round's queries; candidates per query with the 90% t interval over the answered queries; \
         these three judged as numbers (precision target: half-width 5 points).\n\
         - **\"Up to\"**: the largest cell, with an interval for the largest true value from every cell's Fieller interval at the simultaneous level \
         1 - 0.10 / cells (Bonferroni); judged as a number.\n\
         - **Seeds needed**: an inconclusive ordering, cell or family, or an imprecise relative change, names the seeds at which its observed effect and spread give an 80% chance \
         of a decisive verdict under its own rule (simulated: normal seeds with each cell's observed mean and SD, cells independent, Holm within its family; 1,000 experiments per count, \
         2 to 40 seeds); a data factor and the \"up to\" row likewise, through their own procedures; Table I's rows are one recorded round.\n\
         - Results not committed, or too few matched seeds: *not measured at this scale*, naming what is missing.\n\n",
    ));
    md.push_str("| # | section | claim | paper | this harness | verdict | from |\n|---|---|---|---|---|---|---|\n");
    for (i, c) in claims.iter().enumerate() {
        let from = match provenance.get(&c.source) {
            Some(p) => format!("`results/{}` ({p})", c.source),
            None => format!("`results/{}`", c.source),
        };
        // The release's GPT-4o masks leave out the cup's R20: every LLM-mask row is limited by
        // them (the findings below restore it).
        let limited = if c.claim.contains("(LLM)") {
            "; LLM masks: the release's GPT-4o masks, which leave out the cup's R20 (see \"Beyond \
             the paper\" below)"
        } else {
            ""
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | **{}** | {from}{limited} |",
            i + 1,
            c.section,
            c.claim,
            c.paper.replace('|', "\\|"),
            c.value,
            c.verdict.name(),
        );
    }
    let _ = writeln!(md, "\n{}\n\n{}", summary_line(claims), fdr_line(claims));
    if !findings.is_empty() {
        let missed = match cup_misses {
            Some((absent, weighted)) => {
                format!("in {absent} of the {weighted} preferences that weight it")
            }
            None => "(how often: `results/table1` is not committed)".into(),
        };
        let _ = write!(
            md,
            "\n## Beyond the paper: the GPT-4o masks with the cup's R20 restored\n\n\
             The release's GPT-4o masks leave out R20, the one state dimension the cup feature reads, {missed} \
             (`results/table1`). `results/rq1-cup` restores it (`[[training.llm_mask_corrections]]`) and pairs by seed with `results/rq1-demos`. \
             Gain: corrected minus uncorrected win rate, mean over seeds with its 90% paired t interval (and the ordering's verdict by the rule above). \
             Gap closed: (corrected - uncorrected) / (oracle - uncorrected) of the seed means, with Fieller's 90% interval.\n\n\
             | # | finding | this harness | from |\n|---|---|---|---|\n",
        );
        for (i, f) in findings.iter().enumerate() {
            let _ = writeln!(
                md,
                "| {} | {} | {} | `results/{}` |",
                i + 1,
                f.finding,
                f.value,
                f.source.replace(", ", "`, `results/")
            );
        }
    }
    md
}

/// From Table I's mask errors (`table1.json`): in how many of the preferences that weight the
/// cup feature the release's clear-instruction GPT-4o masks leave out its dimension, of how
/// many; `None` without the file.
pub fn cup_misses(path: &Path) -> Result<Option<(u64, u64)>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let row = v["mask_errors"]
        .as_array()
        .and_then(|rows| {
            rows.iter().find(|r| {
                r["source"].as_str() == Some("recorded GPT-4o (release)")
                    && r["instructions"].as_str() == Some("clear, all 242 preferences")
            })
        })
        .and_then(|r| {
            r["errors"]["features"]
                .as_array()?
                .iter()
                .find(|f| f["feature"].as_str() == Some("coffee"))
        });
    let Some(f) = row else {
        bail!(
            "{}: no mask_errors row for the release's clear GPT-4o masks' coffee feature",
            path.display()
        );
    };
    match (f["absent"].as_u64(), f["weighted"].as_u64()) {
        (Some(a), Some(w)) => Ok(Some((a, w))),
        _ => bail!(
            "{}: the coffee row has no absent / weighted counts",
            path.display()
        ),
    }
}

/// What made a results directory's numbers, from its run files: the learner versions (crate
/// version and commit), the pretraining (and fine-tuning) epochs and the seeds. A directory
/// without run files says so; one that is not a sweep's (Table I) has no learner.
pub fn directory_provenance(dir: &Path) -> Result<String> {
    if !dir.join("runs").is_dir() {
        return Ok(if dir.join("table1.json").is_file() {
            "recorded LLM replies; no learner".into()
        } else if dir.is_dir() {
            "no run files committed: learner version not recorded".into()
        } else {
            "not committed".into()
        });
    }
    let runs = committed_runs(dir)?;
    let mut versions: Vec<String> = runs.iter().map(|r| r.learner_version()).collect();
    versions.sort();
    versions.dedup();
    let mut epochs: Vec<String> = runs
        .iter()
        .map(|r| {
            let s = r.spec.training.settings;
            if s.finetune_epochs > 0 {
                format!("{} + {}", s.epochs, s.finetune_epochs)
            } else {
                s.epochs.to_string()
            }
        })
        .collect();
    epochs.sort();
    epochs.dedup();
    let mut seeds: Vec<u64> = runs.iter().map(|r| r.spec.seed()).collect();
    seeds.sort_unstable();
    seeds.dedup();
    Ok(format!(
        "learner {}; {} epochs; {} seeds",
        versions.join(", "),
        epochs.join(" or "),
        seeds.len()
    ))
}

/// "N claims: a confirmed, b consistent but imprecise, ...": each level's count.
pub fn summary_line(claims: &[Claim]) -> String {
    let counts: Vec<String> = Verdict::ALL
        .iter()
        .map(|v| {
            let n = claims.iter().filter(|c| c.verdict == *v).count();
            format!("{n} {}", v.name())
        })
        .collect();
    format!("{} claims: {}.", claims.len(), counts.join(", "))
}

/// The false discovery rate of the table-wide line.
pub const TABLE_FDR: f64 = 0.10;

/// The rows that survive Benjamini-Hochberg at `q` over every row with a p-value: the largest
/// k with p_(k) <= k q / m sets the threshold, and every row at or below it survives.
pub fn benjamini_hochberg(claims: &[Claim], q: f64) -> Vec<bool> {
    let mut p: Vec<f64> = claims.iter().filter_map(|c| c.p_value).collect();
    p.sort_by(f64::total_cmp);
    let m = p.len() as f64;
    let threshold = p
        .iter()
        .enumerate()
        .filter(|(k, pk)| **pk <= (*k + 1) as f64 * q / m)
        .map(|(_, pk)| *pk)
        .fold(f64::NEG_INFINITY, f64::max);
    claims
        .iter()
        .map(|c| c.p_value.is_some_and(|p| p <= threshold))
        .collect()
}

/// The table-wide line: how many confirmed and contradicted ordering-type rows survive
/// Benjamini-Hochberg at [`TABLE_FDR`].
pub fn fdr_line(claims: &[Claim]) -> String {
    let survives = benjamini_hochberg(claims, TABLE_FDR);
    let tested = claims.iter().filter(|c| c.p_value.is_some()).count();
    let count = |v: Verdict| {
        let rows = claims
            .iter()
            .filter(|c| c.p_value.is_some() && c.verdict == v);
        let kept = claims
            .iter()
            .zip(&survives)
            .filter(|(c, s)| **s && c.verdict == v)
            .count();
        (kept, rows.count())
    };
    let (c, ct) = count(Verdict::Confirmed);
    let (x, xt) = count(Verdict::Contradicted);
    format!(
        "Across the table: Benjamini-Hochberg at {:.0}% over the {tested} ordering-type rows (orderings, family cells and families; each row's two-sided p in the direction it decides, unadjusted for a cell or a single ordering, the family's Holm-adjusted one for a family row): \
         {c} of {ct} confirmed and {x} of {xt} contradicted rows survive. Numbers and Table I rows are estimates against the paper's values, not tests of an effect, and are not in it.",
        100.0 * TABLE_FDR
    )
}

/// `mirl claims`: checks every claim against `root` and writes the table to `out` (through a
/// temporary file); returns the Markdown.
pub fn write_claims(root: &Path, out: &Path) -> Result<String> {
    if !root.is_dir() {
        bail!("{} is not a results directory", root.display());
    }
    let claims = claims(root)?;
    let mut provenance = BTreeMap::new();
    for c in &claims {
        if !provenance.contains_key(&c.source) {
            provenance.insert(
                c.source.clone(),
                directory_provenance(&root.join(&c.source))?,
            );
        }
    }
    let md = markdown(
        &claims,
        &findings(root)?,
        &provenance,
        cup_misses(&root.join("table1/table1.json"))?,
    );
    mirl_learn::write_atomically(out, md.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(md)
}

/// The default output of `mirl claims`: `ROOT/CLAIMS.md`.
pub fn default_out(root: &Path) -> PathBuf {
    root.join("CLAIMS.md")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orderings_are_confirmed_contradicted_or_inconclusive_by_the_t_interval() {
        let o = ordering(&[0.8, 0.81, 0.79], &[0.7, 0.72, 0.69]).unwrap();
        assert_eq!(o.verdict, Verdict::Confirmed);
        assert!((o.diff - 0.0966667).abs() < 1e-6);
        // t(0.95, 2) = 2.92: a 3-seed difference of mean 0.01 and sd 0.01 is not resolved.
        let o = ordering(&[0.71, 0.72, 0.70], &[0.70, 0.70, 0.70]).unwrap();
        assert_eq!(o.verdict, Verdict::Inconclusive);
        assert!(o.interval.0 < 0.0 && o.interval.1 > 0.0);
        // Differences 0.01, 0.02, 0: mean 0.01, SE 0.00577, half-width 2.919986 * 0.00577 =
        // 0.01686: [-0.0069, +0.0269], so a gap beyond 0.027 either way is ruled out.
        assert!((o.interval.1 - 0.026858).abs() < 1e-5, "{:?}", o.interval);
        assert!(
            ordering_text(&o).ends_with("3 seeds; rules out a difference beyond ±0.027"),
            "{}",
            ordering_text(&o)
        );
        let o = ordering(&[0.6, 0.61, 0.6], &[0.7, 0.7, 0.72]).unwrap();
        assert_eq!(o.verdict, Verdict::Contradicted);
        assert!(ordering(&[0.6], &[0.5]).is_none());
    }

    #[test]
    fn relative_changes_carry_fiellers_interval() {
        let (r, iv) = relative_change(&[0.6, 0.66, 0.63], &[0.5, 0.55, 0.52]).unwrap();
        let (lo, hi) = iv.unwrap();
        assert!((r - (1.89 / 1.57 - 1.0)).abs() < 1e-12);
        // Hand-computed: a - rho b has mean 0.63 - 0.52333 rho and variance 0.0009 - 0.0015 rho
        // + 0.000633 rho^2 over 3 seeds; with t(0.95, 2)^2 / 3 = 2.84211 the quadratic
        // 0.272078 rho^2 - 0.655137 rho + 0.394342 <= 0 has roots 1.192715 and 1.215188.
        assert!(
            (lo - 0.192715).abs() < 1e-5 && (hi - 0.215188).abs() < 1e-5,
            "{lo} {hi}"
        );
        // Half-width 0.011 <= 0.05: precise.
        assert_eq!(
            judge((lo, hi), 0.2, RELATIVE_PRECISION).0,
            Verdict::Confirmed
        );
        assert_eq!(
            judge((lo, hi), 0.3, RELATIVE_PRECISION),
            (
                Verdict::Smaller,
                "; nearer to no effect than the paper's value, its direction shown"
            )
        );
        assert_eq!(
            judge((lo, hi), 0.1, RELATIVE_PRECISION),
            (
                Verdict::Larger,
                "; farther from no effect than the paper's value"
            )
        );
        assert_eq!(
            judge((-0.3, -0.1), 0.2, RELATIVE_PRECISION),
            (
                Verdict::Contradicted,
                "; the effect is reversed (the interval lies beyond no effect)"
            )
        );
        // The same value, an interval of half-width 0.10: consistent but imprecise.
        assert_eq!(
            judge((0.1, 0.3), 0.2, RELATIVE_PRECISION).0,
            Verdict::Imprecise
        );
        // Exactly at the target is precise; a hair wider is not.
        assert!(RELATIVE_PRECISION.met((0.1, 0.2)));
        assert!(!RELATIVE_PRECISION.met((0.1, 0.2001)));
    }

    #[test]
    fn data_factor_verdicts_keep_censored_ends_censored() {
        // [1.2x, 2.4x] contains 1.33x and spans a ratio of exactly 2: confirmed.
        assert_eq!(
            judge((1.2, 2.4), 4.0 / 3.0, FACTOR_PRECISION).0,
            Verdict::Confirmed
        );
        // Claim 15's shape at 300 epochs: [<= 0.2x, 6.92x] (lower end censored to 0) contains
        // 1.33x but rules out nothing below it: imprecise, not confirmed.
        assert_eq!(
            judge((0.0, 6.92), 4.0 / 3.0, FACTOR_PRECISION).0,
            Verdict::Imprecise
        );
        // "[> 10x, > 10x]" is [10, inf): 4.7x lies below it.
        assert_eq!(
            judge((10.0, f64::INFINITY), 4.7, FACTOR_PRECISION),
            (
                Verdict::Larger,
                "; farther from no effect than the paper's value"
            )
        );
        // "[3x, > 10x]" contains 4.7x, unbounded above: imprecise.
        assert_eq!(
            judge((3.0, f64::INFINITY), 4.7, FACTOR_PRECISION).0,
            Verdict::Imprecise
        );
    }

    /// The hand-computed cases of the number rules: (interval, paper value, precision, verdict).
    fn number_cases() -> Vec<((f64, f64), f64, Precision, Verdict)> {
        let f = |lo, hi| factor_bounds((lo, hi));
        vec![
            (
                (0.1927, 0.2152),
                0.2,
                RELATIVE_PRECISION,
                Verdict::Confirmed,
            ),
            ((0.1, 0.3), 0.2, RELATIVE_PRECISION, Verdict::Imprecise),
            ((0.1927, 0.2152), 0.3, RELATIVE_PRECISION, Verdict::Smaller),
            // Reversed: the paper's +30%, an interval below 0.
            (
                (-0.2, -0.05),
                0.3,
                RELATIVE_PRECISION,
                Verdict::Contradicted,
            ),
            // The paper's -59.4% regret, a reduction smaller and not shown (row 33's shape).
            (
                (-0.353, 0.062),
                -0.594,
                RELATIVE_PRECISION,
                Verdict::Smaller,
            ),
            // A factor below 1: Explicit Mask needing fewer demonstrations, the paper's 1.33x.
            (
                (0.5, 0.9),
                4.0 / 3.0,
                FACTOR_PRECISION,
                Verdict::Contradicted,
            ),
            ((1.2, 2.4), 4.0 / 3.0, FACTOR_PRECISION, Verdict::Confirmed),
            ((1.0, 3.0), 4.0 / 3.0, FACTOR_PRECISION, Verdict::Imprecise),
            (
                f(DataFactor::AtMost(0.2), DataFactor::Reached(6.92)),
                4.0 / 3.0,
                FACTOR_PRECISION,
                Verdict::Imprecise,
            ),
            (
                f(DataFactor::MoreThan(10.0), DataFactor::MoreThan(10.0)),
                4.7,
                FACTOR_PRECISION,
                Verdict::Larger,
            ),
            (
                f(DataFactor::Reached(3.0), DataFactor::MoreThan(10.0)),
                4.7,
                FACTOR_PRECISION,
                Verdict::Imprecise,
            ),
        ]
    }

    fn all_pass(
        cases: &[((f64, f64), f64, Precision, Verdict)],
        rule: impl Fn((f64, f64), f64, Precision) -> Verdict,
    ) -> bool {
        cases
            .iter()
            .all(|(iv, p, pr, want)| rule(*iv, *p, *pr) == *want)
    }

    #[test]
    fn a_loosened_rule_fails_the_hand_computed_cases() {
        let cases = number_cases();
        assert!(all_pass(&cases, |iv, p, pr| judge(iv, p, pr).0));
        // No precision target (every contained value confirmed, the rule before issue #30).
        assert!(!all_pass(&cases, |iv, p, _| {
            judge(iv, p, Precision::HalfWidth(f64::INFINITY)).0
        }));
        // A looser factor target (upper / lower at most 100).
        assert!(!all_pass(&cases, |iv, p, pr| {
            let pr = if pr == FACTOR_PRECISION {
                Precision::Ratio(100.0)
            } else {
                pr
            };
            judge(iv, p, pr).0
        }));
        // Censored ends mapped to everything, [0, inf) (the rule before issue #30).
        let wide: Vec<_> = cases
            .iter()
            .map(|(iv, p, pr, v)| {
                let iv = if iv.1.is_infinite() {
                    (0.0, f64::INFINITY)
                } else {
                    *iv
                };
                (iv, *p, *pr, *v)
            })
            .collect();
        assert!(!all_pass(&wide, |iv, p, pr| judge(iv, p, pr).0));
        // Table I's former rule (the paper's mean +- 2 SE) rejects a value its band accepts:
        // +0.027 from 0.882 +- 0.010.
        let (band, _) = table1_bands(0.010);
        assert!(0.027 <= band && 0.027 > 2.0 * 0.010);
    }

    #[test]
    fn the_up_to_interval_covers_the_largest_true_change() {
        use rand::SeedableRng;
        use rand_chacha::ChaCha8Rng;
        use rand_distr::{Distribution, StandardNormal};
        // 12 cells, LC-RL at 0.60-0.71, seeds with SD 0.03 each and correlation 0.5 within a
        // cell. Two shapes: Masked IRL 0-11% above LC-RL (the largest true change 11%), and all
        // twelve 8% above it, where selecting the largest of twelve lower ends biases the
        // unadjusted rule most. Required at least 88.5% of 2,000 simulated experiments at 3 and
        // 5 seeds; the same rule without Bonferroni (each cell at 90%) must fail the equal
        // shape. Measured: printed below.
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        for (shape, gain_of, truth) in [
            (
                "rising",
                (|k: usize| 0.01 * k as f64) as fn(usize) -> f64,
                0.11,
            ),
            ("equal", (|_k: usize| 0.08) as fn(usize) -> f64, 0.08),
        ] {
            for n in [3, 5] {
                let (mut covered, mut naive) = (0, 0);
                for _ in 0..2000 {
                    let mut z = || -> f64 { StandardNormal.sample(&mut rng) };
                    let cells: Vec<FamilyCell> = (0..12)
                        .map(|k| {
                            let base = 0.60 + 0.01 * k as f64;
                            let gain = gain_of(k);
                            let (a, b): (Vec<f64>, Vec<f64>) = (0..n)
                                .map(|_| {
                                    let (z1, z2) = (z(), z());
                                    let b = base + 0.03 * z1;
                                    let a = base * (1.0 + gain)
                                        + 0.03 * (0.5 * z1 + 0.75f64.sqrt() * z2);
                                    (a, b)
                                })
                                .unzip();
                            (format!("cell {k}"), Some((a, b)))
                        })
                        .collect();
                    let holds = |c: Claim| {
                        usize::from(matches!(c.verdict, Verdict::Confirmed | Verdict::Imprecise))
                    };
                    covered += holds(up_to_at(&cells, truth, bonferroni(12)));
                    naive += holds(up_to_at(&cells, truth, COVERAGE));
                }
                let (c, u) = (covered as f64 / 2000.0, naive as f64 / 2000.0);
                println!(
                    "up-to interval, {shape} gains, {n} seeds: covers {:.1}%, without Bonferroni {:.1}%",
                    100.0 * c,
                    100.0 * u
                );
                assert!(c >= 0.885, "{shape}, {n} seeds: {c}");
                if shape == "equal" {
                    assert!(
                        u < 0.885,
                        "the unadjusted rule passes: {shape}, {n} seeds: {u}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_cup_count_is_read_from_table_one() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/table1/table1.json");
        assert_eq!(cup_misses(&path).unwrap(), Some((149, 162)));
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(cup_misses(&dir.path().join("none.json")).unwrap(), None);
        std::fs::write(dir.path().join("bad.json"), "{\"mask_errors\": []}").unwrap();
        let e = cup_misses(&dir.path().join("bad.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.json") && e.contains("coffee"), "{e}");
    }

    /// Writes `dir/tables/runs_long.csv` with one preference per density and these rows:
    /// (method, mask source, seed, demos, phase, density, win rate, reward variance).
    #[allow(clippy::type_complexity)]
    fn write_cells(dir: &Path, rows: &[(&str, &str, u64, u64, &str, &str, f64, f64)]) {
        let tables = dir.join("tables");
        std::fs::create_dir_all(&tables).unwrap();
        let mut text = String::from(
            "run_id,method,mask_source,instructions,lambda,false_positive,false_negative,seed,demos,phase,preference,density,win_rate,regret,reward_variance\n",
        );
        for (method, source, seed, demos, phase, density, win, var) in rows {
            let key = match *density {
                "sparse" => "1_0_0_0_0",
                "medium" => "1_1_1_0_0",
                _ => "1_1_1_1_0",
            };
            text += &format!(
                "x,{method},{source},clear,,,,{seed},{demos},{phase},{key},{density},{win},0.1,{var}\n"
            );
        }
        std::fs::write(tables.join("runs_long.csv"), text).unwrap();
    }

    /// Fig. 3's 12 cells over 3 seeds: LC-RL at 0.60 + 0.01 s, Masked IRL (Oracle) and (LLM) at
    /// LC-RL times (1 + gain) exactly, the gain per (method, phase, density) from `gain`.
    fn fig3_family(gain: impl Fn(&str, &str, &str) -> f64) -> Vec<Claim> {
        let dir = tempfile::tempdir().unwrap();
        let mut rows = Vec::new();
        for seed in 1..=3u64 {
            for phase in FIG3_PHASES {
                for density in DENSITIES {
                    let base = 0.60 + 0.01 * seed as f64;
                    rows.push(("lcrl", "none", seed, 10, phase, density, base, 0.0));
                    for (m, source) in [("masked-oracle", "oracle"), ("masked-llm", "llm")] {
                        let w = base * (1.0 + gain(m, phase, density));
                        rows.push((m, source, seed, 10, phase, density, w, 0.0));
                    }
                }
            }
        }
        write_cells(dir.path(), &rows);
        let t = LongTable::read(dir.path()).unwrap().unwrap();
        let mut out = Vec::new();
        rq1_orderings(Some(&t), &mut out);
        out
    }

    #[test]
    fn a_family_is_confirmed_only_when_every_cell_is() {
        // Every cell +10% with no spread in the ratio (the differences 0.061-0.063 still vary
        // by seed): all 12 survive Holm (t = 109 on 2 df, p = 4e-5 x 12 < 0.05).
        let c = fig3_family(|_, _, _| 0.10);
        assert_eq!(c.len(), 14, "12 cells, the family, up to");
        assert!(
            c[..12].iter().all(|c| c.verdict == Verdict::Confirmed),
            "{c:#?}"
        );
        assert_eq!(c[12].verdict, Verdict::Confirmed, "{}", c[12].value);
        assert!(
            c[12].value.starts_with("12 of 12 cells confirmed"),
            "{}",
            c[12].value
        );
        // One LLM cell 10% below: it is contradicted, and so is the family.
        let c = fig3_family(|m, p, d| {
            if m == "masked-llm" && p == "finetuned" && d == "dense" {
                -0.10
            } else {
                0.10
            }
        });
        assert_eq!(c[11].verdict, Verdict::Contradicted, "{}", c[11].claim);
        assert_eq!(c[12].verdict, Verdict::Contradicted);
        // One cell equal to LC-RL: inconclusive, and the family inconclusive.
        let c = fig3_family(|m, p, d| {
            if m == "masked-oracle" && p == "pretrain" && d == "sparse" {
                0.0
            } else {
                0.10
            }
        });
        assert_eq!(c[0].verdict, Verdict::Inconclusive, "{}", c[0].value);
        assert_eq!(c[12].verdict, Verdict::Inconclusive);
        assert!(
            c[12]
                .value
                .starts_with("11 of 12 cells confirmed, 0 contradicted, 1 inconclusive")
        );
    }

    #[test]
    fn a_family_cell_significant_alone_is_not_confirmed_after_holm() {
        // Three cells (as RQ2's three methods): one far above (p ~ 1e-4), two with a one-sided
        // raw p of about 0.040 (t = 2.33 on 4 df). Holm: 0.040 x 2 = 0.08 > 0.05, so neither
        // survives, and the family is inconclusive, although each is "above" on its own.
        let base = vec![0.5; 5];
        let with = |d: [f64; 5]| -> Vec<f64> { d.iter().map(|x| 0.5 + x).collect() };
        let weak = [0.0, 0.03, 0.05, 0.0, 0.04];
        let d: Vec<f64> = weak.to_vec();
        let raw = p_above(&d).unwrap();
        assert!((0.03..0.05).contains(&raw), "raw p {raw}");
        let cells: Vec<FamilyCell> = vec![
            (
                "strong".into(),
                Some((with([0.10, 0.11, 0.10, 0.12, 0.11]), base.clone())),
            ),
            ("weak 1".into(), Some((with(weak), base.clone()))),
            ("weak 2".into(), Some((with(weak), base.clone()))),
        ];
        let family = || Family {
            section: "RQ2",
            paper: "all methods",
            source: "rq2",
            claim: "the family",
        };
        let c = family_claims(&cells, family());
        assert_eq!(c.len(), 4, "3 cells and the family");
        assert_eq!(c[0].verdict, Verdict::Confirmed, "{}", c[0].value);
        assert_eq!(c[1].verdict, Verdict::Inconclusive, "{}", c[1].value);
        assert_eq!(c[2].verdict, Verdict::Inconclusive, "{}", c[2].value);
        assert!(c[1].value.contains("p 0.080 above"), "{}", c[1].value);
        assert_eq!(c[3].verdict, Verdict::Inconclusive, "{}", c[3].value);
        // A cell not measured leaves every cell unjudged and the family not measured.
        let mut partial = cells.clone();
        partial[2].1 = None;
        let c = family_claims(&partial, family());
        assert!(
            c.iter().all(|c| c.verdict == Verdict::NotMeasured),
            "{c:#?}"
        );
    }

    #[test]
    fn up_to_reads_the_largest_cell_both_ways() {
        // Gains 0.00 to 0.11 by cell, exact at every seed: every Fieller interval collapses to
        // its ratio, so the largest true change is 11% exactly, below 15% (contradicted); in
        // points, the largest difference is 0.11 x the LC-RL mean 0.62 = 6.8 points.
        let gains: Vec<(String, f64)> = ["masked-oracle", "masked-llm"]
            .iter()
            .flat_map(|m| FIG3_PHASES.iter().map(move |p| (m, p)))
            .flat_map(|(m, p)| DENSITIES.iter().map(move |d| format!("{m} {p} {d}")))
            .enumerate()
            .map(|(k, key)| (key, 0.01 * k as f64))
            .collect();
        let c = fig3_family(|m, p, d| {
            let key = format!("{m} {p} {d}");
            gains.iter().find(|(k, _)| *k == key).unwrap().1
        });
        let up = &c[13];
        assert!(
            up.value.starts_with("relative (judged): largest +11.0% ("),
            "{}",
            up.value
        );
        assert!(
            up.value.contains("in win-rate points: largest +6.8"),
            "{}",
            up.value
        );
        assert_eq!(up.verdict, Verdict::Smaller);
        assert!(
            up.value
                .ends_with("; nearer to no effect than the paper's value, its direction shown"),
            "{}",
            up.value
        );
    }

    #[test]
    fn holm_step_intervals_agree_with_the_holm_verdicts() {
        use rand::{Rng, SeedableRng};
        use rand_chacha::ChaCha8Rng;
        // Random families (2 to 12 cells, 3 or 5 seeds, effects from -0.1 to 0.1): a cell's
        // lower end is above 0 exactly when "above" survives Holm, its upper end below 0 exactly
        // when "below" does.
        let mut rng = ChaCha8Rng::seed_from_u64(38);
        for _ in 0..500 {
            let m = rng.random_range(2..=12);
            let n = if rng.random_bool(0.5) { 3 } else { 5 };
            let diffs: Vec<Vec<f64>> = (0..m)
                .map(|_| {
                    let effect = rng.random_range(-0.1..0.1);
                    (0..n)
                        .map(|_| effect + rng.random_range(-0.05..0.05))
                        .collect()
                })
                .collect();
            let p = |sign: f64| -> Vec<f64> {
                diffs
                    .iter()
                    .map(|d| p_above(&d.iter().map(|x| sign * x).collect::<Vec<_>>()).unwrap())
                    .collect()
            };
            let (above, below) = (holm(&p(1.0)), holm(&p(-1.0)));
            for (k, (lo, hi)) in holm_step_intervals(&diffs).into_iter().enumerate() {
                assert_eq!(
                    lo > 0.0,
                    above[k] <= FAMILY_ALPHA,
                    "{diffs:?} cell {k}: {lo} {}",
                    above[k]
                );
                assert_eq!(
                    hi < 0.0,
                    below[k] <= FAMILY_ALPHA,
                    "{diffs:?} cell {k}: {hi} {}",
                    below[k]
                );
            }
        }
    }

    #[test]
    fn benjamini_hochberg_matches_a_hand_computation() {
        // p = 0.01, 0.04, 0.03, 0.20, none (m = 4 tested) at q = 0.10: thresholds 0.025, 0.05,
        // 0.075, 0.10; sorted 0.01, 0.03, 0.04, 0.20 -> the largest k with p_(k) <= k q / m is
        // 3 (0.04 <= 0.075), so 0.01, 0.04 and 0.03 survive, 0.20 and the untested row do not.
        let row = |p: Option<f64>| Claim {
            section: "RQ1",
            claim: String::new(),
            paper: String::new(),
            value: String::new(),
            verdict: Verdict::Confirmed,
            source: String::new(),
            p_value: p,
        };
        let rows: Vec<Claim> = [Some(0.01), Some(0.04), Some(0.03), Some(0.20), None]
            .into_iter()
            .map(row)
            .collect();
        assert_eq!(
            benjamini_hochberg(&rows, 0.10),
            vec![true, true, true, false, false]
        );
        // Step-up, not step-down: 0.09 alone at k = 1 fails, but with three at 0.07 all pass
        // (0.09 <= 4 x 0.10 / 4).
        let rows: Vec<Claim> = [0.07, 0.07, 0.07, 0.09]
            .into_iter()
            .map(|p| row(Some(p)))
            .collect();
        assert!(benjamini_hochberg(&rows, 0.10).iter().all(|s| *s));
        assert!(
            fdr_line(&rows).contains("4 of 4 confirmed"),
            "{}",
            fdr_line(&rows)
        );
        assert_eq!(decided_p(Verdict::Confirmed, 0.03, 0.9), Some(0.06));
        assert_eq!(decided_p(Verdict::Inconclusive, 0.7, 0.6), Some(1.0));
        assert_eq!(decided_p(Verdict::Imprecise, 0.01, 0.01), None);
    }

    #[test]
    fn orderings_are_paired_so_an_unpaired_rule_fails_this_fixture() {
        // Seeds that move both methods together (SD 0.05 between seeds) and a steady gain of
        // +0.02: paired, the gain is plain; unpaired (Welch), the seeds' spread hides it.
        let b = [0.55, 0.62, 0.70, 0.58, 0.66];
        let noise = [0.003, -0.002, 0.001, -0.003, 0.002];
        let a: Vec<f64> = b.iter().zip(noise).map(|(x, e)| x + 0.02 + e).collect();
        let paired = ordering(&a, &b).unwrap();
        assert_eq!(paired.verdict, Verdict::Confirmed, "{paired:?}");
        let (_, (lo, hi)) = crate::analysis::conformance::welch(&a, &b).unwrap();
        assert!(lo < 0.0 && hi > 0.0, "Welch would not decide: [{lo}, {hi}]");
    }

    #[test]
    fn rq3_needs_every_baseline() {
        // Masked IRL (Oracle) at 0.70 + 0.01 s; LC-RL and the explicit masks 0.05 below (or one
        // of them 0.05 above, or level).
        let rq3 = |explicit_llm: f64| {
            let dir = tempfile::tempdir().unwrap();
            let mut rows = Vec::new();
            for seed in 1..=3u64 {
                let m = 0.70 + 0.01 * seed as f64 + 0.001 * (seed * seed) as f64;
                rows.push((
                    "masked-oracle",
                    "oracle",
                    seed,
                    24,
                    "zero_shot",
                    "sparse",
                    m,
                    1e-3,
                ));
                rows.push((
                    "masked-llm",
                    "llm",
                    seed,
                    24,
                    "zero_shot",
                    "sparse",
                    m,
                    1e-3,
                ));
                rows.push((
                    "lcrl",
                    "none",
                    seed,
                    24,
                    "zero_shot",
                    "sparse",
                    m - 0.05,
                    2e-3,
                ));
                rows.push((
                    "explicit-oracle",
                    "oracle",
                    seed,
                    24,
                    "zero_shot",
                    "sparse",
                    m - 0.05,
                    2e-3,
                ));
                let e = m + explicit_llm + 0.002 * seed as f64;
                rows.push((
                    "explicit-llm",
                    "llm",
                    seed,
                    24,
                    "zero_shot",
                    "sparse",
                    e,
                    2e-3,
                ));
            }
            write_cells(dir.path(), &rows);
            let t = LongTable::read(dir.path()).unwrap().unwrap();
            let mut out = Vec::new();
            let _family = rq3(Some(&t), &mut out);
            out.into_iter()
                .find(|c| {
                    c.claim
                        .starts_with("Masked IRL (Oracle) has the highest win rate")
                })
                .unwrap()
        };
        assert_eq!(rq3(-0.05).verdict, Verdict::Confirmed);
        assert_eq!(rq3(0.05).verdict, Verdict::Contradicted);
        assert_eq!(rq3(-0.004).verdict, Verdict::Inconclusive);
    }

    #[test]
    fn a_table_one_row_is_judged_against_one_rounds_band() {
        // The clear row: the paper 0.882 +- 0.010, bands 0.0522 (SE reading) and 0.0234 (SD
        // reading). 0.900 (+0.018) is inside both, 0.930 (+0.048) inside the SE reading's only
        // (the verdict depends on the reading: not confirmed), 0.940 (+0.058) and 0.820
        // (-0.062) outside both; the all-242 value is shown beside it.
        let row = |f1: f64| {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("table1.json");
            std::fs::write(
                &path,
                format!(
                    "{{\"masks\": [{{\"source\": \"recorded GPT-4o (release)\", \"instructions\": \"clear, RQ2 preferences\", \"f1\": {f1}, \"precision\": 0.9, \"recall\": 1.0, \"masks\": 6}}, \
                     {{\"source\": \"recorded GPT-4o (release)\", \"instructions\": \"clear, all 242 preferences\", \"f1\": 0.875, \"precision\": 0.8, \"recall\": 0.9, \"masks\": 242}}]}}"
                ),
            )
            .unwrap();
            let mut out = Vec::new();
            table1(read_table1(&path).unwrap().as_ref(), &mut out);
            out.remove(0)
        };
        assert_eq!(row(0.900).verdict, Verdict::Confirmed);
        let inside = row(0.930);
        assert_eq!(inside.verdict, Verdict::Imprecise, "{}", inside.value);
        assert!(
            inside.value.contains("the verdict depends on the reading"),
            "{}",
            inside.value
        );
        assert!(
            inside.value.contains("+0.048 from the paper's"),
            "{}",
            inside.value
        );
        assert!(
            inside.value.contains("all 242 preferences 0.875"),
            "{}",
            inside.value
        );
        assert_eq!(row(0.940).verdict, Verdict::Larger);
        assert_eq!(row(0.820).verdict, Verdict::Smaller);
    }

    #[test]
    fn one_rounds_band_covers_a_new_round() {
        use rand::SeedableRng;
        use rand_chacha::ChaCha8Rng;
        use rand_distr::{Distribution, StandardNormal};
        // Five rounds of a normal score (SD 0.02): their mean and SE as the paper reports them;
        // a sixth round falls within table1_bands(SE) of the mean. Nominal 90%; measured 89.9%
        // of 20,000.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut inside = 0;
        for _ in 0..20_000 {
            let mut z = || -> f64 {
                let x: f64 = StandardNormal.sample(&mut rng);
                0.8 + 0.02 * x
            };
            let rounds: Vec<f64> = (0..TABLE1_ROUNDS).map(|_| z()).collect();
            let (m, se) = (mean(&rounds), std_err(&rounds));
            let (band, _) = table1_bands(se);
            inside += usize::from((z() - m).abs() <= band);
        }
        let c = inside as f64 / 20_000.0;
        println!("one round's band covers {:.1}%", 100.0 * c);
        assert!((0.85..=0.95).contains(&c), "{c}");
    }

    #[test]
    fn table_one_compares_one_round_with_one_rounds_spread() {
        // t(0.95, 4) = 2.131847. SE reading: 2.131847 * 0.010 * sqrt(6) = 0.052219; SD reading:
        // 2.131847 * 0.010 * sqrt(1.2) = 0.023353.
        let (se, sd) = table1_bands(0.010);
        assert!(
            (se - 0.052219).abs() < 1e-5 && (sd - 0.023353).abs() < 1e-5,
            "{se} {sd}"
        );
    }

    #[test]
    fn the_summary_line_counts_every_level() {
        let claim = |v| Claim {
            section: "RQ1",
            claim: String::new(),
            paper: String::new(),
            value: String::new(),
            verdict: v,
            source: String::new(),
            p_value: None,
        };
        let c = [
            claim(Verdict::Confirmed),
            claim(Verdict::Confirmed),
            claim(Verdict::Inconclusive),
            claim(Verdict::NotMeasured),
        ];
        assert_eq!(
            summary_line(&c),
            "4 claims: 2 confirmed, 0 consistent but imprecise, 0 larger than the paper, 0 smaller than the paper, 0 contradicted, 1 inconclusive, 1 not measured at this scale."
        );
    }

    #[test]
    fn a_missing_results_root_names_every_claim_not_measured() {
        let dir = tempfile::tempdir().unwrap();
        let c = claims(dir.path()).unwrap();
        assert!(c.len() >= 25, "{}", c.len());
        assert!(
            c.iter().all(|c| c.verdict == Verdict::NotMeasured),
            "{c:#?}"
        );
        assert!(
            c.iter().all(
                |c| c.value.starts_with("not committed") || c.value.starts_with("not measured")
            )
        );
    }

    fn write_long(dir: &Path, rows: &[(&str, &str, u64, u64, &str, f64)]) {
        let tables = dir.join("tables");
        std::fs::create_dir_all(&tables).unwrap();
        let mut text = String::from(
            "run_id,method,mask_source,instructions,lambda,false_positive,false_negative,seed,demos,phase,preference,density,win_rate,regret,reward_variance\n",
        );
        for (method, source, seed, demos, phase, win) in rows {
            text += &format!(
                "x,{method},{source},clear,,,,{seed},{demos},{phase},1_0_0_0_0,sparse,{win},0.1,\n"
            );
        }
        std::fs::write(tables.join("runs_long.csv"), text).unwrap();
    }

    #[test]
    fn the_cup_findings_pair_corrected_uncorrected_and_oracle_runs_by_seed() {
        let root = tempfile::tempdir().unwrap();
        let mut grid = Vec::new();
        let mut cup = Vec::new();
        for (seed, (plain, fixed, oracle)) in [
            (1, (0.60, 0.66, 0.70)),
            (2, (0.62, 0.67, 0.72)),
            (3, (0.61, 0.67, 0.71)),
        ] {
            grid.push(("masked-llm", "llm", seed, 10, "pretrain", plain));
            grid.push(("masked-oracle", "oracle", seed, 10, "pretrain", oracle));
            cup.push(("masked-llm", "llm_corrected", seed, 10, "pretrain", fixed));
        }
        // A seed without its pair is left out.
        cup.push(("masked-llm", "llm_corrected", 4, 10, "pretrain", 0.9));
        write_long(&root.path().join("rq1-demos"), &grid);
        write_long(&root.path().join("rq1-cup"), &cup);
        let f = findings(root.path()).unwrap();
        let row = f
            .iter()
            .find(|f| {
                f.finding
                    .starts_with("Masked IRL (LLM) with R20 restored, 10 demonstrations, train")
            })
            .unwrap();
        // Gain 0.0567 over 3 seeds; gap closed (2.00 - 1.83) / (2.13 - 1.83) = 57%.
        assert!(row.value.starts_with("gain +0.057 ["), "{}", row.value);
        assert!(row.value.contains("3 seeds (confirmed)"), "{}", row.value);
        assert!(row.value.contains("gap closed 57% ["), "{}", row.value);
        assert!(
            row.value
                .contains("uncorrected 0.610, corrected 0.667, oracle 0.710"),
            "{}",
            row.value
        );
        let other = f
            .iter()
            .find(|f| {
                f.finding
                    .starts_with("Masked IRL (LLM) with R20 restored, 50 demonstrations")
            })
            .unwrap();
        assert!(other.value.starts_with("not committed"), "{}", other.value);
    }
}
