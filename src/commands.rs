//! Every command of `mirl`, each a thin layer over the library modules that do its work
//! (`run::sweep`, `gate`, `analysis`, `language`, ...): what it prints, and its defaults.
//! `main.rs` holds the argument definitions and one call per command.

use crate::analysis::inspect;
use crate::records::RunSpec;
use crate::run::{Progress, TrainingProgress};
use crate::run::{load_dataset, load_scenario, make_encoder};
use crate::scenario::{EncoderChoice, MaskNoise, RecordedFile};
use anyhow::{Context, Result, bail};
use mirl_lang::encoder::{EmbeddingTable, HashEncoder, LanguageEncoder};
use mirl_learn::instructions::InstructionKind;
use mirl_learn::method::{MaskOrigin, MaskRole, MethodFamily, MethodId};
use mirl_learn::model::RewardModel;
use mirl_learn::phase::EvalPhase;
use mirl_learn::protocol::{Learner, PhaseReport, PreferenceSplit, TrainSettings};
use mirl_sim::dataset::{Dataset, check_output_dir};
use mirl_sim::preferences::{Density, InstructionStyle, Preference};
use mirl_sim::robot::PandaModel;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Everything needed to rebuild a run's learner, recorded as `run.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    /// Scenario name.
    pub scenario: String,
    /// Scenario file (if any).
    pub scenario_file: Option<PathBuf>,
    /// The dataset directory trained on.
    pub data: PathBuf,
    /// The method (its settings are the spec's).
    pub method: MethodId,
    /// Training settings (seed, epochs, demos, ...).
    pub settings: TrainSettings,
    /// Encoder used.
    pub encoder: EncoderChoice,
    /// Embedding table for `minilm`.
    pub embedding_table: Option<PathBuf>,
    /// Train preference keys.
    pub train_preferences: Vec<String>,
    /// Test preference keys.
    pub test_preferences: Vec<String>,
    /// Version of the harness.
    pub crate_version: String,
    /// The run's id: the id `mirl sweep` gives the same run.
    pub run_id: String,
    /// The run as planned, from which `mirl eval` reassembles its parts (method, masks,
    /// instruction labelling).
    pub spec: RunSpec,
}

/// The command line's parser of a method id: the registry's ids as its possible values (listed
/// by `--help`, and by the error an unknown id gives).
pub fn registered_method() -> impl clap::builder::TypedValueParser<Value = MethodId> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(mirl_learn::method::registered_ids())
        .map(|id: String| MethodId::parse(&id).expect("a possible value is a registered id"))
}

/// `mirl methods`: every registered method, one line each (id, family, mask role and origin,
/// conditioning, name), in the order tables and figures list them.
pub fn methods() {
    println!(
        "{:<22} {:<17} {:<9} {:<7} {:<9} name",
        "id", "family", "masks", "from", "language"
    );
    for m in mirl_learn::method::registered() {
        let i = m.info();
        let family = match i.family {
            MethodFamily::Paper => "paper",
            MethodFamily::ReleaseAblation => "release ablation",
            MethodFamily::Added => "added",
        };
        let role = match i.role {
            MaskRole::None => "none",
            MaskRole::Explicit => "explicit",
            MaskRole::Implicit => "implicit",
        };
        let origin = match i.origin {
            MaskOrigin::None => "-",
            MaskOrigin::Oracle => "oracle",
            MaskOrigin::Llm => "llm",
        };
        let language = match i.conditioning {
            mirl_learn::model::Conditioning::Language => "FiLM",
            mirl_learn::model::Conditioning::None => "none",
        };
        println!(
            "{:<22} {family:<17} {role:<9} {origin:<7} {language:<9} {}",
            m.as_str(),
            i.name
        );
    }
}

