//! Parameters of grid building and goal planning (the `ros__parameters` of `params/goal_planner.yaml`).

use serde::{Deserialize, Serialize};

use crate::PlanError;

/// How the scene cloud becomes a 2D occupancy grid. Field names match `params/goal_planner.yaml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GridParams {
    /// Cell size, m.
    pub resolution_m: f64,
    /// Estimate the floor height as a low percentile of z (true) or use `floor_z_m` (false).
    pub estimate_floor: bool,
    /// Percentile of point z taken as the floor when `estimate_floor`, 0..100.
    pub floor_percentile: f64,
    /// Floor height in the map frame when `estimate_floor` is false, m.
    pub floor_z_m: f64,
    /// Points within this distance of the floor height are floor (free), m.
    pub floor_tolerance_m: f64,
    /// Lower edge of the obstacle band above the floor, m.
    pub obstacle_min_height_m: f64,
    /// Upper edge of the obstacle band above the floor (points above, e.g. ceiling, are ignored), m.
    pub obstacle_max_height_m: f64,
    /// Obstacle points a cell needs to be occupied (filters isolated noise).
    pub min_obstacle_points: u32,
    /// Robot radius; cells whose centre is within it of an occupied cell centre are not traversable, m.
    pub robot_radius_m: f64,
    /// Margin of unknown cells added around the cloud's bounds, m.
    pub padding_m: f64,
    /// Passes of hole filling: an unknown cell with enough free 8-neighbours becomes free.
    pub hole_fill_iterations: u32,
    /// Free 8-neighbours (of 8) an unknown cell needs to be filled.
    pub hole_fill_min_free_neighbors: u32,
    /// Upper bound on width x height (guards against far outlier points).
    pub max_cells: u64,
    /// Largest side of the grid, m: points farther than half of it from the cloud's median
    /// (a bad pose, a depth outlier) are left out of the grid instead of stretching it.
    pub max_extent_m: f64,
    /// A cell without floor points is free when the map's depth rays crossed it in the robot's
    /// height band in at least this many frames (0 = ignore the ray-carved free space).
    pub min_free_ray_frames: u32,
    /// Cells within this of a pose of the map's sensor trajectory are free: the sensor
    /// travelled there (0 = ignore the trajectory), m.
    pub trajectory_free_radius_m: f64,
    /// With the observed free space (maps of format 1.1), cells inside an instance's
    /// gravity-aligned box footprint are occupied where the box reaches into the obstacle band:
    /// objects' far sides and tops are sampled sparsely, and the free space now reaches them.
    pub occupy_instance_footprints: bool,
}

impl Default for GridParams {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            estimate_floor: true,
            floor_percentile: 2.0,
            floor_z_m: 0.0,
            floor_tolerance_m: 0.05,
            obstacle_min_height_m: 0.10,
            obstacle_max_height_m: 1.8,
            min_obstacle_points: 1,
            robot_radius_m: 0.25,
            padding_m: 0.5,
            hole_fill_iterations: 1,
            hole_fill_min_free_neighbors: 5,
            max_cells: 50_000_000,
            max_extent_m: 200.0,
            min_free_ray_frames: 1,
            trajectory_free_radius_m: 0.25,
            occupy_instance_footprints: true,
        }
    }
}

impl GridParams {
    /// Checks ranges so that grid building cannot divide by zero or loop forever.
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |m: &str| Err(PlanError::InvalidParam(m.to_string()));
        if !(self.resolution_m.is_finite() && self.resolution_m > 0.0) {
            return bad("resolution_m must be > 0");
        }
        if !(self.max_extent_m.is_finite() && self.max_extent_m >= self.resolution_m) {
            return bad("max_extent_m must be finite and at least resolution_m");
        }
        if !(self.padding_m.is_finite() && self.padding_m >= 0.0 && self.padding_m <= self.max_extent_m) {
            return bad("padding_m must be in 0..=max_extent_m");
        }
        if !(0.0..=100.0).contains(&self.floor_percentile) {
            return bad("floor_percentile must be in 0..100");
        }
        if !(self.floor_tolerance_m >= 0.0 && self.obstacle_min_height_m >= self.floor_tolerance_m) {
            return bad("need 0 <= floor_tolerance_m <= obstacle_min_height_m");
        }
        if !(self.obstacle_max_height_m > self.obstacle_min_height_m) {
            return bad("obstacle_max_height_m must exceed obstacle_min_height_m");
        }
        if !(self.robot_radius_m.is_finite() && self.robot_radius_m >= 0.0) {
            return bad("robot_radius_m must be >= 0");
        }
        if !(self.padding_m.is_finite() && self.padding_m >= 0.0) {
            return bad("padding_m must be >= 0");
        }
        if !self.floor_z_m.is_finite() {
            return bad("floor_z_m must be finite");
        }
        if !(self.trajectory_free_radius_m.is_finite() && self.trajectory_free_radius_m >= 0.0) {
            return bad("trajectory_free_radius_m must be finite and >= 0");
        }
        Ok(())
    }
}

