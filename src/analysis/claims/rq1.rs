//! RQ1's rows (Fig. 3 and the data factors): the family of Masked IRL above LC-RL, "up to
//! 15%", the data factors at the protocol and on the demonstration grid, and the LLM-mask gap.

use super::long_table::{Cell, LongTable, Metric, paired};
use super::power;
use super::rules::{Family, FamilyCell, family_claims, ordering_value, row_seed, up_to};
use super::sources::{GRID, PROTOCOL};
use super::verdict::{Claim, FACTOR_PRECISION, Verdict, judge, missing};
use crate::analysis::efficiency::{self, factor_bounds};
use crate::analysis::stats::mean;
use crate::records::FIG3_DEMOS;
use crate::records::FIG3_PHASES;
use crate::records::{DENSITIES, paper_name, phase_description};
use crate::records::{RunResult, load_results};
use anyhow::{Result, bail};
use mirl_learn::phase::EvalPhase;
use std::path::Path;

/// The seeds an imprecise data factor needs: the baseline's and Masked IRL (Oracle)'s observed
/// per-count means and SDs in pretraining, simulated through the factor procedure.
pub(super) fn factor_seeds_needed(runs: &[RunResult], baseline: &str, paper: f64) -> String {
    let curves = efficiency::demo_curves(runs);
    let find = |m: &str| {
        curves
            .iter()
            .find(|c| c.method == m && c.phase == EvalPhase::Pretrain && c.instructions == "clear")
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
    let column = |c: &efficiency::DemoCurve, k: usize| -> (f64, f64) {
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

/// The 12 cells of Fig. 3's family: per Masked IRL method, phase and density, the claim and,
/// when measured on 2 or more matched seeds, the paired per-seed win rates (it, LC-RL).
pub(super) fn fig3_cells(t: Option<&LongTable>) -> Vec<FamilyCell> {
    let mut cells: Vec<FamilyCell> = Vec::new();
    for masked in ["masked-oracle", "masked-llm"] {
        for phase in FIG3_PHASES {
            for density in DENSITIES {
                let claim = format!(
                    "{} above LC-RL: {}, {density} preferences, {FIG3_DEMOS} demonstrations",
                    paper_name(masked),
                    phase_description(phase)
                );
                let pair = t.and_then(|t| {
                    let cell = |m| Cell {
                        density: Some(density),
                        ..Cell::new(m, FIG3_DEMOS, phase)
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
pub(super) fn rq1_orderings(t: Option<&LongTable>, out: &mut Vec<Claim>) {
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

/// The run files of a committed results directory; an unreadable one is an error naming it (a
/// committed directory has none).
pub(super) fn committed_runs(dir: &Path) -> Result<Vec<RunResult>> {
    let (runs, bad) = load_results(dir)?;
    if let Some((p, why)) = bad.first() {
        bail!("{}: {why}", p.display());
    }
    Ok(runs)
}

/// Seeds a data factor's verdict needs.
pub(super) const MIN_FACTOR_SEEDS: usize = 3;

/// The two data-factor claims, read from the runs of `dir` (`source` under the results root),
/// labelled with the pretraining epochs those runs trained for.
pub(super) fn rq1_factors(dir: &Path, source: &str, out: &mut Vec<Claim>) -> Result<()> {
    let runs = if dir.join("runs").is_dir() {
        committed_runs(dir)?
    } else {
        Vec::new()
    };
    let e = efficiency::sample_efficiency(&efficiency::demo_curves(&runs));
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
            f.phase == EvalPhase::Pretrain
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
pub(super) fn rq1_llm_gap(t: Option<&LongTable>, out: &mut Vec<Claim>) {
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
