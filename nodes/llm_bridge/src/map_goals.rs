//! The bridge over an `.o3dsim` map: the map's instances as the resolver's [`SceneObject`]s and
//! goals from goal_planner's occupancy-grid planner behind the executor's [`GoalPlanner`] trait.
//! Shared by the `llm_bridge` node and `o3dsim eval`, so both resolve and plan the same way.

use goal_planner::TargetObject;
use o3dsim_msgs::map::{Map, MapInstance};

use crate::executor::{GeometricGoalPlanner, GoalError, GoalPlanner, Pose2D, Target};
use crate::scene::SceneObject;

/// A map instance as the resolver's scene object: its box, centre and (when it has an oriented
/// box) yaw; map instances have no intrinsic front.
pub fn scene_object(i: &MapInstance) -> SceneObject {
    let f = |v: [f32; 3]| v.map(f64::from);
    let has_obb = i.obb.half_extents_m.iter().any(|h| *h > 0.0);
    SceneObject {
        id: i.id,
        label: i.label.clone(),
        center: f(i.aabb.center_m()),
        aabb_min: f(i.aabb.min_m),
        aabb_max: f(i.aabb.max_m),
        front_point: None,
        yaw_rad: has_obb.then_some(f64::from(i.obb.yaw_rad)),
    }
}

/// The map's instances with finite, non-inverted boxes (the rest cannot be reasoned about) and
/// how many were left out.
pub fn scene_objects(map: &Map) -> (Vec<SceneObject>, usize) {
    let objects: Vec<SceneObject> = map.instances.iter().map(scene_object).filter(SceneObject::is_valid).collect();
    let skipped = map.instances.len() - objects.len();
    (objects, skipped)
}

/// Goals from goal_planner on the map's occupancy grid: the reachable free cell nearest the
/// target in the viewer's region (region labels, path by A*). Without a grid (`planner: None`) it falls back to the
/// obstacle-blind geometric planner.
pub struct GridGoals<'a> {
    /// The occupancy-grid planner, if the map gave a grid.
    pub planner: Option<&'a goal_planner::GoalPlanner>,
    /// The map (instance points give the targets' footprints).
    pub map: &'a Map,
    /// The fallback without a grid.
    pub geometric: GeometricGoalPlanner,
}

impl GoalPlanner for GridGoals<'_> {
    fn goal_for(&self, target: &Target) -> Result<Pose2D, GoalError> {
        let Some(planner) = self.planner else {
            return self.geometric.goal_for(target);
        };
        let instances: Vec<&MapInstance> = target
            .objects
            .iter()
            .map(|o| {
                self.map
                    .instance(o.id)
                    .ok_or_else(|| GoalError::BadTarget(format!("instance #{} is not in the map", o.id)))
            })
            .collect::<Result<_, _>>()?;
        let objs: Vec<TargetObject<'_>> = instances.iter().map(|i| TargetObject::from_instance(i)).collect();
        let t = goal_planner::Target::new(target.primitive, &objs).map_err(|e| GoalError::BadTarget(e.to_string()))?;
        let v = target.viewer;
        let plan = planner
            .plan(Some(Pose2D::new(v.position[0], v.position[1], v.yaw_rad)), &t)
            .map_err(|e| GoalError::Unreachable(e.to_string()))?;
        Ok(Pose2D { x_m: plan.goal.x_m, y_m: plan.goal.y_m, yaw_rad: plan.goal.yaw_rad })
    }
}
