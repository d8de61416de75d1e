//! `mirl report`: the tables (polars; Parquet and CSV), `summary.md` and the figures of a results
//! directory, rebuilt from its result files alone.

use crate::analysis::efficiency::{self, SampleEfficiency};
use crate::analysis::figures;
use crate::records::{PlannedRun, RunResult, SummaryRow, display_names, load_results, write_json};
use crate::records::{lambda_value, method_rank, phase_description};
use anyhow::{Context, Result};
use mirl_learn::method::MethodId;
use mirl_learn::phase::EvalPhase;
use mirl_sim::preferences::Density;
use polars::prelude::*;
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::path::Path;

fn density_name(d: Density) -> &'static str {
    match d {
        Density::Sparse => "sparse",
        Density::Medium => "medium",
        Density::Dense => "dense",
    }
}

/// One row per run x phase x preference.
pub fn long_table(results: &[RunResult]) -> Result<DataFrame> {
    let mut run_id = Vec::new();
    let mut method = Vec::new();
    let mut mask_source = Vec::new();
    let mut instructions = Vec::new();
    let mut lambda: Vec<Option<f64>> = Vec::new();
    let mut false_positive: Vec<Option<f64>> = Vec::new();
    let mut false_negative: Vec<Option<f64>> = Vec::new();
    let mut seed = Vec::new();
    let mut demos = Vec::new();
    let mut phase = Vec::new();
    let mut preference = Vec::new();
    let mut density = Vec::new();
    let mut win_rate = Vec::new();
    let mut regret = Vec::new();
    let mut reward_variance: Vec<Option<f64>> = Vec::new();
    for r in results {
        for report in &r.reports {
            for p in &report.preferences {
                run_id.push(r.id.clone());
                method.push(r.spec.method.to_string());
                mask_source.push(r.spec.mask_source().to_string());
                instructions.push(r.spec.instructions().name().to_string());
                lambda.push(r.spec.lambda().map(lambda_value));
                false_positive.push(r.spec.mask_noise.map(|n| n.false_positive));
                false_negative.push(r.spec.mask_noise.map(|n| n.false_negative));
                seed.push(r.spec.seed());
                // polars has no usize column.
                demos.push(r.spec.demos() as u64);
                phase.push(report.phase.name());
                preference.push(p.preference.clone());
                density.push(density_name(p.density).to_string());
                win_rate.push(p.win_rate);
                regret.push(p.regret);
                reward_variance.push(p.reward_variance);
            }
        }
    }
    let df = df!(
        "run_id" => run_id,
        "method" => method,
        "mask_source" => mask_source,
        "instructions" => instructions,
        "lambda" => lambda,
        "false_positive" => false_positive,
        "false_negative" => false_negative,
        "seed" => seed,
        "demos" => demos,
        "phase" => phase,
        "preference" => preference,
        "density" => density,
        "win_rate" => win_rate,
        "regret" => regret,
        "reward_variance" => reward_variance,
    )?;
    Ok(df)
}

