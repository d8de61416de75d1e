//! `mirl train`, `mirl eval` and `mirl embed`: one method trained and evaluated with the
//! scenario's protocol, run directories, and embedding tables.

use crate::scenario::{EncoderChoice, Scenario, SplitChoice};
use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use mirl_lang::encoder::{EmbeddingTable, HashEncoder, LanguageEncoder};
use mirl_learn::method::{GPT4O_CLEAR_MASKS, MaskUse, Method};
use mirl_learn::model::RewardModel;
use mirl_learn::train::{Learner, LogEvent, Observer, PhaseReport, PreferenceSplit, TrainSettings};
use mirl_sim::dataset::Dataset;
use mirl_sim::preferences::{Density, InstructionStyle, Preference};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Reference data directory from `$MIRL_REFERENCE_DATA`, if set.
pub fn reference_data() -> Option<PathBuf> {
    std::env::var_os("MIRL_REFERENCE_DATA").map(PathBuf::from)
}

/// The release's simulation preference split, relative to the reference data.
pub const SIM_SPLIT: &str = "splits/sim_preference_split.json";

/// Everything needed to rebuild a run's learner, recorded as `run.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Scenario name.
    pub scenario: String,
    /// Scenario file (if any).
    pub scenario_file: Option<PathBuf>,
    /// The dataset directory trained on.
    pub data: PathBuf,
    /// The method, in full.
    pub method: Method,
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
}

/// The scenario's encoder.
pub fn make_encoder(
    choice: EncoderChoice,
    table: Option<&Path>,
) -> Result<Box<dyn LanguageEncoder>> {
    Ok(match choice {
        EncoderChoice::Hash => Box::new(HashEncoder),
        EncoderChoice::Minilm => {
            let stem = table.context("the minilm encoder needs an embedding table")?;
            Box::new(
                EmbeddingTable::load(stem)
                    .with_context(|| format!("loading the embedding table {}", stem.display()))?,
            )
        }
    })
}

/// The embedding table stem of a scenario (relative to its file, or to the built-in scenarios).
pub fn table_path(scenario: &Scenario, file: Option<&Path>) -> PathBuf {
    let base = file
        .and_then(|f| f.parent())
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios"));
    base.join(&scenario.training.embedding_table)
}

/// The preference split a scenario asks for.
pub fn preference_split(scenario: &Scenario, seed: u64) -> Result<PreferenceSplit> {
    let t = &scenario.training;
    let seeded = || PreferenceSplit::seeded(t.train_preferences, t.test_preferences, seed);
    let keys = |keys: &[String]| -> Result<Vec<Preference>> {
        keys.iter()
            .map(|k| {
                Preference::from_key(k).with_context(|| format!("{k:?} is not a preference key"))
            })
            .collect()
    };
    Ok(match (t.preference_split, reference_data()) {
        (SplitChoice::Listed, _) => PreferenceSplit {
            train: keys(&t.train_preference_keys)?,
            test: keys(&t.test_preference_keys)?,
        },
        (SplitChoice::Release, Some(dir)) => {
            let mut split =
                PreferenceSplit::from_release_file(&dir.join(SIM_SPLIT), t.train_preferences)?;
            split.test.truncate(t.test_preferences);
            split
        }
        _ => seeded()?,
    })
}

/// The recorded LLM masks the `-llm` presets read: `explicit` if given, else the scenario's
/// `training.llm_masks` (relative to the scenario file), else the release's GPT-4o masks under
/// `$MIRL_REFERENCE_DATA`; `None` when none of these is available.
pub fn llm_mask_file(
    scenario: &Scenario,
    scenario_file: Option<&Path>,
    explicit: Option<&Path>,
) -> Option<PathBuf> {
    if let Some(p) = explicit {
        return Some(p.to_path_buf());
    }
    if let Some(rel) = &scenario.training.llm_masks {
        let base = scenario_file
            .and_then(|f| f.parent())
            .map(Path::to_path_buf)
            .unwrap_or_default();
        return Some(base.join(rel));
    }
    reference_data().map(|d| d.join(GPT4O_CLEAR_MASKS))
}

