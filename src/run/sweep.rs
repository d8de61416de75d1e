//! `mirl sweep`: a scenario expanded into runs (methods x seeds x demonstrations x lambdas) with
//! stable ids, the dataset generated or reused, runs executed in parallel on the rayon pool, each
//! finished run written atomically to `RESULTS/runs/<id>.json` so that a rerun skips it.

use crate::records::{
    PlannedRun, RunResult, RunSpec, Unreadable, WORLDS_FILE, Worlds, load_result, load_results,
    write_json,
};
use crate::run::Progress;
use crate::run::{RunParts, instruction_files, load_dataset, preference_split};
use crate::scenario::reference::file_sha256;
use crate::scenario::{MaskNoise, Scenario};
use anyhow::{Context, Result, bail};
use mirl_learn::instructions::InstructionKind;
use mirl_learn::method::MethodId;
use mirl_learn::protocol::{CurvePoint, LogEvent, Observer};
use mirl_sim::dataset::{Dataset, Manifest};
use mirl_sim::robot::PandaModel;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Expands `scenario` into its runs. LLM methods without a readable mask file are planned as
/// skipped, with the reason.
///
/// Long: the sweep's axes nested in one loop, so that the order of the runs reads from it.
pub fn plan(scenario: &Scenario) -> Result<Vec<PlannedRun>> {
    let t = &scenario.training;
    let w = &scenario.sweep;
    // Seeds outside, counts inside: a sweep without `seeds_by_demos` plans as it always has.
    let seeds = w.all_seeds(t.settings.seed);
    let lambdas = if w.lambdas.is_empty() {
        vec![t.lambda]
    } else {
        w.lambdas.clone()
    };
    // The oracle itself (0, 0) is the plain oracle run, shared with sweeps without noise.
    let noise_levels: Vec<Option<MaskNoise>> = if w.mask_noise.is_empty() {
        vec![None]
    } else {
        let mut levels: Vec<Option<MaskNoise>> = Vec::new();
        for n in &w.mask_noise {
            let level = (!n.is_none()).then_some(*n);
            if !levels.contains(&level) {
                levels.push(level);
            }
        }
        levels
    };
    let imported = match (&scenario.import, &scenario.files.import) {
        (Some(i), Some(dir)) => Some(mirl_sim::import::source_sha256(i.layout, &dir.dir()?)?),
        _ => None,
    };
    let kinds = if w.instructions.is_empty() {
        vec![t.instructions]
    } else {
        w.instructions.clone()
    };
    // The recorded masks are looked up (and checked) only when a planned method reads them.
    let reads_llm = w.methods.iter().any(|m| m.info().reads_llm_masks());
    let masks = if reads_llm {
        scenario.files.llm_masks.path()?
    } else {
        None
    };
    let (masks_sha, masks_missing) = match &masks {
        Some(p) if p.is_file() => (Some(file_sha256(p)?), None),
        Some(p) => (
            None,
            Some(format!("recorded LLM masks {} not found", p.display())),
        ),
        None => (
            None,
            Some(
                "no recorded LLM masks: no reference data (reference/ or MIRL_REFERENCE_DATA) \
                 and no training.llm_masks"
                    .into(),
            ),
        ),
    };
    let mut runs = Vec::new();
    for &method in &w.methods {
        let preset = method.info();
        let llm = preset.reads_llm_masks();
        let method_lambdas: Vec<Option<f32>> = if preset.has_lambda() {
            lambdas.iter().map(|l| Some(*l)).collect()
        } else {
            vec![None]
        };
        let method_noise: &[Option<MaskNoise>] = if preset.uses_oracle_masks() {
            &noise_levels
        } else {
            &[None]
        };
        // The recorded files of each instruction kind, hashed once per method.
        let kind_files = kinds
            .iter()
            .map(|k| instruction_files(scenario, *k, llm))
            .collect::<Result<Vec<_>>>()?;
        let method_demos = w.demos_for(method, t.settings.demos_per_preference);
        for &seed in &seeds {
            let split = preference_split(t, seed)?;
            for &d in method_demos
                .iter()
                .filter(|&&d| w.seeds_for(d, t.settings.seed).contains(&seed))
            {
                let kinds = &kinds;
                let kind_files = &kind_files;
                for (&lambda, &mask_noise, (&kind, files)) in method_lambdas.iter().flat_map(|l| {
                    method_noise
                        .iter()
                        .flat_map(move |n| kinds.iter().zip(kind_files).map(move |k| (l, n, k)))
                }) {
                    let (instructions_sha256, instructions_missing) = files.clone();
                    let mut training = t.clone();
                    training.instructions = kind;
                    training.disambiguator = (kind == InstructionKind::Disambiguated)
                        .then(|| t.disambiguator.unwrap_or_default());
                    training.settings.seed = seed;
                    training.settings.demos_per_preference = d;
                    training.lambda = lambda.unwrap_or(t.lambda);
                    training.llm_masks = None;
                    if !llm {
                        training.llm_mask_corrections.clear();
                    }
                    let spec = RunSpec {
                        scenario: scenario.name.clone(),
                        method,
                        dataset: scenario.dataset,
                        dataset_seed: scenario.seed,
                        training,
                        train_preferences: split.train.iter().map(|p| p.key()).collect(),
                        test_preferences: split.test.iter().map(|p| p.key()).collect(),
                        llm_masks_sha256: if llm { masks_sha.clone() } else { None },
                        mask_noise,
                        imported: imported.clone(),
                        instructions_sha256,
                        method_settings: scenario.methods.get(&method).cloned(),
                    };
                    let skipped = if llm { masks_missing.clone() } else { None };
                    runs.push(PlannedRun {
                        id: spec.id(),
                        skipped: skipped.or(instructions_missing),
                        spec,
                    });
                }
            }
        }
    }
    Ok(runs)
}

