//! Language encoders behind one trait: a bag-of-words hashing encoder for quick runs, and
//! embedding tables (text -> frozen vector) such as the committed all-MiniLM-L6-v2 table.

use crate::error::{LangError, Result};
use mirl_sim::npy::{self, NdArray};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Width of every sentence embedding (all-MiniLM-L6-v2's, and the hashing encoder's).
pub const EMBED_DIM: usize = 384;

/// Maps an instruction to a frozen embedding of [`EMBED_DIM`] values.
pub trait LanguageEncoder: Send + Sync {
    /// Short name recorded with results (e.g. `hash`, `minilm-l6-v2`).
    fn name(&self) -> &str;
    /// The embedding of `text`.
    fn encode(&self, text: &str) -> Result<Vec<f32>>;
}

/// Bag of words and word bigrams hashed (FNV-1a) into signed buckets, L2-normalised.
#[derive(Clone, Copy, Debug, Default)]
pub struct HashEncoder;

fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl LanguageEncoder for HashEncoder {
    fn name(&self) -> &str {
        "hash"
    }

    fn encode(&self, text: &str) -> Result<Vec<f32>> {
        let lower = text.to_lowercase();
        let words: Vec<&str> = lower
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .collect();
        let mut v = vec![0f32; EMBED_DIM];
        let mut add = |token: &str| {
            let h = fnv1a(token);
            let sign = if h >> 63 == 1 { -1.0 } else { 1.0 };
            v[(h % EMBED_DIM as u64) as usize] += sign;
        };
        for w in &words {
            add(w);
        }
        for pair in words.windows(2) {
            add(&format!("{} {}", pair[0], pair[1]));
        }
        let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        if norm > 0.0 {
            v.iter_mut().for_each(|x| *x /= norm);
        }
        Ok(v)
    }
}

/// Description of an embedding table, stored as `<stem>.json` beside `<stem>.npy`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableIndex {
    /// Encoder that produced the vectors.
    pub encoder: String,
    /// SHA-256 of the model file the vectors came from (empty for model-free encoders).
    pub model_sha256: String,
    /// The texts, in the row order of the `.npy` array.
    pub texts: Vec<String>,
}

/// A precomputed table of embeddings: `<stem>.npy` (N, 384) f32 and `<stem>.json`.
#[derive(Clone, Debug)]
pub struct EmbeddingTable {
    index: TableIndex,
    rows: HashMap<String, usize>,
    vectors: Vec<f32>,
    path: PathBuf,
}

impl EmbeddingTable {
    /// Builds a table by encoding `texts` with `encoder` (duplicates are kept once).
    pub fn build(
        encoder: &dyn LanguageEncoder,
        texts: &[String],
        model_sha256: &str,
    ) -> Result<Self> {
        Self::build_with(encoder, texts, model_sha256, || {})
    }

    /// [`EmbeddingTable::build`], calling `progress` after each text is encoded.
    pub fn build_with(
        encoder: &dyn LanguageEncoder,
        texts: &[String],
        model_sha256: &str,
        progress: impl Fn(),
    ) -> Result<Self> {
        let mut unique: Vec<String> = Vec::new();
        for t in texts {
            if !unique.contains(t) {
                unique.push(t.clone());
            }
        }
        let mut vectors = Vec::with_capacity(unique.len() * EMBED_DIM);
        for t in &unique {
            vectors.extend(encoder.encode(t)?);
            progress();
        }
        let rows = unique
            .iter()
            .enumerate()
            .map(|(i, t)| (t.clone(), i))
            .collect();
        Ok(EmbeddingTable {
            index: TableIndex {
                encoder: encoder.name().to_string(),
                model_sha256: model_sha256.to_string(),
                texts: unique,
            },
            rows,
            vectors,
            path: PathBuf::from("(in memory)"),
        })
    }

    /// Loads `<stem>.json` and `<stem>.npy` (`stem` given without extension).
    pub fn load(stem: &Path) -> Result<Self> {
        let json = stem.with_extension("json");
        let text = std::fs::read_to_string(&json).map_err(|e| LangError::io(&json, e))?;
        let index: TableIndex = serde_json::from_str(&text).map_err(|e| LangError::File {
            path: json.clone(),
            message: e.to_string(),
        })?;
        let npy_path = stem.with_extension("npy");
        let array =
            npy::read_shaped::<f32>(&npy_path, &[Some(index.texts.len()), Some(EMBED_DIM)])?;
        if let Some(i) = array.data.iter().position(|v| !v.is_finite()) {
            return Err(LangError::File {
                path: npy_path,
                message: format!("row {} holds a non-finite value", i / EMBED_DIM),
            });
        }
        let rows = index
            .texts
            .iter()
            .enumerate()
            .map(|(i, t)| (t.clone(), i))
            .collect();
        Ok(EmbeddingTable {
            index,
            rows,
            vectors: array.data,
            path: stem.to_path_buf(),
        })
    }

    /// Writes `<stem>.json` and `<stem>.npy`, each through a temporary file and a rename.
    pub fn save(&self, stem: &Path) -> Result<()> {
        let array = NdArray {
            shape: vec![self.index.texts.len(), EMBED_DIM],
            data: self.vectors.clone(),
        };
        let json = serde_json::to_string_pretty(&self.index).expect("table index serialises");
        crate::write_atomically(&stem.with_extension("npy"), &npy::encode(&array))?;
        Ok(crate::write_atomically(
            &stem.with_extension("json"),
            format!("{json}\n").as_bytes(),
        )?)
    }

    /// The table's description.
    pub fn index(&self) -> &TableIndex {
        &self.index
    }
}

impl LanguageEncoder for EmbeddingTable {
    fn name(&self) -> &str {
        &self.index.encoder
    }

    fn encode(&self, text: &str) -> Result<Vec<f32>> {
        let row = *self
            .rows
            .get(text)
            .ok_or_else(|| LangError::MissingEmbedding {
                text: text.to_string(),
                table: self.path.display().to_string(),
                encoder: self.index.encoder.clone(),
            })?;
        Ok(self.vectors[row * EMBED_DIM..(row + 1) * EMBED_DIM].to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hash_encoder_is_normalised_and_separates_instructions() {
        let e = HashEncoder;
        let a = e.encode("Stay away from the laptop.").unwrap();
        let b = e.encode("Stay close to the laptop.").unwrap();
        let again = e.encode("stay away from the LAPTOP").unwrap();
        let dot = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f32>();
        assert!((dot(&a, &a) - 1.0).abs() < 1e-6);
        assert_eq!(a, again);
        assert!(dot(&a, &b) < 0.9);
    }

    #[test]
    fn table_round_trips_and_names_missing_texts() {
        let dir = tempfile::tempdir().unwrap();
        let texts = vec![
            "Stay away.".to_string(),
            "laptop.".to_string(),
            "Stay away.".to_string(),
        ];
        let table = EmbeddingTable::build(&HashEncoder, &texts, "").unwrap();
        let stem = dir.path().join("t");
        table.save(&stem).unwrap();
        let loaded = EmbeddingTable::load(&stem).unwrap();
        assert_eq!(loaded.index().texts.len(), 2);
        assert_eq!(
            loaded.encode("laptop.").unwrap(),
            HashEncoder.encode("laptop.").unwrap()
        );
        let err = loaded.encode("Stay close.").unwrap_err().to_string();
        assert!(
            err.contains("Stay close.") && err.contains("mirl embed"),
            "{err}"
        );
    }
}
