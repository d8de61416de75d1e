//! Where a scenario's file keys point, resolved once when the scenario is loaded: every key
//! written relative to the scenario file (embedding table, LLM masks, disambiguations, prompts,
//! the import directory) made absolute against that file's folder, or, for the built-in
//! scenario, against the repository's `scenarios/`; a key left unset names the release's file in
//! the reference data instead. The keys themselves stay as written (they are part of run specs
//! and their ids); code that reads a file asks [`ScenarioFiles`], never the key.
//!
//! The release's files are looked up (and checked against their checksums) only when a run or
//! command reads them ([`RecordedFile::path`], [`ImportDir::dir`]), so a scenario that never
//! reads the GPT-4o masks loads without them.

use super::reference::{reference_dir, reference_file, verify_folder};
use super::{ImportSection, LlmSection, REFERENCE_PREFIX, TrainingSection};
use anyhow::Result;
use mirl_lang::recorded::{GPT4O_AMBIGUOUS_MASKS, LLM_PER_PREFERENCE};
use mirl_learn::method::GPT4O_CLEAR_MASKS;
use std::path::{Path, PathBuf};

/// A recorded file a scenario may read: one its key names (absolute), or the release's file of
/// that name in the reference data.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RecordedFile {
    /// The file the scenario's key names, made absolute.
    Configured(PathBuf),
    /// The release's file, relative to the reference data.
    Release(&'static str),
}

impl RecordedFile {
    /// The key's file, or the release's under the reference data (checked against its
    /// checksum: an error naming a changed file); `None` when there is no reference data.
    pub fn path(&self) -> Result<Option<PathBuf>> {
        match self {
            RecordedFile::Configured(p) => Ok(Some(p.clone())),
            RecordedFile::Release(relative) => reference_file(relative),
        }
    }
}

/// The directory of `[import] dir`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ImportDir {
    /// A directory relative to the scenario file, made absolute.
    Path(PathBuf),
    /// A folder of the reference data (`$MIRL_REFERENCE_DATA/<folder>`), as written.
    Release(String),
}

impl ImportDir {
    /// The directory to read: for the reference data, its listed files checked against their
    /// checksums (an error naming a changed file, or saying that there is no reference data).
    pub fn dir(&self) -> Result<PathBuf> {
        match self {
            ImportDir::Path(p) => Ok(p.clone()),
            ImportDir::Release(rest) => {
                let dir = reference_dir()
                    .ok_or_else(|| {
                        anyhow::anyhow!(
                            "import.dir \"{REFERENCE_PREFIX}{rest}\" names the reference data: \
                             set MIRL_REFERENCE_DATA (no reference/ beside this binary's sources)"
                        )
                    })?
                    .join(rest);
                verify_folder(&dir, rest.trim_end_matches('/'))?;
                Ok(dir)
            }
        }
    }
}

/// The files of a scenario, resolved when it is loaded (see the module doc).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScenarioFiles {
    /// The scenario file, absolute; `None` for the built-in scenario.
    pub source: Option<PathBuf>,
    /// The embedding table stem of the `minilm` encoder (`training.embedding_table`).
    pub embedding_table: PathBuf,
    /// The recorded LLM masks of clear instructions (`training.llm_masks`).
    pub llm_masks: RecordedFile,
    /// The LLM masks of ambiguous instructions (`training.ambiguous_llm_masks`).
    pub ambiguous_llm_masks: RecordedFile,
    /// The recorded per-preference disambiguations (`training.disambiguations`).
    pub disambiguations: RecordedFile,
    /// The mask-prediction prompt template (`llm.mask_prompt`).
    pub mask_prompt: PathBuf,
    /// The disambiguation prompt template (`llm.disambiguation_prompt`).
    pub disambiguation_prompt: PathBuf,
    /// The directory of `[import]`, if the scenario imports its dataset.
    pub import: Option<ImportDir>,
}

