//! The typed program: what a language command becomes. Never code, only data that is validated
//! before anything moves.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A whole command: steps run in order, the first failure stops the rest.
pub type Program = Vec<Step>;

/// One function primitive with its arguments; JSON form `{"op":"go_to","target":{...}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum Step {
    /// Drive to the instance (stop at a standoff in front of it, facing it).
    GoTo {
        /// Which instance.
        target: Reference,
    },
    /// Drive somewhere close to the instance (looser standoff than `go_to`).
    GoNear {
        /// Which instance.
        target: Reference,
    },
    /// Drive to the space between two instances.
    GoBetween {
        /// First instance.
        a: Reference,
        /// Second instance.
        b: Reference,
    },
    /// Drive to the left side of the instance.
    GoLeftOf {
        /// Which instance.
        target: Reference,
    },
    /// Drive to the right side of the instance.
    GoRightOf {
        /// Which instance.
        target: Reference,
    },
    /// Drive to the front of the instance (its intrinsic front, else the side facing the robot).
    GoInFrontOf {
        /// Which instance.
        target: Reference,
    },
    /// Drive to the far side of the instance (seen from the robot), facing it.
    GoBehind {
        /// Which instance.
        target: Reference,
    },
    /// Turn in place to face the instance.
    Face {
        /// Which instance.
        target: Reference,
    },
}

/// The primitive of a step without its arguments; what a goal planner switches on (the one
/// goal vocabulary of the workspace).
pub use o3dsim_msgs::goal::GoalKind;

/// The `op` names the JSON form accepts, for error messages and the LLM prompt.
pub const KNOWN_OPS: &[&str] =
    &["go_to", "go_near", "go_between", "go_left_of", "go_right_of", "go_in_front_of", "go_behind", "face"];

/// The `rel` names the JSON form accepts.
pub const KNOWN_RELATIONS: &[&str] = &[
    "closest",
    "farthest",
    "between",
    "on",
    "above",
    "below",
    "supporting",
    "left_of",
    "right_of",
    "in_front_of",
    "behind",
    "facing",
];

impl Step {
    /// The primitive of this step.
    pub fn kind(&self) -> GoalKind {
        match self {
            Step::GoTo { .. } => GoalKind::GoTo,
            Step::GoNear { .. } => GoalKind::GoNear,
            Step::GoBetween { .. } => GoalKind::GoBetween,
            Step::GoLeftOf { .. } => GoalKind::GoLeftOf,
            Step::GoRightOf { .. } => GoalKind::GoRightOf,
            Step::GoInFrontOf { .. } => GoalKind::GoInFrontOf,
            Step::GoBehind { .. } => GoalKind::GoBehind,
            Step::Face { .. } => GoalKind::Face,
        }
    }

    /// The instance references this step needs resolved (one, or two for `go_between`).
    pub fn references(&self) -> Vec<&Reference> {
        match self {
            Step::GoBetween { a, b } => vec![a, b],
            Step::GoTo { target }
            | Step::GoNear { target }
            | Step::GoLeftOf { target }
            | Step::GoRightOf { target }
            | Step::GoInFrontOf { target }
            | Step::GoBehind { target }
            | Step::Face { target } => vec![target],
        }
    }
}

/// Which instance a step means: a noun phrase plus optional ordinal and relations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reference {
    /// The object class or noun phrase ("chair", "coffee table", "brown sofa").
    pub description: String,
    /// Pick the n-th of the matching instances in the viewer's frame ("second from the left").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ordinal: Option<Ordinal>,
    /// Spatial relations to other instances, all of which should hold.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub relations: Vec<Relation>,
}

impl Reference {
    /// A plain description with no ordinal or relation ("the sofa").
    pub fn plain(description: impl Into<String>) -> Self {
        Reference { description: description.into(), ordinal: None, relations: Vec::new() }
    }

    /// This reference with an ordinal added.
    pub fn with_ordinal(mut self, index: u32, from: OrdinalFrom) -> Self {
        self.ordinal = Some(Ordinal { index, from });
        self
    }