/// Mean and standard error over seeds of the per-run means, by method x lambda x mask noise x
/// demos x phase x density (`all` = every preference of the phase).
///
/// Long: one polars query with its aggregations listed.
pub fn summary_table(long: &DataFrame) -> Result<DataFrame> {
    let run_keys = [
        "run_id",
        "method",
        "mask_source",
        "instructions",
        "lambda",
        "false_positive",
        "false_negative",
        "seed",
        "demos",
        "phase",
    ];
    let metrics = || {
        [
            col("win_rate").mean().alias("win_rate"),
            col("regret").mean().alias("regret"),
            col("reward_variance").mean().alias("reward_variance"),
        ]
    };
    let mut by_density: Vec<Expr> = run_keys.iter().map(|k| col(*k)).collect();
    by_density.push(col("density"));
    let per_density = long
        .clone()
        .lazy()
        .group_by_stable(by_density)
        .agg(metrics())
        .collect()?;
    let overall = long
        .clone()
        .lazy()
        .group_by_stable(run_keys.iter().map(|k| col(*k)).collect::<Vec<_>>())
        .agg(metrics())
        .with_column(lit("all").alias("density"))
        .collect()?;
    let order: Vec<&str> = run_keys
        .iter()
        .copied()
        .chain(["density", "win_rate", "regret", "reward_variance"])
        .collect();
    let per_run = per_density
        .select(order.clone())?
        .vstack(&overall.select(order)?)?;
    let group = [
        "method",
        "mask_source",
        "instructions",
        "lambda",
        "false_positive",
        "false_negative",
        "demos",
        "phase",
        "density",
    ];
    let mut summary = per_run
        .lazy()
        .group_by_stable(group.iter().map(|k| col(*k)).collect::<Vec<_>>())
        .agg([
            col("win_rate").mean().alias("win_rate_mean"),
            col("win_rate").std(1).alias("win_rate_std"),
            col("seed").count().alias("seeds"),
            col("regret").mean().alias("regret_mean"),
            col("regret").std(1).alias("regret_std"),
            col("reward_variance").mean().alias("reward_variance_mean"),
            col("reward_variance").std(1).alias("reward_variance_std"),
        ])
        .sort(
            group.to_vec(),
            SortMultipleOptions::default().with_nulls_last(true),
        )
        .collect()?;
    // Standard errors: std / sqrt(seeds) (0 for a single seed).
    let seeds: Vec<f64> = summary
        .column("seeds")?
        .cast(&DataType::Float64)?
        .f64()?
        .iter()
        .map(|v| v.unwrap_or(0.0))
        .collect();
    for (std_col, se_col) in [
        ("win_rate_std", "win_rate_se"),
        ("regret_std", "regret_se"),
        ("reward_variance_std", "reward_variance_se"),
    ] {
        let se: Vec<f64> = summary
            .column(std_col)?
            .f64()?
            .iter()
            .zip(&seeds)
            .map(|(s, n)| {
                if *n > 1.0 {
                    s.unwrap_or(0.0) / n.sqrt()
                } else {
                    0.0
                }
            })
            .collect();
        summary.with_column(Column::new(se_col.into(), se))?;
    }
    Ok(summary)
}

/// A table's column as strings (nulls empty).
pub fn string_column(df: &DataFrame, name: &str) -> Result<Vec<String>> {
    Ok(df
        .column(name)
        .with_context(|| format!("no column {name}"))?
        .cast(&DataType::String)?
        .str()?
        .iter()
        .map(|v| v.unwrap_or_default().to_string())
        .collect())
}

/// A table's column as numbers (`None` for nulls).
pub fn number_column(df: &DataFrame, name: &str) -> Result<Vec<Option<f64>>> {
    Ok(df
        .column(name)
        .with_context(|| format!("no column {name}"))?
        .cast(&DataType::Float64)?
        .f64()?
        .iter()
        .collect())
}

/// The summary table's rows.
pub fn summary_rows(summary: &DataFrame) -> Result<Vec<SummaryRow>> {
    let s = |name: &str| string_column(summary, name);
    let f = |name: &str| number_column(summary, name);
    let (method, phase, density) = (s("method")?, s("phase")?, s("density")?);
    let instructions = s("instructions")?;
    let mask_source = s("mask_source")?;
    let (fp, fn_) = (f("false_positive")?, f("false_negative")?);
    let (lambda, demos, win, se, seeds, regret, variance) = (
        f("lambda")?,
        f("demos")?,
        f("win_rate_mean")?,
        f("win_rate_se")?,
        f("seeds")?,
        f("regret_mean")?,
        f("reward_variance_mean")?,
    );
    let (regret_se, variance_se) = (f("regret_se")?, f("reward_variance_se")?);
    let phase = phase
        .iter()
        .enumerate()
        .map(|(i, p)| {
            EvalPhase::parse(p)
                .with_context(|| format!("summary row {}: unknown phase {p:?}", i + 1))
        })
        .collect::<Result<Vec<EvalPhase>>>()?;
    let method = method
        .iter()
        .enumerate()
        .map(|(i, m)| MethodId::parse(m).with_context(|| format!("summary row {}: method", i + 1)))
        .collect::<Result<Vec<MethodId>>>()?;
    Ok((0..summary.height())
        .map(|i| SummaryRow {
            method: method[i],
            instructions: instructions[i].clone(),
            mask_source: mask_source[i].clone(),
            lambda: lambda[i],
            mask_noise: fp[i].zip(fn_[i]),
            demos: demos[i].unwrap_or(0.0) as usize,
            phase: phase[i],
            density: density[i].clone(),
            win_rate: win[i].unwrap_or(f64::NAN),
            win_rate_se: se[i].unwrap_or(0.0),
            seeds: seeds[i].unwrap_or(0.0) as u64,
            regret: regret[i].unwrap_or(f64::NAN),
            regret_se: regret_se[i].unwrap_or(0.0),
            reward_variance: variance[i],
            reward_variance_se: variance_se[i].unwrap_or(0.0),
        })
        .collect())
}