/// Options of `mirl train`.
#[derive(Debug, clap::Args)]
pub struct TrainOptions {
    /// Scenario TOML; the built-in scenarios/paper.toml when omitted.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Dataset directory written by `mirl generate`.
    #[arg(long)]
    pub data: PathBuf,
    /// A registered method (`mirl methods` describes each): the paper's five, the release's
    /// no-language ablations and the methods added to the harness.
    #[arg(long, value_parser = registered_method())]
    pub method: MethodId,
    /// Demonstrations per preference (overrides the scenario).
    #[arg(long)]
    pub demos: Option<usize>,
    /// Training seed (overrides the scenario).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Pretraining epochs (overrides the scenario).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Fine-tuning epochs (overrides the scenario).
    #[arg(long)]
    pub finetune_epochs: Option<usize>,
    /// Recorded LLM masks (default: the scenario's training.llm_masks, else the release's
    /// reference/llm/gpt4o_masks_clear.json, or under MIRL_REFERENCE_DATA when it is set).
    #[arg(long)]
    pub llm_masks: Option<PathBuf>,
    /// Lambda of the implicit-mask methods (overrides the scenario).
    #[arg(long)]
    pub lambda: Option<f32>,
    /// Instructions of the demonstrations: clear, ambiguous or disambiguated (overrides the
    /// scenario).
    #[arg(long)]
    pub instructions: Option<String>,
    /// Corrupt the oracle masks: "FALSE_POSITIVE,FALSE_NEGATIVE" rates (oracle-mask methods).
    #[arg(long)]
    pub mask_noise: Option<String>,
    /// Run directory to create (must not exist or be empty).
    #[arg(long)]
    pub out: PathBuf,
}

fn print_reports(reports: &[PhaseReport]) {
    println!(
        "{:<10} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10}",
        "phase", "prefs", "win", "sparse", "medium", "dense", "regret", "variance"
    );
    for r in reports {
        let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
        let d = |density| r.density_win_rate(density);
        println!(
            "{:<10} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10}",
            r.phase,
            r.overall.preferences,
            fmt(Some(r.overall.win_rate)),
            fmt(d(Density::Sparse)),
            fmt(d(Density::Medium)),
            fmt(d(Density::Dense)),
            fmt(Some(r.overall.regret)),
            r.overall
                .reward_variance
                .map_or("-".into(), |v| format!("{v:.5}"))
        );
    }
}

/// The run `mirl train`'s options pick (see [`crate::run::RunChoice`]).
fn run_choice(opts: &TrainOptions) -> Result<crate::run::RunChoice> {
    let instructions = match opts.instructions.as_deref() {
        None => None,
        Some("clear") => Some(InstructionKind::Clear),
        Some("ambiguous") => Some(InstructionKind::Ambiguous),
        Some("disambiguated") => Some(InstructionKind::Disambiguated),
        Some(other) => {
            bail!("--instructions {other:?}: expected clear, ambiguous or disambiguated")
        }
    };
    let mask_noise = match opts.mask_noise.as_deref() {
        None => None,
        Some(text) => {
            let rates: Vec<f64> = text
                .split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<std::result::Result<_, _>>()
                .ok()
                .filter(|r: &Vec<f64>| r.len() == 2 && r.iter().all(|x| (0.0..=1.0).contains(x)))
                .with_context(|| {
                    format!(
                        "--mask-noise {text:?}: expected FALSE_POSITIVE,FALSE_NEGATIVE in [0, 1]"
                    )
                })?;
            Some(MaskNoise {
                false_positive: rates[0],
                false_negative: rates[1],
            })
        }
    };
    Ok(crate::run::RunChoice {
        method: opts.method,
        seed: opts.seed,
        demos: opts.demos,
        lambda: opts.lambda,
        instructions,
        mask_noise,
    })
}

