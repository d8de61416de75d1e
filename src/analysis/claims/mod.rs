//! `mirl claims`: every quantitative claim of the paper against the committed results, in one
//! table (`results/CLAIMS.md`): the claim, the paper's statement and number, this harness's value
//! with its uncertainty, a verdict by a stated rule, and the results directory it came from.
//!
//! Rules (also in the file's header and docs/claims.md), in four levels:
//! - **Orderings** ("A above B"): per seed the difference of the two methods' mean win rates
//!   (seeds matched); the 90% two-sided t interval of the mean difference. *confirmed*: it lies
//!   above 0; *contradicted*: below 0; otherwise *inconclusive*, with the largest difference the
//!   interval rules out (an equivalence bound).
//! - **Numbers** (a relative change, a data factor): a relative change with Fieller's 90%
//!   interval of the ratio of paired means; a data factor with the monotone interval of
//!   [`efficiency::factor_interval`] (censored ends stay censored), from 3 seeds. *confirmed*:
//!   the interval contains the paper's value and meets the kind's [`Precision`] (relative
//!   change: half-width at most 5 points; factor: upper / lower at most 2); *consistent but
//!   imprecise*: contains it, misses the target; *contradicted*: excludes it, with the side.
//! - **Table I F1**: the release's recorded masks are one round, compared with one round's 90%
//!   spread about the paper's mean of 5 rounds ([`table1_bands`]): *confirmed* inside it,
//!   *contradicted* outside.
//! - **Families** (Fig. 3's 12 cells, RQ2's 3 methods): each cell's ordering, its verdict
//!   Holm-adjusted within the family ([`family_claims`]); one family row.
//! - **"Up to"**: the largest cell, with a simultaneous (Bonferroni over Fieller) interval.
//! - Anything whose results are not committed, or have too few matched seeds, is *not
//!   measured*, with what is missing.

mod findings;
mod long_table;
mod power;
mod rq1;
mod rq2;
mod rq3;
mod rules;
mod sources;
mod statements;
mod table1;
mod verdict;

pub use findings::{Finding, cup_misses, findings, language_findings};
pub use long_table::LongTable;
pub(crate) use long_table::per_seed_win_rate;
pub use power::{POWER, ordering_seeds, text as seeds_text, text_in as power_text};
pub use rules::{
    HolmCell, Ordering, RelativeChange, decided_p, holm_cells, holm_step_intervals, ordering,
    relative_change, row_seed,
};
pub use statements::{NON_INFERIORITY_MARGIN, wilson};
pub use table1::{table1_bands, table1_verdict};
pub use verdict::{Claim, FACTOR_PRECISION, Precision, RELATIVE_PRECISION, Verdict};

use crate::records::FIG3_PHASES;
use anyhow::{Context, Result, bail};
use rq1::{committed_runs, rq1_factors, rq1_llm_gap, rq1_orderings};
use rq2::rq2;
use rq3::rq3;
use sources::{GRID, PROTOCOL, RQ2};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use table1::{read_table1, table1};

/// Every claim, checked against the results under `root` (`results/`).
pub fn claims(root: &Path) -> Result<Vec<Claim>> {
    let mut out = Vec::new();
    let table = |name: &str| LongTable::read(&root.join(name));
    // Fig. 3 and the data factors at the paper's protocol (1000 pretraining epochs, 5 seeds);
    // the 300-epoch demonstration grid for the data factors as a demonstration-count picture
    // and for the GPT-4o-mask methods from 1 to 50 demonstrations.
    rq1_orderings(table(PROTOCOL)?.as_ref(), &mut out);
    rq1_factors(&root.join(PROTOCOL), PROTOCOL, &mut out)?;
    rq1_factors(&root.join(GRID), GRID, &mut out)?;
    rq1_llm_gap(table(GRID)?.as_ref(), &mut out);
    rq2(table(RQ2)?.as_ref(), &mut out);
    let table1_rows = read_table1(&root.join("table1/table1.json"))?;
    table1(table1_rows.as_ref(), &mut out);
    let rq3_family = rq3(table(sources::RQ3)?.as_ref(), &mut out);
    // The results section's statements without digits (after the numbered rows, which keep
    // their numbers).
    let factor_row = out
        .iter()
        .position(|c| c.claim.starts_with("Data factor of LC-RL") && c.source == PROTOCOL);
    statements::rq1(table(PROTOCOL)?.as_ref(), table(GRID)?.as_ref(), &mut out);
    statements::rq2(table(RQ2)?.as_ref(), RQ2, &mut out);
    statements::table1_scores(table1_rows.as_ref(), &mut out);
    statements::rq3(table(sources::RQ3)?.as_ref(), &mut out);
    let conclusion =
        statements::conclusion(factor_row.map(|i| &out[i]), factor_row.map_or(0, |i| i + 1));
    out.push(conclusion);
    // RQ3's sentence as one family (after every numbered row, which keep their numbers).
    out.push(rq3_family);
    Ok(out)
}

