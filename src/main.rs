//! `mirl`: the command-line interface of the masked-irl harness. Argument definitions and dispatch only: every command's work is in the library
//! (`masked_irl::commands` and the modules it calls).

use anyhow::Result;
use clap::{Parser, Subcommand};
use masked_irl::commands;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "mirl", version, about = "Masked IRL benchmark harness")]
struct Cli {
    /// Print no progress (a bar on a terminal, plain lines at a bounded rate otherwise).
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate a scenario's dataset into OUT (training set, split, test pairs, demonstrations,
    /// a manifest with every file's checksum).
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
    /// List the registered methods (the ids `--method`, `sweep.methods` and run files take):
    /// id, family (paper, release ablation, added), how masks are used and where they come
    /// from, language conditioning, name.
    Methods,
    /// Train one method on a dataset with the scenario's protocol (pretrain, evaluate,
    /// fine-tune, evaluate); writes OUT/model.safetensors, run.json, metrics.json and log.jsonl.
    Train(commands::TrainOptions),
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
    /// Evaluate a trained run's model (`mirl train`'s OUT) on a dataset's test set; prints the
    /// metrics per preference set and writes them as JSON with --out.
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
    /// Write or extend an embedding table of instructions: a new table embeds every
    /// preference's instructions, an existing one keeps its rows; both add --add's texts, and
    /// write STEM.npy and STEM.json.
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
    /// Run every run of a scenario's [sweep] (skipping finished ones): reads the scenario TOML
    /// and the files it names, writes RESULTS/plan.json, RESULTS/data (the dataset),
    /// RESULTS/runs/<id>.json, then the tables, summary.md and figures into RESULTS.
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
    /// Run one task of a Slurm manifest written by `mirl sweep --emit-slurm`, writing its run
    /// file into the manifest's results directory.
    RunTask {
        /// The manifest (manifest.jsonl).
        #[arg(long)]
        manifest: PathBuf,
        /// The task's index ($SLURM_ARRAY_TASK_ID).
        #[arg(long)]
        index: usize,
    },
    /// Rebuild the tables, summary.md and figures of a results directory from its result files:
    /// reads RESULTS/plan.json and RESULTS/runs/, writes RESULTS/tables/, summary.md and
    /// figures/.
    Report {
        /// Results directory written by `mirl sweep`.
        results: PathBuf,
    },
    /// Check every claim of the paper against the committed results (rq1-protocol, rq1-demos,
    /// rq1-cup, rq2-protocol, rq3, table1, no-language and rq3-no-language under RESULTS, each
    /// its tables/runs_long.csv and runs/) and write the table (RESULTS/CLAIMS.md).
    Claims {
        /// The results root holding rq1-protocol/, rq1-demos/, rq1-cup/, rq2-protocol/, rq3/,
        /// table1/, no-language/ and rq3-no-language/.
        #[arg(long, default_value = "results")]
        results: PathBuf,
        /// Output Markdown (default RESULTS/CLAIMS.md).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Compare a method with the paper's five from committed run files: per Fig. 3 cell (train
    /// after pretraining, test fine-tuned; each density and all) its win rate minus each paper
    /// method's, paired by seed, judged with Holm over the table (CLAIMS.md's "which cells"
    /// rule); refuses runs whose specs differ in anything but the method. Reads RUNS/runs and
    /// BASELINE/runs, writes OUT/compare.md, compare.csv, compare.json and figures/ (Fig. 3).
    Compare {
        /// The method compared (a registered id).
        #[arg(long, value_parser = commands::registered_method())]
        method: mirl_learn::method::MethodId,
        /// Results directory holding its runs.
        #[arg(long)]
        runs: PathBuf,
        /// Results directory holding the paper methods' runs.
        #[arg(long, default_value = "results/rq1-protocol")]
        baseline: PathBuf,
        /// Also judge non-inferiority at this margin (the lower end above -MARGIN).
        #[arg(long)]
        margin: Option<f64>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
    /// Compare a results directory of real-robot runs with the reference trainer's runs over
    /// seeds (release-trainer-real-seeds/runs.json) at every checkpoint: win rates by TOST at
    /// fixed margins, spreads, loss terms; writes results/CONFORMANCE.md.
    Conformance {
        /// Results directory of scenarios/paper-rq3-conformance.toml.
        #[arg(long, default_value = "results/rq3-conformance")]
        results: PathBuf,
        /// The fixture directory (default $MIRL_REFERENCE_DATA/release-trainer-real-seeds).
        #[arg(long)]
        fixture: Option<PathBuf>,
        /// Output Markdown.
        #[arg(long, default_value = "results/CONFORMANCE.md")]
        out: PathBuf,
    },
    /// Ask an LLM (or its cache) for state masks or clarified instructions: reads the
    /// scenario's [llm] table and prompts, writes release-format files into OUT and every
    /// request and reply into the cache.
    Llm {
        #[command(subcommand)]
        command: LlmCommand,
    },
    /// Table I: mask precision, recall and F1 for clear, ambiguous and disambiguated
    /// instructions, and instruction accuracy, from every source available (the release's
    /// recorded outputs in reference/ or MIRL_REFERENCE_DATA, the geometric disambiguator on
    /// DATA, the LLM with --llm); writes OUT/table1.{md,csv,json}.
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
        llm: masked_irl::run::LlmOptions,
    },
    /// Print a dataset's statistics, verify its checksums and draw a top view of one
    /// object configuration (a PNG, DIR/topview-config-<N>.png by default).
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
    /// Masks of every preference's instruction in a style: OUT/masks-<style>-round<r>.json (one
    /// release-format file per round) and OUT/failures.json.
    Masks {
        /// clear (all 242 preferences), omit-referent or omit-expression (the six RQ2 ones).
        #[arg(long, default_value = "clear")]
        style: String,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        llm: masked_irl::run::LlmOptions,
    },
    /// Clarify the RQ2 ambiguous instructions given a dataset's demonstrations (read from DATA):
    /// the clarified commands per query, OUT/disambiguation-round<r>.json per round.
    Disambiguate {
        /// Dataset directory.
        #[arg(long)]
        data: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        llm: masked_irl::run::LlmOptions,
    },
}

/// Long: one match arm per command.
fn main() -> Result<()> {
    let cli = Cli::parse();
    masked_irl::run::set_quiet(cli.quiet);
    match cli.command {
        Command::Generate {
            scenario,
            out,
            seed,
            urdf,
        } => commands::generate(scenario, out, seed, urdf),
        Command::Inspect { dir, config, png } => commands::inspect_dataset(dir, config, png),
        Command::Methods => {
            commands::methods();
            Ok(())
        }
        Command::Train(options) => commands::train(options),
        Command::Import { layout, dir, out } => commands::import(layout, &dir, &out),
        Command::Eval { model, data, out } => commands::eval(&model, &data, out.as_deref()),
        Command::Sweep {
            scenario,
            out,
            emit_slurm,
            max_parallel,
        } => commands::sweep(scenario, &out, emit_slurm, max_parallel),
        Command::Check {
            scenario,
            baseline,
            out,
            results,
            write_baseline,
            reason,
        } => commands::check(
            &scenario,
            &baseline,
            out,
            results,
            reason.filter(|_| write_baseline),
        ),
        Command::RunTask { manifest, index } => commands::run_task(&manifest, index),
        Command::Claims { results, out } => commands::claims(&results, out),
        Command::Conformance {
            results,
            fixture,
            out,
        } => commands::conformance(&results, fixture, &out),
        Command::Report { results } => commands::report(&results),
        Command::Compare {
            method,
            runs,
            baseline,
            margin,
            out,
        } => commands::compare(method, &runs, &baseline, margin, &out),
        Command::Llm {
            command: LlmCommand::Masks { style, out, llm },
        } => commands::llm_masks(&llm, &style, &out),
        Command::Llm {
            command: LlmCommand::Disambiguate { data, out, llm },
        } => commands::llm_disambiguate(&llm, &data, &out),
        Command::Table1 {
            data,
            demos,
            out,
            llm,
        } => commands::table1(&data, &llm, demos, &out),
        Command::Embed {
            encoder,
            model,
            table,
            add,
        } => commands::embed(&encoder, model.as_deref(), &table, &add),
    }
}
