//! Conclusions across worlds (a results directory of several dataset seeds,
//! `sweep.dataset_seeds`): each oracle ordering of Fig. 3 with the dataset as the resampling
//! unit, its per-world verdicts, and the variance of the paired difference split between
//! datasets and training seeds. Writes `RESULTS/summary.md` and `RESULTS/tables/worlds.csv`
//! beside the worlds' own results directories.

use crate::analysis::claims::{
    LongTable, Ordering, POWER, Verdict, ordering, ordering_seeds, per_seed_win_rate, power_text,
    row_seed,
};
use crate::analysis::stats::mean;
use crate::records::Worlds;
use crate::records::{DENSITIES, FIG3_PHASES, paper_name, phase_description};
use anyhow::{Result, bail};
use mirl_learn::phase::EvalPhase;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// The oracle orderings of Fig. 3: (method, baseline).
pub const ORACLE_ORDERINGS: [(&str, &str); 3] = [
    ("masked-oracle", "lcrl"),
    ("explicit-oracle", "lcrl"),
    ("masked-oracle", "explicit-oracle"),
];

/// One ordering over the worlds.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldOrdering {
    /// The method (preset id).
    pub method: &'static str,
    /// Its baseline (preset id).
    pub baseline: &'static str,
    /// Demonstrations per preference.
    pub demos: usize,
    /// Evaluation phase.
    pub phase: EvalPhase,
    /// A density class, or every preference.
    pub density: Option<&'static str>,
    /// Per world: its dataset seed and the paired ordering over its training seeds (`None`
    /// with fewer than 2 matched seeds).
    pub per_world: Vec<(u64, Option<Ordering>)>,
    /// Over the worlds' mean differences: the mean, its 90% t interval (worlds - 1 degrees of
    /// freedom) and verdict; `None` with fewer than 2 measured worlds.
    pub across: Option<Ordering>,
    /// The variance of a run's paired difference between worlds and between training seeds
    /// within a world (one-way random effects, method of moments; the between part clipped at
    /// 0); `None` with fewer than 2 worlds.
    pub variance: Option<(f64, f64)>,
    /// When the ordering across worlds is inconclusive: the worlds (each at its training seeds)
    /// at which the observed mean and SD of the worlds' mean differences give a [`POWER`] chance
    /// of a decisive verdict by the same rule, simulated (`claims::ordering_seeds`), or `None`
    /// when not within `claims::MAX_SEEDS` worlds. Absent when decided or not measured.
    pub worlds_needed: Option<Option<usize>>,
}

/// Per world, per training seed, the paired difference `method - baseline`.
type Differences = Vec<(u64, BTreeMap<u64, f64>)>;

/// The worlds' tables (`tables/runs_long.csv` of each world directory); an absent one is an
/// error naming it.
fn world_tables(results: &Path, worlds: &Worlds) -> Result<Vec<(u64, LongTable)>> {
    let mut out = Vec::new();
    for (seed, dir) in &worlds.worlds {
        match LongTable::read(&results.join(dir))? {
            Some(t) => out.push((*seed, t)),
            None => bail!(
                "{}: no tables/runs_long.csv (run `mirl report` on it)",
                results.join(dir).display()
            ),
        }
    }
    Ok(out)
}

/// Every oracle ordering of Fig. 3 over the worlds of `results`.
pub fn orderings(results: &Path, worlds: &Worlds) -> Result<Vec<WorldOrdering>> {
    let tables = world_tables(results, worlds)?;
    let mut demos: Vec<usize> = tables
        .iter()
        .flat_map(|(_, t)| t.demo_counts("lcrl"))
        .collect();
    demos.sort_unstable();
    demos.dedup();
    let mut out = Vec::new();
    for &d in &demos {
        for (method, baseline) in ORACLE_ORDERINGS {
            for phase in FIG3_PHASES {
                for density in std::iter::once(None).chain(DENSITIES.iter().map(|d| Some(*d))) {
                    let diffs: Differences = tables
                        .iter()
                        .map(|(w, t)| {
                            let a = per_seed_win_rate(t, method, d, phase, density);
                            let b = per_seed_win_rate(t, baseline, d, phase, density);
                            let diff = a
                                .iter()
                                .filter_map(|(s, x)| b.get(s).map(|y| (*s, x - y)))
                                .collect();
                            (*w, diff)
                        })
                        .collect();
                    out.push(judge(method, baseline, d, phase, density, &diffs));
                }
            }
        }
    }
    Ok(out)
}