/// `mirl train`: trains one run of the scenario (chosen by the options) with its protocol on a
/// dataset directory into a new run directory.
pub fn train(opts: TrainOptions) -> Result<()> {
    let mut scenario = load_scenario(&opts.scenario)?;
    mirl_sim::dataset::check_output_dir(&opts.out)?;
    if let Some(p) = &opts.llm_masks {
        let p = std::path::absolute(p).with_context(|| format!("resolving {}", p.display()))?;
        scenario.files.llm_masks = RecordedFile::Configured(p);
    }
    // The run as `mirl sweep` plans it; the epoch overrides make it another run (another id).
    let mut spec = crate::run::single_run(&scenario, &run_choice(&opts)?)?;
    if let Some(v) = opts.epochs {
        spec.training.settings.epochs = v;
    }
    if let Some(v) = opts.finetune_epochs {
        spec.training.settings.finetune_epochs = v;
    }
    let settings = spec.training.settings;
    let dataset = load_dataset(&opts.data)?;
    let parts = crate::run::RunParts::new(&spec, &scenario, &dataset)?;
    let learner = parts.learner(&dataset)?;
    let (method, split) = (&parts.method, &parts.split);
    let table = (scenario.training.encoder == EncoderChoice::Minilm)
        .then(|| scenario.files.embedding_table.clone());
    let run_id = spec.id();

    mirl_sim::dataset::write_dir_atomically(&opts.out, |tmp| -> Result<()> {
        let log = std::fs::File::create(tmp.join("log.jsonl")).context("creating log.jsonl")?;
        let mut observer = TrainingProgress::new(
            format!("training {}", method.id),
            settings.epochs + settings.finetune_epochs,
            Some(log),
        );
        let outcome = learner
            .run(&mut observer)
            .with_context(|| format!("training {} on {}", method.id, opts.data.display()))?;
        observer.finish()?;
        outcome
            .pretrained
            .save(&tmp.join("pretrained.safetensors"))?;
        outcome.finetuned.save(&tmp.join("model.safetensors"))?;
        let record = RunRecord {
            scenario: scenario.name.clone(),
            scenario_file: opts.scenario.clone(),
            data: opts.data.clone(),
            method: method.id,
            settings,
            encoder: scenario.training.encoder,
            embedding_table: table.clone(),
            train_preferences: split.train.iter().map(|p| p.key()).collect(),
            test_preferences: split.test.iter().map(|p| p.key()).collect(),
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            run_id: run_id.clone(),
            spec: spec.clone(),
        };
        std::fs::write(
            tmp.join("run.json"),
            serde_json::to_string_pretty(&record)? + "\n",
        )
        .context("writing run.json")?;
        std::fs::write(
            tmp.join("metrics.json"),
            serde_json::to_string_pretty(&outcome.reports)? + "\n",
        )
        .context("writing metrics.json")?;
        print_reports(&outcome.reports);
        Ok(())
    })?;
    println!("run {run_id} written to {}", opts.out.display());
    Ok(())
}

fn keys(list: &[String], what: &str) -> Result<Vec<Preference>> {
    list.iter()
        .enumerate()
        .map(|(i, k)| {
            Preference::from_key(k)
                .with_context(|| format!("run.json {what}[{i}] = {k:?} is not a preference"))
        })
        .collect()
}

