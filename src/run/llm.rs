//! The LLM set-up a run (and the LLM commands) need: the command-line options of the endpoint,
//! its prompts and clients ([`LlmSetup`]), and the LLM as a sweep's disambiguator
//! ([`LlmDisambiguator`], `disambiguator = "llm"`).

use crate::scenario::{LlmSection, Scenario};
use anyhow::{Context, Result, bail};
use mirl_lang::llm::{LlmClient, LlmMode};
use mirl_lang::prompts::{PromptTemplate, trajectory_table};
use mirl_lang::replies::{Command, parse_commands_reply, parse_mask_reply};
use mirl_sim::dataset::Dataset;
use mirl_sim::preferences::{InstructionStyle, Preference, StateMask};
use mirl_sim::robot::PandaModel;
use std::path::PathBuf;

/// Options shared by the LLM commands.
#[derive(clap::Args, Clone, Debug)]
pub struct LlmOptions {
    /// Scenario TOML whose [llm] table configures the endpoint and prompts (defaults otherwise).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// `live` (cache first, then the endpoint) or `offline` (cache only; a miss is an error).
    /// `mirl llm` defaults to live; `mirl table1` asks the LLM only when this is given.
    #[arg(long)]
    pub llm: Option<String>,
    /// Cache directory of requests and replies.
    #[arg(long, default_value = ".mirl-cache/llm")]
    pub cache: PathBuf,
    /// Override the endpoint's base URL.
    #[arg(long)]
    pub base_url: Option<String>,
    /// Override the model.
    #[arg(long)]
    pub model: Option<String>,
    /// Override the number of rounds.
    #[arg(long)]
    pub rounds: Option<u32>,
}

/// The LLM setup of a command: the section, its prompts and the clients.
pub struct LlmSetup {
    /// The scenario's [llm] table with the command-line overrides.
    pub section: LlmSection,
    mask_prompt: PromptTemplate,
    disambiguation_prompt: PromptTemplate,
    masks: LlmClient,
    disambiguation: LlmClient,
}

fn mode(name: &str) -> Result<LlmMode> {
    match name {
        "live" => Ok(LlmMode::Live),
        "offline" => Ok(LlmMode::Offline),
        other => bail!("--llm must be live or offline, not {other:?}"),
    }
}

impl LlmSetup {
    /// Reads the scenario's [llm] table, applies the overrides, loads the prompts and makes the
    /// clients.
    pub fn new(o: &LlmOptions) -> Result<LlmSetup> {
        Self::for_scenario(&Scenario::from_file_or_builtin(o.scenario.as_deref())?, o)
    }

    /// As [`LlmSetup::new`], for a scenario already loaded (`o.scenario` is not read).
    pub fn for_scenario(scenario: &Scenario, o: &LlmOptions) -> Result<LlmSetup> {
        let mut section = scenario.llm.clone().unwrap_or_default();
        if let Some(u) = &o.base_url {
            section.endpoint.base_url = u.clone();
        }
        if let Some(m) = &o.model {
            section.endpoint.model = m.clone();
            section.disambiguation_model = None;
        }
        if let Some(r) = o.rounds {
            if r == 0 {
                bail!("--rounds must be at least 1");
            }
            section.rounds = r;
        }
        let mask_prompt = PromptTemplate::load(&scenario.files.mask_prompt)?;
        let disambiguation_prompt = PromptTemplate::load(&scenario.files.disambiguation_prompt)?;
        let mode = mode(o.llm.as_deref().unwrap_or("live"))?;
        let masks = LlmClient::new(section.endpoint.clone(), &o.cache, mode)
            .context("setting up the LLM client")?;
        let mut d = section.endpoint.clone();
        if let Some(m) = &section.disambiguation_model {
            d.model = m.clone();
        }
        let disambiguation =
            LlmClient::new(d, &o.cache, mode).context("setting up the LLM client")?;
        Ok(LlmSetup {
            section,
            mask_prompt,
            disambiguation_prompt,
            masks,
            disambiguation,
        })
    }

    /// The mask of `instruction` in `round`: `Ok(Err(reason))` when every reply was invalid.
    pub fn mask(&self, instruction: &str, round: u32) -> Result<Result<StateMask, String>> {
        let messages = self.mask_prompt.render(&[("instruction", instruction)])?;
        let answer = self.masks.ask(
            &messages,
            round,
            &format!("mask of {instruction:?}, round {round}"),
            |t| parse_mask_reply(t).map_err(|e| e.to_string()),
        )?;
        Ok(answer.value)
    }

    /// The clarified commands of `instruction` given a demonstration and its reference.
    pub fn disambiguate(
        &self,
        instruction: &str,
        demo: &[f32],
        reference: &[f32],
        round: u32,
        what: &str,
    ) -> Result<Result<Vec<Command>, String>> {
        let messages = self.disambiguation_prompt.render(&[
            ("instruction", instruction),
            ("demo", &trajectory_table(demo)),
            ("reference", &trajectory_table(reference)),
        ])?;
        let answer = self.disambiguation.ask(&messages, round, what, |t| {
            parse_commands_reply(t).map_err(|e| e.to_string())
        })?;
        Ok(answer.value)
    }
}

/// The LLM as a disambiguator of sweeps (`disambiguator = "llm"`): each demonstration and its
/// reference path go to the scenario's endpoint with the disambiguation prompt, in one round.
pub struct LlmDisambiguator<'a> {
    setup: LlmSetup,
    dataset: &'a Dataset,
    model: PandaModel,
    round: u32,
}

impl<'a> LlmDisambiguator<'a> {
    /// The scenario's `[llm]` table (defaults when absent) on `dataset`'s demonstrations.
    pub fn new(scenario: &Scenario, dataset: &'a Dataset) -> Result<Self> {
        let section = scenario.llm.clone().unwrap_or_default();
        let options = LlmOptions {
            scenario: scenario.files.source.clone(),
            llm: Some(section.mode.clone()),
            cache: PathBuf::from(&section.cache),
            base_url: None,
            model: None,
            rounds: None,
        };
        Ok(LlmDisambiguator {
            setup: LlmSetup::for_scenario(scenario, &options)?,
            dataset,
            model: PandaModel::new()?,
            round: section.disambiguation_round,
        })
    }
}

impl mirl_learn::instructions::Disambiguator for LlmDisambiguator<'_> {
    fn candidates(
        &self,
        preference: &Preference,
        style: InstructionStyle,
        trajectory: usize,
    ) -> mirl_learn::Result<Vec<Preference>> {
        let (demo, reference) =
            mirl_learn::instructions::demo_and_reference(self.dataset, &self.model, trajectory)?;
        let instruction = preference.instruction(style);
        let what = format!(
            "disambiguation of {instruction:?} ({}, trajectory {trajectory}), round {}",
            preference.key(),
            self.round
        );
        let failed = |message: String| mirl_learn::LearnError::invalid("llm", message);
        match self
            .setup
            .disambiguate(&instruction, &demo, &reference, self.round, &what)
        {
            Ok(Ok(commands)) => Ok(commands.iter().map(Command::preference).collect()),
            Ok(Err(reason)) => Err(failed(format!("{what}: no valid reply ({reason})"))),
            Err(e) => Err(failed(format!("{what}: {e:#}"))),
        }
    }
}