/// One ordering from its per-world, per-seed differences.
fn judge(
    method: &'static str,
    baseline: &'static str,
    demos: usize,
    phase: EvalPhase,
    density: Option<&'static str>,
    diffs: &Differences,
) -> WorldOrdering {
    let per_world: Vec<(u64, Option<Ordering>)> = diffs
        .iter()
        .map(|(w, d)| {
            let d: Vec<f64> = d.values().copied().collect();
            (*w, ordering(&d, &vec![0.0; d.len()]))
        })
        .collect();
    let measured: Vec<Vec<f64>> = diffs
        .iter()
        .map(|(_, d)| d.values().copied().collect::<Vec<f64>>())
        .filter(|d| d.len() >= 2)
        .collect();
    let means: Vec<f64> = measured.iter().map(|d| mean(d)).collect();
    let across = ordering(&means, &vec![0.0; means.len()]);
    let variance = (measured.len() >= 2).then(|| variance_split(&measured));
    let mut o = WorldOrdering {
        method,
        baseline,
        demos,
        phase,
        density,
        per_world,
        across,
        variance,
        worlds_needed: None,
    };
    if o.across.is_some_and(|a| a.verdict == Verdict::Inconclusive) {
        o.worlds_needed = Some(ordering_seeds(&means, row_seed(&name(&o))));
    }
    o
}

/// One-way random effects by the method of moments: (between-world, within-world) variance of
/// the groups' values. With unequal group sizes the between part uses n0 = (N - sum n_i^2 / N)
/// / (groups - 1).
pub fn variance_split(groups: &[Vec<f64>]) -> (f64, f64) {
    let k = groups.len() as f64;
    let n: f64 = groups.iter().map(|g| g.len() as f64).sum();
    let grand = groups.iter().flatten().sum::<f64>() / n;
    let within: f64 = groups
        .iter()
        .map(|g| {
            let m = mean(g);
            g.iter().map(|x| (x - m).powi(2)).sum::<f64>()
        })
        .sum::<f64>()
        / (n - k);
    let between: f64 = groups
        .iter()
        .map(|g| g.len() as f64 * (mean(g) - grand).powi(2))
        .sum::<f64>()
        / (k - 1.0);
    let n0 = (n - groups.iter().map(|g| (g.len() as f64).powi(2)).sum::<f64>() / n) / (k - 1.0);
    (((between - within) / n0).max(0.0), within)
}

fn signed(x: f64) -> String {
    format!("{x:+.3}")
}

/// The ordering's row name: "Masked IRL (Oracle) above LC-RL: train, after pretraining, all".
fn name(o: &WorldOrdering) -> String {
    format!(
        "{} above {}: {}, {}",
        paper_name(o.method),
        paper_name(o.baseline),
        phase_description(o.phase),
        o.density.unwrap_or("all preferences")
    )
}