/// Which one of a scenario's runs to pick ([`single_run`]): the method, and optionally the seed,
/// demonstrations, lambda and instructions (each defaulting to the scenario's `[training]` value)
/// and mask noise (default: the uncorrupted oracle).
#[derive(Clone, Debug)]
pub struct RunChoice {
    /// The method.
    pub method: MethodId,
    /// Training seed.
    pub seed: Option<u64>,
    /// Demonstrations per preference.
    pub demos: Option<usize>,
    /// Lambda (implicit-mask methods).
    pub lambda: Option<f32>,
    /// Instructions of the demonstrations.
    pub instructions: Option<InstructionKind>,
    /// Mask noise (oracle-mask methods).
    pub mask_noise: Option<MaskNoise>,
}

/// The one run of `scenario` that `choice` names, planned exactly as `mirl sweep` plans it (the
/// sweep's lists replaced by the choice), so that its id and every number are the sweep's run's.
pub fn single_run(scenario: &Scenario, choice: &RunChoice) -> Result<RunSpec> {
    let t = &scenario.training;
    let mut one = scenario.clone();
    one.sweep.methods = vec![choice.method];
    one.sweep.seeds = vec![choice.seed.unwrap_or(t.settings.seed)];
    one.sweep.demos = vec![choice.demos.unwrap_or(t.settings.demos_per_preference)];
    one.sweep.demos_by_method.clear();
    one.sweep.seeds_by_demos.clear();
    one.sweep.lambdas = vec![choice.lambda.unwrap_or(t.lambda)];
    one.sweep.instructions = vec![choice.instructions.unwrap_or(t.instructions)];
    one.sweep.mask_noise = choice.mask_noise.into_iter().collect();
    let runs = plan(&one)?;
    let [run] = runs.as_slice() else {
        bail!("expected one planned run, got {}", runs.len());
    };
    if let Some(why) = &run.skipped {
        bail!("run {} ({}) cannot run: {why}", run.id, run.spec.describe());
    }
    Ok(run.spec.clone())
}

/// An observer that records nothing (a sweep's runs report only when they finish).
pub struct Quiet;
impl Observer for Quiet {
    fn log(&mut self, _: &LogEvent) -> mirl_learn::Result<()> {
        Ok(())
    }
}

