//! The release's recorded GPT-4o masks load as a mask source and score, against this project's
//! oracle masks, the precision and recall REFERENCE.md reports (0.846 / 0.905, F1 0.875).
//! Needs `MIRL_REFERENCE_DATA`; skipped (with a message) when it is unset.

use mirl_learn::masks::{MaskSource, mask_scores};
use mirl_sim::preferences::Preference;
use std::path::PathBuf;

#[test]
fn gpt4o_clear_masks_score_as_reported() {
    let Some(dir) = std::env::var_os("MIRL_REFERENCE_DATA").map(PathBuf::from) else {
        eprintln!("skipped: MIRL_REFERENCE_DATA is not set");
        return;
    };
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
