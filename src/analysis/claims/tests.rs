//! The claims table's rules and rows, on hand-made results and fixtures.

use super::rules::{Family, FamilyCell, bonferroni, family_claims, ordering_text, up_to_at};
use super::table1::TABLE1_ROUNDS;
use super::verdict::{FAMILY_ALPHA, judge};
use super::*;
use crate::analysis::efficiency::{DataFactor, factor_bounds};
use crate::analysis::stats::COVERAGE;
use crate::analysis::stats::{holm, mean, p_above, std_err};
use crate::records::DENSITIES;
use mirl_learn::phase::EvalPhase;

#[test]
fn orderings_are_confirmed_contradicted_or_inconclusive_by_the_t_interval() {
    let o = ordering(&[0.8, 0.81, 0.79], &[0.7, 0.72, 0.69]).unwrap();
    assert_eq!(o.verdict, Verdict::Confirmed);
    assert!((o.diff - 0.0966667).abs() < 1e-6);
    // t(0.95, 2) = 2.92: a 3-seed difference of mean 0.01 and sd 0.01 is not resolved.
    let o = ordering(&[0.71, 0.72, 0.70], &[0.70, 0.70, 0.70]).unwrap();
    assert_eq!(o.verdict, Verdict::Inconclusive);
    assert!(o.interval.0 < 0.0 && o.interval.1 > 0.0);
    // Differences 0.01, 0.02, 0: mean 0.01, SE 0.00577, half-width 2.919986 * 0.00577 =
    // 0.01686: [-0.0069, +0.0269], so a gap beyond 0.027 either way is ruled out.
    assert!((o.interval.1 - 0.026858).abs() < 1e-5, "{:?}", o.interval);
    assert!(
        ordering_text(&o).ends_with("3 seeds; rules out a difference beyond ±0.027"),
        "{}",
        ordering_text(&o)
    );
    let o = ordering(&[0.6, 0.61, 0.6], &[0.7, 0.7, 0.72]).unwrap();
    assert_eq!(o.verdict, Verdict::Contradicted);
    assert!(ordering(&[0.6], &[0.5]).is_none());
}

#[test]
fn relative_changes_carry_fiellers_interval() {
    let (r, iv) = relative_change(&[0.6, 0.66, 0.63], &[0.5, 0.55, 0.52]).unwrap();
    let (lo, hi) = iv.unwrap();
    assert!((r - (1.89 / 1.57 - 1.0)).abs() < 1e-12);
    // Hand-computed: a - rho b has mean 0.63 - 0.52333 rho and variance 0.0009 - 0.0015 rho
    // + 0.000633 rho^2 over 3 seeds; with t(0.95, 2)^2 / 3 = 2.84211 the quadratic
    // 0.272078 rho^2 - 0.655137 rho + 0.394342 <= 0 has roots 1.192715 and 1.215188.
    assert!(
        (lo - 0.192715).abs() < 1e-5 && (hi - 0.215188).abs() < 1e-5,
        "{lo} {hi}"
    );
    // Half-width 0.011 <= 0.05: precise.
    assert_eq!(
        judge((lo, hi), 0.2, RELATIVE_PRECISION).0,
        Verdict::Confirmed
    );
    assert_eq!(
        judge((lo, hi), 0.3, RELATIVE_PRECISION),
        (
            Verdict::Smaller,
            "; nearer to no effect than the paper's value, its direction shown"
        )
    );
    assert_eq!(
        judge((lo, hi), 0.1, RELATIVE_PRECISION),
        (
            Verdict::Larger,
            "; farther from no effect than the paper's value"
        )
    );
    assert_eq!(
        judge((-0.3, -0.1), 0.2, RELATIVE_PRECISION),
        (
            Verdict::Contradicted,
            "; the effect is reversed (the interval lies beyond no effect)"
        )
    );
    // The same value, an interval of half-width 0.10: consistent but imprecise.
    assert_eq!(
        judge((0.1, 0.3), 0.2, RELATIVE_PRECISION).0,
        Verdict::Imprecise
    );
    // Exactly at the target is precise; a hair wider is not.
    assert!(RELATIVE_PRECISION.met((0.1, 0.2)));
    assert!(!RELATIVE_PRECISION.met((0.1, 0.2001)));
}