/// Trains and evaluates one planned run on `dataset`.
pub fn execute(
    spec: &RunSpec,
    scenario: &Scenario,
    dataset: &Dataset,
    observer: &mut dyn Observer,
) -> Result<RunResult> {
    let start = Instant::now();
    let parts = RunParts::new(spec, scenario, dataset)?;
    let learner = parts.learner(dataset)?;
    let mut recorder = CurveRecorder {
        inner: observer,
        curves: Vec::new(),
    };
    let outcome = learner
        .run(&mut recorder)
        .with_context(|| format!("run {} ({})", spec.id(), spec.describe()))?;
    Ok(RunResult {
        id: spec.id(),
        spec: spec.clone(),
        reports: outcome.reports,
        seconds: start.elapsed().as_secs_f64(),
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        commit: crate::records::build_commit(),
        curves: Some(recorder.curves),
    })
}

/// Passes a run's log events on and keeps its learning-curve points for the run file.
struct CurveRecorder<'a> {
    inner: &'a mut dyn Observer,
    curves: Vec<CurvePoint>,
}

impl Observer for CurveRecorder<'_> {
    fn log(&mut self, event: &LogEvent) -> mirl_learn::Result<()> {
        if let LogEvent::Curve(point) = event {
            self.curves.push(point.clone());
        }
        self.inner.log(event)
    }

    fn progress(&mut self, done: usize, total: usize) {
        self.inner.progress(done, total);
    }
}

/// Generates the scenario's dataset into `dir`, or loads it if it is already there (and was
/// made from the same specification and seed).
pub fn dataset_for(scenario: &Scenario, dir: &Path) -> Result<Dataset> {
    if let (Some(import), Some(import_dir)) = (&scenario.import, &scenario.files.import) {
        let source = import_dir.dir()?;
        let sha = mirl_sim::import::source_sha256(import.layout, &source)?;
        if dir.join("manifest.json").exists() {
            let (dataset, _) = Dataset::load(dir)
                .with_context(|| format!("loading the sweep's dataset {}", dir.display()))?;
            if dataset.origin.as_ref().map(|o| &o.sha256) != Some(&sha) {
                bail!(
                    "{} was not imported from {} as it is now; remove it or use another results directory",
                    dir.display(),
                    source.display()
                );
            }
            return Ok(dataset);
        }
        let dataset = mirl_sim::import::import(import.layout, &source).with_context(|| {
            format!("importing {} ({})", source.display(), import.layout.name())
        })?;
        let scenario_json = serde_json::to_value(scenario).context("recording the scenario")?;
        dataset.write(dir, &scenario_json)?;
        return load_dataset(dir);
    }
    if dir.join("manifest.json").exists() {
        let (dataset, manifest): (Dataset, Manifest) = Dataset::load(dir)
            .with_context(|| format!("loading the sweep's dataset {}", dir.display()))?;
        if manifest.spec != scenario.dataset || manifest.seed != scenario.seed {
            bail!(
                "{} was generated from a different dataset specification or seed than scenario {}; \
                 remove it or use another results directory",
                dir.display(),
                scenario.name
            );
        }
        return Ok(dataset);
    }
    let dataset = generate_with_progress(&PandaModel::new()?, scenario)?;
    let scenario_json = serde_json::to_value(scenario).context("recording the scenario")?;
    dataset.write(dir, &scenario_json)?;
    // Read back, so that a fresh and a reused dataset feed the runs the very same numbers.
    load_dataset(dir)
}

/// Generates `scenario`'s dataset with a progress bar over trajectories.
pub fn generate_with_progress(model: &PandaModel, scenario: &Scenario) -> Result<Dataset> {
    let spec = &scenario.dataset;
    let total = spec.configs * spec.pairs_per_config * spec.trajectories_per_pair
        + spec.test_configs * spec.test_pairs_per_config * 2;
    let progress = Progress::new(
        format!("generating {}", scenario.name),
        total as u64,
        "trajectories",
    );
    let dataset = Dataset::generate(model, spec, scenario.seed, &|n| progress.inc(n))
        .with_context(|| format!("generating the dataset of scenario {}", scenario.name))?;
    progress.finish();
    Ok(dataset)
}

/// A results directory made ready for running: its plan written, its dataset there.
struct Prepared {
    scenario: Scenario,
    planned: Vec<PlannedRun>,
    dataset: Dataset,
    existing: Vec<RunResult>,
    unreadable: Unreadable,
}

