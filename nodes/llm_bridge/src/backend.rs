//! Choosing how a command becomes a program: the rule parser, the LLM, or rules first.

use crate::llm::{LlmClient, LlmError};
use crate::parser::{ParseError, RuleParser};
use crate::program::Program;
use crate::scene::SceneObject;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why no program came out of a command.
#[derive(Debug, Error)]
pub enum CommandError {
    /// The rule parser rejected it (and no LLM was tried).
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// The LLM backend failed or its reply was rejected.
    #[error(transparent)]
    Llm(#[from] LlmError),
}

/// Anything that turns a command into a validated program.
pub trait CommandParser {
    /// Parse `text`; the program returned has passed [`crate::program::validate`].
    fn parse_command(&self, text: &str) -> Result<Program, CommandError>;

    /// [`Self::parse_command`] for a command about `objects` (the map it will run on): a chat
    /// model gets their labels and places as context; the rule parser needs none.
    fn parse_command_in(&self, text: &str, objects: &[SceneObject]) -> Result<Program, CommandError> {
        let _ = objects;
        self.parse_command(text)
    }
}

impl CommandParser for RuleParser {
    fn parse_command(&self, text: &str) -> Result<Program, CommandError> {
        Ok(self.parse(text)?)
    }
}

impl CommandParser for LlmClient {
    fn parse_command(&self, text: &str) -> Result<Program, CommandError> {
        Ok(self.parse(text)?)
    }
    fn parse_command_in(&self, text: &str, objects: &[SceneObject]) -> Result<Program, CommandError> {
        Ok(self.parse_in(text, Some(objects))?)
    }
}

/// Which backend answers commands (`backend:` in `params/llm_bridge.yaml`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// Only the built-in parser: offline, deterministic.
    Rules,
    /// Only the chat model.
    Llm,
    /// The parser first; the chat model for what it does not understand.
    RulesThenLlm,
}

/// The configured backend.
pub struct Backend {
    /// Which one answers.
    pub kind: BackendKind,
    /// The built-in parser (always present).
    pub rules: RuleParser,
    /// The chat client, needed for `Llm` and `RulesThenLlm`.
    pub llm: Option<LlmClient>,
}

impl Backend {
    /// The offline default: rules only.
    pub fn rules_only(rules: RuleParser) -> Self {
        Backend { kind: BackendKind::Rules, rules, llm: None }
    }
}

impl CommandParser for Backend {
    fn parse_command(&self, text: &str) -> Result<Program, CommandError> {
        self.parse_with(text, None)
    }
    fn parse_command_in(&self, text: &str, objects: &[SceneObject]) -> Result<Program, CommandError> {
        self.parse_with(text, Some(objects))
    }
}

impl Backend {
    fn parse_with(&self, text: &str, objects: Option<&[SceneObject]>) -> Result<Program, CommandError> {
        let llm = || {
            self.llm.as_ref().ok_or_else(|| {
                CommandError::Llm(LlmError::Transport("backend needs an LLM client but none is configured".into()))
            })
        };
        match self.kind {
            BackendKind::Rules => self.rules.parse_command(text),
            BackendKind::Llm => Ok(llm()?.parse_in(text, objects)?),
            BackendKind::RulesThenLlm => match self.rules.parse(text) {
                Ok(program) => Ok(program),
                Err(
                    e @ (ParseError::Unrecognized { .. } | ParseError::DanglingPronoun { .. } | ParseError::NotEnglish),
                ) => {
                    tracing::info!(error = %e, "rule parser gave up; asking the LLM");
                    Ok(llm()?.parse_in(text, objects)?)
                }
                Err(e) => Err(e.into()),
            },
        }
    }
}
