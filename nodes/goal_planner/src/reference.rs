//! The reference planner: a full 8-connected Dijkstra flood (bucket queue) from the start over
//! every reachable cell, the goal chosen on the flood's costs, the path backtracked from the
//! flood's parents. This was [`GoalPlanner::plan`] before component labels and A*; it is kept
//! to check that the fast path chooses the same goals with the same path costs (tests) and to
//! measure the speed-up side by side (`benches/plan.rs`). Linear in the grid's reachable cells
//! per query.

use crate::planner::Start;
use crate::search::{backtrack, dijkstra, COST_DIAGONAL, COST_STRAIGHT};
use crate::{GoalKind, GoalPlan, GoalPlanner, PlanError, Pose2D, Target};

/// Costs of a full flood from one start over the whole grid.
#[derive(Debug, Clone)]
pub struct Flood {
    start: Start,
    /// Costs (70 per straight, 99 per diagonal step) in padded indices, `u32::MAX` = unreachable.
    cost: Vec<u32>,
    /// Move index that reached each padded cell.
    parent: Vec<u8>,
    /// Grid width in cells (padded rows are this + 2).
    width_cells: usize,
    reachable_cells: usize,
}

impl Flood {
    /// The cell the flood started from.
    pub fn start_cell(&self) -> [u32; 2] {
        self.start.cell
    }
    /// Cells reached (including the start).
    pub fn reachable_cells(&self) -> usize {
        self.reachable_cells
    }
    /// Whether a row-major grid cell index was reached.
    pub fn is_reachable(&self, index: usize) -> bool {
        self.cost_at(index).is_some()
    }
    /// Path cost of a row-major grid cell index in step units (70 straight, 99 diagonal), if
    /// reached.
    pub fn cost_at(&self, index: usize) -> Option<u32> {
        let w = self.width_cells;
        let p = (index / w + 1) * (w + 2) + index % w + 1;
        self.cost.get(p).copied().filter(|c| *c != u32::MAX)
    }
}

/// Floods the whole grid from the robot pose with the planner's mask and start search (the
/// same start cell and warnings as [`GoalPlanner::flood`]).
pub fn flood(planner: &GoalPlanner, start: Option<Pose2D>) -> Result<Flood, PlanError> {
    let start = planner.resolve_start(start)?;
    let (pp, pw) = planner.padded_mask();
    let s = planner.pad(planner.grid().index(start.cell));
    let (cost, parent, reachable_cells) = dijkstra(pp, pw, s);
    Ok(Flood { start, cost, parent, width_cells: planner.grid().width_cells() as usize, reachable_cells })
}

/// Plans `target` on an existing flood (goal on the flood's reachable cells, path backtracked).
pub fn plan_from(planner: &GoalPlanner, flood: &Flood, target: &Target<'_>) -> Result<GoalPlan, PlanError> {
    if target.kind == GoalKind::Face {
        return planner.face(flood.start.pose, target);
    }
    let (_, pw) = planner.padded_mask();
    planner.plan_on(
        &flood.start,
        flood.reachable_cells,
        |i| flood.is_reachable(i),
        |goal| Ok(backtrack(&flood.parent, pw, planner.pad(goal)).into_iter().map(|p| planner.unpad_cell(p)).collect()),
        target,
    )
}

/// Floods from `start` and plans `target`: what [`GoalPlanner::plan`] computed before the
/// component labels and A*.
pub fn plan(planner: &GoalPlanner, start: Option<Pose2D>, target: &Target<'_>) -> Result<GoalPlan, PlanError> {
    if target.kind == GoalKind::Face {
        return planner.face(start.ok_or(PlanError::RobotPoseUnknown)?, target);
    }
    let f = flood(planner, start)?;
    plan_from(planner, &f, target)
}

/// Path cost of a cell path in step units: 70 per straight step, 99 per diagonal step (what
/// the searches minimise; equal costs mean equally short paths for the planner).
pub fn path_cost(cells: &[[u32; 2]]) -> u64 {
    cells
        .windows(2)
        .map(|s| u64::from(if s[0][0] != s[1][0] && s[0][1] != s[1][1] { COST_DIAGONAL } else { COST_STRAIGHT }))
        .sum()
}
