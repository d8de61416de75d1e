//! The native all-MiniLM-L6-v2 encoder (feature `minilm`) reproduces sentence-transformers'
//! embeddings and token ids (fixture recorded with `scripts/minilm-reference.py`), and the
//! committed table `scenarios/embeddings/minilm-l6-v2` is what it computes. Needs the model
//! directory in `MIRL_MINILM_MODEL` (`scripts/fetch-minilm.sh DIR`): those tests are ignored by
//! default and `.ci/run` runs them, failing when it is unset or the files are missing.

#![cfg(feature = "minilm")]

use mirl_lang::encoder::{EMBED_DIM, EmbeddingTable, LanguageEncoder};
use mirl_lang::minilm::{MODEL_ENV, MiniLm};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
struct Fixture {
    model_sha256: String,
    sentences: Vec<Sentence>,
}

#[derive(Deserialize)]
struct Sentence {
    text: String,
    ids: Vec<u32>,
    embedding: Vec<f32>,
}

fn model() -> MiniLm {
    let dir = std::env::var_os(MODEL_ENV)
        .map(PathBuf::from)
        .unwrap_or_else(|| panic!("needs {MODEL_ENV} (scripts/fetch-minilm.sh DIR, then set it)"));
    MiniLm::load(&dir).unwrap_or_else(|e| panic!("{MODEL_ENV}={}: {e}", dir.display()))
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
#[ignore = "needs MIRL_MINILM_MODEL"]
fn matches_sentence_transformers() {
    let m = model();
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/minilm-sentence-transformers.json");
    let fixture: Fixture = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    assert_eq!(
        m.model_sha256(),
        fixture.model_sha256,
        "a different model file"
    );
    for s in &fixture.sentences {
        assert_eq!(
            m.tokenizer().encode(&s.text),
            s.ids,
            "token ids of {:?}",
            s.text
        );
        let e = m.encode(&s.text).unwrap();
        assert_eq!(e.len(), EMBED_DIM);
        let d = max_diff(&e, &s.embedding);
        assert!(
            d < 1e-5,
            "{:?}: differs from sentence-transformers by {d}",
            s.text
        );
    }
}

#[test]
#[ignore = "needs MIRL_MINILM_MODEL"]
fn committed_table_is_what_the_encoder_computes() {
    let m = model();
    let stem = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/embeddings/minilm-l6-v2");
    let table = EmbeddingTable::load(&stem).unwrap();
    assert_eq!(table.index().encoder, m.name());
    assert_eq!(table.index().model_sha256, m.model_sha256());
    let texts = &table.index().texts;
    for text in texts.iter().step_by(texts.len() / 12) {
        let d = max_diff(&m.encode(text).unwrap(), &table.encode(text).unwrap());
        assert!(d < 1e-5, "{text:?}: table row differs by {d}");
    }
}

#[test]
fn a_model_directory_without_weights_is_a_named_error() {
    let dir = tempfile::tempdir().unwrap();
    let err = MiniLm::load(dir.path())
        .err()
        .expect("no model there")
        .to_string();
    assert!(err.contains("model.safetensors"), "{err}");
    std::fs::write(dir.path().join("model.safetensors"), b"junk").unwrap();
    let err = MiniLm::load(dir.path())
        .err()
        .expect("junk model")
        .to_string();
    assert!(err.contains("not a safetensors file"), "{err}");
}
