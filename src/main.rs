//! `mirl`: the command-line interface of the masked-irl harness.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use masked_irl::scenario::Scenario;
use masked_irl::{inspect, training};
use mirl_sim::dataset::{Dataset, check_output_dir};
use mirl_sim::robot::PandaModel;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Parser)]
#[command(name = "mirl", version, about = "Masked IRL benchmark harness")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate a scenario's dataset (training set, split, test pairs, demonstrations).
    Generate {
        /// Scenario TOML; the built-in scenarios/paper.toml when omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Output directory (must not exist or be empty).
        #[arg(long)]
        out: PathBuf,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// A robot URDF to use instead of the built-in Panda.
        #[arg(long)]
        urdf: Option<PathBuf>,
    },
    /// Train one method with the scenario's protocol (pretrain, evaluate, fine-tune, evaluate).
    Train(training::TrainOptions),
    /// Import trajectories recorded elsewhere into a dataset directory (`real-robot`: the
    /// release's real-robot files; `states19`: states.npy (N,21,19), optional joints.npy,
    /// description.json with train, test_pairs, demos, table_height).
    Import {
        /// `real-robot` or `states19`.
        #[arg(long)]
        layout: mirl_sim::import::Layout,
        /// Directory holding the layout's files.
        dir: PathBuf,
        /// Output dataset directory (must not exist or be empty).
        #[arg(long)]
        out: PathBuf,
    },
    /// Evaluate a trained run's model on a dataset's test set.
    Eval {
        /// Run directory written by `mirl train`.
        #[arg(long)]
        model: PathBuf,
        /// Dataset directory.
        #[arg(long)]
        data: PathBuf,
        /// Also write the metrics as JSON here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Write or extend an embedding table of instructions.
    Embed {
        /// Encoder: hash, or minilm (needs a build with `--features minilm`).
        #[arg(long)]
        encoder: String,
        /// all-MiniLM-L6-v2 model directory (model.safetensors, vocab.txt); default
        /// $MIRL_MINILM_MODEL.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Table stem (writes STEM.npy and STEM.json).
        #[arg(long)]
        table: PathBuf,
        /// Extra instructions to add.
        #[arg(long)]
        add: Vec<String>,
    },
    /// Run every run of a scenario's [sweep] (skipping finished ones), then write the tables,
    /// summary.md and figures into RESULTS.
    Sweep {
        /// Scenario TOML; the built-in scenarios/paper.toml when omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Results directory (created if needed; reused to resume).
        #[arg(long)]
        out: PathBuf,
        /// Instead of running, write a Slurm job array (manifest.jsonl, sweep.sbatch) into DIR.
        #[arg(long)]
        emit_slurm: Option<PathBuf>,
        /// Most array tasks running at once (the %P of --array).
        #[arg(long, default_value_t = 16)]
        max_parallel: usize,
    },
    /// The CI regression gate: run a scenario's sweep (or read `--results`) and test its win
    /// rates, orderings and cost spreads against a committed baseline (fails on a regression);
    /// reports whether every number equals the baseline bit for bit.
    Check {
        /// Scenario TOML (e.g. scenarios/ci.toml).
        #[arg(long)]
        scenario: PathBuf,
        /// Baseline directory (holds baseline.json).
        #[arg(long)]
        baseline: PathBuf,
        /// Results directory of the sweep; finished runs in it are reused (default
        /// target/mirl-check-<scenario name>, emptied first).
        #[arg(long, conflicts_with = "results")]
        out: Option<PathBuf>,
        /// Check the result files already in this directory (e.g. from a Slurm sweep) instead
        /// of running the sweep.
        #[arg(long)]
        results: Option<PathBuf>,
        /// Write the baseline from this sweep instead of checking against it.
        #[arg(long, requires = "reason")]
        write_baseline: bool,
        /// Why the baseline is rewritten (recorded in it with the commit and scenario hash).
        #[arg(long, requires = "write_baseline")]
        reason: Option<String>,
    },
    /// Run one task of a Slurm manifest written by `mirl sweep --emit-slurm`.
    RunTask {
        /// The manifest (manifest.jsonl).
        #[arg(long)]
        manifest: PathBuf,
        /// The task's index ($SLURM_ARRAY_TASK_ID).
        #[arg(long)]
        index: usize,
    },
    /// Rebuild the tables, summary.md and figures of a results directory from its result files.
    Report {
        /// Results directory written by `mirl sweep`.
        results: PathBuf,
    },
    /// Ask an LLM (or its cache) for state masks or clarified instructions.
    Llm {
        #[command(subcommand)]
        command: LlmCommand,
    },
    /// Table I: mask precision, recall and F1 for clear, ambiguous and disambiguated
    /// instructions, and instruction accuracy, from every source available.
    Table1 {
        /// Dataset whose demonstrations are disambiguated (e.g. from `mirl generate`).
        #[arg(long)]
        data: PathBuf,
        /// Demonstrations per preference and ambiguity style.
        #[arg(long, default_value_t = 10)]
        demos: usize,
        /// Output directory (table1.md, table1.csv, table1.json).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        llm: masked_irl::language::LlmOptions,
    },
    /// Print a dataset's statistics, verify its checksums and draw a top view of one
    /// object configuration.
    Inspect {
        /// Dataset directory written by `mirl generate`.
        dir: PathBuf,
        /// Training object configuration to draw.
        #[arg(long, default_value_t = 0)]
        config: usize,
        /// Where to write the PNG (default DIR/topview-config-<N>.png).
        #[arg(long)]
        png: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum LlmCommand {
    /// Masks of every preference's instruction in a style, one release-format file per round.
    Masks {
        /// clear (all 242 preferences), omit-referent or omit-expression (the six RQ2 ones).
        #[arg(long, default_value = "clear")]
        style: String,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        llm: masked_irl::language::LlmOptions,
    },
    /// Clarify the RQ2 ambiguous instructions given a dataset's demonstrations.
    Disambiguate {
        /// Dataset directory.
        #[arg(long)]
        data: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        llm: masked_irl::language::LlmOptions,
    },
}

fn generate(
    scenario: Option<PathBuf>,
    out: PathBuf,
    seed: Option<u64>,
    urdf: Option<PathBuf>,
) -> Result<()> {
    let mut scenario = masked_irl::training::load_scenario(&scenario)?;
    if let Some(seed) = seed {
        scenario.seed = seed;
    }
    check_output_dir(&out)?;
    let model = match &urdf {
        Some(p) => PandaModel::from_urdf_file(p)?,
        None => PandaModel::new()?,
    };
    let start = Instant::now();
    let dataset = masked_irl::sweep::generate_with_progress(&model, &scenario)?;
    let elapsed = start.elapsed();
    let scenario_json = serde_json::to_value(&scenario).context("recording the scenario")?;
    dataset.write(&out, &scenario_json)?;
    let n = dataset.train.len() + dataset.test.len();
    println!(
        "wrote {} ({} training + {} test trajectories) in {:.2} s ({:.3} ms per trajectory); IK success rate {:.1}%",
        out.display(),
        dataset.train.len(),
        dataset.test.len(),
        elapsed.as_secs_f64(),
        1e3 * elapsed.as_secs_f64() / n as f64,
        100.0 * {
            let mut s = dataset.train.stats;
            s.merge(&dataset.test.stats);
            s.ik_success_rate()
        }
    );
    Ok(())
}

fn import(layout: mirl_sim::import::Layout, dir: &Path, out: &Path) -> Result<()> {
    check_output_dir(out)?;
    let dataset = mirl_sim::import::import(layout, dir)
        .with_context(|| format!("importing {} as {}", dir.display(), layout.name()))?;
    let record = serde_json::json!({ "import": { "layout": layout.name(), "dir": dir } });
    dataset.write(out, &record)?;
    let demos: usize = dataset
        .demos
        .preferences
        .iter()
        .map(|p| dataset.demos.of(p).len())
        .sum();
    println!(
        "wrote {}: {} trajectories ({} train, {} held out), {} test pairs, {} recorded demonstrations of {} preferences",
        out.display(),
        dataset.train.len(),
        dataset.split.train.len(),
        dataset.split.validation.len(),
        dataset.test.len() / 2,
        demos,
        dataset.demos.preferences.len()
    );
    Ok(())
}

fn inspect_dataset(dir: PathBuf, config: usize, png: Option<PathBuf>) -> Result<()> {
    let (dataset, manifest) = Dataset::load(&dir)?;
    print!("{}", inspect::statistics_text(&dir, &dataset, &manifest));
    let png = png.unwrap_or_else(|| dir.join(format!("topview-config-{config}.png")));
    inspect::top_view(&dataset, config, &png)?;
    println!("top view of configuration {config}: {}", png.display());
    Ok(())
}

/// The commit of the working directory's checkout (`-dirty` with uncommitted changes to tracked
/// files), or why it is unknown.
fn git_commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "HEAD"]) {
        Some(head) => match git(&["status", "--porcelain", "--untracked-files=no"]) {
            Some(changes) if changes.is_empty() => head,
            _ => format!("{head}-dirty"),
        },
        None => "unknown (not a git checkout)".into(),
    }
}

