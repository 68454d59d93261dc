//! llm_bridge: language commands → typed navigation programs → goals, without ROS.
//!
//! A command ("go to the second chair from the left, then face the tv") becomes a [`Program`]
//! of typed primitives, either by the built-in [`RuleParser`] (offline, microseconds) or by an
//! OpenAI-compatible chat model ([`LlmClient`]) whose JSON reply is parsed and validated, never
//! executed. The [`Resolver`] picks instances of a [`SceneObject`] list; [`execute`] drives a
//! [`Navigator`] through the steps with goals from a [`GoalPlanner`].

#![warn(missing_docs)]

pub mod backend;
pub mod executor;
pub mod llm;
pub mod map_goals;
pub mod params;
pub mod referit;
pub mod service;

/// The command language and resolver live in the `grounding` crate (shared with goal_planner
/// and the CLI); their modules are re-exported here under their old paths.
pub use grounding::{matcher, parser, program, query_matcher, resolve, scene};

pub use backend::{Backend, BackendKind, CommandError, CommandParser};
pub use executor::{
    execute, run_command, CancelToken, ExecConfig, ExecError, ExecReport, GeometricGoalPlanner, GoalError, GoalPlanner,
    NavError, NavGoal, NavOutcome, Navigator, Pose2D, StatusEvent, StepContext, Target,
};
pub use grounding::{scene_object, scene_objects};
pub use grounding::{GroundError, PhraseGrounder};
pub use llm::{LlmClient, LlmConfig, LlmError};
pub use map_goals::GridGoals;
pub use matcher::{normalize_phrase, LabelMatcher, Matcher};
pub use params::{BridgeParams, NODE_PARAMETERS};
pub use parser::{ParseError, RuleParser};
pub use program::{
    program_from_json, validate, GoalKind, Ordinal, OrdinalFrom, Program, ProgramError, ProgramLimits, Reference,
    Relation, Step,
};
pub use query_matcher::QueryMatcher;
pub use resolve::{
    AmbiguityPolicy, InstanceResolver, ResolveError, Resolved, Resolver, ResolverConfig, SideConvention,
};
pub use scene::{load_scene, viewer_at_centroid, Scene, SceneError, SceneObject, Viewpoint};
#[cfg(feature = "models")]
pub use service::resolver_for;
pub use service::{CommandEngine, CommandRunner, GoalSource, StampClock, StatusBuilder};