/// Writes `df` as `stem.csv` and `stem.parquet`, each through a temporary file and a rename.
pub fn write_frame(df: &mut DataFrame, stem: &Path) -> Result<()> {
    let csv = stem.with_extension("csv");
    let parquet = stem.with_extension("parquet");
    let tmp = |p: &Path| {
        p.with_file_name(format!(
            ".{}.tmp",
            p.file_name().unwrap_or_default().to_string_lossy()
        ))
    };
    {
        let mut f = std::fs::File::create(tmp(&csv))
            .with_context(|| format!("creating {}", csv.display()))?;
        let written = CsvWriter::new(&mut f).finish(df);
        anyhow::Context::with_context(written, || format!("writing {}", csv.display()))?;
    }
    std::fs::rename(tmp(&csv), &csv).with_context(|| format!("writing {}", csv.display()))?;
    {
        let mut f = std::fs::File::create(tmp(&parquet))
            .with_context(|| format!("creating {}", parquet.display()))?;
        let written = ParquetWriter::new(&mut f).finish(df);
        anyhow::Context::with_context(written, || format!("writing {}", parquet.display()))?;
    }
    std::fs::rename(tmp(&parquet), &parquet)
        .with_context(|| format!("writing {}", parquet.display()))?;
    Ok(())
}

/// A mean with its standard error over seeds; the mean alone from one seed (no error to give).
fn mean_se_text(mean: f64, se: f64, seeds: u64) -> String {
    if seeds < 2 {
        format!("{mean:.3}")
    } else {
        format!("{mean:.3} ± {se:.3}")
    }
}

/// Long: `summary.md`'s sections in order.
fn markdown(
    rows: &[SummaryRow],
    planned: &[PlannedRun],
    results: &[RunResult],
    unreadable: &[(std::path::PathBuf, String)],
    efficiency: &SampleEfficiency,
    improvements: &[crate::analysis::reliability::Improvement],
) -> String {
    let mut md = String::new();
    let finished: HashSet<&str> = results.iter().map(|r| r.id.as_str()).collect();
    let _ = writeln!(md, "# Sweep summary\n");
    let _ = writeln!(
        md,
        "{} runs finished, {} planned. Win rate: mean ± standard error over seeds (n = seeds; the mean alone when n = 1).\n",
        results.len(),
        planned.len()
    );
    if !results.is_empty() {
        let _ = writeln!(md, "Learner: {}.\n", learner_versions(results));
    }
    let names = display_names(rows);
    for phase in EvalPhase::PROTOCOL {
        let phase_rows: Vec<&SummaryRow> = rows.iter().filter(|r| r.phase == phase).collect();
        if phase_rows.is_empty() {
            continue;
        }
        let title = phase_description(phase);
        let _ = writeln!(
            md,
            "## {}{} (`{phase}`)\n",
            title[..1].to_uppercase(),
            &title[1..]
        );
        let _ = writeln!(
            md,
            "| method | demos | sparse | medium | dense | all | regret | n |\n|---|---|---|---|---|---|---|---|"
        );
        let keys: Vec<(usize, String, usize, String)> = phase_rows
            .iter()
            .map(|r| {
                (
                    method_rank(&r.method),
                    r.label(),
                    r.demos,
                    r.display(&names),
                )
            })
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        for (_, label, demos, name) in keys {
            let cell = |density: &str| {
                phase_rows
                    .iter()
                    .find(|r| r.label() == label && r.demos == demos && r.density == density)
                    .map_or("-".to_string(), |r| {
                        mean_se_text(r.win_rate, r.win_rate_se, r.seeds)
                    })
            };
            let all = phase_rows
                .iter()
                .find(|r| r.label() == label && r.demos == demos && r.density == "all");
            let _ = writeln!(
                md,
                "| {name} | {demos} | {} | {} | {} | {} | {} | {} |",
                cell("sparse"),
                cell("medium"),
                cell("dense"),
                cell("all"),
                all.map_or("-".into(), |r| format!("{:.3}", r.regret)),
                all.map_or(0, |r| r.seeds)
            );
        }
        let _ = writeln!(md);
    }
    let reductions = regret_reductions(rows);
    if !reductions.is_empty() {
        let _ = writeln!(
            md,
            "## Zero-shot on the test preferences

Regret (mean ± standard error over seeds), reward variance, and the regret reduction against LC-RL (paper, real robot: 59.4% Masked IRL oracle, 44.8% Masked IRL LLM).
"
        );
        let _ = writeln!(
            md,
            "| method | demos | win rate | reward variance | regret | regret vs LC-RL |\n|---|---|---|---|---|---|"
        );
        for (r, reduction) in reductions {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} |",
                r.display(&names),
                r.demos,
                mean_se_text(r.win_rate, r.win_rate_se, r.seeds),
                r.reward_variance.map_or("-".into(), |v| if r.seeds < 2 {
                    format!("{v:.2e}")
                } else {
                    format!("{v:.2e} ± {:.1e}", r.reward_variance_se)
                }),
                mean_se_text(r.regret, r.regret_se, r.seeds),
                reduction.map_or("-".into(), |x| format!("{:+.1}%", -100.0 * x))
            );
        }
        let _ = writeln!(md);
    }
    md.push_str(&efficiency::markdown(efficiency));
    md.push_str(&crate::analysis::curves::markdown(results));
    md.push_str(&crate::analysis::reliability::markdown(improvements));
    let skipped: BTreeMap<(MethodId, String), usize> = planned
        .iter()
        .filter_map(|p| {
            p.skipped
                .as_ref()
                .map(|why| ((p.spec.method, why.clone()), 1))
        })
        .fold(BTreeMap::new(), |mut m, (k, n)| {
            *m.entry(k).or_insert(0) += n;
            m
        });
    if !skipped.is_empty() {
        let _ = writeln!(md, "## Skipped\n");
        for ((method, why), n) in skipped {
            let _ = writeln!(md, "- {method}: {n} runs skipped: {why}");
        }
        let _ = writeln!(md);
    }
    let missing: Vec<&PlannedRun> = planned
        .iter()
        .filter(|p| p.skipped.is_none() && !finished.contains(p.id.as_str()))
        .collect();
    if !missing.is_empty() || !unreadable.is_empty() {
        let _ = writeln!(md, "## Missing\n");
        for p in &missing {
            let _ = writeln!(md, "- {} ({})", p.id, p.spec.describe());
        }
        for (path, why) in unreadable {
            let _ = writeln!(md, "- unreadable {}: {why}", path.display());
        }
        let _ = writeln!(md);
    }
    md
}

