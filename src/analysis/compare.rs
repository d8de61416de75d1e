//! `mirl compare`: any registered method against the paper's five, from run files alone. Per
//! Fig. 3 cell (train preferences after pretraining, test preferences fine-tuned; each density
//! and all preferences) and paper method: the method's win rate minus the paper method's,
//! paired by seed, judged by the claims table's "which cells" rule over the whole table as one
//! family (Holm, one-sided at 0.05 each way; each interval at its Holm step; the seeds that would
//! decide an undecided cell), with an optional non-inferiority margin. Runs whose specs differ in
//! anything but the method are refused, naming the field: another protocol is not a comparison.
//! Writes `compare.md`, `compare.csv`, `compare.json` (what was compared: the method, both
//! directories, the margin, every run id) and Fig. 3 of the method beside the paper's.

use crate::analysis::claims::{HolmCell, Verdict, holm_cells, row_seed, seeds_text};
use crate::analysis::report::{long_table, summary_rows, summary_table};
use crate::analysis::stats::mean;
use crate::records::{DENSITIES, FIG3_DEMOS, FIG3_PHASES, RunResult, load_results, paper_name};
use crate::records::{phase_description, write_json};
use anyhow::{Context, Result, bail};
use mirl_learn::instructions::InstructionKind;
use mirl_learn::method::{MethodId, registered};
use mirl_learn::phase::EvalPhase;
use mirl_sim::preferences::Density;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// Spec fields that may differ between a method's runs and a paper method's: the method, its
/// settings table and what only some methods read (the recorded LLM masks, their corrections,
/// the lambda of an implicit mask); the scenario's name.
const METHOD_FIELDS: [&str; 6] = [
    "scenario",
    "method",
    "method_settings",
    "llm_masks_sha256",
    "lambda",
    "training.llm_mask_corrections",
];

/// One cell of the comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct CellComparison {
    /// The paper's method compared with.
    pub paper: MethodId,
    /// The phase (Fig. 3's two).
    pub phase: EvalPhase,
    /// A density class, or every preference (`None`).
    pub density: Option<&'static str>,
    /// The method's mean win rate over the matched seeds.
    pub method_mean: f64,
    /// The paper method's.
    pub paper_mean: f64,
    /// The judgement: the paired difference method - paper, its Holm-step interval, verdict,
    /// adjusted p-values and seeds needed.
    pub judged: HolmCell,
    /// With a margin: whether the difference's lower Holm-step end lies above -margin.
    pub non_inferior: Option<bool>,
}

/// A method against the paper's five.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// The method compared.
    pub method: MethodId,
    /// Demonstrations per preference (Fig. 3's).
    pub demos: usize,
    /// The non-inferiority margin, if any.
    pub margin: Option<f64>,
    /// Every cell, paper method by paper method.
    pub cells: Vec<CellComparison>,
}

/// The plain runs (clear instructions, no mask noise) of `method` at `demos`, by seed.
fn plain_runs(runs: &[RunResult], method: MethodId, demos: usize) -> BTreeMap<u64, &RunResult> {
    runs.iter()
        .filter(|r| {
            r.spec.method == method
                && r.spec.demos() == demos
                && r.spec.mask_noise.is_none()
                && r.spec.instructions() == InstructionKind::Clear
        })
        .map(|r| (r.spec.seed(), r))
        .collect()
}

/// A spec as JSON without the fields a method may change.
fn protocol_of(r: &RunResult) -> Result<serde_json::Value> {
    let mut v = serde_json::to_value(&r.spec)?;
    for field in METHOD_FIELDS {
        let mut at = &mut v;
        let mut parts = field.split('.').peekable();
        while let Some(part) = parts.next() {
            let Some(obj) = at.as_object_mut() else { break };
            if parts.peek().is_none() {
                obj.remove(part);
                break;
            }
            match obj.get_mut(part) {
                Some(next) => at = next,
                None => break,
            }
        }
    }
    Ok(v)
}

/// The first path at which `a` and `b` differ, with both values.
fn first_difference(a: &serde_json::Value, b: &serde_json::Value, path: &str) -> Option<String> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let at = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => first_difference(p, q, &at),
                    (p, q) => Some(format!("{at} ({} vs {})", show(p), show(q))),
                }
            })
        }
        _ if a == b => None,
        _ => Some(format!("{path} ({a} vs {b})")),
    }
}

fn show(v: Option<&serde_json::Value>) -> String {
    v.map_or("absent".into(), |v| v.to_string())
}

/// A run's win rate in `phase` over `density`'s preferences (every preference for `None`);
/// `None` when the phase evaluated none of the density's preferences.
fn win_rate(r: &RunResult, phase: EvalPhase, density: Option<&str>) -> Result<Option<f64>> {
    let report = r
        .reports
        .iter()
        .find(|p| p.phase == phase)
        .with_context(|| format!("run {} has no {phase} report", r.id))?;
    match density {
        None => Ok(Some(report.overall.win_rate)),
        Some(d) => {
            let class = Density::ALL
                .into_iter()
                .find(|c| c.name() == d)
                .with_context(|| format!("no density {d:?}"))?;
            Ok(report.density_win_rate(class))
        }
    }
}