/// `results/CLAIMS.md`: the rules and one table of every claim, then the findings beyond them.
pub fn markdown(
    claims: &[Claim],
    findings: &[Finding],
    language: &[Finding],
    provenance: &BTreeMap<String, String>,
    cup_misses: Option<(u64, u64)>,
) -> String {
    let mut md = String::from("# The paper's claims, checked\n\n");
    md.push_str(&format!(
        "Written by `mirl claims` from the committed results (`results/`); a test regenerates it and fails when it differs. \
         Values are over seeds, paired where the seeds match (every run of a comparison shares its seeds).\n\n\
         Rules, in four levels (each level's count is in the last line):\n\
         - **Orderings** (\"A above B\"): per seed, the difference of the mean win rates (or the metric named), seeds matched; its 90% two-sided t interval (shown). \
         *confirmed*: the interval lies above 0; *contradicted*: below 0; otherwise *inconclusive*, with the largest difference either way the interval rules out.\n\
         - **Numbers** (relative changes, data factors): relative changes (mean(A) / mean(B) - 1) with Fieller's 90% interval of the ratio of paired means \
         (unbounded, and no verdict, when mean(B) is not separated from 0); data factors from the measured counts alone, assuming only a rising curve: the crossing lies beyond the largest count where a one-sided paired t test at 5% shows the baseline below the target \
         and before the smallest count where one shows it above (no interpolation; ends censored at the smallest or largest count; the estimate always inside), from 3 seeds. \
         Relative changes cover 90% at 3 and 5 seeds on normal data; the factor interval at least 88% on linear, power-law and exponential learning curves over both grids at 3 and 5 seeds (simulated in the tests). \
         *confirmed*: the interval contains the paper's value and meets the precision target (relative change: half-width at most 5 points; data factor: upper / lower at most 2); \
         *consistent but imprecise*: contains it and misses the target. An interval that excludes it is *larger than the paper* (farther from no effect: 0 for a relative change, 1 for a factor) \
         or *smaller than the paper* (nearer to it, saying whether its direction is still shown), and *contradicted* only when the effect is reversed (the interval lies beyond no effect, away from the paper's value).\n\
         - **Table I F1**: the release's recorded masks are one round, compared with one round's 90% spread about the paper's mean of 5 rounds under both readings of its ±: \
         t(0.95, 4) × SE × sqrt(6) reading it as standard errors (its words), t(0.95, 4) × SD × sqrt(1.2) reading it as the rounds' SD. *confirmed* inside both; \
         *consistent but imprecise* inside the first only (the verdict depends on the reading, and the row says so); *larger* or *smaller than the paper* outside both.\n\
         - **Families** (a claim the paper states of several cells: Fig. 3's 12, RQ2's 3 methods, RQ3's 3 baselines per row and its sentence's 12 in the last row): each cell's ordering with its verdict Holm-adjusted \
         within the family (one-sided paired t tests at 0.05, \"above\" and \"below\" each adjusted): *confirmed* when \"above\" survives, *contradicted* \
         when \"below\" does; the family row is confirmed when every cell is, contradicted when one is, otherwise inconclusive. \
         A cell's interval (and its \"rules out\" bound) is at the level its Holm step used: each end one-sided at 0.05 / the hypotheses left at the cell's step \
         (or at the step where Holm stopped), so it lies above 0 exactly when the cell is confirmed and below 0 exactly when contradicted.\n\
         - **Families in one row** (the results section's statements without digits, rows after the numbered claims): the same Holm rule within the row, \
         each cell's mean difference and adjusted p above / below shown in the row. *Non-inferiority* (\"matches or outperforms\"): the cell's difference plus the \
         margin of {NON_INFERIORITY_MARGIN} win rate (fixed before the 10-seed runs) is tested instead: *confirmed* when it is above -{NON_INFERIORITY_MARGIN}, \
         *contradicted* when below. Area under the demonstration curve: per seed the trapezoid area of the win rate against ln(demonstrations), \
         divided by the range (a mean win rate), on the counts both methods ran at.\n\
         - **Table I beyond F1**: precision and recall by the F1 band rule; the relative F1 of disambiguated over ambiguous with the two F1 bands combined on the log scale; \
         instruction accuracy with its 90% Wilson interval over the round's queries; candidates per query with the 90% t interval over the answered queries; \
         these three judged as numbers (precision target: half-width 5 points).\n\
         - **\"Up to\"**: the largest cell, with an interval for the largest true value from every cell's Fieller interval at the simultaneous level \
         1 - 0.10 / cells (Bonferroni); judged as a number.\n\
         - **Seeds needed**: an inconclusive ordering, cell or family, or an imprecise relative change, names the seeds at which its observed effect and spread give an 80% chance \
         of a decisive verdict under its own rule (simulated: normal seeds with each cell's observed mean and SD, cells independent, Holm within its family; 1,000 experiments per count, \
         2 to 40 seeds); a data factor and the \"up to\" row likewise, through their own procedures; Table I's rows are one recorded round.\n\
         - Results not committed, or too few matched seeds: *not measured at this scale*, naming what is missing.\n\n",
    ));
    md.push_str("| # | section | claim | paper | this harness | verdict | from |\n|---|---|---|---|---|---|---|\n");
    for (i, c) in claims.iter().enumerate() {
        let from = match provenance.get(&c.source) {
            Some(p) => format!("`results/{}` ({p})", c.source),
            None => format!("`results/{}`", c.source),
        };
        // The release's GPT-4o masks leave out the cup's R20: every LLM-mask row is limited by
        // them (the findings below restore it).
        let limited = if c.claim.contains("(LLM)") {
            "; LLM masks: the release's GPT-4o masks, which leave out the cup's R20 (see \"Beyond \
             the paper\" below)"
        } else {
            ""
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | **{}** | {from}{limited} |",
            i + 1,
            c.section,
            c.claim,
            c.paper.replace('|', "\\|"),
            c.value,
            c.verdict.name(),
        );
    }
    let _ = writeln!(md, "\n{}\n\n{}", summary_line(claims), fdr_line(claims));
    if !findings.is_empty() {
        let missed = match cup_misses {
            Some((absent, weighted)) => {
                format!("in {absent} of the {weighted} preferences that weight it")
            }
            None => "(how often: `results/table1` is not committed)".into(),
        };
        let _ = write!(
            md,
            "\n## Beyond the paper: the GPT-4o masks with the cup's R20 restored\n\n\
             The release's GPT-4o masks leave out R20, the one state dimension the cup feature reads, {missed} \
             (`results/table1`). `results/rq1-cup` restores it (`[[training.llm_mask_corrections]]`) and pairs by seed with `results/rq1-demos`. \
             Gain: corrected minus uncorrected win rate, mean over seeds with its 90% paired t interval (and the ordering's verdict by the rule above). \
             Gap closed: (corrected - uncorrected) / (oracle - uncorrected) of the seed means, with Fieller's 90% interval.\n\n\
             | # | finding | this harness | from |\n|---|---|---|---|\n",
        );
        finding_rows(&mut md, findings);
    }
    if !language.is_empty() {
        let _ = write!(
            md,
            "\n## Beyond the paper: what the language conditioning adds\n\n\
             The release's no-language ablations (`meirl_no_lang`, `explicitmask_no_lang`, `maskedrl_no_lang`: the same networks without FiLM, so the reward reads the states alone; \
             Explicit Mask still masks the states and Masked IRL still applies the masking loss with the preference's mask) against the methods they ablate, \
             at the paper's simulation protocol (`results/no-language` paired by seed with `results/rq1-protocol`) and on the real robot (`results/rq3-no-language` with `results/rq3`). \
             Value: win rate with language minus without, mean over the matched seeds with its 90% paired t interval and the ordering's verdict by the rule above \
             (confirmed: the conditioning helps; contradicted: the ablation does better).\n\n\
             | # | finding | this harness | from |\n|---|---|---|---|\n",
        );
        finding_rows(&mut md, language);
    }
    md
}