/// Reads the scenario, creates `results/runs`, writes `plan.json`, generates or reuses the
/// dataset and reads the results already there (shared by `sweep` and `--emit-slurm`).
fn prepare(scenario: Scenario, results: &Path) -> Result<Prepared> {
    std::fs::create_dir_all(results.join("runs"))
        .with_context(|| format!("creating the results directory {}", results.display()))?;
    let planned = plan(&scenario)?;
    write_json(&results.join("plan.json"), &planned)?;
    let dataset = dataset_for(&scenario, &results.join("data"))?;
    let (existing, unreadable) = load_results(results)?;
    Ok(Prepared {
        scenario,
        planned,
        dataset,
        existing,
        unreadable,
    })
}

/// What a sweep did.
#[derive(Debug, Default)]
pub struct SweepOutcome {
    /// Runs finished by this invocation.
    pub ran: usize,
    /// Runs whose result was already there.
    pub reused: usize,
    /// Runs skipped (with reasons) because they cannot run here.
    pub skipped: usize,
    /// Result files that were unreadable and have been redone.
    pub redone: Vec<PathBuf>,
    /// Runs that failed, one line each (run id, method, error); the others are saved.
    pub failures: Vec<String>,
}

impl SweepOutcome {
    /// An error listing the failed runs, if any (after the caller has reported the others).
    pub fn check_failures(&self) -> Result<()> {
        if !self.failures.is_empty() {
            bail!(
                "{} of {} runs failed (the others are saved; rerun to retry):\n{}",
                self.failures.len(),
                self.ran + self.failures.len(),
                self.failures.join("\n")
            );
        }
        Ok(())
    }
}

/// The scenario's worlds, each with its results directory under `results`; with several, also
/// writes `results/worlds.json`.
fn world_dirs(scenario: &Scenario, results: &Path) -> Result<Vec<(Scenario, PathBuf)>> {
    let worlds = scenario.worlds();
    if worlds.iter().any(|(_, sub)| sub.is_some()) {
        std::fs::create_dir_all(results)
            .with_context(|| format!("creating the results directory {}", results.display()))?;
        let listing = Worlds {
            scenario: scenario.name.clone(),
            worlds: worlds
                .iter()
                .map(|(w, sub)| (w.seed, sub.clone().expect("every world has a directory")))
                .collect(),
        };
        write_json(&results.join(WORLDS_FILE), &listing)?;
    }
    Ok(worlds
        .into_iter()
        .map(|(w, sub)| {
            let dir = sub.map_or_else(|| results.to_path_buf(), |s| results.join(s));
            (w, dir)
        })
        .collect())
}

/// `mirl sweep`: plans the scenario's runs into `results` (with `sweep.dataset_seeds`, each
/// world's into its subdirectory), generates or reuses each dataset and runs what has no result
/// yet. Failed runs are listed in the outcome ([`SweepOutcome::check_failures`]); the command
/// then rebuilds the tables and figures from the run files (`analysis::report`), which this
/// module does not import.
pub fn sweep(scenario: &Scenario, results: &Path) -> Result<SweepOutcome> {
    let mut outcome = SweepOutcome::default();
    for (world, dir) in world_dirs(scenario, results)? {
        let o = sweep_world(world, &dir)?;
        outcome.ran += o.ran;
        outcome.reused += o.reused;
        outcome.skipped += o.skipped;
        outcome.redone.extend(o.redone);
        outcome.failures.extend(o.failures);
    }
    Ok(outcome)
}

/// One world's sweep into `results`.
fn sweep_world(scenario: Scenario, results: &Path) -> Result<SweepOutcome> {
    let Prepared {
        scenario,
        planned,
        dataset,
        existing,
        unreadable,
    } = prepare(scenario, results)?;
    for (_, why) in &unreadable {
        eprintln!("warning: {why}; the run is redone");
    }
    let done: std::collections::HashSet<String> = existing.iter().map(|r| r.id.clone()).collect();
    let mut outcome = SweepOutcome {
        redone: unreadable.iter().map(|(p, _)| p.clone()).collect(),
        ..Default::default()
    };
    let mut todo = Vec::new();
    for run in &planned {
        if run.skipped.is_some() {
            outcome.skipped += 1;
        } else if done.contains(&run.id) {
            outcome.reused += 1;
        } else {
            todo.push(run);
        }
    }
    let progress = Progress::new(
        format!("sweep {}", scenario.name),
        todo.len() as u64,
        "runs",
    );
    let failures = Mutex::new(Vec::new());
    todo.par_iter().for_each(|run| {
        let started = Instant::now();
        let result = execute(&run.spec, &scenario, &dataset, &mut Quiet)
            .and_then(|r| write_json(&results.join("runs").join(format!("{}.json", r.id)), &r));
        let what = run.spec.describe();
        match result {
            Ok(()) => progress.item_done(&what, started.elapsed()),
            Err(e) => {
                progress.item_done(&format!("{what} FAILED"), started.elapsed());
                failures
                    .lock()
                    .expect("no panics while holding the lock")
                    .push(format!("{} ({}): {e:#}", run.id, run.spec.method));
            }
        }
    });
    progress.finish();
    let failures = failures
        .into_inner()
        .expect("no panics while holding the lock");
    outcome.ran = todo.len() - failures.len();
    outcome.failures = failures;
    Ok(outcome)
}