/// `method`'s runs in `runs` against the paper's methods' in `baseline` (run files of
/// `mirl sweep`), at Fig. 3's demonstration count.
pub fn compare(
    method: MethodId,
    runs: &[RunResult],
    baseline: &[RunResult],
    margin: Option<f64>,
) -> Result<Comparison> {
    if let Some(m) = margin
        && !(m.is_finite() && m > 0.0)
    {
        bail!("the non-inferiority margin must be finite and > 0, got {m}");
    }
    let demos = FIG3_DEMOS;
    let ours = plain_runs(runs, method, demos);
    if ours.len() < 2 {
        bail!(
            "{method} has {} run(s) at {demos} demonstrations with clear instructions: a \
             comparison needs 2 seeds or more",
            ours.len()
        );
    }
    let mut groups = Vec::new();
    for paper in registered()
        .into_iter()
        .filter(|m| m.info().is_paper() && *m != method)
    {
        let theirs = plain_runs(baseline, paper, demos);
        let seeds: Vec<u64> = ours
            .keys()
            .filter(|s| theirs.contains_key(s))
            .copied()
            .collect();
        if seeds.len() < 2 {
            continue;
        }
        for s in &seeds {
            let (a, b) = (protocol_of(ours[s])?, protocol_of(theirs[s])?);
            if let Some(field) = first_difference(&a, &b, "") {
                bail!(
                    "run {} ({method}) and run {} ({paper}) at seed {s} differ in {field}: \
                     another protocol is not a comparison",
                    ours[s].id,
                    theirs[s].id
                );
            }
        }
        groups.push((paper, seeds, theirs));
    }
    if groups.is_empty() {
        bail!("no paper method has 2 or more seeds in common with {method}'s runs");
    }
    let mut cells = Vec::new();
    let mut diffs = Vec::new();
    for (paper, seeds, theirs) in &groups {
        for phase in FIG3_PHASES {
            for density in std::iter::once(None).chain(DENSITIES.iter().map(|d| Some(*d))) {
                let mut a = Vec::new();
                let mut b = Vec::new();
                for s in seeds {
                    a.extend(win_rate(ours[s], phase, density)?);
                    b.extend(win_rate(theirs[s], phase, density)?);
                }
                // A density the split has no preference of is not a cell.
                if a.len() != seeds.len() || b.len() != seeds.len() {
                    continue;
                }
                diffs.push(a.iter().zip(&b).map(|(x, y)| x - y).collect::<Vec<f64>>());
                cells.push((*paper, phase, density, mean(&a), mean(&b)));
            }
        }
    }
    let judged = holm_cells(&diffs, row_seed(&format!("compare {method}")));
    Ok(Comparison {
        method,
        demos,
        margin,
        cells: cells
            .into_iter()
            .zip(judged)
            .map(
                |((paper, phase, density, method_mean, paper_mean), judged)| CellComparison {
                    paper,
                    phase,
                    density,
                    method_mean,
                    paper_mean,
                    non_inferior: margin.map(|m| judged.ordering.interval.0 > -m),
                    judged,
                },
            )
            .collect(),
    })
}

/// A cell's verdict as the tables write it: above, below, or undecided.
fn verdict_word(v: Verdict) -> &'static str {
    match v {
        Verdict::Confirmed => "above",
        Verdict::Contradicted => "below",
        _ => "inconclusive",
    }
}