#[test]
fn data_factor_verdicts_keep_censored_ends_censored() {
    // [1.2x, 2.4x] contains 1.33x and spans a ratio of exactly 2: confirmed.
    assert_eq!(
        judge((1.2, 2.4), 4.0 / 3.0, FACTOR_PRECISION).0,
        Verdict::Confirmed
    );
    // Claim 15's shape at 300 epochs: [<= 0.2x, 6.92x] (lower end censored to 0) contains
    // 1.33x but rules out nothing below it: imprecise, not confirmed.
    assert_eq!(
        judge((0.0, 6.92), 4.0 / 3.0, FACTOR_PRECISION).0,
        Verdict::Imprecise
    );
    // "[> 10x, > 10x]" is [10, inf): 4.7x lies below it.
    assert_eq!(
        judge((10.0, f64::INFINITY), 4.7, FACTOR_PRECISION),
        (
            Verdict::Larger,
            "; farther from no effect than the paper's value"
        )
    );
    // "[3x, > 10x]" contains 4.7x, unbounded above: imprecise.
    assert_eq!(
        judge((3.0, f64::INFINITY), 4.7, FACTOR_PRECISION).0,
        Verdict::Imprecise
    );
}

/// The hand-computed cases of the number rules: (interval, paper value, precision, verdict).
fn number_cases() -> Vec<((f64, f64), f64, Precision, Verdict)> {
    let f = |lo, hi| factor_bounds((lo, hi));
    vec![
        (
            (0.1927, 0.2152),
            0.2,
            RELATIVE_PRECISION,
            Verdict::Confirmed,
        ),
        ((0.1, 0.3), 0.2, RELATIVE_PRECISION, Verdict::Imprecise),
        ((0.1927, 0.2152), 0.3, RELATIVE_PRECISION, Verdict::Smaller),
        // Reversed: the paper's +30%, an interval below 0.
        (
            (-0.2, -0.05),
            0.3,
            RELATIVE_PRECISION,
            Verdict::Contradicted,
        ),
        // The paper's -59.4% regret, a reduction smaller and not shown (row 33's shape).
        (
            (-0.353, 0.062),
            -0.594,
            RELATIVE_PRECISION,
            Verdict::Smaller,
        ),
        // A factor below 1: Explicit Mask needing fewer demonstrations, the paper's 1.33x.
        (
            (0.5, 0.9),
            4.0 / 3.0,
            FACTOR_PRECISION,
            Verdict::Contradicted,
        ),
        ((1.2, 2.4), 4.0 / 3.0, FACTOR_PRECISION, Verdict::Confirmed),
        ((1.0, 3.0), 4.0 / 3.0, FACTOR_PRECISION, Verdict::Imprecise),
        (
            f(DataFactor::AtMost(0.2), DataFactor::Reached(6.92)),
            4.0 / 3.0,
            FACTOR_PRECISION,
            Verdict::Imprecise,
        ),
        (
            f(DataFactor::MoreThan(10.0), DataFactor::MoreThan(10.0)),
            4.7,
            FACTOR_PRECISION,
            Verdict::Larger,
        ),
        (
            f(DataFactor::Reached(3.0), DataFactor::MoreThan(10.0)),
            4.7,
            FACTOR_PRECISION,
            Verdict::Imprecise,
        ),
    ]
}

fn all_pass(
    cases: &[((f64, f64), f64, Precision, Verdict)],
    rule: impl Fn((f64, f64), f64, Precision) -> Verdict,
) -> bool {
    cases
        .iter()
        .all(|(iv, p, pr, want)| rule(*iv, *p, *pr) == *want)
}