/// Copies a results directory's record (plan, run files, summary) into a new baseline
/// directory and swaps it in for `baseline`, so that a failure leaves the old one whole.
fn write_baseline(
    baseline_dir: &Path,
    results: &Path,
    baseline: &masked_irl::check::Baseline,
) -> Result<()> {
    let parent = baseline_dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let name = baseline_dir
        .file_name()
        .context("the baseline directory needs a name")?
        .to_string_lossy()
        .to_string();
    let staged = parent.join(format!(".{name}.new-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staged);
    std::fs::create_dir_all(staged.join("runs"))
        .with_context(|| format!("creating {}", staged.display()))?;
    let copy = |from: &Path, to: &Path| -> Result<()> {
        std::fs::copy(from, to)
            .map(|_| ())
            .with_context(|| format!("copying {} to {}", from.display(), to.display()))
    };
    copy(&results.join("plan.json"), &staged.join("plan.json"))?;
    copy(&results.join("summary.md"), &staged.join("summary.md"))?;
    std::fs::create_dir_all(staged.join("tables"))?;
    copy(
        &results.join("tables/summary.csv"),
        &staged.join("tables/summary.csv"),
    )?;
    let runs = results.join("runs");
    for e in std::fs::read_dir(&runs).with_context(|| format!("listing {}", runs.display()))? {
        let p = e?.path();
        if p.extension().is_some_and(|x| x == "json") {
            copy(
                &p,
                &staged
                    .join("runs")
                    .join(p.file_name().context("a file name")?),
            )?;
        }
    }
    masked_irl::results::write_json(&staged.join("baseline.json"), baseline)?;
    let old = parent.join(format!(".{name}.old-{}", std::process::id()));
    if baseline_dir.exists() {
        std::fs::rename(baseline_dir, &old)
            .with_context(|| format!("moving the old baseline {} aside", baseline_dir.display()))?;
    }
    std::fs::rename(&staged, baseline_dir)
        .with_context(|| format!("moving the new baseline to {}", baseline_dir.display()))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

fn check(
    scenario: &Path,
    baseline: &Path,
    out: Option<PathBuf>,
    results: Option<PathBuf>,
    reason: Option<String>,
) -> Result<()> {
    use masked_irl::check;
    let name = Scenario::from_file(scenario)?.name;
    let scenario_sha256 = masked_irl::results::file_sha256(scenario)?;
    let dir = match results {
        Some(dir) => dir,
        None => {
            // The default directory is the check's own scratch: emptied first, so that a rerun
            // after a code change does not reuse the runs of the code before it.
            let out = match out {
                Some(out) => out,
                None => {
                    let out = PathBuf::from(format!("target/mirl-check-{name}"));
                    if out.exists() {
                        std::fs::remove_dir_all(&out)
                            .with_context(|| format!("emptying {}", out.display()))?;
                    }
                    out
                }
            };
            let started = Instant::now();
            masked_irl::sweep::sweep(Some(scenario), &out)?;
            eprintln!(
                "sweep of {name} finished in {:.0} s",
                started.elapsed().as_secs_f64()
            );
            out
        }
    };
    let (runs, unreadable) = masked_irl::results::load_results(&dir)?;
    if let Some((path, why)) = unreadable.first() {
        bail!(
            "{} result files in {} are unreadable, e.g. {}: {why}",
            unreadable.len(),
            dir.display(),
            path.display()
        );
    }
    if runs.is_empty() {
        bail!("no result files in {}", dir.join("runs").display());
    }
    if let Some(r) = runs.iter().find(|r| r.spec.scenario != name) {
        bail!(
            "{} holds runs of scenario {:?} (run {}), not {name:?}",
            dir.display(),
            r.spec.scenario,
            r.id
        );
    }
    if let Some(reason) = reason {
        if reason.trim().is_empty() {
            bail!("--reason must say why the baseline is rewritten");
        }
        masked_irl::report::report(&dir)?;
        let provenance = check::Provenance {
            scenario: name,
            scenario_sha256,
            commit: git_commit(),
            reason,
            platform: check::platform(),
        };
        let b = check::build_baseline(provenance, check::GateRule::default(), &runs)?;
        let report = check::evaluate(&b, &runs, &b.scenario_sha256, &b.platform);
        print!("{}", report.render());
        write_baseline(baseline, &dir, &b)?;
        println!(
            "baseline of {} cells, {} orderings and {} runs written to {} (commit {})",
            b.cells.len(),
            b.orderings.len(),
            b.runs.len(),
            baseline.display(),
            b.commit
        );
        return Ok(());
    }
    let b = check::load_baseline(baseline)?;
    if b.scenario != name {
        bail!(
            "the baseline was measured with scenario {:?}, not {name:?}",
            b.scenario
        );
    }
    let report = check::evaluate(&b, &runs, &scenario_sha256, &check::platform());
    print!("{}", report.render());
    if !report.passed() {
        bail!("win-rate regression against {}", baseline.display());
    }
    Ok(())
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Generate {
            scenario,
            out,
            seed,
            urdf,
        } => generate(scenario, out, seed, urdf),
        Command::Inspect { dir, config, png } => inspect_dataset(dir, config, png),
        Command::Train(options) => training::train(options),
        Command::Import { layout, dir, out } => import(layout, &dir, &out),
        Command::Eval { model, data, out } => training::eval(&model, &data, out.as_deref()),
        Command::Sweep {
            scenario,
            out,
            emit_slurm: Some(dir),
            max_parallel,
        } => {
            let n = masked_irl::sweep::emit_slurm(scenario.as_deref(), &out, &dir, max_parallel)?;
            println!(
                "{n} tasks in {}; submit with `sbatch {}`, then `mirl report {}`",
                dir.join("manifest.jsonl").display(),
                dir.join("sweep.sbatch").display(),
                out.display()
            );
            Ok(())
        }
        Command::Check {
            scenario,
            baseline,
            out,
            results,
            write_baseline,
            reason,
        } => check(
            &scenario,
            &baseline,
            out,
            results,
            reason.filter(|_| write_baseline),
        ),
        Command::RunTask { manifest, index } => {
            println!("{}", masked_irl::sweep::run_task(&manifest, index)?);
            Ok(())
        }
        Command::Sweep { scenario, out, .. } => {
            let o = masked_irl::sweep::sweep(scenario.as_deref(), &out)?;
            println!(
                "{} runs run, {} reused, {} skipped; tables, summary.md and figures in {}",
                o.ran,
                o.reused,
                o.skipped,
                out.display()
            );
            Ok(())
        }
        Command::Report { results } => {
            let o = masked_irl::report::report(&results)?;
            print!("{}", masked_irl::efficiency::markdown(&o.efficiency));
            println!(
                "{} runs in the tables, {} planned runs missing; summary in {}",
                o.runs,
                o.missing.len(),
                results.join("summary.md").display()
            );
            Ok(())
        }
        Command::Llm {
            command: LlmCommand::Masks { style, out, llm },
        } => masked_irl::language::llm_masks(&llm, &style, &out),
        Command::Llm {
            command: LlmCommand::Disambiguate { data, out, llm },
        } => masked_irl::language::llm_disambiguate(&llm, &data, &out),
        Command::Table1 {
            data,
            demos,
            out,
            llm,
        } => {
            let t = masked_irl::language::table1(&data, &llm, demos, &out)?;
            print!("{}", masked_irl::language::markdown(&t));
            println!("\nwritten to {}", out.join("table1.md").display());
            Ok(())
        }
        Command::Embed {
            encoder,
            model,
            table,
            add,
        } => training::embed(&encoder, model.as_deref(), &table, &add),
    }
}