impl Comparison {
    /// The comparison as Markdown: its rule, then a row per cell.
    pub fn markdown(&self) -> String {
        let m = self.cells.len();
        let name = paper_name(&self.method);
        let mut s = format!(
            "# {name} against the paper's methods\n\n\
             Fig. 3's cells at {} demonstrations per preference: the win rate of {name} \
             (`{}`) minus each paper method's, paired by seed. Rule: the {m} cells (cells x \
             paper methods) are one family, judged as CLAIMS.md judges a family's cells: Holm, \
             one-sided at 0.05 each way (\"above\" when the method is above the paper method, \
             \"below\" when under it); each interval is at its cell's Holm step (one-sided \
             0.05 / hypotheses left, each end), so it is a per-cell interval, not a \
             simultaneous one. An undecided cell names the seeds at which its observed effect \
             would decide it with an 80% chance (simulated from the observed means and SDs).",
            self.demos, self.method
        );
        if let Some(margin) = self.margin {
            let _ = write!(
                s,
                " Non-inferior: the interval's lower end above -{margin}."
            );
        }
        s.push_str("\n\n| paper method | cell | seeds | method | paper | difference [Holm-step interval] | adjusted p above / below | verdict |");
        if self.margin.is_some() {
            s.push_str(" non-inferior |");
        }
        s.push_str("\n|---|---|---|---|---|---|---|---|");
        if self.margin.is_some() {
            s.push_str("---|");
        }
        s.push('\n');
        for c in &self.cells {
            let o = &c.judged.ordering;
            let needed = c.judged.seeds_needed.map(seeds_text).unwrap_or_default();
            let _ = write!(
                s,
                "| {} | {}, {} | {} | {:.3} | {:.3} | {:+.3} [{:+.3}, {:+.3}] | {:.3} / {:.3} | {}{needed} |",
                paper_name(&c.paper),
                phase_description(c.phase),
                c.density.unwrap_or("all"),
                o.seeds,
                c.method_mean,
                c.paper_mean,
                o.diff,
                o.interval.0,
                o.interval.1,
                c.judged.above,
                c.judged.below,
                verdict_word(o.verdict)
            );
            if let Some(ni) = c.non_inferior {
                let _ = write!(s, " {} |", if ni { "yes" } else { "no" });
            }
            s.push('\n');
        }
        let count = |v: Verdict| {
            self.cells
                .iter()
                .filter(|c| c.judged.ordering.verdict == v)
                .count()
        };
        let _ = writeln!(
            s,
            "\n{m} cells: {} above, {} below, {} inconclusive.",
            count(Verdict::Confirmed),
            count(Verdict::Contradicted),
            count(Verdict::Inconclusive)
        );
        s
    }

    /// The comparison as CSV, a row per cell.
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "method,paper_method,phase,density,seeds,method_win_rate,paper_win_rate,difference,\
             lower,upper,p_above_holm,p_below_holm,verdict,seeds_needed,non_inferior\n",
        );
        for c in &self.cells {
            let o = &c.judged.ordering;
            let needed = match c.judged.seeds_needed {
                Some(Some(n)) => n.to_string(),
                Some(None) => "more than 40".into(),
                None => String::new(),
            };
            let _ = writeln!(
                s,
                "{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{needed},{}",
                self.method,
                c.paper,
                c.phase,
                c.density.unwrap_or("all"),
                o.seeds,
                c.method_mean,
                c.paper_mean,
                o.diff,
                o.interval.0,
                o.interval.1,
                c.judged.above,
                c.judged.below,
                verdict_word(o.verdict),
                c.non_inferior.map_or(String::new(), |n| n.to_string())
            );
        }
        s
    }
}

/// `mirl compare`: reads the run files of `runs` (the method's) and `baseline` (the paper's),
/// writes `out/compare.md`, `out/compare.csv` and `out/figures/` (Fig. 3 of the method beside
/// the paper's, from both sets of runs); the comparison.
pub fn run(
    method: MethodId,
    runs: &Path,
    baseline: &Path,
    margin: Option<f64>,
    out: &Path,
) -> Result<Comparison> {
    let read = |dir: &Path| -> Result<Vec<RunResult>> {
        let (good, bad) = load_results(dir)?;
        if let Some((path, why)) = bad.first() {
            bail!("{}: {why}", path.display());
        }
        Ok(good)
    };
    let (ours, theirs) = (read(runs)?, read(baseline)?);
    let comparison = compare(method, &ours, &theirs, margin)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    mirl_learn::write_atomically(&out.join("compare.md"), comparison.markdown().as_bytes())
        .with_context(|| format!("writing {}", out.join("compare.md").display()))?;
    mirl_learn::write_atomically(&out.join("compare.csv"), comparison.csv().as_bytes())
        .with_context(|| format!("writing {}", out.join("compare.csv").display()))?;
    // Fig. 3 of the runs compared: the method's and the paper methods' at the seeds they share.
    let compared = plain_runs(&ours, method, FIG3_DEMOS);
    let seeds: std::collections::BTreeSet<u64> = compared.keys().copied().collect();
    let mut both: Vec<RunResult> = compared.into_values().cloned().collect();
    let papers: std::collections::BTreeSet<MethodId> =
        comparison.cells.iter().map(|c| c.paper).collect();
    for p in papers {
        both.extend(
            plain_runs(&theirs, p, FIG3_DEMOS)
                .into_iter()
                .filter(|(s, _)| seeds.contains(s))
                .map(|(_, r)| r.clone()),
        );
    }
    let rows = summary_rows(&summary_table(&long_table(&both)?)?)?;
    crate::analysis::figures::fig3(&rows, &out.join("figures"))?;
    // What was compared, so that the comparison can be made again from the same files.
    let record = serde_json::json!({
        "method": method,
        "runs": runs,
        "baseline": baseline,
        "margin": margin,
        "run_ids": both.iter().map(|r| r.id.clone()).collect::<Vec<_>>(),
    });
    write_json(&out.join("compare.json"), &record)?;
    Ok(comparison)
}