    /// This reference with a relation added.
    pub fn with_relation(mut self, relation: Relation) -> Self {
        self.relations.push(relation);
        self
    }
}

/// "the n-th from <side>", counted 1-based in the viewer's (robot's) frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ordinal {
    /// 1 = first (leftmost, rightmost, nearest...). 0 is rejected by validation.
    pub index: u32,
    /// Where counting starts.
    pub from: OrdinalFrom,
}

/// The side from which an ordinal counts, egocentric (viewer frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OrdinalFrom {
    /// Largest bearing first (viewer's left is +y in an x-forward, z-up frame).
    Left,
    /// Smallest bearing first.
    Right,
    /// Nearest to the viewer first.
    Nearest,
    /// Farthest from the viewer first.
    Farthest,
    /// Biggest box volume first ("the largest table").
    Largest,
    /// Smallest box volume first.
    Smallest,
    /// Tallest box first ("the taller desk").
    Tallest,
    /// Shortest box first.
    Shortest,
    /// Highest centre first ("the top shelf").
    Highest,
    /// Lowest centre first.
    Lowest,
}

/// A spatial relation of the target to one or two anchor references (JSON `{"rel":"closest",...}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rel", rename_all = "snake_case", deny_unknown_fields)]
pub enum Relation {
    /// Closest to / near / next to / beside the anchor (the candidate nearest to it).
    #[serde(alias = "near", alias = "next_to", alias = "beside")]
    Closest {
        /// The other instance.
        anchor: Box<Reference>,
    },
    /// Farthest from the anchor.
    #[serde(alias = "far_from")]
    Farthest {
        /// The other instance.
        anchor: Box<Reference>,
    },
    /// Between two anchors (closest to the segment joining them).
    Between {
        /// One end.
        a: Box<Reference>,
        /// The other end.
        b: Box<Reference>,
    },
    /// Resting on top of the anchor (supported by it).
    #[serde(alias = "on_top_of", alias = "supported_by")]
    On {
        /// The supporting instance.
        anchor: Box<Reference>,
    },
    /// Above / over the anchor, not necessarily touching.
    #[serde(alias = "over")]
    Above {
        /// The instance below.
        anchor: Box<Reference>,
    },
    /// Below / under / beneath the anchor.
    #[serde(alias = "under", alias = "beneath")]
    Below {
        /// The instance above.
        anchor: Box<Reference>,
    },
    /// The target supports the anchor ("the table with a lamp on it").
    Supporting {
        /// The supported instance.
        anchor: Box<Reference>,
    },
    /// Left of the anchor (the anchor's own front if it has one, else the viewer's view).
    LeftOf {
        /// The other instance.
        anchor: Box<Reference>,
    },
    /// Right of the anchor (same convention as `left_of`).
    RightOf {
        /// The other instance.
        anchor: Box<Reference>,
    },
    /// In front of the anchor (its intrinsic front, else the side towards the viewer).
    InFrontOf {
        /// The other instance.
        anchor: Box<Reference>,
    },
    /// Behind the anchor.
    Behind {
        /// The other instance.
        anchor: Box<Reference>,
    },
    /// The target's intrinsic front faces the anchor ("the chair facing the tv"); holds only
    /// for targets with a front.
    Facing {
        /// What it faces.
        anchor: Box<Reference>,
    },
}