/// `mirl eval`: evaluates a run's final model on a dataset's test set.
pub fn eval(run: &Path, data: &Path, out: Option<&Path>) -> Result<()> {
    let path = run.join("run.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let record: RunRecord =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    // The saved parameters, read as the run's method reads them (with or without language).
    let model = RewardModel::load(&run.join("model.safetensors"))?
        .with_conditioning(record.method.info().conditioning);
    let dataset = load_dataset(data)?;
    let split = PreferenceSplit {
        train: keys(&record.train_preferences, "train_preferences")?,
        test: keys(&record.test_preferences, "test_preferences")?,
    };
    let encoder = make_encoder(record.encoder, record.embedding_table.as_deref())?;
    // The run's own parts from its spec: its method and masks, and its demonstrations'
    // instructions, which decide the instructions each preference is evaluated under.
    let scenario = load_scenario(&record.scenario_file)?;
    let parts = crate::run::RunParts::new(&record.spec, &scenario, &dataset)
        .with_context(|| format!("reassembling the run of {}", path.display()))?;
    let learner = Learner::with_labelling(
        &dataset,
        &parts.method,
        encoder.as_ref(),
        &split,
        record.settings,
        &parts.labelling,
    )?;
    let progress = Progress::new(
        format!("evaluating {}", record.method),
        2,
        "preference sets",
    );
    let mut reports = vec![learner.evaluate(&model, EvalPhase::TrainPreferences, &split.train)?];
    progress.inc(1);
    if !split.test.is_empty() {
        reports.push(learner.evaluate(&model, EvalPhase::TestPreferences, &split.test)?);
    }
    progress.inc(1);
    progress.finish();
    print_reports(&reports);
    if let Some(out) = out {
        mirl_learn::write_atomically(
            out,
            (serde_json::to_string_pretty(&reports)? + "\n").as_bytes(),
        )?;
        println!("metrics written to {}", out.display());
    }
    Ok(())
}

/// Every instruction the scenarios use: clear, omit-referent and omit-expression, all preferences.
pub fn scenario_instructions() -> Vec<String> {
    let mut out = Vec::new();
    for style in [
        InstructionStyle::Clear,
        InstructionStyle::OmitReferent,
        InstructionStyle::OmitExpression,
    ] {
        for p in Preference::all() {
            let text = p.instruction(style);
            if !out.contains(&text) {
                out.push(text);
            }
        }
    }
    out
}

/// The encoder `mirl embed` writes a table with, and the checksum of its model file.
fn table_encoder(
    encoder: &str,
    model: Option<&Path>,
) -> Result<(Box<dyn LanguageEncoder>, String)> {
    match encoder {
        "hash" => Ok((Box::new(HashEncoder), String::new())),
        "minilm" => minilm_encoder(model),
        other => bail!("unknown encoder {other:?} (hash, minilm)"),
    }
}

#[cfg(feature = "minilm")]
fn minilm_encoder(model: Option<&Path>) -> Result<(Box<dyn LanguageEncoder>, String)> {
    use mirl_lang::minilm::{MODEL_ENV, MiniLm};
    let dir = match model {
        Some(dir) => dir.to_path_buf(),
        None => std::env::var_os(MODEL_ENV).map(PathBuf::from).with_context(|| {
            format!(
                "the minilm encoder needs its model directory: pass --model DIR or set {MODEL_ENV} \
                 (scripts/fetch-minilm.sh DIR downloads it)"
            )
        })?,
    };
    let m = MiniLm::load(&dir)
        .with_context(|| format!("loading all-MiniLM-L6-v2 from {}", dir.display()))?;
    let sha = m.model_sha256().to_string();
    Ok((Box::new(m), sha))
}

#[cfg(not(feature = "minilm"))]
fn minilm_encoder(_model: Option<&Path>) -> Result<(Box<dyn LanguageEncoder>, String)> {
    bail!(
        "this build has no native all-MiniLM-L6-v2 encoder; rebuild with `--features minilm` \
         (the committed table scenarios/embeddings/minilm-l6-v2 needs no rebuild to be read)"
    )
}

/// `mirl embed`: writes (or extends) an embedding table with `encoder`. A new table holds every
/// instruction of [`scenario_instructions`]; an existing one keeps its texts, must come from the
/// same encoder (and model file), and gains `add`.
pub fn embed(encoder: &str, model: Option<&Path>, table: &Path, add: &[String]) -> Result<()> {
    let (enc, sha) = table_encoder(encoder, model)?;
    let mut texts = if table.with_extension("json").exists() {
        let existing = EmbeddingTable::load(table)?;
        let index = existing.index();
        if index.encoder != enc.name() || index.model_sha256 != sha {
            bail!(
                "{} was written by encoder {:?} (model sha256 {:?}); it cannot be extended with {:?} \
                 (model sha256 {sha:?})",
                table.display(),
                index.encoder,
                index.model_sha256,
                enc.name()
            );
        }
        index.texts.clone()
    } else {
        scenario_instructions()
    };
    texts.extend(add.iter().cloned());
    let progress = Progress::new("embedding", texts.len() as u64, "instructions");
    let built = EmbeddingTable::build_with(enc.as_ref(), &texts, &sha, || progress.inc(1))?;
    progress.finish();
    built.save(table)?;
    println!(
        "{} instructions embedded with {} into {}.npy/.json",
        built.index().texts.len(),
        enc.name(),
        table.display()
    );
    Ok(())
}

/// `mirl generate`: a scenario's dataset (optionally from another URDF) into a new directory.
pub fn generate(
    scenario: Option<PathBuf>,
    out: PathBuf,
    seed: Option<u64>,
    urdf: Option<PathBuf>,
) -> Result<()> {
    let mut scenario = crate::run::load_scenario(&scenario)?;
    if let Some(seed) = seed {
        scenario.seed = seed;
    }
    check_output_dir(&out)?;
    let model = match &urdf {
        Some(p) => PandaModel::from_urdf_file(p)?,
        None => PandaModel::new()?,
    };
    let start = Instant::now();
    let dataset = crate::run::generate_with_progress(&model, &scenario)?;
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

/// `mirl import`: trajectories recorded elsewhere into a new dataset directory.
pub fn import(layout: mirl_sim::import::Layout, dir: &Path, out: &Path) -> Result<()> {
    check_output_dir(out)?;
    // The release's own files (the repository's reference/ or MIRL_REFERENCE_DATA's) are
    // checked against their checksums first.
    crate::scenario::reference::verify_if_reference(dir)?;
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

/// `mirl inspect`: a dataset's statistics, checksums and a top view of one configuration.
pub fn inspect_dataset(dir: PathBuf, config: usize, png: Option<PathBuf>) -> Result<()> {
    let (dataset, manifest) = Dataset::load(&dir)?;
    print!("{}", inspect::statistics_text(&dir, &dataset, &manifest));
    let png = png.unwrap_or_else(|| dir.join(format!("topview-config-{config}.png")));
    inspect::top_view(&dataset, config, &png)?;
    println!("top view of configuration {config}: {}", png.display());
    Ok(())
}

/// `mirl sweep`: the scenario's runs into `out` and its report, or, with `emit_slurm`, a Slurm
/// array of the runs still to do.
pub fn sweep(
    scenario: Option<PathBuf>,
    out: &Path,
    emit_slurm: Option<PathBuf>,
    max_parallel: usize,
) -> Result<()> {
    let scenario = load_scenario(&scenario)?;
    if let Some(dir) = emit_slurm {
        let n = crate::run::emit_slurm(&scenario, out, &dir, max_parallel)?;
        println!(
            "{n} tasks in {}; submit with `sbatch {}`, then `mirl report {}`",
            dir.join("manifest.jsonl").display(),
            dir.join("sweep.sbatch").display(),
            out.display()
        );
        return Ok(());
    }
    let o = crate::run::sweep(&scenario, out)?;
    crate::analysis::report::report(out)?;
    o.check_failures()?;
    println!(
        "{} runs run, {} reused, {} skipped; tables, summary.md and figures in {}",
        o.ran,
        o.reused,
        o.skipped,
        out.display()
    );
    Ok(())
}

/// `mirl compare`: a method against the paper's five; prints the summary line and where the
/// files went.
pub fn compare(
    method: MethodId,
    runs: &Path,
    baseline: &Path,
    margin: Option<f64>,
    out: &Path,
) -> Result<()> {
    let c = crate::analysis::compare::run(method, runs, baseline, margin, out)?;
    let md = c.markdown();
    if let Some(last) = md.lines().rev().find(|l| !l.is_empty()) {
        println!("{method} against the paper's methods: {last}");
    }
    println!("written to {}", out.display());
    Ok(())
}

/// `mirl check`: the CI gate, whose report is its output.
pub use crate::gate::run as check;

/// `mirl run-task`: one task of a Slurm manifest.
pub fn run_task(manifest: &Path, index: usize) -> Result<()> {
    println!("{}", crate::run::run_task(manifest, index)?);
    Ok(())
}

/// `mirl report`: a results directory's tables, summary and figures from its run files.
pub fn report(results: &Path) -> Result<()> {
    let o = crate::analysis::report::report(results)?;
    print!("{}", crate::analysis::efficiency::markdown(&o.efficiency));
    println!(
        "{} runs in the tables, {} planned runs missing; summary in {}",
        o.runs,
        o.missing.len(),
        results.join("summary.md").display()
    );
    Ok(())
}

/// `mirl claims`: the paper's claims judged from the committed results under `results`.
pub fn claims(results: &Path, out: Option<PathBuf>) -> Result<()> {
    let out = out.unwrap_or_else(|| crate::analysis::claims::default_out(results));
    let md = crate::analysis::claims::write_claims(results, &out)
        .with_context(|| format!("checking the claims against {}", results.display()))?;
    print!("{md}");
    println!("written to {}", out.display());
    Ok(())
}

/// `mirl conformance`: a results directory's real-robot runs against the reference class's
/// runs over seeds (`fixture`, default `$MIRL_REFERENCE_DATA/release-trainer-real-seeds`).
pub fn conformance(results: &Path, fixture: Option<PathBuf>, out: &Path) -> Result<()> {
    let fixture = match fixture {
        Some(f) => f,
        None => PathBuf::from(std::env::var_os("MIRL_REFERENCE_DATA").context(
            "no --fixture and MIRL_REFERENCE_DATA is not set (the fixture is \
             release-trainer-real-seeds/ of the reference data)",
        )?)
        .join("release-trainer-real-seeds"),
    };
    let md = crate::analysis::conformance::write(results, &fixture, out)
        .with_context(|| format!("comparing {} with {}", results.display(), fixture.display()))?;
    print!("{md}");
    println!("written to {}", out.display());
    Ok(())
}

/// `mirl llm masks` and `mirl llm disambiguate`: the LLM's masks of every instruction of a
/// style, and its clarifications of the RQ2 ambiguous instructions.
pub use crate::language::{llm_disambiguate, llm_masks};

/// `mirl table1`: Table I from the recorded (or asked) LLM outputs.
pub fn table1(data: &Path, llm: &crate::run::LlmOptions, demos: usize, out: &Path) -> Result<()> {
    let t = crate::language::table1(data, llm, demos, out)?;
    print!("{}", crate::language::markdown(&t));
    println!("\nwritten to {}", out.join("table1.md").display());
    Ok(())
}
