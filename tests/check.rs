//! End-to-end tests of `mirl check`, the CI regression gate, on committed result files: two of
//! the baseline's runs trained again reproduce their digests and pass; planned runs without a
//! result fail; one method's win rates
//! lowered by the printed minimum detectable drop fail and lowered by half of it pass; the CI
//! results of the learner before the conformance fixes fail in the Masked IRL checks.

use masked_irl::gate::{self, Baseline};
use masked_irl::records::{PlannedRun, RunResult, load_results};
use mirl_learn::phase::EvalPhase;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn baseline_dir() -> PathBuf {
    root().join("results/ci-baseline")
}

/// Runs `mirl check` with `args`; (passed, stdout + stderr).
fn mirl_check(args: &[&std::ffi::OsStr]) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_mirl"))
        .arg("check")
        .arg("--scenario")
        .arg(root().join("scenarios/ci.toml"))
        .args(args)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    (o.status.success(), text)
}

/// Runs `mirl check` on the result files in `results` against the committed baseline.
fn gate(results: &Path) -> (bool, String) {
    let baseline = baseline_dir();
    mirl_check(&[
        "--baseline".as_ref(),
        baseline.as_os_str(),
        "--results".as_ref(),
        results.as_os_str(),
    ])
}

fn baseline() -> (Baseline, Vec<RunResult>) {
    let b = gate::load_baseline(&baseline_dir()).unwrap();
    let (runs, bad) = load_results(&baseline_dir()).unwrap();
    assert!(bad.is_empty(), "{bad:?}");
    (b, runs)
}

/// The report lines of the cells of `method`.
fn cell_lines<'a>(text: &'a str, method: &str) -> Vec<&'a str> {
    text.lines()
        .filter(|l| {
            l.starts_with(method)
                && l[method.len()..].starts_with(' ')
                && ["pretrain", "zero_shot", "finetuned"]
                    .iter()
                    .any(|p| l.contains(p))
                && !l.contains(" > ")
        })
        .collect()
}