impl Relation {
    /// The `rel` name of this relation.
    pub fn name(&self) -> &'static str {
        match self {
            Relation::Closest { .. } => "closest",
            Relation::Farthest { .. } => "farthest",
            Relation::Between { .. } => "between",
            Relation::On { .. } => "on",
            Relation::Above { .. } => "above",
            Relation::Below { .. } => "below",
            Relation::Supporting { .. } => "supporting",
            Relation::LeftOf { .. } => "left_of",
            Relation::RightOf { .. } => "right_of",
            Relation::InFrontOf { .. } => "in_front_of",
            Relation::Behind { .. } => "behind",
            Relation::Facing { .. } => "facing",
        }
    }

    /// The anchor references of this relation.
    pub fn anchors(&self) -> Vec<&Reference> {
        match self {
            Relation::Between { a, b } => vec![a, b],
            Relation::Closest { anchor }
            | Relation::Farthest { anchor }
            | Relation::On { anchor }
            | Relation::Above { anchor }
            | Relation::Below { anchor }
            | Relation::Supporting { anchor }
            | Relation::LeftOf { anchor }
            | Relation::RightOf { anchor }
            | Relation::InFrontOf { anchor }
            | Relation::Behind { anchor }
            | Relation::Facing { anchor } => vec![anchor],
        }
    }

    /// The anchor references, to edit in place (what [`Relation::anchors`] gives, mutably).
    pub fn anchors_mut(&mut self) -> Vec<&mut Reference> {
        match self {
            Relation::Between { a, b } => vec![a, b],
            Relation::Closest { anchor }
            | Relation::Farthest { anchor }
            | Relation::On { anchor }
            | Relation::Above { anchor }
            | Relation::Below { anchor }
            | Relation::Supporting { anchor }
            | Relation::LeftOf { anchor }
            | Relation::RightOf { anchor }
            | Relation::InFrontOf { anchor }
            | Relation::Behind { anchor }
            | Relation::Facing { anchor } => vec![anchor],
        }
    }
}

/// Bounds every program must respect; from `params/llm_bridge.yaml`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProgramLimits {
    /// Most steps in one command.
    pub max_steps: usize,
    /// Most characters in one description.
    pub max_description_chars: usize,
    /// Most relations on one reference.
    pub max_relations: usize,
    /// Deepest nesting of anchors ("the chair next to the table under the window" = 2).
    pub max_depth: usize,
}

impl Default for ProgramLimits {
    fn default() -> Self {
        ProgramLimits { max_steps: 8, max_description_chars: 64, max_relations: 3, max_depth: 3 }
    }
}

