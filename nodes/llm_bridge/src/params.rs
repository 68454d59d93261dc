//! All tunables of the bridge in one serde struct, mirroring `params/llm_bridge.yaml`
//! (`llm_bridge: ros__parameters: ...`); every field has its default.

use crate::backend::{Backend, BackendKind};
use crate::executor::{ExecConfig, GeometricGoalPlanner};
use crate::llm::{LlmClient, LlmConfig, LlmError};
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

/// Parameters of `params/llm_bridge.yaml` that the node reads itself (map, Nav2 and TF
/// wiring); they are not part of [`BridgeParams`] and are set aside before it is parsed.
pub const NODE_PARAMETERS: &[&str] = &[
    "map_path",
    "goal_source",
    "nav2_mode",
    "nav2_distro",
    "nav2_action",
    "nav2_server_timeout_s",
    "service_mapping",
    "map_frame",
    "robot_frame",
    "start_pose",
    "use_tf_start",
    "query_space",
    "minilm_model_dir",
];

impl BridgeParams {
    /// Parses the node's `ros__parameters` mapping, leaving out [`NODE_PARAMETERS`]; any other
    /// unknown key is an error (a misspelt parameter must not pass silently).
    pub fn from_ros_parameters(mut params: serde_norway::Value) -> Result<BridgeParams, serde_norway::Error> {
        if let serde_norway::Value::Mapping(m) = &mut params {
            for key in NODE_PARAMETERS {
                m.remove(*key);
            }
        }
        serde_norway::from_value(params)
    }

    /// The backend these parameters describe (the LLM client is built only when used); an LLM
    /// endpoint that would leak the API key (plain http to a remote host) is refused here.
    pub fn backend(&self) -> Result<Backend, LlmError> {
        let rules = RuleParser { limits: self.limits.clone(), max_input_chars: self.max_input_chars };
        let llm = (self.backend != BackendKind::Rules)
            .then(|| LlmClient::new(self.llm.clone(), self.limits.clone()))
            .transpose()?;
        Ok(Backend { kind: self.backend, rules, llm })
    }

    /// The label-matching resolver these parameters describe.
    pub fn resolver(&self) -> Resolver {
        Resolver::new(Box::new(self.matcher.clone()), self.resolver.clone())
    }
}