/// The plan of the committed baseline's sweep.
fn planned() -> Vec<PlannedRun> {
    let text = std::fs::read_to_string(baseline_dir().join("plan.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// A results directory holding the baseline's plan and its run files except those `drop`
/// rejects.
fn baseline_copy(dir: &Path, drop: impl Fn(&RunResult) -> bool) -> usize {
    let (_, runs) = baseline();
    std::fs::create_dir_all(dir.join("runs")).unwrap();
    std::fs::copy(baseline_dir().join("plan.json"), dir.join("plan.json")).unwrap();
    let mut dropped = 0;
    for r in &runs {
        if drop(r) {
            dropped += 1;
            continue;
        }
        let text = serde_json::to_string_pretty(r).unwrap();
        std::fs::write(dir.join("runs").join(format!("{}.json", r.id)), text).unwrap();
    }
    dropped
}

/// Two of the baseline's runs are trained again by the gate's own sweep (the other 38 are
/// reused): on the baseline's machine kind their numbers must equal the baseline's bit for bit,
/// and the gate must pass with every cell and ordering printed as ok.
#[test]
fn rerun_baseline_runs_reproduce_their_digests_and_pass_the_gate() {
    let (b, runs) = baseline();
    assert_eq!(runs.len(), b.runs.len());
    let rerun = |r: &RunResult| r.spec.seed() == 20;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("check");
    assert_eq!(baseline_copy(&out, rerun), 2);
    let baseline = baseline_dir();
    let (passed, text) = mirl_check(&[
        "--baseline".as_ref(),
        baseline.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(passed, "{text}");
    let (again, _) = load_results(&out).unwrap();
    assert_eq!(again.len(), 40);
    let same_kind = gate::platform() == b.platform;
    for r in runs.iter().filter(|r| rerun(r)) {
        let new = again
            .iter()
            .find(|n| n.id == r.id)
            .expect("rerun run written");
        let same = gate::run_digest(new) == gate::run_digest(r);
        if same_kind {
            assert!(
                same,
                "{} seed {} differs from the baseline",
                r.spec.method,
                r.spec.seed()
            );
        } else if !same {
            eprintln!(
                "note: {} seed {} differs from the baseline written on {:?} (this machine: {:?})",
                r.spec.method,
                r.spec.seed(),
                b.platform,
                gate::platform()
            );
        }
    }
    if same_kind {
        assert!(
            text.contains(&format!(
                "Exactness: all {} runs equal the baseline's bit for bit",
                b.runs.len()
            )),
            "{text}"
        );
    }
    // Every gated cell is printed with its standard error, threshold and detectable drop, and
    // meets the stated power: SE over seeds <= 0.01.
    for c in &b.cells {
        assert!(
            c.win_rate_se <= 0.01,
            "{} {} {}: SE {}",
            c.method,
            c.demos,
            c.phase,
            c.win_rate_se
        );
    }
    assert_eq!(
        text.lines()
            .filter(|l| l.trim_end().ends_with(" ok"))
            .count(),
        b.cells.len() + b.orderings.len(),
        "{text}"
    );
    assert!(text.contains("Gate: passed"), "{text}");
}

/// The committed baseline's own statistics meet the gate's design: every cell detects a drop
/// of 0.03 and "Masked IRL (oracle) above LC-RL on the train preferences after pretraining" is
/// an ordering with a positive margin, at the family-wise false-alarm rate.
#[test]
fn the_baseline_supports_masked_irl_above_lcrl_and_detects_drops_of_003() {
    let (b, runs) = baseline();
    let own = gate::evaluate(&b, &planned(), &runs, &b.scenario_sha256, &b.platform);
    assert!(own.passed());
    for c in &own.cells {
        assert!(
            c.detectable_drop <= 0.03,
            "{} {} {}: MDD {}",
            c.method,
            c.demos,
            c.phase,
            c.detectable_drop
        );
    }
    let masked = own
        .orderings
        .iter()
        .find(|o| o.claim.better == "masked-oracle (lambda 10)" && o.claim.worse == "lcrl")
        .expect("the Masked IRL ordering is gated");
    assert_eq!(masked.claim.phase, EvalPhase::Pretrain);
    assert!(masked.margin > 0.0, "{masked:?}");
    assert!(gate::unsupported_claims(&own).is_empty());
}

/// A results directory that lost half its runs fails the gate, which names how many and where.
#[test]
fn planned_runs_without_a_result_fail_the_gate_by_cell_and_seed() {
    let tmp = tempfile::tempdir().unwrap();
    let lost = |r: &RunResult| r.spec.seed() > 10;
    assert_eq!(baseline_copy(tmp.path(), lost), 20);
    let (passed, text) = gate(tmp.path());
    assert!(!passed, "{text}");
    assert!(
        text.contains("MISSING RUNS: 20 of 40 planned runs have no result, in 2 cells:"),
        "{text}"
    );
    assert!(
        text.contains(
            "  masked-oracle (lambda 10) at 5 demos: seeds 11, 12, 13, 14, 15, 16, 17, 18, 19, 20"
        ),
        "{text}"
    );
    // One run lost is named as such too.
    let tmp = tempfile::tempdir().unwrap();
    let one = |r: &RunResult| r.spec.seed() == 4 && r.spec.method == "lcrl";
    assert_eq!(baseline_copy(tmp.path(), one), 1);
    let (passed, text) = gate(tmp.path());
    assert!(!passed, "{text}");
    assert!(
        text.contains("MISSING RUNS: 1 of 40 planned runs have no result, in 1 cell:")
            && text.contains("  lcrl at 5 demos: seed 4\n"),
        "{text}"
    );
}

/// Writes `runs` with `method`'s win rates lowered, per phase, by `fraction` of its cell's
/// minimum detectable drop, into a new results directory.
fn lowered(dir: &Path, runs: &[RunResult], method: &str, drops: &[(EvalPhase, usize, f64)]) {
    std::fs::create_dir_all(dir.join("runs")).unwrap();
    for r in runs {
        let mut r = r.clone();
        if r.spec.label() == method {
            for rep in &mut r.reports {
                let drop = drops
                    .iter()
                    .find(|(p, d, _)| *p == rep.phase && *d == r.spec.demos())
                    .map(|x| x.2)
                    .unwrap();
                for p in &mut rep.preferences {
                    p.win_rate -= drop;
                }
                rep.overall.win_rate -= drop;
                for (_, s) in &mut rep.by_density {
                    s.win_rate -= drop;
                }
            }
        }
        let text = serde_json::to_string_pretty(&r).unwrap();
        std::fs::write(dir.join("runs").join(format!("{}.json", r.id)), text).unwrap();
    }
}

#[test]
fn win_rates_lowered_by_the_detectable_drop_fail_and_by_half_of_it_pass() {
    let (b, runs) = baseline();
    let own = gate::evaluate(&b, &planned(), &runs, &b.scenario_sha256, &b.platform);
    assert!(own.passed());
    let tmp = tempfile::tempdir().unwrap();
    let mut methods: Vec<String> = b.cells.iter().map(|c| c.method.clone()).collect();
    methods.sort();
    methods.dedup();
    assert_eq!(methods.len(), 2, "{methods:?}");
    for method in &methods {
        for (fraction, fails) in [(1.0, true), (0.5, false)] {
            let drops: Vec<(EvalPhase, usize, f64)> = own
                .cells
                .iter()
                .filter(|c| &c.method == method)
                .map(|c| {
                    assert!(c.detectable_drop > 0.0 && c.detectable_drop < 0.05, "{c:?}");
                    (c.phase, c.demos, fraction * c.detectable_drop)
                })
                .collect();
            let dir = tmp
                .path()
                .join(format!("{}-{fraction}", method.replace(' ', "_")));
            lowered(&dir, &runs, method, &drops);
            let (passed, text) = gate(&dir);
            assert_eq!(
                passed, !fails,
                "{method} lowered by {fraction} x MDD:\n{text}"
            );
            let lines = cell_lines(&text, method);
            assert_eq!(lines.len(), drops.len(), "{text}");
            for l in lines {
                assert_eq!(l.contains("REGRESSION"), fails, "{l}\n{text}");
            }
            // Numbers changed without a rewritten baseline: flagged, not failed.
            assert!(text.contains("WARNING (exactness)"), "{text}");
        }
    }
}

#[test]
fn the_pre_fix_learners_ci_results_fail_in_the_masked_irl_checks() {
    let fixture = root().join("tests/fixtures/ci-pre-fix-learner");
    let (passed, text) = gate(&fixture);
    assert!(!passed, "{text}");
    let masked = "masked-oracle (lambda 10)";
    let regressions = cell_lines(&text, masked)
        .into_iter()
        .filter(|l| l.contains("REGRESSION"))
        .count();
    let ordering = text
        .lines()
        .any(|l| l.starts_with(&format!("{masked} > lcrl")) && l.contains("ORDERING FAILED"));
    assert!(regressions > 0 && ordering, "{text}");
    // Its files predate the cost spread: reported as not checked, not as a constant reward.
    assert!(text.contains("no recorded cost spreads"), "{text}");
    assert!(!text.contains("NEAR-CONSTANT REWARD"), "{text}");
}

#[test]
fn a_near_constant_reward_fails_as_such() {
    let (_, runs) = baseline();
    let tmp = tempfile::tempdir().unwrap();
    let masked = "masked-oracle (lambda 10)";
    std::fs::create_dir_all(tmp.path().join("runs")).unwrap();
    for r in &runs {
        let mut r = r.clone();
        if r.spec.label() == masked && r.spec.seed() == 3 {
            // The learned test costs of every train preference barely vary: win rates untouched.
            for p in &mut r.reports[0].preferences {
                p.cost_spread = Some(0.01);
            }
        }
        let text = serde_json::to_string_pretty(&r).unwrap();
        std::fs::write(tmp.path().join("runs").join(format!("{}.json", r.id)), text).unwrap();
    }
    let (passed, text) = gate(tmp.path());
    assert!(!passed, "{text}");
    assert!(
        text.contains(&format!(
            "NEAR-CONSTANT REWARD: {masked} at 5 demos, seed 3 (pretrain): median cost spread 0.0100"
        )),
        "{text}"
    );
    assert_eq!(text.matches("NEAR-CONSTANT REWARD").count(), 1, "{text}");
    assert!(!text.contains("REGRESSION"), "{text}");
}

#[test]
fn write_baseline_records_why_and_from_what_and_the_new_baseline_passes() {
    let (committed, _) = baseline();
    let tmp = tempfile::tempdir().unwrap();
    let results = tmp.path().join("results");
    std::fs::create_dir_all(results.join("runs")).unwrap();
    std::fs::copy(baseline_dir().join("plan.json"), results.join("plan.json")).unwrap();
    for e in std::fs::read_dir(baseline_dir().join("runs")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, results.join("runs").join(p.file_name().unwrap())).unwrap();
    }
    let written = tmp.path().join("baseline");
    let args = |extra: &[&str]| -> (bool, String) {
        let mut a: Vec<&std::ffi::OsStr> = vec![
            "--baseline".as_ref(),
            written.as_os_str(),
            "--results".as_ref(),
            results.as_os_str(),
        ];
        a.extend(extra.iter().map(std::ffi::OsStr::new));
        mirl_check(&a)
    };
    // A rewrite needs a reason.
    let (ok, text) = args(&["--write-baseline"]);
    assert!(!ok && text.contains("--reason"), "{text}");
    assert!(!written.exists());
    let (ok, text) = args(&["--write-baseline", "--reason", "a test of the rewrite"]);
    assert!(ok, "{text}");
    assert!(
        text.contains("baseline of 6 cells, 1 ordering and 40 runs written"),
        "{text}"
    );
    let b = gate::load_baseline(&written).unwrap();
    assert_eq!(b.reason, "a test of the rewrite");
    assert_eq!(
        b.scenario_sha256,
        masked_irl::scenario::reference::file_sha256(&root().join("scenarios/ci.toml")).unwrap()
    );
    assert!(!b.commit.is_empty() && !b.platform.is_empty());
    assert_eq!(b.cells, committed.cells);
    assert_eq!(b.orderings, committed.orderings);
    assert_eq!(b.runs, committed.runs);
    assert_eq!(std::fs::read_dir(written.join("runs")).unwrap().count(), 40);
    assert!(written.join("summary.md").is_file() && written.join("tables/summary.csv").is_file());
    // The new baseline passes the results it was written from, bit for bit.
    let (ok, text) = args(&[]);
    assert!(
        ok && text.contains("Exactness: all 40 runs equal"),
        "{text}"
    );
}
