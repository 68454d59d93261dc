//! All tunables of the bridge in one serde struct, mirroring `params/llm_bridge.yaml`
//! (`llm_bridge: ros__parameters: ...`); every field has its default.

use crate::backend::{Backend, BackendKind};
use crate::executor::{ExecConfig, GeometricGoalPlanner};
use crate::llm::{LlmClient, LlmConfig};
use crate::matcher::LabelMatcher;
use crate::parser::RuleParser;
use crate::program::ProgramLimits;
use crate::resolve::{Resolver, ResolverConfig};
use serde::{Deserialize, Serialize};

/// The `ros__parameters` of `params/llm_bridge.yaml`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeParams {
    /// Which backend parses commands.
    pub backend: BackendKind,
    /// Longest command accepted, characters.
    pub max_input_chars: usize,
    /// Bounds on programs.
    pub limits: ProgramLimits,
    /// The chat-completions client.
    pub llm: LlmConfig,
    /// Instance selection.
    pub resolver: ResolverConfig,
    /// Label matching.
    pub matcher: LabelMatcher,
    /// The geometric fallback goal planner.
    pub planner: GeometricGoalPlanner,
    /// Execution.
    pub exec: ExecConfig,
}

impl Default for BridgeParams {
    fn default() -> Self {
        BridgeParams {
            backend: BackendKind::Rules,
            max_input_chars: 1000,
            limits: ProgramLimits::default(),
            llm: LlmConfig::default(),
            resolver: ResolverConfig::default(),
            matcher: LabelMatcher::default(),
            planner: GeometricGoalPlanner::default(),
            exec: ExecConfig::default(),
        }
    }
}

impl BridgeParams {
    /// The backend these parameters describe (the LLM client is built only when used).
    pub fn backend(&self) -> Backend {
        let rules = RuleParser {
            limits: self.limits.clone(),
            max_input_chars: self.max_input_chars,
        };
        let llm = (self.backend != BackendKind::Rules)
            .then(|| LlmClient::new(self.llm.clone(), self.limits.clone()));
        Backend {
            kind: self.backend,
            rules,
            llm,
        }
    }

    /// The label-matching resolver these parameters describe.
    pub fn resolver(&self) -> Resolver {
        Resolver::new(Box::new(self.matcher.clone()), self.resolver.clone())
    }
}