#[test]
fn a_loosened_rule_fails_the_hand_computed_cases() {
    let cases = number_cases();
    assert!(all_pass(&cases, |iv, p, pr| judge(iv, p, pr).0));
    // No precision target (every contained value confirmed, the rule before issue #30).
    assert!(!all_pass(&cases, |iv, p, _| {
        judge(iv, p, Precision::HalfWidth(f64::INFINITY)).0
    }));
    // A looser factor target (upper / lower at most 100).
    assert!(!all_pass(&cases, |iv, p, pr| {
        let pr = if pr == FACTOR_PRECISION {
            Precision::Ratio(100.0)
        } else {
            pr
        };
        judge(iv, p, pr).0
    }));
    // Censored ends mapped to everything, [0, inf) (the rule before issue #30).
    let wide: Vec<_> = cases
        .iter()
        .map(|(iv, p, pr, v)| {
            let iv = if iv.1.is_infinite() {
                (0.0, f64::INFINITY)
            } else {
                *iv
            };
            (iv, *p, *pr, *v)
        })
        .collect();
    assert!(!all_pass(&wide, |iv, p, pr| judge(iv, p, pr).0));
    // Table I's former rule (the paper's mean +- 2 SE) rejects a value its band accepts:
    // +0.027 from 0.882 +- 0.010.
    let (band, _) = table1_bands(0.010);
    assert!(0.027 <= band && 0.027 > 2.0 * 0.010);
}

#[test]
fn the_up_to_interval_covers_the_largest_true_change() {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};
    // 12 cells, LC-RL at 0.60-0.71, seeds with SD 0.03 each and correlation 0.5 within a
    // cell. Two shapes: Masked IRL 0-11% above LC-RL (the largest true change 11%), and all
    // twelve 8% above it, where selecting the largest of twelve lower ends biases the
    // unadjusted rule most. Required at least 88.5% of 2,000 simulated experiments at 3 and
    // 5 seeds; the same rule without Bonferroni (each cell at 90%) must fail the equal
    // shape. Measured: printed below.
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    for (shape, gain_of, truth) in [
        (
            "rising",
            (|k: usize| 0.01 * k as f64) as fn(usize) -> f64,
            0.11,
        ),
        ("equal", (|_k: usize| 0.08) as fn(usize) -> f64, 0.08),
    ] {
        for n in [3, 5] {
            let (mut covered, mut naive) = (0, 0);
            for _ in 0..2000 {
                let mut z = || -> f64 { StandardNormal.sample(&mut rng) };
                let cells: Vec<FamilyCell> = (0..12)
                    .map(|k| {
                        let base = 0.60 + 0.01 * k as f64;
                        let gain = gain_of(k);
                        let (a, b): (Vec<f64>, Vec<f64>) = (0..n)
                            .map(|_| {
                                let (z1, z2) = (z(), z());
                                let b = base + 0.03 * z1;
                                let a =
                                    base * (1.0 + gain) + 0.03 * (0.5 * z1 + 0.75f64.sqrt() * z2);
                                (a, b)
                            })
                            .unzip();
                        (format!("cell {k}"), Some((a, b)))
                    })
                    .collect();
                let holds = |c: Claim| {
                    usize::from(matches!(c.verdict, Verdict::Confirmed | Verdict::Imprecise))
                };
                covered += holds(up_to_at(&cells, truth, bonferroni(12)));
                naive += holds(up_to_at(&cells, truth, COVERAGE));
            }
            let (c, u) = (covered as f64 / 2000.0, naive as f64 / 2000.0);
            println!(
                "up-to interval, {shape} gains, {n} seeds: covers {:.1}%, without Bonferroni {:.1}%",
                100.0 * c,
                100.0 * u
            );
            assert!(c >= 0.885, "{shape}, {n} seeds: {c}");
            if shape == "equal" {
                assert!(
                    u < 0.885,
                    "the unadjusted rule passes: {shape}, {n} seeds: {u}"
                );
            }
        }
    }
}

#[test]
fn the_cup_count_is_read_from_table_one() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/table1/table1.json");
    assert_eq!(cup_misses(&path).unwrap(), Some((149, 162)));
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(cup_misses(&dir.path().join("none.json")).unwrap(), None);
    std::fs::write(dir.path().join("bad.json"), "{\"mask_errors\": []}").unwrap();
    let e = cup_misses(&dir.path().join("bad.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.json") && e.contains("coffee"), "{e}");
}