/// A file of the scenario's `[training]` table: `configured` relative to the scenario file's
/// directory, else `default` under `$MIRL_REFERENCE_DATA`; `None` when neither is available.
pub fn training_file(
    configured: Option<&str>,
    scenario_file: Option<&Path>,
    default: &str,
) -> Option<PathBuf> {
    match configured {
        Some(rel) => Some(
            scenario_file
                .and_then(|f| f.parent())
                .map(Path::to_path_buf)
                .unwrap_or_default()
                .join(rel),
        ),
        None => reference_data().map(|d| d.join(default)),
    }
}

/// A method by preset name, with the scenario's masking-loss settings; `llm_masks` is the file
/// the `-llm` presets read (see [`llm_mask_file`]).
pub fn make_method(name: &str, scenario: &Scenario, llm_masks: Option<&Path>) -> Result<Method> {
    let masks = llm_masks.map(Path::to_path_buf);
    let t = &scenario.training;
    let mut method = Method::preset(name, masks.as_deref(), t.lambda)?;
    method.irl = t.irl;
    method.irl_form = t.irl_form;
    if let MaskUse::Implicit { form, repeats, .. } = &mut method.masks {
        *form = t.mask_loss;
        *repeats = t.mask_repeats;
    }
    Ok(method)
}

/// Streams log events to `log.jsonl` and shows progress.
struct RunObserver {
    log: std::io::BufWriter<std::fs::File>,
    bar: ProgressBar,
}

impl Observer for RunObserver {
    fn log(&mut self, event: &LogEvent) -> mirl_learn::Result<()> {
        let line = serde_json::to_string(event).expect("log events serialise");
        writeln!(self.log, "{line}").map_err(|e| mirl_learn::LearnError::io("log.jsonl", e))?;
        if let LogEvent::Epoch { phase, loss, .. } = event {
            self.bar.set_message(format!("{phase} loss {loss:.4}"));
        }
        Ok(())
    }

    fn progress(&mut self, done: usize, total: usize) {
        self.bar.set_length(total as u64);
        self.bar.set_position(done as u64);
    }
}

/// A progress bar over `len` `unit`s with elapsed time and ETA (shared by every long command).
pub fn progress_bar(len: u64, unit: &str) -> ProgressBar {
    ProgressBar::new(len).with_style(
        ProgressStyle::with_template(&format!(
            "{{msg}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {{elapsed}} elapsed, eta {{eta}}"
        ))
        .expect("valid template")
        .progress_chars("=> "),
    )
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
    /// Method preset: lcrl, explicit-oracle, explicit-llm, masked-oracle, masked-llm.
    #[arg(long)]
    pub method: String,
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
    /// Recorded LLM masks (default $MIRL_REFERENCE_DATA/llm/gpt4o_masks_clear.json).
    #[arg(long)]
    pub llm_masks: Option<PathBuf>,
    /// Run directory to create (must not exist or be empty).
    #[arg(long)]
    pub out: PathBuf,
}

/// The scenario of a `--scenario` option: the file, or the built-in paper scenario.
pub fn load_scenario(path: &Option<PathBuf>) -> Result<Scenario> {
    Ok(Scenario::from_file_or_builtin(path.as_deref())?)
}