/// Why a program (from the parser or an LLM) was rejected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProgramError {
    /// Nothing to do.
    #[error("empty program: no step to run")]
    Empty,
    /// More steps than allowed.
    #[error("too many steps: {count} (at most {max})")]
    TooManySteps {
        /// Steps given.
        count: usize,
        /// Limit.
        max: usize,
    },
    /// An `op` that is not one of the primitives.
    #[error("unknown function '{name}' (known: {known})")]
    UnknownFunction {
        /// The name given.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// A `rel` that is not one of the relations.
    #[error("unknown relation '{name}' (known: {known})")]
    UnknownRelation {
        /// The name given.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// A step whose arguments do not fit its primitive.
    #[error("step {step}: bad argument: {detail}")]
    BadArgument {
        /// 1-based step number.
        step: usize,
        /// What is wrong.
        detail: String,
    },
    /// A description that is empty after trimming.
    #[error("step {step}: empty description")]
    EmptyDescription {
        /// 1-based step number.
        step: usize,
    },
    /// A description with characters or a length we do not accept.
    #[error("step {step}: bad description '{description}': {why}")]
    BadDescription {
        /// 1-based step number.
        step: usize,
        /// The description (cut to 80 characters).
        description: String,
        /// What is wrong.
        why: String,
    },
    /// Too many relations or too deep a nesting.
    #[error("step {step}: reference too complex: {detail}")]
    TooComplex {
        /// 1-based step number.
        step: usize,
        /// What limit was passed.
        detail: String,
    },
    /// The JSON is not a program at all.
    #[error("not a program: {detail}")]
    NotAProgram {
        /// Why.
        detail: String,
    },
}

/// Check every step against `limits`; the one gate both backends go through.
pub fn validate(program: &[Step], limits: &ProgramLimits) -> Result<(), ProgramError> {
    if program.is_empty() {
        return Err(ProgramError::Empty);
    }
    if program.len() > limits.max_steps {
        return Err(ProgramError::TooManySteps { count: program.len(), max: limits.max_steps });
    }
    for (i, step) in program.iter().enumerate() {
        for reference in step.references() {
            validate_reference(reference, i + 1, 1, limits)?;
        }
    }
    Ok(())
}

fn validate_reference(
    reference: &Reference,
    step: usize,
    depth: usize,
    limits: &ProgramLimits,
) -> Result<(), ProgramError> {
    if depth > limits.max_depth {
        return Err(ProgramError::TooComplex {
            step,
            detail: format!("anchors nested deeper than {}", limits.max_depth),
        });
    }
    let description = reference.description.trim();
    if description.is_empty() {
        return Err(ProgramError::EmptyDescription { step });
    }
    let shown: String = description.chars().take(80).collect();
    if description.chars().count() > limits.max_description_chars {
        return Err(ProgramError::BadDescription {
            step,
            description: shown,
            why: format!("longer than {} characters", limits.max_description_chars),
        });
    }
    if let Some(c) = description.chars().find(|c| !(c.is_alphanumeric() || matches!(c, ' ' | '-' | '\'' | '/'))) {
        return Err(ProgramError::BadDescription {
            step,
            description: shown,
            why: format!("character {c:?} not allowed"),
        });
    }
    if reference.relations.len() > limits.max_relations {
        return Err(ProgramError::TooComplex {
            step,
            detail: format!("{} relations (at most {})", reference.relations.len(), limits.max_relations),
        });
    }
    for relation in &reference.relations {
        for anchor in relation.anchors() {
            validate_reference(anchor, step, depth + 1, limits)?;
        }
    }
    Ok(())
}

/// Parse a JSON program (a bare array, or `{"program":[...]}`) and validate it.
///
/// Unknown functions and relations get named in the error rather than a generic serde message.
pub fn program_from_json(text: &str, limits: &ProgramLimits) -> Result<Program, ProgramError> {
    let value: serde_json::Value = serde_json::from_str(text.trim())
        .map_err(|e| ProgramError::NotAProgram { detail: format!("invalid JSON: {e}") })?;
    program_from_value(value, limits)
}

/// As [`program_from_json`], from an already parsed JSON value.
pub fn program_from_value(value: serde_json::Value, limits: &ProgramLimits) -> Result<Program, ProgramError> {
    let steps = match value {
        serde_json::Value::Array(steps) => steps,
        serde_json::Value::Object(mut map) => {
            if map.len() != 1 {
                return Err(ProgramError::NotAProgram {
                    detail: "expected {\"program\": [...]} with no other keys".into(),
                });
            }
            match map.remove("program") {
                Some(serde_json::Value::Array(steps)) => steps,
                _ => return Err(ProgramError::NotAProgram { detail: "expected {\"program\": [...]}".into() }),
            }
        }
        _ => return Err(ProgramError::NotAProgram { detail: "expected a JSON array of steps".into() }),
    };
    if steps.len() > limits.max_steps {
        return Err(ProgramError::TooManySteps { count: steps.len(), max: limits.max_steps });
    }
    let mut program = Vec::with_capacity(steps.len());
    for (i, step) in steps.into_iter().enumerate() {
        let op = step
            .get("op")
            .and_then(|v| v.as_str())
            .ok_or_else(|| ProgramError::BadArgument { step: i + 1, detail: "missing string field 'op'".into() })?;
        if !KNOWN_OPS.contains(&op) {
            return Err(ProgramError::UnknownFunction {
                name: op.chars().take(40).collect(),
                known: KNOWN_OPS.join(", "),
            });
        }
        check_relation_names(&step, i + 1)?;
        let parsed: Step = serde_json::from_value(step)
            .map_err(|e| ProgramError::BadArgument { step: i + 1, detail: e.to_string() })?;
        program.push(parsed);
    }
    validate(&program, limits)?;
    Ok(program)
}

/// Walk the JSON of a step and name the first unknown `rel`, for a clearer message than serde's.
fn check_relation_names(value: &serde_json::Value, step: usize) -> Result<(), ProgramError> {
    const ALIASES: &[&str] =
        &["near", "next_to", "beside", "far_from", "on_top_of", "supported_by", "over", "under", "beneath"];
    match value {
        serde_json::Value::Object(map) => {
            if let Some(rel) = map.get("rel") {
                let name = rel
                    .as_str()
                    .ok_or_else(|| ProgramError::BadArgument { step, detail: "'rel' must be a string".into() })?;
                if !KNOWN_RELATIONS.contains(&name) && !ALIASES.contains(&name) {
                    return Err(ProgramError::UnknownRelation {
                        name: name.chars().take(40).collect(),
                        known: KNOWN_RELATIONS.join(", "),
                    });
                }
            }
            for v in map.values() {
                check_relation_names(v, step)?;
            }
            Ok(())
        }
        serde_json::Value::Array(items) => {
            for v in items {
                check_relation_names(v, step)?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip() {
        let program = vec![
            Step::GoTo { target: Reference::plain("chair").with_ordinal(2, OrdinalFrom::Left) },
            Step::GoBetween { a: Reference::plain("sofa"), b: Reference::plain("tv") },
        ];
        let text = serde_json::to_string(&program).expect("serialise");
        assert!(
            text.contains(r#"{"op":"go_to","target":{"description":"chair","ordinal":{"index":2,"from":"left"}}}"#),
            "{text}"
        );
        let back = program_from_json(&text, &ProgramLimits::default()).expect("parse");
        assert_eq!(back, program);
    }

    #[test]
    fn rejects_bad_programs() {
        let limits = ProgramLimits::default();
        let e = program_from_json(r#"[{"op":"delete_map"}]"#, &limits).unwrap_err();
        assert!(e.to_string().starts_with("unknown function 'delete_map'"), "{e}");
        let e = program_from_json(r#"[{"op":"go_to","target":{"description":"  "}}]"#, &limits).unwrap_err();
        assert_eq!(e.to_string(), "step 1: empty description");
        // Ordinal 0 is a valid program: the resolver answers it with the number of chairs.
        program_from_json(
            r#"[{"op":"go_to","target":{"description":"chair","ordinal":{"index":0,"from":"left"}}}]"#,
            &limits,
        )
        .expect("ordinal 0 reaches the resolver");
        let e = program_from_json(r#"[{"op":"go_to","target":{"description":"chair"},"shell":"rm"}]"#, &limits)
            .unwrap_err();
        assert!(matches!(e, ProgramError::BadArgument { .. }), "{e}");
        let e = program_from_json(r#"[{"op":"go_between","a":{"description":"chair"}}]"#, &limits).unwrap_err();
        assert!(e.to_string().contains("missing field `b`"), "{e}");
        let many = [r#"{"op":"face","target":{"description":"tv"}}"#; 9].join(",");
        let e = program_from_json(&format!("[{many}]"), &limits).unwrap_err();
        assert_eq!(e.to_string(), "too many steps: 9 (at most 8)");
        let e = program_from_json("[]", &limits).unwrap_err();
        assert_eq!(e, ProgramError::Empty);
        let e = program_from_json(
            r#"[{"op":"go_to","target":{"description":"chair","relations":[{"rel":"inside","anchor":{"description":"box"}}]}}]"#,
            &limits,
        )
        .unwrap_err();
        assert!(e.to_string().starts_with("unknown relation 'inside'"), "{e}");
        let e =
            program_from_json(r#"[{"op":"go_to","target":{"description":"chair; rm -rf /"}}]"#, &limits).unwrap_err();
        assert!(matches!(e, ProgramError::BadDescription { .. }), "{e}");
        let e = program_from_json("go to the chair", &limits).unwrap_err();
        assert!(matches!(e, ProgramError::NotAProgram { .. }), "{e}");
    }

    #[test]
    fn relation_aliases() {
        let p = program_from_json(
            r#"{"program":[{"op":"go_to","target":{"description":"chair","relations":[{"rel":"next_to","anchor":{"description":"table"}}]}}]}"#,
            &ProgramLimits::default(),
        )
        .expect("alias accepted");
        let Step::GoTo { target } = &p[0] else { panic!("go_to expected") };
        assert_eq!(target.relations[0].name(), "closest");
    }
}