/// One line of a Slurm manifest: a run and where its result goes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskLine {
    /// Array index of the task.
    pub index: usize,
    /// The run's id.
    pub id: String,
    /// The run.
    pub spec: RunSpec,
    /// The scenario file, absolute (`None`: the built-in scenario), read again when the task
    /// runs; the run's world is the one of its spec's dataset seed.
    pub scenario_file: Option<PathBuf>,
    /// The results directory (absolute), holding `data/` and `runs/`.
    pub results: PathBuf,
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("resolving {}", p.display()))
}

/// `mirl sweep --emit-slurm DIR`: plans the sweep into `results`, generates its dataset, and
/// writes `DIR/manifest.jsonl` (one line per run still to do) and `DIR/sweep.sbatch`, an
/// `sbatch --array=0-N%P` script whose tasks run `mirl run-task`. Returns the number of tasks.
pub fn emit_slurm(
    all: &Scenario,
    results: &Path,
    dir: &Path,
    max_parallel: usize,
) -> Result<usize> {
    std::fs::create_dir_all(dir.join("logs"))
        .with_context(|| format!("creating the Slurm directory {}", dir.display()))?;
    let mut lines = String::new();
    let mut n = 0;
    // One manifest for every world: each task names its world's scenario and directory.
    for (world, world_results) in world_dirs(all, results)? {
        let Prepared {
            scenario,
            planned,
            existing,
            ..
        } = prepare(world, &world_results)?;
        let done: std::collections::HashSet<String> = existing.into_iter().map(|r| r.id).collect();
        let results_abs = absolute(&world_results)?;
        for run in planned
            .iter()
            .filter(|r| r.skipped.is_none() && !done.contains(&r.id))
        {
            let line = TaskLine {
                index: n,
                id: run.id.clone(),
                spec: run.spec.clone(),
                scenario_file: scenario.files.source.clone(),
                results: results_abs.clone(),
            };
            lines.push_str(&serde_json::to_string(&line)?);
            lines.push('\n');
            n += 1;
        }
    }
    if max_parallel == 0 {
        bail!("--max-parallel must be at least 1");
    }
    let manifest = absolute(&dir.join("manifest.jsonl"))?;
    mirl_learn::write_atomically(&manifest, lines.as_bytes())?;
    if n == 0 {
        return Ok(0);
    }
    let exe = std::env::current_exe().context("locating the mirl binary")?;
    let logs = absolute(&dir.join("logs"))?;
    let script = format!(
        "#!/bin/bash\n\
         # {n} runs of scenario {name}; submit with `sbatch {script}`, then `mirl report {results}`.\n\
         #SBATCH --job-name=mirl-{name}\n\
         #SBATCH --array=0-{last}%{max_parallel}\n\
         #SBATCH --cpus-per-task=2\n\
         #SBATCH --output={logs}/%A_%a.out\n\
         set -euo pipefail\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-2}}\"\n\
         exec \"{exe}\" run-task --manifest \"{manifest}\" --index \"$SLURM_ARRAY_TASK_ID\"\n",
        name = all.name,
        script = absolute(&dir.join("sweep.sbatch"))?.display(),
        results = absolute(results)?.display(),
        last = n.saturating_sub(1),
        logs = logs.display(),
        exe = exe.display(),
        manifest = manifest.display(),
    );
    let script_path = dir.join("sweep.sbatch");
    mirl_learn::write_atomically(&script_path, script.as_bytes())?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&script_path, std::fs::Permissions::from_mode(0o755))
            .with_context(|| format!("making {} executable", script_path.display()))?;
    }
    Ok(n)
}