/// Writes `dir/tables/runs_long.csv` with one preference per density and these rows:
/// (method, mask source, seed, demos, phase, density, win rate, reward variance).
#[allow(clippy::type_complexity)]
fn write_cells(dir: &Path, rows: &[(&str, &str, u64, u64, EvalPhase, &str, f64, f64)]) {
    let tables = dir.join("tables");
    std::fs::create_dir_all(&tables).unwrap();
    let mut text = String::from(
        "run_id,method,mask_source,instructions,lambda,false_positive,false_negative,seed,demos,phase,preference,density,win_rate,regret,reward_variance\n",
    );
    for (method, source, seed, demos, phase, density, win, var) in rows {
        let key = match *density {
            "sparse" => "1_0_0_0_0",
            "medium" => "1_1_1_0_0",
            _ => "1_1_1_1_0",
        };
        text += &format!(
            "x,{method},{source},clear,,,,{seed},{demos},{phase},{key},{density},{win},0.1,{var}\n"
        );
    }
    std::fs::write(tables.join("runs_long.csv"), text).unwrap();
}

/// Fig. 3's 12 cells over 3 seeds: LC-RL at 0.60 + 0.01 s, Masked IRL (Oracle) and (LLM) at
/// LC-RL times (1 + gain) exactly, the gain per (method, phase, density) from `gain`.
fn fig3_family(gain: impl Fn(&str, EvalPhase, &str) -> f64) -> Vec<Claim> {
    let dir = tempfile::tempdir().unwrap();
    let mut rows = Vec::new();
    for seed in 1..=3u64 {
        for phase in FIG3_PHASES {
            for density in DENSITIES {
                let base = 0.60 + 0.01 * seed as f64;
                rows.push(("lcrl", "none", seed, 10, phase, density, base, 0.0));
                for (m, source) in [("masked-oracle", "oracle"), ("masked-llm", "llm")] {
                    let w = base * (1.0 + gain(m, phase, density));
                    rows.push((m, source, seed, 10, phase, density, w, 0.0));
                }
            }
        }
    }
    write_cells(dir.path(), &rows);
    let t = LongTable::read(dir.path()).unwrap().unwrap();
    let mut out = Vec::new();
    rq1_orderings(Some(&t), &mut out);
    out
}

#[test]
fn a_family_is_confirmed_only_when_every_cell_is() {
    // Every cell +10% with no spread in the ratio (the differences 0.061-0.063 still vary
    // by seed): all 12 survive Holm (t = 109 on 2 df, p = 4e-5 x 12 < 0.05).
    let c = fig3_family(|_, _, _| 0.10);
    assert_eq!(c.len(), 14, "12 cells, the family, up to");
    assert!(
        c[..12].iter().all(|c| c.verdict == Verdict::Confirmed),
        "{c:#?}"
    );
    assert_eq!(c[12].verdict, Verdict::Confirmed, "{}", c[12].value);
    assert!(
        c[12].value.starts_with("12 of 12 cells confirmed"),
        "{}",
        c[12].value
    );
    // One LLM cell 10% below: it is contradicted, and so is the family.
    let c = fig3_family(|m, p, d| {
        if m == "masked-llm" && p == EvalPhase::Finetuned && d == "dense" {
            -0.10
        } else {
            0.10
        }
    });
    assert_eq!(c[11].verdict, Verdict::Contradicted, "{}", c[11].claim);
    assert_eq!(c[12].verdict, Verdict::Contradicted);
    // One cell equal to LC-RL: inconclusive, and the family inconclusive.
    let c = fig3_family(|m, p, d| {
        if m == "masked-oracle" && p == EvalPhase::Pretrain && d == "sparse" {
            0.0
        } else {
            0.10
        }
    });
    assert_eq!(c[0].verdict, Verdict::Inconclusive, "{}", c[0].value);
    assert_eq!(c[12].verdict, Verdict::Inconclusive);
    assert!(
        c[12]
            .value
            .starts_with("11 of 12 cells confirmed, 0 contradicted, 1 inconclusive")
    );
}

