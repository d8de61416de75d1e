//! The committed protocol runs were made at several learner commits (their run files name
//! them). Each commit's set is shown to be this learner's: one run of each commit, retrained
//! by the current code to its first learning-curve point (epoch 25), gives that point's win
//! rates bit for bit and its regrets and cost spreads to 4 units in the last place. The
//! release build reproduces them bit for bit (`mirl train ... --epochs 25`, measured for LC-RL
//! seed 12345 at 50 demonstrations with 1 and 2 threads); the test build's regret of that run's
//! test preferences lies 1 unit in the last place off, a difference of build profile that no
//! change to training could stay within. (A full run, 1000 epochs, is too long for CI; the
//! note of issue #38 measured one per commit once.)

use masked_irl::records::{RunResult, load_results};
use masked_irl::run::{Quiet, dataset_for, execute};
use masked_irl::scenario::Scenario;
use mirl_learn::phase::TrainingPhase;
use std::collections::BTreeMap;
use std::path::Path;

/// Per commit, the cheapest run that needs no reference data: LC-RL before the oracle-mask
/// methods, fewest demonstrations first.
fn one_run_per_commit(runs: &[RunResult]) -> BTreeMap<String, &RunResult> {
    let cost = |r: &RunResult| {
        let method = match r.spec.method.as_str() {
            "lcrl" => 0,
            "explicit-oracle" => 1,
            "masked-oracle" => 2,
            _ => 9,
        };
        (method, r.spec.demos(), r.spec.seed())
    };
    let mut out: BTreeMap<String, &RunResult> = BTreeMap::new();
    for r in runs.iter().filter(|r| cost(r).0 < 9) {
        let commit = r.commit.clone().expect("protocol runs record their commit");
        let e = out.entry(commit).or_insert(r);
        if cost(r) < cost(e) {
            *e = r;
        }
    }
    out
}

#[test]
#[ignore = "needs MIRL_REFERENCE_DATA (the release's preference split)"]
fn every_learner_commit_of_the_protocol_runs_is_reproduced_to_its_first_curve_point() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("results/rq1-protocol");
    let (runs, bad) = load_results(&dir).unwrap();
    assert!(bad.is_empty(), "{bad:?}");
    let commits: std::collections::BTreeSet<&str> =
        runs.iter().filter_map(|r| r.commit.as_deref()).collect();
    let chosen = one_run_per_commit(&runs);
    assert_eq!(
        chosen.len(),
        commits.len(),
        "every commit has a run without LLM masks: {commits:?}"
    );
    let file = root.join("scenarios/paper-rq1-protocol.toml");
    let scenario = Scenario::from_file(&file).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dataset = dataset_for(&scenario, &tmp.path().join("data")).unwrap();
    for (commit, run) in chosen {
        let mut spec = run.spec.clone();
        spec.training.settings.epochs = 25;
        spec.training.settings.finetune_epochs = 0;
        let fresh = execute(&spec, &scenario, &dataset, &mut Quiet).unwrap();
        let points = |r: &RunResult| -> Vec<(TrainingPhase, usize, String, u64, f64, f64)> {
            r.curves
                .as_ref()
                .expect("curves")
                .iter()
                .filter(|c| c.phase == TrainingPhase::Pretrain && c.epoch == 25)
                .map(|c| {
                    (
                        c.phase,
                        c.epoch,
                        c.preferences.clone(),
                        c.win_rate.to_bits(),
                        c.regret,
                        c.cost_spread,
                    )
                })
                .collect()
        };
        let (want, got) = (points(run), points(&fresh));
        assert_eq!(
            want.len(),
            2,
            "{commit}: the committed run has both epoch-25 points"
        );
        let ulps = |a: f64, b: f64| (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs();
        for (g, w) in got.iter().zip(&want) {
            let what = format!(
                "{commit}: {} ({}), {} preferences",
                run.id,
                run.spec.describe(),
                w.2
            );
            assert_eq!(
                (&g.0, g.1, &g.2, g.3),
                (&w.0, w.1, &w.2, w.3),
                "{what}: win rate"
            );
            assert!(
                ulps(g.4, w.4) <= 4,
                "{what}: regret {} against {}",
                g.4,
                w.4
            );
            assert!(
                ulps(g.5, w.5) <= 4,
                "{what}: cost spread {} against {}",
                g.5,
                w.5
            );
        }
        println!(
            "{commit}: {} ({}) reproduced at epoch 25",
            run.id,
            run.spec.describe()
        );
    }
}