/// Loads a dataset directory, with a hint on how to make one.
pub fn load_dataset(dir: &Path) -> Result<Dataset> {
    Ok(Dataset::load(dir)
        .with_context(|| {
            format!(
                "loading the dataset {} (make one with `mirl generate`)",
                dir.display()
            )
        })?
        .0)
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

/// `mirl train`: trains one method with the scenario's protocol into a new run directory.
pub fn train(opts: TrainOptions) -> Result<()> {
    let scenario = load_scenario(&opts.scenario)?;
    mirl_sim::dataset::check_output_dir(&opts.out)?;
    let mut settings = scenario.training.settings;
    if let Some(v) = opts.demos {
        settings.demos_per_preference = v;
    }
    if let Some(v) = opts.seed {
        settings.seed = v;
    }
    if let Some(v) = opts.epochs {
        settings.epochs = v;
    }
    if let Some(v) = opts.finetune_epochs {
        settings.finetune_epochs = v;
    }
    let dataset = load_dataset(&opts.data)?;
    let masks = llm_mask_file(
        &scenario,
        opts.scenario.as_deref(),
        opts.llm_masks.as_deref(),
    );
    let method = make_method(&opts.method, &scenario, masks.as_deref())?;
    let table = (scenario.training.encoder == EncoderChoice::Minilm)
        .then(|| table_path(&scenario, opts.scenario.as_deref()));
    let encoder = make_encoder(scenario.training.encoder, table.as_deref())?;
    let split = preference_split(&scenario, settings.seed)?;
    let learner = Learner::new(&dataset, &method, encoder.as_ref(), &split, settings)?;

    mirl_sim::dataset::write_dir_atomically(&opts.out, |tmp| -> Result<()> {
        let log = std::fs::File::create(tmp.join("log.jsonl")).context("creating log.jsonl")?;
        let mut observer = RunObserver {
            log: std::io::BufWriter::new(log),
            bar: progress_bar(
                (settings.epochs + settings.finetune_epochs) as u64,
                "epochs",
            ),
        };
        let outcome = learner
            .run(&mut observer)
            .with_context(|| format!("training {} on {}", method.name, opts.data.display()))?;
        observer.bar.finish_and_clear();
        observer.log.flush().context("writing log.jsonl")?;
        outcome
            .pretrained
            .save(&tmp.join("pretrained.safetensors"))?;
        outcome.finetuned.save(&tmp.join("model.safetensors"))?;
        let record = RunRecord {
            scenario: scenario.name.clone(),
            scenario_file: opts.scenario.clone(),
            data: opts.data.clone(),
            method: method.clone(),
            settings,
            encoder: scenario.training.encoder,
            embedding_table: table.clone(),
            train_preferences: split.train.iter().map(|p| p.key()).collect(),
            test_preferences: split.test.iter().map(|p| p.key()).collect(),
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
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
    println!("run written to {}", opts.out.display());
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
    let model = RewardModel::load(&run.join("model.safetensors"))?;
    let dataset = load_dataset(data)?;
    let split = PreferenceSplit {
        train: keys(&record.train_preferences, "train_preferences")?,
        test: keys(&record.test_preferences, "test_preferences")?,
    };
    let encoder = make_encoder(record.encoder, record.embedding_table.as_deref())?;
    let learner = Learner::new(
        &dataset,
        &record.method,
        encoder.as_ref(),
        &split,
        record.settings,
    )?;
    let bar = progress_bar(2, "preference sets");
    bar.set_message(format!("evaluating {}", record.method.name));
    let mut reports = vec![learner.evaluate(&model, "train_prefs", &split.train)?];
    bar.inc(1);
    if !split.test.is_empty() {
        reports.push(learner.evaluate(&model, "test_prefs", &split.test)?);
    }
    bar.finish_and_clear();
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
    let bar = ProgressBar::new(texts.len() as u64).with_style(
        ProgressStyle::with_template("embedding {bar:30} {pos}/{len} [{elapsed_precise}]")
            .expect("valid template"),
    );
    let built = EmbeddingTable::build_with(enc.as_ref(), &texts, &sha, || bar.inc(1))?;
    bar.finish_and_clear();
    built.save(table)?;
    println!(
        "{} instructions embedded with {} into {}.npy/.json",
        built.index().texts.len(),
        enc.name(),
        table.display()
    );
    Ok(())
}
