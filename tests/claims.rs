//! `mirl claims`: results/CLAIMS.md is what the committed results say (regenerated here, so it
//! cannot go stale when results are added), and bad results are named.

mod common;
use common::{fails, mirl, ok, s};

#[test]
fn the_committed_claims_table_is_regenerated_from_the_committed_results() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("CLAIMS.md");
    let stdout = ok(&mirl(&["claims", "--out", s(&out)]));
    let fresh = std::fs::read_to_string(&out).unwrap();
    assert!(stdout.contains("| # | section | claim |"), "{stdout}");
    let committed = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("results/CLAIMS.md"),
    )
    .unwrap();
    assert!(
        fresh == committed,
        "results/CLAIMS.md is stale: run `mirl claims` and commit it. Fresh:\n{fresh}"
    );
    // Every claim the issue lists has a row.
    for needle in [
        "Masked IRL (Oracle) above LC-RL: train, after pretraining, sparse",
        "Masked IRL (LLM) above LC-RL: test, fine-tuned, dense",
        "up to 15%",
        "(4.7x)",
        "(1.33x)",
        // The data factors at the paper's protocol and on the 300-epoch grid, each labelled.
        "Data factor of LC-RL against Masked IRL (Oracle) at 5 demonstrations, train, 1000 pretraining epochs",
        "Data factor of Explicit Mask (Oracle) against Masked IRL (Oracle) at 5 demonstrations, train, 300 pretraining epochs",
        "`results/rq1-protocol`",
        "especially as the number of demonstrations increases",
        "Masked IRL (LLM): disambiguated above ambiguous",
        "21.4%",
        "0.882 ± 0.010",
        "0.783 ± 0.009",
        "0.670 ± 0.005",
        "highest win rate",
        "lowest reward variance",
        "-59.4%",
        "-44.8%",
        // The results section's statements without digits (issue #36).
        "matches or outperforms the language-conditioned baseline",
        "larger area under the win rate curve",
        "Both explicit masking and Masked IRL outperform LC-RL when oracle masks are provided",
        "stable gains over LC-RL",
        "significantly outperform LC-RL on train preferences",
        "Masked IRL using disambiguated instructions show the highest performance",
        "Precision of the LLM's state masks from clear instructions",
        "Recall of the LLM's state masks from ambiguous instructions",
        "16.9% higher F1",
        "76.4%",
        "1.12",
        "significantly lower reward variance compared to LC-RL and Explicit Mask",
        "lower win rates on optimized trajectories than baselines",
        "up to 4.7 times fewer demonstrations",
        // The table-wide line (issue #38).
        "Across the table: Benjamini-Hochberg at 10%",
    ] {
        assert!(fresh.contains(needle), "no claim {needle:?}");
    }
}

#[test]
fn bad_results_are_named_by_file_and_row() {
    let tmp = tempfile::tempdir().unwrap();
    let e = fails(&mirl(&["claims", "--results", s(&tmp.path().join("nope"))]));
    assert!(
        e.contains("nope") && e.contains("not a results directory"),
        "{e}"
    );
    let tables = tmp.path().join("rq1-demos/tables");
    std::fs::create_dir_all(&tables).unwrap();
    std::fs::write(
        tables.join("runs_long.csv"),
        "run_id,method,mask_source,instructions,lambda,false_positive,false_negative,seed,demos,phase,preference,density,win_rate,regret,reward_variance\n\
         a,lcrl,none,clear,,,,1,10,pretrain,1_0_0_0_0,sparse,0.5,0.1,\n\
         a,lcrl,none,clear,,,,1,10,pretrain,0_1_0_0_0,sparse,,0.1,\n",
    )
    .unwrap();
    let out = tmp.path().join("CLAIMS.md");
    let claims = || mirl(&["claims", "--results", s(tmp.path()), "--out", s(&out)]);
    let e = fails(&claims());
    assert!(
        e.contains("rq1-demos/tables/runs_long.csv row 2: win_rate is missing"),
        "{e}"
    );
    assert!(!out.exists(), "a failed check wrote its output");
    // Without any results every claim reads "not measured".
    std::fs::remove_dir_all(tmp.path().join("rq1-demos")).unwrap();
    let stdout = ok(&claims());
    assert!(
        stdout.contains(
            "53 claims: 0 confirmed, 0 consistent but imprecise, 0 larger than the paper, 0 smaller than the paper, 0 contradicted, 0 inconclusive, 53 not measured at this scale."
        ),
        "{stdout}"
    );
}
