//! grounding: words → instances of a map, without ROS. The one parser and resolver behind every
//! query side: the llm_bridge's commands, the goal_planner node's phrase requests, `o3dsim goal`,
//! `o3dsim ground` and the evaluation.
//!
//! A command becomes a typed [`Program`] ([`RuleParser`]; or an LLM's JSON, validated by
//! [`program_from_json`]); a noun phrase becomes a [`Reference`]; the [`Resolver`] picks the
//! instance of a [`SceneObject`] list it means (labels, then the text query in the map's
//! embedding space, then ordinals and spatial relations seen from a [`Viewpoint`]).
//! [`PhraseGrounder`] is that path for one phrase.

#![warn(missing_docs)]

pub mod matcher;
pub mod parser;
pub mod phrase;
pub mod program;
pub mod query_matcher;
pub mod resolve;
pub mod scene;

pub use matcher::{normalize_phrase, LabelMatcher, Matcher};
pub use parser::{ParseError, RuleParser};
#[cfg(feature = "models")]
pub use phrase::resolver_for;
pub use phrase::{GroundError, PhraseGrounder};
pub use program::{
    program_from_json, validate, GoalKind, Ordinal, OrdinalFrom, Program, ProgramError, ProgramLimits, Reference,
    Relation, Step,
};
pub use query_matcher::QueryMatcher;
pub use resolve::{
    AmbiguityPolicy, InstanceResolver, ResolveError, Resolved, Resolver, ResolverConfig, SideConvention,
};
pub use scene::{
    load_scene, scene_object, scene_objects, viewer_at_centroid, Scene, SceneError, SceneObject, Viewpoint,
};