/// How goals are chosen on the grid. Field names match `params/goal_planner.yaml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlannerParams {
    /// go_to: minimum distance of the goal cell from the object's footprint (0 = just nearest), m.
    pub standoff_m: f64,
    /// go_near: minimum distance of the goal cell from the object's footprint, m.
    pub near_standoff_m: f64,
    /// left_of/right_of/in_front_of/behind: gap between the object's extent and the offset point, m.
    pub side_offset_m: f64,
    /// The goal must lie within this distance of the target region (footprint + standoff, or the
    /// target point); otherwise the target is reported unreachable, m.
    pub max_goal_distance_m: f64,
    /// When the robot cell is blocked, search this far for the nearest traversable cell, m.
    pub start_search_radius_m: f64,
    /// A start in unknown space (clear of obstacles by the robot radius) is allowed, as Nav2's
    /// `allow_unknown`: the path crosses unknown cells to the nearest free cell within
    /// `start_search_radius_m`. False: such a start is moved like a blocked one.
    pub allow_unknown_start: bool,
}

impl Default for PlannerParams {
    fn default() -> Self {
        Self {
            standoff_m: 0.0,
            near_standoff_m: 0.5,
            side_offset_m: 0.5,
            max_goal_distance_m: 1.0,
            start_search_radius_m: 1.0,
            allow_unknown_start: true,
        }
    }
}

impl PlannerParams {
    /// Checks that distances are finite and non-negative.
    pub fn validate(&self) -> Result<(), PlanError> {
        for (name, v) in [
            ("standoff_m", self.standoff_m),
            ("near_standoff_m", self.near_standoff_m),
            ("side_offset_m", self.side_offset_m),
            ("max_goal_distance_m", self.max_goal_distance_m),
            ("start_search_radius_m", self.start_search_radius_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(PlanError::InvalidParam(format!("{name} must be finite and >= 0")));
            }
        }
        Ok(())
    }
}

/// Everything the goal_planner node reads from `params/goal_planner.yaml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GoalPlannerNodeParams {
    /// Frame of the grid and of the goals (REP 105 `map`).
    pub map_frame: String,
    /// Robot frame; the start is TF `map_frame` → `robot_frame`.
    pub robot_frame: String,
    /// Take the start from TF (true) or always from `start_pose` (false).
    pub use_tf_start: bool,
    /// Start `[x_m, y_m, yaw_rad]` when TF is unavailable or disabled.
    pub start_pose: [f64; 3],
    /// Grid construction.
    pub grid: GridParams,
    /// Goal selection.
    pub planner: PlannerParams,
}

impl Default for GoalPlannerNodeParams {
    fn default() -> Self {
        Self {
            map_frame: "map".into(),
            robot_frame: "base_link".into(),
            use_tf_start: true,
            start_pose: [0.0; 3],
            grid: GridParams::default(),
            planner: PlannerParams::default(),
        }
    }
}

impl GoalPlannerNodeParams {
    /// Parses the `ros__parameters` of `node_name` from a ROS 2 params YAML (missing keys keep
    /// their defaults; a missing node section gives all defaults).
    pub fn from_ros_yaml(text: &str, node_name: &str) -> Result<Self, serde_norway::Error> {
        o3dsim_msgs::params::node_parameters(text, node_name)
    }
}

/// How phrases are grounded (`resolver:` and `matcher:` of a node's `ros__parameters`): the
/// goal_planner node and `o3dsim goal` read them from `params/goal_planner.yaml`, the llm_bridge
/// from `params/llm_bridge.yaml`, and the two files hold the same values (a test compares
/// them), so every query side picks the same instance for the same words.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct PhraseParams {
    /// Spatial relations, ordinals, ties.
    pub resolver: grounding::ResolverConfig,
    /// Label matching.
    pub matcher: grounding::LabelMatcher,
}

impl PhraseParams {
    /// The `resolver:` and `matcher:` blocks of `node_name`'s `ros__parameters` (defaults where
    /// absent; other keys are not read).
    pub fn from_ros_yaml(text: &str, node_name: &str) -> Result<Self, serde_norway::Error> {
        o3dsim_msgs::params::node_parameters(text, node_name)
    }
}

#[cfg(test)]
mod phrase_tests {
    use super::*;

    fn read(file: &str, node: &str) -> serde_norway::Value {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params").join(file);
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let p = PhraseParams::from_ros_yaml(&text, node).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        serde_norway::to_value(p).expect("serialises")
    }

    #[test]
    fn goal_planner_and_llm_bridge_ground_phrases_with_the_same_parameters() {
        let goal_planner = read("goal_planner.yaml", "goal_planner");
        assert_eq!(goal_planner, read("llm_bridge.yaml", "llm_bridge"));
        // The files are read, not defaulted: a changed value shows.
        let text = "goal_planner:\n  ros__parameters:\n    matcher:\n      threshold: 0.9\n";
        let changed = serde_norway::to_value(PhraseParams::from_ros_yaml(text, "goal_planner").expect("yaml"))
            .expect("serialises");
        assert_ne!(changed, goal_planner);
    }
}
