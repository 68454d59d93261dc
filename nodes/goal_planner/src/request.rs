//! The goal_planner node's requests on `/o3dsim/goal_request`: a phrase ("the sofa", "the
//! second chair from the left") grounded by the same parser and resolver as the llm_bridge's
//! commands, or JSON `{"instance_id": 3, "kind": "go_near"}`; and the plan of a named instance.

use grounding::{PhraseGrounder, SceneObject, Viewpoint};
use o3dsim_msgs::map::Map;

use crate::{GoalKind, GoalPlan, GoalPlanner, Pose2D, Target, TargetObject};

/// What a goal request asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum GoalRequest {
    /// An instance by id, with the primitive (`go_to` when the JSON has no `kind`).
    Instance {
        /// The instance.
        id: u32,
        /// The primitive.
        kind: GoalKind,
    },
    /// Words naming an object, for the text query to rank.
    Phrase(String),
}

/// The JSON form of a request.
#[derive(Debug, serde::Deserialize)]
struct JsonRequest {
    /// The instance.
    instance_id: u32,
    /// The primitive (`go_to` when absent).
    #[serde(default)]
    kind: Option<String>,
}

impl GoalRequest {
    /// Reads a request: JSON when it starts with `{`, else a phrase.
    pub fn parse(text: &str) -> Result<GoalRequest, String> {
        let text = text.trim();
        if !text.starts_with('{') {
            return Ok(GoalRequest::Phrase(text.to_string()));
        }
        let r: JsonRequest = serde_json::from_str(text).map_err(|e| format!("bad JSON goal request: {e}"))?;
        let kind = match r.kind.as_deref() {
            None => GoalKind::GoTo,
            Some(k) => k.parse::<GoalKind>().map_err(|e| e.to_string())?,
        };
        Ok(GoalRequest::Instance { id: r.instance_id, kind })
    }
}

/// Plans primitive `kind` at instance `id` of `map` from `start` (one-object primitives only:
/// `go_between` needs two instances, which the llm_bridge's commands name).
pub fn plan_instance(
    planner: &GoalPlanner,
    map: &Map,
    id: u32,
    kind: GoalKind,
    start: Pose2D,
) -> Result<GoalPlan, String> {
    let inst = map.instance(id).ok_or_else(|| format!("the map has no instance #{id}"))?;
    if kind == GoalKind::GoBetween {
        return Err("go_between needs two instances; use the llm_bridge node".into());
    }
    let target = Target::new(kind, &[TargetObject::from_instance(inst)]).map_err(|e| e.to_string())?;
    planner.plan(Some(start), &target).map_err(|e| format!("{} #{}: {e}", inst.label, inst.id))
}

/// One map's goals for requests: its planner, its instances as scene objects and the phrase
/// grounder (one per served map version).
pub struct MapGoals {
    /// The map.
    pub map: Map,
    /// Grid + planner of the map.
    pub planner: GoalPlanner,
    objects: Vec<SceneObject>,
    grounder: PhraseGrounder,
}

impl MapGoals {
    /// Goals on `map` with `planner`, phrases grounded by `grounder` (its resolver built for this
    /// map, e.g. by `grounding::resolver_for`).
    pub fn new(map: Map, planner: GoalPlanner, grounder: PhraseGrounder) -> Self {
        let (objects, _) = grounding::scene_objects(&map);
        Self { map, planner, objects, grounder }
    }

    /// The instance a phrase names, egocentric words seen from `start`.
    pub fn ground(&self, phrase: &str, start: Pose2D) -> Result<u32, String> {
        let r = self.grounder.ground(phrase, &self.objects, &Viewpoint::at_floor(start)).map_err(|e| e.to_string())?;
        tracing::info!(phrase, instance = r.id, "{}", r.why);
        Ok(r.id)
    }

    /// The plan for one request text from `start` (a phrase goes to its instance).
    pub fn plan(&self, request: &str, start: Pose2D) -> Result<GoalPlan, String> {
        let (id, kind) = match GoalRequest::parse(request)? {
            GoalRequest::Instance { id, kind } => (id, kind),
            GoalRequest::Phrase(p) => (self.ground(&p, start)?, GoalKind::GoTo),
        };
        plan_instance(&self.planner, &self.map, id, kind, start)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_are_phrases_or_json_with_a_kind() {
        assert_eq!(GoalRequest::parse("  the sofa "), Ok(GoalRequest::Phrase("the sofa".into())));
        assert_eq!(
            GoalRequest::parse(r#"{"instance_id": 3, "kind": "go_near"}"#),
            Ok(GoalRequest::Instance { id: 3, kind: GoalKind::GoNear })
        );
        assert_eq!(
            GoalRequest::parse(r#"{"instance_id": 4}"#),
            Ok(GoalRequest::Instance { id: 4, kind: GoalKind::GoTo })
        );
        assert!(GoalRequest::parse(r#"{"instance_id": "x"}"#).unwrap_err().contains("bad JSON"));
        assert!(GoalRequest::parse(r#"{"instance_id": 1, "kind": "fly"}"#).is_err());
    }
}
