//! Goals over an `.o3dsim` map: goal_planner's occupancy-grid planner behind the executor's
//! [`GoalPlanner`] trait (the map's instances as scene objects are `grounding::scene_objects`).
//! Shared by the `llm_bridge` node and `o3dsim eval`, so both resolve and plan the same way.

use goal_planner::TargetObject;
use o3dsim_msgs::map::{Map, MapInstance};

use crate::executor::{GeometricGoalPlanner, GoalError, GoalPlanner, Pose2D, Target};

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