/// The rows of a findings table, numbered from 1, each directory of `source` as a path under
/// `results/`.
fn finding_rows(md: &mut String, findings: &[Finding]) {
    for (i, f) in findings.iter().enumerate() {
        let _ = writeln!(
            md,
            "| {} | {} | {} | `results/{}` |",
            i + 1,
            f.finding,
            f.value,
            f.source.replace(", ", "`, `results/")
        );
    }
}

/// What made a results directory's numbers, from its run files: the learner versions (crate
/// version and commit), the pretraining (and fine-tuning) epochs and the seeds. A directory
/// without run files says so; one that is not a sweep's (Table I) has no learner.
pub fn directory_provenance(dir: &Path) -> Result<String> {
    if !dir.join("runs").is_dir() {
        return Ok(if dir.join("table1.json").is_file() {
            "recorded LLM replies; no learner".into()
        } else if dir.is_dir() {
            "no run files committed: learner version not recorded".into()
        } else {
            "not committed".into()
        });
    }
    let runs = committed_runs(dir)?;
    let mut versions: Vec<String> = runs.iter().map(|r| r.learner_version()).collect();
    versions.sort();
    versions.dedup();
    let mut epochs: Vec<String> = runs
        .iter()
        .map(|r| {
            let s = r.spec.training.settings;
            if s.finetune_epochs > 0 {
                format!("{} + {}", s.epochs, s.finetune_epochs)
            } else {
                s.epochs.to_string()
            }
        })
        .collect();
    epochs.sort();
    epochs.dedup();
    let mut seeds: Vec<u64> = runs.iter().map(|r| r.spec.seed()).collect();
    seeds.sort_unstable();
    seeds.dedup();
    Ok(format!(
        "learner {}; {} epochs; {} seeds",
        versions.join(", "),
        epochs.join(" or "),
        seeds.len()
    ))
}

