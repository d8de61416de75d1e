//! The release's recorded GPT-4o masks load as a mask source and score, against this project's
//! oracle masks, the precision and recall REFERENCE.md reports (0.846 / 0.905, F1 0.875).
//! The release's files are read from the repository's `reference/` (or `MIRL_REFERENCE_DATA`
//! when set).

use mirl_learn::masks::{MaskSource, mask_scores};
use mirl_sim::preferences::Preference;
use std::path::PathBuf;

/// The release's data files: `MIRL_REFERENCE_DATA` when set, else the repository's copy.
fn release_data() -> PathBuf {
    std::env::var_os("MIRL_REFERENCE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../reference"))
}

#[test]
fn gpt4o_clear_masks_score_as_reported() {
    let dir = release_data();
    let prefs = Preference::all();
    let source = MaskSource::File {
        path: dir.join("llm/gpt4o_masks_clear.json"),
    };
    let table = source.resolve(&prefs).unwrap();
    let (mut p, mut r) = (0.0, 0.0);
    for pref in &prefs {
        let (pi, ri, _) = mask_scores(&table.get(pref), &pref.oracle_mask());
        p += pi;
        r += ri;
    }
    let (p, r) = (p / prefs.len() as f64, r / prefs.len() as f64);
    let f1 = 2.0 * p * r / (p + r);
    println!("GPT-4o clear masks: precision {p:.3}, recall {r:.3}, F1 {f1:.3}");
    assert!((p - 0.846).abs() < 5e-4 && (r - 0.905).abs() < 5e-4 && (f1 - 0.875).abs() < 5e-4);
}

/// The recorded ambiguous masks and disambiguations load, and their statistics are those of the
/// release's files: 20 ambiguous masks; 88 per-demonstration queries with 75.0% instruction
/// accuracy and 1.125 candidates per query (the paper reports 76.4% and 1.12 over its rounds).
#[test]
fn recorded_ambiguous_masks_and_disambiguations_load() {
    use mirl_lang::disambiguate::is_correct;
    use mirl_lang::recorded::{read_ambiguous_masks, read_per_demo, read_per_preference};
    use mirl_lang::replies::Command;
    use mirl_learn::masks::MaskScores;
    let dir = release_data();
    let ambiguous = read_ambiguous_masks(&dir.join("llm/gpt4o_masks_ambiguous.json")).unwrap();
    assert_eq!(ambiguous.len(), 20);
    let pairs: Vec<_> = ambiguous
        .iter()
        .map(|m| (m.mask, m.preference.oracle_mask()))
        .collect();
    let s = MaskScores::of(&pairs).unwrap();
    assert!(
        (s.precision - 0.507).abs() < 1e-3 && (s.recall - 0.725).abs() < 1e-3,
        "{s:?}"
    );

    let queries = read_per_demo(&dir.join("llm/gpt5_disambiguation_per_demo.json")).unwrap();
    assert_eq!(queries.len(), 88);
    let correct = queries
        .iter()
        .filter(|q| {
            let c: Vec<Command> = q
                .candidates
                .iter()
                .filter_map(|t| Command::understand(t))
                .collect();
            is_correct(&c, &q.preference)
        })
        .count();
    let candidates: usize = queries.iter().map(|q| q.candidates.len()).sum();
    assert_eq!(correct, 66);
    assert_eq!(candidates, 99);
    let per_pref = read_per_preference(&dir.join("llm/llm_disambiguation_per_pref.json")).unwrap();
    assert_eq!(per_pref.len(), 12);

    // The ambiguous masks load as a mask source, one style at a time.
    use mirl_sim::preferences::InstructionStyle;
    let path = dir.join("llm/gpt4o_masks_ambiguous.json");
    let p = Preference::from_key("-1_0_0_0_0").unwrap();
    for style in [
        InstructionStyle::OmitReferent,
        InstructionStyle::OmitExpression,
    ] {
        let t = MaskSource::AmbiguousFile {
            path: path.clone(),
            style,
        }
        .resolve(&[p])
        .unwrap();
        let want = ambiguous
            .iter()
            .find(|m| m.preference == p && m.style == style)
            .unwrap()
            .mask;
        assert_eq!(t.get(&p), want);
    }
    let dense = Preference::from_key("1_1_1_1_1").unwrap();
    let e = MaskSource::AmbiguousFile {
        path,
        style: InstructionStyle::OmitReferent,
    }
    .resolve(&[dense])
    .unwrap_err()
    .to_string();
    assert!(e.contains("1_1_1_1_1"), "{e}");
}