/// `RESULTS/summary.md` of a worlds directory.
pub fn markdown(worlds: &Worlds, orderings: &[WorldOrdering]) -> String {
    let mut md = format!(
        "# Worlds: {}\n\n{} worlds (dataset seeds {}), each a results directory of its own ({}). \
         Per world: the paired difference over its training seeds, mean and 90% t interval, and the \
         ordering's verdict (confirmed above 0, contradicted below, otherwise inconclusive). Across \
         worlds: the same rule on the worlds' mean differences, the dataset the resampling unit \
         ({} - 1 degrees of freedom). Variance split: a run's paired difference, between worlds and \
         between training seeds within a world (one-way random effects, method of moments; the \
         between part clipped at 0), with the between share. An ordering inconclusive across \
         worlds names the worlds (each at its training seeds) at which its observed mean and SD \
         of the worlds' differences give an {:.0}% chance of a decisive verdict (simulated).\n\n",
        worlds.scenario,
        worlds.worlds.len(),
        worlds
            .worlds
            .iter()
            .map(|(s, _)| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        worlds
            .worlds
            .iter()
            .map(|(_, d)| format!("`{d}/`"))
            .collect::<Vec<_>>()
            .join(", "),
        worlds.worlds.len(),
        100.0 * POWER
    );
    let mut demos: Vec<usize> = orderings.iter().map(|o| o.demos).collect();
    demos.dedup();
    for d in demos {
        let _ = write!(
            md,
            "## {d} demonstrations\n\n| ordering | across worlds | worlds confirmed / contradicted / inconclusive | per world | SD between worlds | SD within (seeds) | between share |\n|---|---|---|---|---|---|---|\n"
        );
        for o in orderings.iter().filter(|o| o.demos == d) {
            let across = match &o.across {
                Some(a) => format!(
                    "{} [{}, {}], {} worlds: **{}**{}",
                    signed(a.diff),
                    signed(a.interval.0),
                    signed(a.interval.1),
                    a.seeds,
                    a.verdict.name(),
                    o.worlds_needed
                        .map_or(String::new(), |n| power_text(n, "worlds"))
                ),
                None => "fewer than 2 measured worlds".into(),
            };
            let count = |v: Verdict| {
                o.per_world
                    .iter()
                    .filter(|(_, p)| p.is_some_and(|p| p.verdict == v))
                    .count()
            };
            let per_world: Vec<String> = o
                .per_world
                .iter()
                .map(|(w, p)| match p {
                    Some(p) => format!("{w}: {}", signed(p.diff)),
                    None => format!("{w}: -"),
                })
                .collect();
            let (sd_b, sd_w, share) = match o.variance {
                Some((b, w)) => (
                    format!("{:.3}", b.sqrt()),
                    format!("{:.3}", w.sqrt()),
                    if b + w > 0.0 {
                        format!("{:.0}%", 100.0 * b / (b + w))
                    } else {
                        "-".into()
                    },
                ),
                None => ("-".into(), "-".into(), "-".into()),
            };
            let _ = writeln!(
                md,
                "| {} | {across} | {} / {} / {} | {} | {sd_b} | {sd_w} | {share} |",
                name(o),
                count(Verdict::Confirmed),
                count(Verdict::Contradicted),
                count(Verdict::Inconclusive),
                per_world.join("; ")
            );
        }
        md.push('\n');
    }
    md
}

/// `RESULTS/tables/worlds.csv`: one line per ordering and world (and one with world "all" for
/// the ordering across worlds).
pub fn csv(orderings: &[WorldOrdering]) -> String {
    let mut out = String::from(
        "method,baseline,demos,phase,density,world,diff,lower,upper,seeds,verdict,var_between,var_within\n",
    );
    for o in orderings {
        let density = o.density.unwrap_or("all");
        let (vb, vw) = o.variance.map_or((String::new(), String::new()), |(b, w)| {
            (b.to_string(), w.to_string())
        });
        let mut line = |world: String, p: &Option<Ordering>, vb: &str, vw: &str| {
            let (diff, lo, hi, n, v) = match p {
                Some(p) => (
                    p.diff.to_string(),
                    p.interval.0.to_string(),
                    p.interval.1.to_string(),
                    p.seeds.to_string(),
                    p.verdict.name().to_string(),
                ),
                None => Default::default(),
            };
            let _ = writeln!(
                out,
                "{},{},{},{},{density},{world},{diff},{lo},{hi},{n},{v},{vb},{vw}",
                o.method, o.baseline, o.demos, o.phase
            );
        };
        for (w, p) in &o.per_world {
            line(w.to_string(), p, "", "");
        }
        line("all".into(), &o.across, &vb, &vw);
    }
    out
}

/// Writes a worlds directory's `summary.md` and `tables/worlds.csv`.
pub fn write(results: &Path, worlds: &Worlds) -> Result<Vec<WorldOrdering>> {
    let orderings = orderings(results, worlds)?;
    let tables = results.join("tables");
    std::fs::create_dir_all(&tables)
        .map_err(|e| anyhow::anyhow!("creating {}: {e}", tables.display()))?;
    mirl_learn::write_atomically(&tables.join("worlds.csv"), csv(&orderings).as_bytes())?;
    mirl_learn::write_atomically(
        &results.join("summary.md"),
        markdown(worlds, &orderings).as_bytes(),
    )?;
    Ok(orderings)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::stats::COVERAGE;
    use crate::analysis::stats::{std_err, t_quantile};

    #[test]
    fn the_variance_split_matches_hand_values() {
        // Two worlds of two seeds: means 1 and 3, within-world deviations +-1.
        // MS within = 4 / 2 = 2; MS between = 2 (1 + 1) / 1 = 4; n0 = 2: between (4 - 2) / 2 = 1.
        let (b, w) = variance_split(&[vec![0.0, 2.0], vec![2.0, 4.0]]);
        assert!(
            (b - 1.0).abs() < 1e-12 && (w - 2.0).abs() < 1e-12,
            "{b} {w}"
        );
        // No world effect beyond the seeds' spread: the between part is clipped at 0.
        let (b, _) = variance_split(&[vec![0.0, 2.0], vec![0.1, 1.9]]);
        assert_eq!(b, 0.0);
    }

    /// Per world, three training seeds at the world's mean (+-0.001).
    fn worlds_at(means: &[f64]) -> Differences {
        means
            .iter()
            .enumerate()
            .map(|(w, m)| {
                let d = [(1, m + 0.001), (2, m - 0.001), (3, *m)]
                    .into_iter()
                    .collect();
                (w as u64, d)
            })
            .collect()
    }

    #[test]
    fn an_inconclusive_ordering_across_worlds_names_the_worlds_that_would_decide_it() {
        let judged = |means: &[f64]| {
            judge(
                "masked-oracle",
                "lcrl",
                10,
                EvalPhase::Pretrain,
                None,
                &worlds_at(means),
            )
        };
        // Two worlds agree in sign but one degree of freedom cannot decide: an effect of about
        // 3 SDs of the world means is decided with 80% power by a handful of worlds.
        let two = judged(&[0.05, 0.03]);
        assert_eq!(two.across.unwrap().verdict, Verdict::Inconclusive);
        let n = two
            .worlds_needed
            .unwrap()
            .expect("decidable within 40 worlds");
        assert!((3..=6).contains(&n), "{n} worlds");
        // No effect: no number of worlds decides it.
        let flat = judged(&[0.01, -0.01, 0.0, 0.005, -0.005]);
        assert_eq!(flat.across.unwrap().verdict, Verdict::Inconclusive);
        assert_eq!(flat.worlds_needed, Some(None));
        // Decided: nothing to say.
        let decided = judged(&[0.05, 0.04, 0.06, 0.05, 0.045]);
        assert_eq!(decided.across.unwrap().verdict, Verdict::Confirmed);
        assert_eq!(decided.worlds_needed, None);
        // The summary says it.
        let worlds = Worlds {
            scenario: "t".into(),
            worlds: vec![(0, "dataset-0".into()), (1, "dataset-1".into())],
        };
        let md = markdown(&worlds, &[two]);
        assert!(
            md.contains(&format!(
                "**inconclusive**; {n} worlds for an 80% chance of a decisive verdict (simulated)"
            )),
            "{md}"
        );
    }

    #[test]
    fn the_world_is_the_resampling_unit() {
        // Three worlds whose seeds agree closely, but whose means differ in sign: each world's
        // own verdict is decisive, the ordering across worlds is not.
        let diffs = worlds_at(&[0.05, 0.06, -0.04]);
        let o = judge(
            "masked-oracle",
            "lcrl",
            10,
            EvalPhase::Pretrain,
            None,
            &diffs,
        );
        let verdicts: Vec<Verdict> = o
            .per_world
            .iter()
            .map(|(_, p)| p.unwrap().verdict)
            .collect();
        assert_eq!(
            verdicts,
            vec![
                Verdict::Confirmed,
                Verdict::Confirmed,
                Verdict::Contradicted
            ]
        );
        let across = o.across.unwrap();
        assert_eq!(across.seeds, 3, "three worlds");
        assert_eq!(across.verdict, Verdict::Inconclusive, "{across:?}");
        let (b, w) = o.variance.unwrap();
        assert!(b > 100.0 * w, "the worlds dominate: {b} {w}");
        let means = [0.05, 0.06, -0.04];
        let half = t_quantile(0.5 + COVERAGE / 2.0, 2.0) * std_err(&means);
        assert!((across.interval.1 - across.diff - half).abs() < 1e-12);
    }
}
