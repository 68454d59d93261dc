//! goal_planner: turns a target object of the 3D instance map into a Nav2 goal pose.
//!
//! The scene cloud becomes a 2D occupancy grid (floor band → free, obstacle band → occupied,
//! rest unknown), obstacles are inflated by the robot radius with an exact distance transform,
//! the connected regions of traversable cells are labelled once per grid, and the goal is the
//! reachable cell (same region as the robot) nearest the primitive's target point, facing the
//! object, with the path from A* (jump-point pruning). [`mod@reference`] keeps the full-flood
//! planner for comparison (`docs/goal_planning.md`). Also: conversion to
//! `nav_msgs/OccupancyGrid`, Nav2 map_server YAML+PGM export and a top-down PNG.
//! No ROS I/O here; the node wires TF, parameters and topics.

#![warn(missing_docs)]

mod error;
mod export;
mod grid;
mod params;
mod planner;
pub mod reference;
mod render;
mod request;
mod search;

pub use error::{ExportError, PlanError};
pub use export::{
    map_server_yaml, read_pgm, to_pgm_pixels, write_map_server_files, MapServerFiles, PgmImage, FREE_THRESH,
    OCCUPIED_THRESH, PGM_FREE, PGM_OCCUPIED, PGM_UNKNOWN,
};
pub use grid::{CellState, Grid, GridStats, Observations, OccupancyLayer};
pub use params::{GoalPlannerNodeParams, GridParams, PhraseParams, PlannerParams};
pub use planner::{path_length_m, GoalKind, GoalPlan, GoalPlanner, Pose2D, Reachability, Target, TargetObject};
pub use render::{draw_text, instance_rgb, render_map, render_top_down, MapPicture, PictureOptions, RenderMark};
pub use request::{plan_instance, GoalRequest, MapGoals};