/// The learner versions `results` were made with and how many runs each made, sorted:
/// `0.1.0 7b99b2f4c755 (45 runs)`, `0.1.0 (commit unknown) (78 runs)`.
pub fn learner_versions(results: &[RunResult]) -> String {
    let mut versions: Vec<(String, usize)> = Vec::new();
    for r in results {
        let v = r.learner_version();
        match versions.iter_mut().find(|(k, _)| *k == v) {
            Some((_, n)) => *n += 1,
            None => versions.push((v, 1)),
        }
    }
    versions.sort();
    versions
        .iter()
        .map(|(v, n)| format!("`{v}` ({n} runs)"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// What `report` found.
#[derive(Debug)]
pub struct ReportOutcome {
    /// Finished runs in the tables.
    pub runs: usize,
    /// Planned runs with no result (not skipped).
    pub missing: Vec<String>,
    /// The summary rows.
    pub rows: Vec<SummaryRow>,
    /// Data factors and areas (sweeps with 3 or more demonstration counts).
    pub efficiency: SampleEfficiency,
}

/// A directory of several worlds: each world's report, then the orderings across them
/// (`analysis::worlds`). The outcome sums the worlds' runs and missing runs; its rows and
/// efficiency are empty (each world's are in its own directory).
fn report_worlds(results: &Path, worlds: &crate::records::Worlds) -> Result<ReportOutcome> {
    let mut outcome = ReportOutcome {
        runs: 0,
        missing: Vec::new(),
        rows: Vec::new(),
        efficiency: SampleEfficiency::default(),
    };
    for (_, dir) in &worlds.worlds {
        let dir = results.join(dir);
        let o = report(&dir).with_context(|| format!("reporting the world {}", dir.display()))?;
        outcome.runs += o.runs;
        outcome.missing.extend(o.missing);
    }
    crate::analysis::worlds::write(results, worlds)?;
    Ok(outcome)
}

/// The zero-shot rows (all preferences) of runs without fine-tuning, each with its regret
/// reduction against LC-RL at the same demonstration count ((LC-RL - method) / LC-RL; `None` for
/// LC-RL itself or without an LC-RL row).
pub fn regret_reductions(rows: &[SummaryRow]) -> Vec<(SummaryRow, Option<f64>)> {
    let zero_shot_only = |r: &SummaryRow| {
        !rows
            .iter()
            .any(|o| o.phase == EvalPhase::Finetuned && o.method == r.method && o.demos == r.demos)
    };
    let mut out: Vec<&SummaryRow> = rows
        .iter()
        .filter(|r| r.phase == EvalPhase::ZeroShot && r.density == "all" && zero_shot_only(r))
        .collect();
    out.sort_by_key(|r| (r.demos, method_rank(&r.method), r.label()));
    out.iter()
        .map(|r| {
            let lcrl = out.iter().find(|o| {
                o.method.info().is_unmasked_baseline()
                    && o.demos == r.demos
                    && o.instructions == r.instructions
            });
            let reduction = lcrl
                .filter(|l| l.method != r.method && l.regret > 0.0)
                .map(|l| (l.regret - r.regret) / l.regret);
            ((*r).clone(), reduction)
        })
        .collect()
}

/// Rebuilds `tables/`, `figures/` and `summary.md` of `results` from its result files (and
/// `plan.json`, when present, for the skipped and missing runs).
pub fn report(results: &Path) -> Result<ReportOutcome> {
    if !results.is_dir() {
        anyhow::bail!("{} is not a results directory", results.display());
    }
    if let Some(worlds) = crate::records::Worlds::read(results)? {
        return report_worlds(results, &worlds);
    }
    let (runs, unreadable) = load_results(results)?;
    for (path, why) in &unreadable {
        eprintln!("warning: skipping {}: {why}", path.display());
    }
    let plan_path = results.join("plan.json");
    let planned: Vec<PlannedRun> = if plan_path.exists() {
        let text = std::fs::read_to_string(&plan_path)
            .with_context(|| format!("reading {}", plan_path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", plan_path.display()))?
    } else {
        Vec::new()
    };
    let tables = results.join("tables");
    std::fs::create_dir_all(&tables).with_context(|| format!("creating {}", tables.display()))?;
    let mut long = long_table(&runs)?;
    let mut summary = summary_table(&long)?;
    write_frame(&mut long, &tables.join("runs_long"))?;
    write_frame(&mut summary, &tables.join("summary"))?;
    if let Some(mut curves) = crate::analysis::curves::curve_table(&runs)? {
        write_frame(&mut curves, &tables.join("curves"))?;
    }
    let reliability = crate::analysis::reliability::method_runs(&runs);
    let improvements = crate::analysis::reliability::improvements(&reliability);
    if let Some((mut profiles, mut improvement)) =
        crate::analysis::reliability::tables(&reliability, &improvements)?
    {
        write_frame(&mut profiles, &tables.join("profiles"))?;
        write_frame(&mut improvement, &tables.join("improvement"))?;
    }
    let rows = summary_rows(&summary)?;
    let sample_efficiency = efficiency::sample_efficiency(&efficiency::demo_curves(&runs));
    let md = markdown(
        &rows,
        &planned,
        &runs,
        &unreadable,
        &sample_efficiency,
        &improvements,
    );
    mirl_learn::write_atomically(&results.join("summary.md"), md.as_bytes())?;
    figures::fig3(&rows, &results.join("figures"))?;
    figures::mask_noise(&rows, &results.join("figures"))?;
    figures::fig4(&rows, &results.join("figures"))?;
    figures::fig5(&regret_reductions(&rows), &results.join("figures"))?;
    figures::curves(
        &crate::analysis::curves::mean_curves(&runs),
        &results.join("figures"),
    )?;
    figures::profiles(&reliability, &results.join("figures"))?;
    let finished: HashSet<&str> = runs.iter().map(|r| r.id.as_str()).collect();
    let missing: Vec<String> = planned
        .iter()
        .filter(|p| p.skipped.is_none() && !finished.contains(p.id.as_str()))
        .map(|p| p.id.clone())
        .collect();
    write_json(&results.join("tables").join("missing.json"), &missing)?;
    Ok(ReportOutcome {
        runs: runs.len(),
        missing,
        rows,
        efficiency: sample_efficiency,
    })
}