#[test]
fn malformed_recorded_files_are_named() {
    use mirl_lang::recorded::{read_ambiguous_masks, read_per_demo};
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let ones = format!("[{}]", vec!["1"; 19].join(","));
    let short = format!("[{}]", vec!["1"; 18].join(","));
    let p = write(
        "a.json",
        &format!(
            "{{\"1_0_0_0_0\": {{\"omit_referent\": {{\"pred_state_mask\": {ones}}}, \"omit_expression\": {{\"pred_state_mask\": {short}}}}}}}"
        ),
    );
    let e = read_ambiguous_masks(&p).unwrap_err().to_string();
    assert!(
        e.contains("1_0_0_0_0.omit_expression") && e.contains("18 values"),
        "{e}"
    );
    let p = write(
        "d.json",
        &format!(
            "{{\"1_0_0_0_0\": {{\"omit_referent\": {{\"disambiguated_instructions\": {{\"7\": [\"a\", \"b\"]}}, \"pred_state_masks\": {{\"7\": [{ones}]}}}}, \"omit_expression\": {{\"disambiguated_instructions\": {{}}, \"pred_state_masks\": {{}}}}}}}}"
        ),
    );
    let e = read_per_demo(&p).unwrap_err().to_string();
    assert!(
        e.contains("1_0_0_0_0.omit_referent.7") && e.contains("2 candidates but 1 masks"),
        "{e}"
    );
    let p = write("k.json", "{\"2_0_0_0_0\": {}}");
    assert!(
        read_per_demo(&p)
            .unwrap_err()
            .to_string()
            .contains("2_0_0_0_0")
    );
    let p = write("j.json", "[1, 2");
    assert!(
        read_per_demo(&p)
            .unwrap_err()
            .to_string()
            .contains("j.json")
    );
}

/// The recorded per-preference GPT-5 disambiguations as a disambiguator of RQ2: every one of the
/// six preferences and both forms has candidates, and "Stay away." of "stay away from the table"
/// is answered with all three objects; a candidate naming no object is refused, naming the file.
#[test]
fn recorded_disambiguations_answer_every_rq2_query() {
    use mirl_lang::disambiguate::{AMBIGUOUS_STYLES, rq2_preferences};
    use mirl_learn::instructions::{Disambiguator, RecordedDisambiguations};
    use mirl_sim::preferences::InstructionStyle;
    let dir = release_data();
    let recorded =
        RecordedDisambiguations::load(&dir.join("llm/llm_disambiguation_per_pref.json")).unwrap();
    for p in rq2_preferences() {
        for style in AMBIGUOUS_STYLES {
            let c = recorded.candidates(&p, style, 0).unwrap();
            assert!(
                !c.is_empty() && c.len() <= 3,
                "{} {style:?}: {c:?}",
                p.key()
            );
        }
    }
    let table_away = Preference::from_key("-1_0_0_0_0").unwrap();
    let c = recorded
        .candidates(&table_away, InstructionStyle::OmitReferent, 7)
        .unwrap();
    assert_eq!(c.len(), 3);
    assert!(c.contains(&table_away));
    let c = recorded
        .candidates(&table_away, InstructionStyle::OmitExpression, 7)
        .unwrap();
    assert_eq!(c, [table_away]);

    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.json");
    std::fs::write(
        &bad,
        r#"{"-1_0_0_0_0": {
            "omit_referent": {"pred_state_masks": [[1,1,1,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,1]], "disambiguated_instruction": ["Stay away from table"]},
            "omit_expression": {"pred_state_masks": [[1,1,1,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,1]], "disambiguated_instruction": ["Be nice"]}}}"#,
    )
    .unwrap();
    let e = RecordedDisambiguations::load(&bad)
        .err()
        .expect("a candidate naming no object is refused")
        .to_string();
    assert!(e.contains("bad.json") && e.contains("Be nice"), "{e}");
}
