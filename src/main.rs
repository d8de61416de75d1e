//! `mirl`: the command-line interface of the masked-irl harness.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use masked_irl::scenario::Scenario;
use masked_irl::{inspect, training};
use mirl_sim::dataset::{Dataset, check_output_dir};
use mirl_sim::robot::PandaModel;
use std::path::PathBuf;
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
    },
    /// Rebuild the tables, summary.md and figures of a results directory from its result files.
    Report {
        /// Results directory written by `mirl sweep`.
        results: PathBuf,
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

fn load_scenario(path: &Option<PathBuf>) -> Result<Scenario> {
    Ok(match path {
        Some(p) => Scenario::from_file(p)?,
        None => Scenario::builtin(),
    })
}

fn generate(
    scenario: Option<PathBuf>,
    out: PathBuf,
    seed: Option<u64>,
    urdf: Option<PathBuf>,
) -> Result<()> {
    let mut scenario = load_scenario(&scenario)?;
    if let Some(seed) = seed {
        scenario.seed = seed;
    }
    check_output_dir(&out)?;
    let model = match &urdf {
        Some(p) => PandaModel::from_urdf_file(p)?,
        None => PandaModel::new()?,
    };
    let spec = &scenario.dataset;
    let total = spec.configs * spec.pairs_per_config * spec.trajectories_per_pair
        + spec.test_configs * spec.test_pairs_per_config * 2;
    let bar = ProgressBar::new(total as u64).with_style(
        ProgressStyle::with_template(
            "{msg} [{bar:40}] {pos}/{len} trajectories, {elapsed} elapsed, eta {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_message(format!("generating {}", scenario.name));
    let start = Instant::now();
    let dataset = Dataset::generate(&model, spec, scenario.seed, &|n| bar.inc(n))
        .with_context(|| format!("generating the dataset of scenario {}", scenario.name))?;
    bar.finish_and_clear();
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

fn inspect_dataset(dir: PathBuf, config: usize, png: Option<PathBuf>) -> Result<()> {
    let (dataset, manifest) = Dataset::load(&dir)?;
    print!("{}", inspect::statistics_text(&dir, &dataset, &manifest));
    let png = png.unwrap_or_else(|| dir.join(format!("topview-config-{config}.png")));
    inspect::top_view(&dataset, config, &png)?;
    println!("top view of configuration {config}: {}", png.display());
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
        Command::Eval { model, data, out } => training::eval(&model, &data, out.as_deref()),
        Command::Sweep { scenario, out } => {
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
            println!(
                "{} runs in the tables, {} planned runs missing; summary in {}",
                o.runs,
                o.missing.len(),
                results.join("summary.md").display()
            );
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