#[test]
fn a_family_cell_significant_alone_is_not_confirmed_after_holm() {
    // Three cells (as RQ2's three methods): one far above (p ~ 1e-4), two with a one-sided
    // raw p of about 0.040 (t = 2.33 on 4 df). Holm: 0.040 x 2 = 0.08 > 0.05, so neither
    // survives, and the family is inconclusive, although each is "above" on its own.
    let base = vec![0.5; 5];
    let with = |d: [f64; 5]| -> Vec<f64> { d.iter().map(|x| 0.5 + x).collect() };
    let weak = [0.0, 0.03, 0.05, 0.0, 0.04];
    let d: Vec<f64> = weak.to_vec();
    let raw = p_above(&d).unwrap();
    assert!((0.03..0.05).contains(&raw), "raw p {raw}");
    let cells: Vec<FamilyCell> = vec![
        (
            "strong".into(),
            Some((with([0.10, 0.11, 0.10, 0.12, 0.11]), base.clone())),
        ),
        ("weak 1".into(), Some((with(weak), base.clone()))),
        ("weak 2".into(), Some((with(weak), base.clone()))),
    ];
    let family = || Family {
        section: "RQ2",
        paper: "all methods",
        source: "rq2",
        claim: "the family",
    };
    let c = family_claims(&cells, family());
    assert_eq!(c.len(), 4, "3 cells and the family");
    assert_eq!(c[0].verdict, Verdict::Confirmed, "{}", c[0].value);
    assert_eq!(c[1].verdict, Verdict::Inconclusive, "{}", c[1].value);
    assert_eq!(c[2].verdict, Verdict::Inconclusive, "{}", c[2].value);
    assert!(c[1].value.contains("p 0.080 above"), "{}", c[1].value);
    assert_eq!(c[3].verdict, Verdict::Inconclusive, "{}", c[3].value);
    // A cell not measured leaves every cell unjudged and the family not measured.
    let mut partial = cells.clone();
    partial[2].1 = None;
    let c = family_claims(&partial, family());
    assert!(
        c.iter().all(|c| c.verdict == Verdict::NotMeasured),
        "{c:#?}"
    );
}

#[test]
fn up_to_reads_the_largest_cell_both_ways() {
    // Gains 0.00 to 0.11 by cell, exact at every seed: every Fieller interval collapses to
    // its ratio, so the largest true change is 11% exactly, below 15% (contradicted); in
    // points, the largest difference is 0.11 x the LC-RL mean 0.62 = 6.8 points.
    let gains: Vec<(String, f64)> = ["masked-oracle", "masked-llm"]
        .iter()
        .flat_map(|m| FIG3_PHASES.iter().map(move |p| (m, p)))
        .flat_map(|(m, p)| DENSITIES.iter().map(move |d| format!("{m} {p} {d}")))
        .enumerate()
        .map(|(k, key)| (key, 0.01 * k as f64))
        .collect();
    let c = fig3_family(|m, p, d| {
        let key = format!("{m} {p} {d}");
        gains.iter().find(|(k, _)| *k == key).unwrap().1
    });
    let up = &c[13];
    assert!(
        up.value.starts_with("relative (judged): largest +11.0% ("),
        "{}",
        up.value
    );
    assert!(
        up.value.contains("in win-rate points: largest +6.8"),
        "{}",
        up.value
    );
    assert_eq!(up.verdict, Verdict::Smaller);
    assert!(
        up.value
            .ends_with("; nearer to no effect than the paper's value, its direction shown"),
        "{}",
        up.value
    );
}

#[test]
fn holm_step_intervals_agree_with_the_holm_verdicts() {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    // Random families (2 to 12 cells, 3 or 5 seeds, effects from -0.1 to 0.1): a cell's
    // lower end is above 0 exactly when "above" survives Holm, its upper end below 0 exactly
    // when "below" does.
    let mut rng = ChaCha8Rng::seed_from_u64(38);
    for _ in 0..500 {
        let m = rng.random_range(2..=12);
        let n = if rng.random_bool(0.5) { 3 } else { 5 };
        let diffs: Vec<Vec<f64>> = (0..m)
            .map(|_| {
                let effect = rng.random_range(-0.1..0.1);
                (0..n)
                    .map(|_| effect + rng.random_range(-0.05..0.05))
                    .collect()
            })
            .collect();
        let p = |sign: f64| -> Vec<f64> {
            diffs
                .iter()
                .map(|d| p_above(&d.iter().map(|x| sign * x).collect::<Vec<_>>()).unwrap())
                .collect()
        };
        let (above, below) = (holm(&p(1.0)), holm(&p(-1.0)));
        for (k, (lo, hi)) in holm_step_intervals(&diffs).into_iter().enumerate() {
            assert_eq!(
                lo > 0.0,
                above[k] <= FAMILY_ALPHA,
                "{diffs:?} cell {k}: {lo} {}",
                above[k]
            );
            assert_eq!(
                hi < 0.0,
                below[k] <= FAMILY_ALPHA,
                "{diffs:?} cell {k}: {hi} {}",
                below[k]
            );
        }
    }
}