/// `mirl run-task`: runs line `index` of a Slurm manifest (nothing if its result exists).
pub fn run_task(manifest: &Path, index: usize) -> Result<String> {
    let text = std::fs::read_to_string(manifest)
        .with_context(|| format!("reading {}", manifest.display()))?;
    let line = text.lines().nth(index).with_context(|| {
        format!(
            "{} has no task {index} ({} lines)",
            manifest.display(),
            text.lines().count()
        )
    })?;
    let task: TaskLine = serde_json::from_str(line)
        .with_context(|| format!("{} line {}: not a task", manifest.display(), index + 1))?;
    if task.index != index || task.id != task.spec.id() {
        bail!(
            "{} line {}: index or id does not match",
            manifest.display(),
            index + 1
        );
    }
    let out = task.results.join("runs").join(format!("{}.json", task.id));
    if out.exists() && load_result(&out).is_ok() {
        return Ok(format!("run {} already finished", task.id));
    }
    let dataset = load_dataset(&task.results.join("data"))?;
    let settings = &task.spec.training.settings;
    let mut observer = crate::run::TrainingProgress::new(
        format!("task {index}: {}", task.spec.describe()),
        settings.epochs + settings.finetune_epochs,
        None,
    );
    let all = Scenario::from_file_or_builtin(task.scenario_file.as_deref())?;
    let Some((scenario, _)) = all
        .worlds()
        .into_iter()
        .find(|(w, _)| w.seed == task.spec.dataset_seed)
    else {
        bail!(
            "{} line {}: scenario {} has no world of dataset seed {}",
            manifest.display(),
            index + 1,
            all.name,
            task.spec.dataset_seed
        );
    };
    let result = execute(&task.spec, &scenario, &dataset, &mut observer)?;
    observer.finish()?;
    write_json(&out, &result)?;
    Ok(format!(
        "run {} ({}) finished in {:.1} s",
        task.id,
        task.spec.describe(),
        result.seconds
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_demonstration_grid_plans_each_methods_own_counts() {
        let grid = Scenario::from_file(
            &std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("scenarios/paper-rq1-demos.toml"),
        )
        .unwrap();
        let plan = plan(&grid).unwrap();
        // The paper's 5 seeds x (6 + 6 + 6 oracle-grid counts + 4 + 4 GPT-4o-mask counts).
        assert_eq!(plan.len(), 5 * (6 + 6 + 4 + 6 + 4));
        let llm_demos: std::collections::BTreeSet<usize> = plan
            .iter()
            .filter(|r| r.spec.method == "masked-llm")
            .map(|r| r.spec.demos())
            .collect();
        assert_eq!(
            llm_demos.into_iter().collect::<Vec<_>>(),
            vec![1, 5, 10, 50]
        );
    }

    #[test]
    fn seeds_by_demos_adds_seeds_at_one_count_and_keeps_the_other_ids() {
        let methods = "methods = ['lcrl', 'masked-oracle']\nseeds = [1, 2]\ndemos = [3, 10]\n";
        let plain = plan(&scenario(methods)).unwrap();
        let more = plan(&scenario(&format!(
            "{methods}[sweep.seeds_by_demos]\n10 = [1, 2, 7, 8]\n"
        )))
        .unwrap();
        assert_eq!(plain.len(), 2 * 2 * 2);
        // Each method: 2 seeds at 3 demonstrations, 4 at 10.
        assert_eq!(more.len(), 2 * (2 + 4));
        // The runs of the old seeds come first, in the old order, with the old ids.
        let old: Vec<&str> = plain.iter().map(|r| r.id.as_str()).collect();
        let kept: Vec<&str> = more
            .iter()
            .map(|r| r.id.as_str())
            .filter(|id| old.contains(id))
            .collect();
        assert_eq!(kept, old);
        for r in &more {
            let seeds: &[u64] = if r.spec.demos() == 10 {
                &[1, 2, 7, 8]
            } else {
                &[1, 2]
            };
            assert!(seeds.contains(&r.spec.seed()), "{}", r.spec.describe());
        }
        // A count that no method runs at, a key that is not a count, a repeated seed: named.
        for (table, key) in [
            ("5 = [1]", "sweep.seeds_by_demos.5"),
            ("ten = [1]", "sweep.seeds_by_demos.ten"),
            ("10 = []", "sweep.seeds_by_demos.10"),
            ("10 = [1, 2, 1]", "sweep.seeds_by_demos.10[2]"),
        ] {
            let text = format!(
                "name = 'x'\nseed = 1\n[sweep]\n{methods}[sweep.seeds_by_demos]\n{table}\n"
            );
            let e = Scenario::parse(&text, Path::new("s.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains("s.toml"), "{table}: {e}");
        }
    }

    fn scenario(sweep: &str) -> Scenario {
        let text = format!(
            "name = 'noise'\nseed = 1\n[training]\nencoder = 'hash'\npreference_split = 'seeded'\n\
             train_preferences = 4\ntest_preferences = 2\n[sweep]\n{sweep}"
        );
        Scenario::parse(&text, Path::new("noise.toml")).unwrap()
    }

    #[test]
    fn mask_noise_multiplies_only_the_oracle_mask_methods_and_keeps_plain_ids() {
        let methods = "methods = ['lcrl', 'explicit-oracle', 'masked-oracle']\nseeds = [1, 2]\n";
        let plain = plan(&scenario(methods)).unwrap();
        let noisy = plan(&scenario(&format!(
            "{methods}mask_noise = [{{ false_positive = 0.0, false_negative = 0.0 }}, \
                 {{ false_positive = 0.3, false_negative = 0.0 }}, \
                 {{ false_positive = 0.0, false_negative = 0.5 }}]\n"
        )))
        .unwrap();
        assert_eq!(plain.len(), 3 * 2);
        // lcrl 2 runs; each oracle method 3 levels x 2 seeds.
        assert_eq!(noisy.len(), 2 + 2 * 3 * 2);
        // The (0, 0) level is the plain oracle: the same runs, the same ids.
        for run in &plain {
            assert!(noisy.iter().any(|n| n.id == run.id), "{} missing", run.id);
        }
        let corrupted: Vec<&PlannedRun> = noisy
            .iter()
            .filter(|r| r.spec.mask_noise.is_some())
            .collect();
        assert_eq!(corrupted.len(), 2 * 2 * 2);
        assert!(
            corrupted
                .iter()
                .all(|r| r.spec.method.info().uses_oracle_masks()
                    && r.spec.mask_source() == "noisy_oracle")
        );
        let ids: std::collections::HashSet<&str> = noisy.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(ids.len(), noisy.len(), "ids are unique");
        // Plain runs do not mention mask noise in the spec their id hashes.
        let json = serde_json::to_string(&plain[0].spec).unwrap();
        assert!(!json.contains("mask_noise"), "{json}");
    }

    #[test]
    fn mask_corrections_reach_only_the_llm_mask_runs_and_keep_the_other_ids() {
        let head = "name = 'fix'\nseed = 1\n[training]\nencoder = 'hash'\npreference_split = 'seeded'\n\
                    train_preferences = 4\ntest_preferences = 2\n";
        let sweep = "[sweep]\nmethods = ['lcrl', 'masked-oracle', 'masked-llm', 'explicit-llm']\n\
                     seeds = [1, 2]\n";
        let fix = "[[training.llm_mask_corrections]]\nfeature = 'coffee'\nrelevant = ['R20']\n";
        let p = Path::new("fix.toml");
        let plain = plan(&Scenario::parse(&format!("{head}{sweep}"), p).unwrap()).unwrap();
        let fixed = plan(&Scenario::parse(&format!("{head}{fix}{sweep}"), p).unwrap()).unwrap();
        assert_eq!(plain.len(), fixed.len());
        for (a, b) in plain.iter().zip(&fixed) {
            assert_eq!(a.spec.method, b.spec.method);
            if b.spec.method.info().reads_llm_masks() {
                assert_ne!(a.id, b.id, "{}", b.spec.method);
                assert!(b.spec.corrected_masks() && !a.spec.corrected_masks());
                assert_eq!(b.spec.mask_source(), "llm_corrected");
                assert_eq!(a.spec.mask_source(), "llm");
            } else {
                assert_eq!(a.id, b.id, "{} carries the corrections", b.spec.method);
            }
        }
    }
}