/// "N claims: a confirmed, b consistent but imprecise, ...": each level's count.
pub fn summary_line(claims: &[Claim]) -> String {
    let counts: Vec<String> = Verdict::ALL
        .iter()
        .map(|v| {
            let n = claims.iter().filter(|c| c.verdict == *v).count();
            format!("{n} {}", v.name())
        })
        .collect();
    format!("{} claims: {}.", claims.len(), counts.join(", "))
}

/// The false discovery rate of the table-wide line.
pub const TABLE_FDR: f64 = 0.10;

/// The rows that survive Benjamini-Hochberg at `q` over every row with a p-value: the largest
/// k with p_(k) <= k q / m sets the threshold, and every row at or below it survives.
pub fn benjamini_hochberg(claims: &[Claim], q: f64) -> Vec<bool> {
    let mut p: Vec<f64> = claims.iter().filter_map(|c| c.p_value).collect();
    p.sort_by(f64::total_cmp);
    let m = p.len() as f64;
    let threshold = p
        .iter()
        .enumerate()
        .filter(|(k, pk)| **pk <= (*k + 1) as f64 * q / m)
        .map(|(_, pk)| *pk)
        .fold(f64::NEG_INFINITY, f64::max);
    claims
        .iter()
        .map(|c| c.p_value.is_some_and(|p| p <= threshold))
        .collect()
}

/// The table-wide line: how many confirmed and contradicted ordering-type rows survive
/// Benjamini-Hochberg at [`TABLE_FDR`].
pub fn fdr_line(claims: &[Claim]) -> String {
    let survives = benjamini_hochberg(claims, TABLE_FDR);
    let tested = claims.iter().filter(|c| c.p_value.is_some()).count();
    let count = |v: Verdict| {
        let rows = claims
            .iter()
            .filter(|c| c.p_value.is_some() && c.verdict == v);
        let kept = claims
            .iter()
            .zip(&survives)
            .filter(|(c, s)| **s && c.verdict == v)
            .count();
        (kept, rows.count())
    };
    let (c, ct) = count(Verdict::Confirmed);
    let (x, xt) = count(Verdict::Contradicted);
    format!(
        "Across the table: Benjamini-Hochberg at {:.0}% over the {tested} ordering-type rows (orderings, family cells and families; each row's two-sided p in the direction it decides, unadjusted for a cell or a single ordering, the family's Holm-adjusted one for a family row): \
         {c} of {ct} confirmed and {x} of {xt} contradicted rows survive. Numbers and Table I rows are estimates against the paper's values, not tests of an effect, and are not in it.",
        100.0 * TABLE_FDR
    )
}

/// `mirl claims`: checks every claim against `root` and writes the table to `out` (through a
/// temporary file); returns the Markdown.
pub fn write_claims(root: &Path, out: &Path) -> Result<String> {
    if !root.is_dir() {
        bail!("{} is not a results directory", root.display());
    }
    let claims = claims(root)?;
    let mut provenance = BTreeMap::new();
    for c in &claims {
        if !provenance.contains_key(&c.source) {
            provenance.insert(
                c.source.clone(),
                directory_provenance(&root.join(&c.source))?,
            );
        }
    }
    let md = markdown(
        &claims,
        &findings(root)?,
        &language_findings(root)?,
        &provenance,
        cup_misses(&root.join("table1/table1.json"))?,
    );
    mirl_learn::write_atomically(out, md.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(md)
}

/// The default output of `mirl claims`: `ROOT/CLAIMS.md`.
pub fn default_out(root: &Path) -> PathBuf {
    root.join("CLAIMS.md")
}

#[cfg(test)]
mod tests;