#[test]
fn benjamini_hochberg_matches_a_hand_computation() {
    // p = 0.01, 0.04, 0.03, 0.20, none (m = 4 tested) at q = 0.10: thresholds 0.025, 0.05,
    // 0.075, 0.10; sorted 0.01, 0.03, 0.04, 0.20 -> the largest k with p_(k) <= k q / m is
    // 3 (0.04 <= 0.075), so 0.01, 0.04 and 0.03 survive, 0.20 and the untested row do not.
    let row = |p: Option<f64>| Claim {
        section: "RQ1",
        claim: String::new(),
        paper: String::new(),
        value: String::new(),
        verdict: Verdict::Confirmed,
        source: String::new(),
        p_value: p,
    };
    let rows: Vec<Claim> = [Some(0.01), Some(0.04), Some(0.03), Some(0.20), None]
        .into_iter()
        .map(row)
        .collect();
    assert_eq!(
        benjamini_hochberg(&rows, 0.10),
        vec![true, true, true, false, false]
    );
    // Step-up, not step-down: 0.09 alone at k = 1 fails, but with three at 0.07 all pass
    // (0.09 <= 4 x 0.10 / 4).
    let rows: Vec<Claim> = [0.07, 0.07, 0.07, 0.09]
        .into_iter()
        .map(|p| row(Some(p)))
        .collect();
    assert!(benjamini_hochberg(&rows, 0.10).iter().all(|s| *s));
    assert!(
        fdr_line(&rows).contains("4 of 4 confirmed"),
        "{}",
        fdr_line(&rows)
    );
    assert_eq!(decided_p(Verdict::Confirmed, 0.03, 0.9), Some(0.06));
    assert_eq!(decided_p(Verdict::Inconclusive, 0.7, 0.6), Some(1.0));
    assert_eq!(decided_p(Verdict::Imprecise, 0.01, 0.01), None);
}

#[test]
fn orderings_are_paired_so_an_unpaired_rule_fails_this_fixture() {
    // Seeds that move both methods together (SD 0.05 between seeds) and a steady gain of
    // +0.02: paired, the gain is plain; unpaired (Welch), the seeds' spread hides it.
    let b = [0.55, 0.62, 0.70, 0.58, 0.66];
    let noise = [0.003, -0.002, 0.001, -0.003, 0.002];
    let a: Vec<f64> = b.iter().zip(noise).map(|(x, e)| x + 0.02 + e).collect();
    let paired = ordering(&a, &b).unwrap();
    assert_eq!(paired.verdict, Verdict::Confirmed, "{paired:?}");
    let (_, (lo, hi)) = crate::analysis::conformance::welch(&a, &b).unwrap();
    assert!(lo < 0.0 && hi > 0.0, "Welch would not decide: [{lo}, {hi}]");
}

#[test]
fn rq3_needs_every_baseline() {
    // Masked IRL (Oracle) at 0.70 + 0.01 s; LC-RL and the explicit masks 0.05 below (or one
    // of them 0.05 above, or level).
    let rq3 = |explicit_llm: f64| {
        let dir = tempfile::tempdir().unwrap();
        let mut rows = Vec::new();
        for seed in 1..=3u64 {
            let m = 0.70 + 0.01 * seed as f64 + 0.001 * (seed * seed) as f64;
            rows.push((
                "masked-oracle",
                "oracle",
                seed,
                24,
                EvalPhase::ZeroShot,
                "sparse",
                m,
                1e-3,
            ));
            rows.push((
                "masked-llm",
                "llm",
                seed,
                24,
                EvalPhase::ZeroShot,
                "sparse",
                m,
                1e-3,
            ));
            rows.push((
                "lcrl",
                "none",
                seed,
                24,
                EvalPhase::ZeroShot,
                "sparse",
                m - 0.05,
                2e-3,
            ));
            rows.push((
                "explicit-oracle",
                "oracle",
                seed,
                24,
                EvalPhase::ZeroShot,
                "sparse",
                m - 0.05,
                2e-3,
            ));
            let e = m + explicit_llm + 0.002 * seed as f64;
            rows.push((
                "explicit-llm",
                "llm",
                seed,
                24,
                EvalPhase::ZeroShot,
                "sparse",
                e,
                2e-3,
            ));
        }
        write_cells(dir.path(), &rows);
        let t = LongTable::read(dir.path()).unwrap().unwrap();
        let mut out = Vec::new();
        let _family = rq3(Some(&t), &mut out);
        out.into_iter()
            .find(|c| {
                c.claim
                    .starts_with("Masked IRL (Oracle) has the highest win rate")
            })
            .unwrap()
    };
    assert_eq!(rq3(-0.05).verdict, Verdict::Confirmed);
    assert_eq!(rq3(0.05).verdict, Verdict::Contradicted);
    assert_eq!(rq3(-0.004).verdict, Verdict::Inconclusive);
}