/// The folder the built-in scenario's relative keys resolve against.
fn builtin_base() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios")
}

/// `path` made absolute against the working directory (as it stands when it cannot be).
fn absolute(path: &Path) -> PathBuf {
    if path.as_os_str().is_empty() {
        return std::env::current_dir().unwrap_or_default();
    }
    std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf())
}

impl ScenarioFiles {
    /// The files the keys of these sections name, for a scenario read from `source` (`None`:
    /// the built-in scenario).
    pub(super) fn from_keys(
        t: &TrainingSection,
        llm: Option<&LlmSection>,
        import: Option<&ImportSection>,
        source: Option<&Path>,
    ) -> ScenarioFiles {
        let source = source.map(absolute);
        let base = match &source {
            Some(file) => file.parent().map(Path::to_path_buf).unwrap_or_default(),
            None => builtin_base(),
        };
        let recorded = |key: &Option<String>, release: &'static str| match key {
            Some(rel) => RecordedFile::Configured(base.join(rel)),
            None => RecordedFile::Release(release),
        };
        let llm = llm.cloned().unwrap_or_default();
        ScenarioFiles {
            embedding_table: base.join(&t.embedding_table),
            llm_masks: recorded(&t.llm_masks, GPT4O_CLEAR_MASKS),
            ambiguous_llm_masks: recorded(&t.ambiguous_llm_masks, GPT4O_AMBIGUOUS_MASKS),
            disambiguations: recorded(&t.disambiguations, LLM_PER_PREFERENCE),
            mask_prompt: base.join(&llm.mask_prompt),
            disambiguation_prompt: base.join(&llm.disambiguation_prompt),
            import: import.map(|i| match i.dir.strip_prefix(REFERENCE_PREFIX) {
                Some(rest) => ImportDir::Release(rest.to_string()),
                None => ImportDir::Path(base.join(&i.dir)),
            }),
            source,
        }
    }
}

impl Default for ScenarioFiles {
    /// The files of a scenario without keys, as the built-in scenario resolves them (a parsed
    /// scenario replaces them at once: see [`super::Scenario::parse`]).
    fn default() -> Self {
        ScenarioFiles::from_keys(&TrainingSection::default(), None, None, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn relative_keys_resolve_against_the_scenario_file_and_unset_ones_name_the_release() {
        let text = "name = 'x'\nseed = 1\n[training]\nembedding_table = 'emb/t'\n\
                    disambiguations = 'd.json'\n[import]\nlayout = 'real-robot'\ndir = 'robot'\n";
        let s = Scenario::parse(text, Path::new("some/dir/s.toml")).unwrap();
        let here = std::env::current_dir().unwrap().join("some/dir");
        assert_eq!(s.files.source, Some(here.join("s.toml")));
        assert_eq!(s.files.embedding_table, here.join("emb/t"));
        assert_eq!(
            s.files.disambiguations,
            RecordedFile::Configured(here.join("d.json"))
        );
        assert_eq!(s.files.llm_masks, RecordedFile::Release(GPT4O_CLEAR_MASKS));
        assert_eq!(s.files.import, Some(ImportDir::Path(here.join("robot"))));
        assert_eq!(s.files.mask_prompt, here.join("prompts/mask-v1.txt"));
        // A clone (a world of a multi-world sweep) keeps them.
        assert_eq!(s.worlds()[0].0.files, s.files);
        let b = Scenario::builtin();
        assert_eq!(b.files.source, None);
        assert_eq!(
            b.files.embedding_table,
            builtin_base().join("embeddings/minilm-l6-v2")
        );
        let r = Scenario::parse(
            "name = 'x'\nseed = 1\n[import]\nlayout = 'real-robot'\ndir = '$MIRL_REFERENCE_DATA/real-robot'\n",
            Path::new("s.toml"),
        )
        .unwrap();
        assert_eq!(
            r.files.import,
            Some(ImportDir::Release("real-robot".into()))
        );
    }
}