#[test]
fn a_table_one_row_is_judged_against_one_rounds_band() {
    // The clear row: the paper 0.882 +- 0.010, bands 0.0522 (SE reading) and 0.0234 (SD
    // reading). 0.900 (+0.018) is inside both, 0.930 (+0.048) inside the SE reading's only
    // (the verdict depends on the reading: not confirmed), 0.940 (+0.058) and 0.820
    // (-0.062) outside both; the all-242 value is shown beside it.
    let row = |f1: f64| {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("table1.json");
        std::fs::write(
            &path,
            format!(
                "{{\"masks\": [{{\"source\": \"recorded GPT-4o (release)\", \"instructions\": \"clear, RQ2 preferences\", \"f1\": {f1}, \"precision\": 0.9, \"recall\": 1.0, \"masks\": 6}}, \
                 {{\"source\": \"recorded GPT-4o (release)\", \"instructions\": \"clear, all 242 preferences\", \"f1\": 0.875, \"precision\": 0.8, \"recall\": 0.9, \"masks\": 242}}]}}"
            ),
        )
        .unwrap();
        let mut out = Vec::new();
        table1(read_table1(&path).unwrap().as_ref(), &mut out);
        out.remove(0)
    };
    assert_eq!(row(0.900).verdict, Verdict::Confirmed);
    let inside = row(0.930);
    assert_eq!(inside.verdict, Verdict::Imprecise, "{}", inside.value);
    assert!(
        inside.value.contains("the verdict depends on the reading"),
        "{}",
        inside.value
    );
    assert!(
        inside.value.contains("+0.048 from the paper's"),
        "{}",
        inside.value
    );
    assert!(
        inside.value.contains("all 242 preferences 0.875"),
        "{}",
        inside.value
    );
    assert_eq!(row(0.940).verdict, Verdict::Larger);
    assert_eq!(row(0.820).verdict, Verdict::Smaller);
}

#[test]
fn one_rounds_band_covers_a_new_round() {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};
    // Five rounds of a normal score (SD 0.02): their mean and SE as the paper reports them;
    // a sixth round falls within table1_bands(SE) of the mean. Nominal 90%; measured 89.9%
    // of 20,000.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut inside = 0;
    for _ in 0..20_000 {
        let mut z = || -> f64 {
            let x: f64 = StandardNormal.sample(&mut rng);
            0.8 + 0.02 * x
        };
        let rounds: Vec<f64> = (0..TABLE1_ROUNDS).map(|_| z()).collect();
        let (m, se) = (mean(&rounds), std_err(&rounds));
        let (band, _) = table1_bands(se);
        inside += usize::from((z() - m).abs() <= band);
    }
    let c = inside as f64 / 20_000.0;
    println!("one round's band covers {:.1}%", 100.0 * c);
    assert!((0.85..=0.95).contains(&c), "{c}");
}

#[test]
fn table_one_compares_one_round_with_one_rounds_spread() {
    // t(0.95, 4) = 2.131847. SE reading: 2.131847 * 0.010 * sqrt(6) = 0.052219; SD reading:
    // 2.131847 * 0.010 * sqrt(1.2) = 0.023353.
    let (se, sd) = table1_bands(0.010);
    assert!(
        (se - 0.052219).abs() < 1e-5 && (sd - 0.023353).abs() < 1e-5,
        "{se} {sd}"
    );
}

#[test]
fn the_summary_line_counts_every_level() {
    let claim = |v| Claim {
        section: "RQ1",
        claim: String::new(),
        paper: String::new(),
        value: String::new(),
        verdict: v,
        source: String::new(),
        p_value: None,
    };
    let c = [
        claim(Verdict::Confirmed),
        claim(Verdict::Confirmed),
        claim(Verdict::Inconclusive),
        claim(Verdict::NotMeasured),
    ];
    assert_eq!(
        summary_line(&c),
        "4 claims: 2 confirmed, 0 consistent but imprecise, 0 larger than the paper, 0 smaller than the paper, 0 contradicted, 1 inconclusive, 1 not measured at this scale."
    );
}

#[test]
fn a_missing_results_root_names_every_claim_not_measured() {
    let dir = tempfile::tempdir().unwrap();
    let c = claims(dir.path()).unwrap();
    assert!(c.len() >= 25, "{}", c.len());
    assert!(
        c.iter().all(|c| c.verdict == Verdict::NotMeasured),
        "{c:#?}"
    );
    assert!(
        c.iter()
            .all(|c| c.value.starts_with("not committed") || c.value.starts_with("not measured"))
    );
}

fn write_long(dir: &Path, rows: &[(&str, &str, u64, u64, EvalPhase, f64)]) {
    let tables = dir.join("tables");
    std::fs::create_dir_all(&tables).unwrap();
    let mut text = String::from(
        "run_id,method,mask_source,instructions,lambda,false_positive,false_negative,seed,demos,phase,preference,density,win_rate,regret,reward_variance\n",
    );
    for (method, source, seed, demos, phase, win) in rows {
        text += &format!(
            "x,{method},{source},clear,,,,{seed},{demos},{phase},1_0_0_0_0,sparse,{win},0.1,\n"
        );
    }
    std::fs::write(tables.join("runs_long.csv"), text).unwrap();
}

#[test]
fn the_cup_findings_pair_corrected_uncorrected_and_oracle_runs_by_seed() {
    let root = tempfile::tempdir().unwrap();
    let mut grid = Vec::new();
    let mut cup = Vec::new();
    for (seed, (plain, fixed, oracle)) in [
        (1, (0.60, 0.66, 0.70)),
        (2, (0.62, 0.67, 0.72)),
        (3, (0.61, 0.67, 0.71)),
    ] {
        grid.push(("masked-llm", "llm", seed, 10, EvalPhase::Pretrain, plain));
        grid.push((
            "masked-oracle",
            "oracle",
            seed,
            10,
            EvalPhase::Pretrain,
            oracle,
        ));
        cup.push((
            "masked-llm",
            "llm_corrected",
            seed,
            10,
            EvalPhase::Pretrain,
            fixed,
        ));
    }
    // A seed without its pair is left out.
    cup.push((
        "masked-llm",
        "llm_corrected",
        4,
        10,
        EvalPhase::Pretrain,
        0.9,
    ));
    write_long(&root.path().join("rq1-demos"), &grid);
    write_long(&root.path().join("rq1-cup"), &cup);
    let f = findings(root.path()).unwrap();
    let row = f
        .iter()
        .find(|f| {
            f.finding
                .starts_with("Masked IRL (LLM) with R20 restored, 10 demonstrations, train")
        })
        .unwrap();
    // Gain 0.0567 over 3 seeds; gap closed (2.00 - 1.83) / (2.13 - 1.83) = 57%.
    assert!(row.value.starts_with("gain +0.057 ["), "{}", row.value);
    assert!(row.value.contains("3 seeds (confirmed)"), "{}", row.value);
    assert!(row.value.contains("gap closed 57% ["), "{}", row.value);
    assert!(
        row.value
            .contains("uncorrected 0.610, corrected 0.667, oracle 0.710"),
        "{}",
        row.value
    );
    let other = f
        .iter()
        .find(|f| {
            f.finding
                .starts_with("Masked IRL (LLM) with R20 restored, 50 demonstrations")
        })
        .unwrap();
    assert!(other.value.starts_with("not committed"), "{}", other.value);
}
