//! Reachability from the robot and goal selection for the language primitives.
//!
//! Moves are 8-connected over traversable cells with integer step costs 70 and 99
//! (1 : 1.4143 ≈ 1 : √2); diagonal steps may not cut an obstacle corner. The planner labels the
//! connected components of the traversable cells once, so reachability is a label comparison;
//! a query searches rings around its target point for the nearest reachable cell and runs A*
//! (octile heuristic, jump-point pruning) from the start to that goal only. The full-grid
//! Dijkstra flood this replaced is kept as [`mod@crate::reference`]; it gives the same goals and
//! path costs. Reported
//! path lengths are exact along the returned cell path (resolution per straight step,
//! √2·resolution per diagonal step), in metres.

use std::sync::Arc;

pub use o3dsim_msgs::goal::{GoalKind, Pose2D};
use o3dsim_msgs::PoseStamped;
use serde::{Deserialize, Serialize};
use tracing::{debug, warn};

use crate::search::{astar, Components};
use crate::{CellState, Grid, PlanError, PlannerParams};

/// An object of the map that a target refers to (plain data, borrowed from the map).
#[derive(Debug, Clone, Copy)]
pub struct TargetObject<'a> {
    /// Instance id.
    pub id: u32,
    /// Label, for messages.
    pub label: &'a str,
    /// Centroid in the map frame, m.
    pub centroid_m: [f64; 3],
    /// The instance's points in the map frame (their xy projection is the footprint), m.
    pub points_m: &'a [[f32; 3]],
}

/// A primitive with its object(s).
#[derive(Debug, Clone, Copy)]
pub struct Target<'a> {
    /// What to do.
    pub kind: GoalKind,
    /// The object (go_between: the first one).
    pub object: TargetObject<'a>,
    /// The second object of go_between.
    pub other: Option<TargetObject<'a>>,
}

impl<'a> Target<'a> {
    /// A target of `kind` on `objects` (exactly `kind.arity()` of them).
    pub fn new(kind: GoalKind, objects: &[TargetObject<'a>]) -> Result<Self, PlanError> {
        if objects.len() != kind.arity() {
            return Err(PlanError::InvalidTarget(format!(
                "{kind} needs {} object(s), got {}",
                kind.arity(),
                objects.len()
            )));
        }
        Ok(Self { kind, object: objects[0], other: objects.get(1).copied() })
    }
    /// A go_to target.
    pub fn go_to(object: TargetObject<'a>) -> Self {
        Self { kind: GoalKind::GoTo, object, other: None }
    }
    pub(crate) fn ids(&self) -> Vec<u32> {
        std::iter::once(self.object.id).chain(self.other.map(|o| o.id)).collect()
    }
}

/// A planned goal: pose, path and bookkeeping. Serialises to JSON for the CLI.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalPlan {
    /// The primitive.
    pub kind: GoalKind,
    /// The instance id(s) of the target.
    pub instance_ids: Vec<u32>,
    /// Goal pose in `map` (face: the robot's position with the new yaw).
    pub goal: Pose2D,
    /// The point the goal was chosen nearest to (centroid, midpoint or offset point), m.
    pub target_xy_m: [f64; 2],
    /// Distance from the goal to `target_xy_m`, m.
    pub goal_to_target_m: f64,
    /// Distance from the goal to the object's footprint, m.
    pub goal_to_footprint_m: f64,
    /// Length of the 8-connected path (√2 per diagonal step), m.
    pub path_length_m: f64,
    /// Path cells `[col, row]` from the start cell to the goal cell.
    pub path_cells: Vec<[u32; 2]>,
    /// Where the path starts: the robot's cell (also when it lies in unknown space and
    /// `allow_unknown_start`), or the nearest free cell when the robot's cell was blocked.
    pub start_cell: [u32; 2],
    /// The goal cell.
    pub goal_cell: [u32; 2],
    /// Non-fatal problems (start moved out of an obstacle, standoff relaxed, ...).
    pub warnings: Vec<String>,
}

impl GoalPlan {
    /// The goal as a `PoseStamped` in `map`, for Nav2's NavigateToPose.
    pub fn goal_pose_stamped(&self, stamp_ns: i64) -> PoseStamped {
        self.goal.to_pose_stamped(stamp_ns, "map")
    }
    /// Path cell centres in the map frame, m.
    pub fn path_xy_m(&self, grid: &Grid) -> Vec<[f64; 2]> {
        self.path_cells.iter().map(|c| grid.cell_center_m(*c)).collect()
    }
}

/// Where the robot can go from one start: the start cell and its connected component of
/// traversable cells. Reusable for several targets from the same pose; cheap to make (the
/// component labels are computed once per planner) and to clone (the labels are shared).
#[derive(Debug, Clone)]
pub struct Reachability {
    start_pose: Pose2D,
    start_cell: [u32; 2],
    /// Cells from the robot's unknown-space cell to `start_cell` (empty when the robot's cell is
    /// traversable or was moved).
    lead_in: Vec<[u32; 2]>,
    /// Component label of the start cell (never 0: the start cell is traversable).
    label: u32,
    /// The planner's component labels, row-major.
    labels: Arc<[u32]>,
    reachable_cells: usize,
    warnings: Vec<String>,
}

impl Reachability {
    /// The robot pose the reachability was computed for.
    pub fn start_pose(&self) -> Pose2D {
        self.start_pose
    }
    /// The traversable cell the searches start from: the robot's cell, the nearest free cell
    /// when that was blocked, or where a start in unknown space joins the free space.
    pub fn start_cell(&self) -> [u32; 2] {
        self.start_cell
    }
    /// Cells a start in unknown space crosses to reach [`Self::start_cell`], from the robot's
    /// cell (empty otherwise).
    pub fn lead_in(&self) -> &[[u32; 2]] {
        &self.lead_in
    }
    /// Cells reachable from the start (including it).
    pub fn reachable_cells(&self) -> usize {
        self.reachable_cells
    }
    /// Warnings from the start search.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }
    /// Whether a row-major grid cell index is reachable (O(1): same component as the start).
    pub fn is_reachable(&self, index: usize) -> bool {
        self.labels.get(index) == Some(&self.label)
    }
}

/// The start of a search: the robot pose, the traversable cell searches begin from, the cells
/// from a robot in unknown space to it, and the warning when that cell had to be moved out of
/// an obstacle.
#[derive(Debug, Clone)]
pub(crate) struct Start {
    pub pose: Pose2D,
    pub cell: [u32; 2],
    pub lead_in: Vec<[u32; 2]>,
    pub warnings: Vec<String>,
}

/// Plans goals on one grid. Construction computes, once, the traversability mask (the grid's
/// distance transform thresholded at the robot radius) and the connected-component labels of
/// the traversable cells; each plan then only searches around the target (nearest reachable
/// cell = nearest cell with the start's label) and runs A* from the start to the goal.
#[derive(Debug, Clone)]
pub struct GoalPlanner {
    grid: Grid,
    params: PlannerParams,
    /// Traversability with a one-cell non-passable border, (w+2) x (h+2): searches need no
    /// bounds checks or divisions.
    padded: Vec<bool>,
    /// Component label per cell (row-major), 0 = not traversable.
    labels: Arc<[u32]>,
    /// Cells per component label (index 0 unused).
    component_sizes: Vec<usize>,
}

/// Geometry of a target object on the grid.
struct Footprint {
    centroid_xy_m: [f64; 2],
    points_xy_m: Vec<[f64; 2]>,
    /// Half-extents of the xy bounding box around the centroid, m.
    half_extent_m: [f64; 2],
}

impl Footprint {
    fn new(grid: &Grid, object: &TargetObject<'_>) -> Result<Self, PlanError> {
        let c = object.centroid_m;
        if !(c[0].is_finite() && c[1].is_finite()) {
            return Err(PlanError::InvalidTarget(format!("{} #{} has a non-finite centroid", object.label, object.id)));
        }
        // One point per grid cell keeps distance queries cheap on dense instance clouds.
        let mut cells: Vec<(i64, i64)> = object
            .points_m
            .iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
            .map(|p| {
                (
                    ((f64::from(p[0]) - grid.origin_xy_m()[0]) / grid.resolution_m()).floor() as i64,
                    ((f64::from(p[1]) - grid.origin_xy_m()[1]) / grid.resolution_m()).floor() as i64,
                )
            })
            .collect();
        cells.sort_unstable();
        cells.dedup();
        let res = grid.resolution_m();
        let o = grid.origin_xy_m();
        let mut points_xy_m: Vec<[f64; 2]> =
            cells.iter().map(|(cx, cy)| [o[0] + (*cx as f64 + 0.5) * res, o[1] + (*cy as f64 + 0.5) * res]).collect();
        if points_xy_m.is_empty() {
            points_xy_m.push([c[0], c[1]]);
        }
        let mut half_extent_m = [0.0f64; 2];
        for p in &points_xy_m {
            half_extent_m[0] = half_extent_m[0].max((p[0] - c[0]).abs() + 0.5 * res);
            half_extent_m[1] = half_extent_m[1].max((p[1] - c[1]).abs() + 0.5 * res);
        }
        Ok(Self { centroid_xy_m: [c[0], c[1]], points_xy_m, half_extent_m })
    }

    fn distance_m(&self, xy: [f64; 2]) -> f64 {
        self.points_xy_m
            .iter()
            .map(|p| (p[0] - xy[0]).powi(2) + (p[1] - xy[1]).powi(2))
            .fold(f64::INFINITY, f64::min)
            .sqrt()
    }

    /// Extent of the box from the centroid along unit direction `d`, m.
    fn extent_along_m(&self, d: [f64; 2]) -> f64 {
        d[0].abs() * self.half_extent_m[0] + d[1].abs() * self.half_extent_m[1]
    }
}

fn unit(v: [f64; 2]) -> Option<[f64; 2]> {
    let n = v[0].hypot(v[1]);
    (n > 1e-9 && n.is_finite()).then(|| [v[0] / n, v[1] / n])
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl GoalPlanner {
    /// A planner over `grid` with `params` (validated). Computes the traversability mask and
    /// the connected components once (linear in the cells; see `docs/goal_planning.md`).
    pub fn new(grid: Grid, params: PlannerParams) -> Result<Self, PlanError> {
        params.validate()?;
        let passable = grid.traversable_mask();
        let (w, h) = (grid.width_cells() as usize, grid.height_cells() as usize);
        let components = Components::label(&passable, w, h);
        if components.count() == 0 {
            warn!("occupancy grid has no traversable cell");
        }
        let mut padded = vec![false; (w + 2) * (h + 2)];
        for r in 0..h {
            padded[(r + 1) * (w + 2) + 1..(r + 1) * (w + 2) + 1 + w].copy_from_slice(&passable[r * w..(r + 1) * w]);
        }
        Ok(Self { grid, params, padded, labels: components.labels.into(), component_sizes: components.sizes })
    }
    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    /// The parameters.
    pub fn params(&self) -> &PlannerParams {
        &self.params
    }
    /// Number of connected regions of traversable cells (8-connected without corner cutting).
    pub fn component_count(&self) -> usize {
        self.component_sizes.len().saturating_sub(1)
    }

    /// Whether grid index `i` is traversable.
    pub(crate) fn passable(&self, i: usize) -> bool {
        self.labels.get(i).is_some_and(|l| *l != 0)
    }
    /// The padded traversability mask and its row width.
    pub(crate) fn padded_mask(&self) -> (&[bool], usize) {
        (&self.padded, self.grid.width_cells() as usize + 2)
    }

    /// Resolves the robot pose to the start cell (`None` = unknown → error), as Nav2 does: a
    /// start in unknown space (not within the robot radius of an obstacle) is allowed when
    /// `allow_unknown_start`: the path crosses unknown cells to the nearest free cell within
    /// `start_search_radius_m`. A start in an occupied or inflated cell (or in unknown space
    /// when not allowed) is moved to the nearest traversable cell within that radius, with a
    /// warning stating the distance.
    pub(crate) fn resolve_start(&self, start: Option<Pose2D>) -> Result<Start, PlanError> {
        let start_pose = start.ok_or(PlanError::RobotPoseUnknown)?;
        if !start_pose.is_finite() {
            return Err(PlanError::RobotPoseUnknown);
        }
        let g = &self.grid;
        let robot_cell = g
            .cell_of(start_pose.x_m, start_pose.y_m)
            .ok_or(PlanError::StartOutsideMap { x_m: start_pose.x_m, y_m: start_pose.y_m })?;
        let ri = g.index(robot_cell);
        if self.passable(ri) {
            return Ok(Start { pose: start_pose, cell: robot_cell, lead_in: Vec::new(), warnings: Vec::new() });
        }
        let r = self.params.start_search_radius_m;
        let state = g.state(robot_cell);
        let clear_of_obstacles = f64::from(g.clearance_m(robot_cell)) > g.robot_radius_m() + 1e-6;
        if self.params.allow_unknown_start && state == CellState::Unknown && clear_of_obstacles {
            if let Some(mut cells) = self.through_unknown(robot_cell, [start_pose.x_m, start_pose.y_m], r) {
                let entry = cells.pop().unwrap_or(robot_cell);
                debug!(?robot_cell, ?entry, steps = cells.len(), "start in unknown space; joining the free space");
                return Ok(Start { pose: start_pose, cell: entry, lead_in: cells, warnings: Vec::new() });
            }
        }
        let found = self.nearest_cell([start_pose.x_m, start_pose.y_m], Some(r), |i| self.passable(i));
        let (i, d) = found.ok_or(PlanError::StartBlocked { x_m: start_pose.x_m, y_m: start_pose.y_m, radius_m: r })?;
        let what = match state {
            CellState::Occupied => "an occupied cell",
            CellState::Free => "an inflated cell (within the robot radius of an obstacle)",
            CellState::Unknown if clear_of_obstacles => {
                "an unknown cell (allow_unknown_start is false or no free cell joins it)"
            }
            CellState::Unknown => "an unknown cell within the robot radius of an obstacle",
        };
        let msg = format!(
            "robot at ({:.2}, {:.2}) is in {what}; starting from the nearest free cell {d:.2} m away",
            start_pose.x_m, start_pose.y_m
        );
        warn!("{msg}");
        Ok(Start { pose: start_pose, cell: g.cell_of_index(i), lead_in: Vec::new(), warnings: vec![msg] })
    }

    /// Shortest 8-connected path (no corner cutting) from `from` through unknown cells clear of
    /// obstacles by the robot radius to the nearest traversable cell, staying within `radius_m`
    /// of `xy`; the cells from `from` to that cell (inclusive), or `None`.
    fn through_unknown(&self, from: [u32; 2], xy: [f64; 2], radius_m: f64) -> Option<Vec<[u32; 2]>> {
        use std::cmp::Reverse;
        use std::collections::{BinaryHeap, HashMap};
        let g = &self.grid;
        let (w, h) = (i64::from(g.width_cells()), i64::from(g.height_cells()));
        let rr = g.robot_radius_m() + 1e-6;
        let enterable = |c: i64, r: i64| {
            if c < 0 || r < 0 || c >= w || r >= h {
                return false;
            }
            let cell = [c as u32, r as u32];
            let centre = g.cell_center_m(cell);
            let near = dist(centre, xy) <= radius_m + 0.5 * g.resolution_m();
            let unknown_clear = g.state(cell) == CellState::Unknown && f64::from(g.clearance_m(cell)) > rr;
            near && (self.passable(g.index(cell)) || unknown_clear)
        };
        let start = (i64::from(from[0]), i64::from(from[1]));
        let mut cost: HashMap<(i64, i64), u32> = HashMap::from([(start, 0)]);
        let mut parent: HashMap<(i64, i64), (i64, i64)> = HashMap::new();
        let mut heap = BinaryHeap::from([Reverse((0u32, start))]);
        while let Some(Reverse((c, at))) = heap.pop() {
            if cost.get(&at).is_some_and(|&best| c > best) {
                continue;
            }
            if at != start && self.passable(g.index([at.0 as u32, at.1 as u32])) {
                let mut cells = vec![[at.0 as u32, at.1 as u32]];
                let mut cur = at;
                while let Some(&p) = parent.get(&cur) {
                    cells.push([p.0 as u32, p.1 as u32]);
                    cur = p;
                }
                cells.reverse();
                return Some(cells);
            }
            for (dc, dr) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let next = (at.0 + dc, at.1 + dr);
                if !enterable(next.0, next.1) {
                    continue;
                }
                let diagonal = dc != 0 && dr != 0;
                if diagonal && !(enterable(at.0 + dc, at.1) && enterable(at.0, at.1 + dr)) {
                    continue;
                }
                let nc = c + if diagonal { crate::search::COST_DIAGONAL } else { crate::search::COST_STRAIGHT };
                if cost.get(&next).is_none_or(|&best| nc < best) {
                    cost.insert(next, nc);
                    parent.insert(next, at);
                    heap.push(Reverse((nc, next)));
                }
            }
        }
        None
    }

    /// Where the robot can go from `start` (`None` = unknown → error). A blocked start cell
    /// (occupied, inflated or unknown) is replaced by the nearest traversable cell within
    /// `start_search_radius_m`, with a warning. O(1) after the start search: reachability is
    /// membership in the start cell's connected component.
    pub fn flood(&self, start: Option<Pose2D>) -> Result<Reachability, PlanError> {
        let s = self.resolve_start(start)?;
        let i = self.grid.index(s.cell);
        let label = self.labels.get(i).copied().unwrap_or(0);
        let reachable_cells = self.component_sizes.get(label as usize).copied().unwrap_or(0);
        Ok(Reachability {
            start_pose: s.pose,
            start_cell: s.cell,
            lead_in: s.lead_in,
            label,
            labels: Arc::clone(&self.labels),
            reachable_cells,
            warnings: s.warnings,
        })
    }

    /// Padded index of a grid index.
    pub(crate) fn pad(&self, i: usize) -> usize {
        let w = self.grid.width_cells() as usize;
        (i / w + 1) * (w + 2) + i % w + 1
    }
    /// Grid cell of a padded index (inside the border).
    pub(crate) fn unpad_cell(&self, p: usize) -> [u32; 2] {
        let pw = self.grid.width_cells() as usize + 2;
        [(p % pw - 1) as u32, (p / pw - 1) as u32]
    }

    /// Nearest cell (by centre distance to `xy`) that satisfies `accept`, searching square rings
    /// outwards from the cell of `xy` (or all cells when `xy` is outside the grid), at most
    /// `max_radius_m` away. Ties go to the lower index.
    fn nearest_cell(
        &self,
        xy: [f64; 2],
        max_radius_m: Option<f64>,
        accept: impl Fn(usize) -> bool,
    ) -> Option<(usize, f64)> {
        let g = &self.grid;
        let res = g.resolution_m();
        let (w, h) = (i64::from(g.width_cells()), i64::from(g.height_cells()));
        let mut best: Option<(usize, f64)> = None;
        let consider = |i: usize, best: &mut Option<(usize, f64)>| {
            if !accept(i) {
                return;
            }
            let d = dist(g.cell_center_m(g.cell_of_index(i)), xy);
            if max_radius_m.is_some_and(|r| d > r) {
                return;
            }
            if best.is_none_or(|(_, bd)| d < bd) {
                *best = Some((i, d));
            }
        };
        let Some(center) = g.cell_of(xy[0], xy[1]) else {
            for i in 0..self.labels.len() {
                consider(i, &mut best);
            }
            return best;
        };
        let (cc, cr) = (i64::from(center[0]), i64::from(center[1]));
        let k_max = w.max(h);
        let k_limit = max_radius_m.map(|r| (r / res).ceil() as i64 + 1).unwrap_or(k_max).min(k_max);
        for k in 0..=k_limit {
            if let Some((_, bd)) = best {
                if (k as f64 - 0.5) * res > bd {
                    break;
                }
            }
            let (r0, r1) = ((cr - k).max(0), (cr + k).min(h - 1));
            for r in r0..=r1 {
                let full_row = (r - cr).abs() == k;
                if full_row {
                    for c in (cc - k).max(0)..=(cc + k).min(w - 1) {
                        consider((r * w + c) as usize, &mut best);
                    }
                } else {
                    for c in [cc - k, cc + k] {
                        if c >= 0 && c < w && (k > 0 || c == cc) {
                            consider((r * w + c) as usize, &mut best);
                        }
                    }
                }
            }
        }
        best
    }

    /// Plans `target` from `start` (see [`GoalPlanner::plan_from`]); face needs no search.
    pub fn plan(&self, start: Option<Pose2D>, target: &Target<'_>) -> Result<GoalPlan, PlanError> {
        if target.kind == GoalKind::Face {
            return self.face(start.ok_or(PlanError::RobotPoseUnknown)?, target);
        }
        let reach = self.flood(start)?;
        self.plan_from(&reach, target)
    }

    pub(crate) fn face(&self, start: Pose2D, target: &Target<'_>) -> Result<GoalPlan, PlanError> {
        if !start.is_finite() {
            return Err(PlanError::RobotPoseUnknown);
        }
        let fp = Footprint::new(&self.grid, &target.object)?;
        let here = [start.x_m, start.y_m];
        let yaw_rad = unit([fp.centroid_xy_m[0] - here[0], fp.centroid_xy_m[1] - here[1]])
            .map_or(start.yaw_rad, |d| d[1].atan2(d[0]));
        let cell = self.grid.cell_of(here[0], here[1]).unwrap_or([0, 0]);
        Ok(GoalPlan {
            kind: GoalKind::Face,
            instance_ids: target.ids(),
            goal: Pose2D::new(here[0], here[1], yaw_rad),
            target_xy_m: fp.centroid_xy_m,
            goal_to_target_m: dist(here, fp.centroid_xy_m),
            goal_to_footprint_m: fp.distance_m(here),
            path_length_m: 0.0,
            path_cells: vec![cell],
            start_cell: cell,
            goal_cell: cell,
            warnings: Vec::new(),
        })
    }

    /// Plans `target` from an existing reachability: computes the target point for the
    /// primitive, takes the reachable cell nearest to it (respecting the standoff; rings around
    /// the target, O(1) reachability test per cell), checks it is within `max_goal_distance_m`
    /// of the target region, and finds the path with A* (octile heuristic) from the start cell.
    pub fn plan_from(&self, reach: &Reachability, target: &Target<'_>) -> Result<GoalPlan, PlanError> {
        if target.kind == GoalKind::Face {
            return self.face(reach.start_pose, target);
        }
        let start = Start {
            pose: reach.start_pose,
            cell: reach.start_cell,
            lead_in: reach.lead_in.clone(),
            warnings: reach.warnings.clone(),
        };
        let label = reach.label;
        let labels = &self.labels;
        self.plan_on(
            &start,
            reach.reachable_cells,
            |i| labels[i] == label,
            |goal_i| self.astar_path(reach.start_cell, goal_i),
            target,
        )
    }

    /// Shortest path (grid cells, start first) from `start_cell` to grid index `goal`: A* with
    /// the octile heuristic and jump-point pruning.
    fn astar_path(&self, start_cell: [u32; 2], goal: usize) -> Result<Vec<[u32; 2]>, PlanError> {
        let (pp, pw) = self.padded_mask();
        let s = self.pad(self.grid.index(start_cell));
        let path = astar(pp, pw, s, self.pad(goal)).ok_or_else(|| {
            // Not expected: the goal was chosen in the start's component.
            PlanError::Unreachable(format!(
                "no path from cell {start_cell:?} to cell {:?}",
                self.grid.cell_of_index(goal)
            ))
        })?;
        debug!(cost = path.cost, expanded = path.expanded, steps = path.cells.len(), "A* path");
        Ok(path.cells.iter().map(|p| self.unpad_cell(*p)).collect())
    }

    /// Goal selection shared by the fast planner and the reference: `reachable(i)` says whether
    /// grid index `i` can be reached from `start`, `path(goal)` returns the cell path to it.
    pub(crate) fn plan_on(
        &self,
        start: &Start,
        reachable_cells: usize,
        reachable: impl Fn(usize) -> bool,
        path: impl FnOnce(usize) -> Result<Vec<[u32; 2]>, PlanError>,
        target: &Target<'_>,
    ) -> Result<GoalPlan, PlanError> {
        let g = &self.grid;
        let p = &self.params;
        let fp = Footprint::new(g, &target.object)?;
        let start_xy = [start.pose.x_m, start.pose.y_m];
        let mut warnings = start.warnings.clone();
        // Viewer-centric direction robot → object (REP 103: left is +90° counter-clockwise).
        let view = unit([fp.centroid_xy_m[0] - start_xy[0], fp.centroid_xy_m[1] - start_xy[1]]).unwrap_or([1.0, 0.0]);
        let offset_point = |dir: [f64; 2]| {
            let s = fp.extent_along_m(dir) + p.side_offset_m;
            [fp.centroid_xy_m[0] + dir[0] * s, fp.centroid_xy_m[1] + dir[1] * s]
        };
        let other = match (target.kind, target.other) {
            (GoalKind::GoBetween, Some(o)) => Some(Footprint::new(g, &o)?),
            (GoalKind::GoBetween, None) => {
                return Err(PlanError::InvalidTarget("go_between needs two objects".into()));
            }
            _ => None,
        };
        let (target_xy, standoff_m, footprint_goal) = match target.kind {
            GoalKind::GoTo => (fp.centroid_xy_m, p.standoff_m, true),
            GoalKind::GoNear => (fp.centroid_xy_m, p.near_standoff_m, true),
            GoalKind::GoBetween => {
                let o = other.as_ref().map_or(fp.centroid_xy_m, |o| o.centroid_xy_m);
                ([(fp.centroid_xy_m[0] + o[0]) / 2.0, (fp.centroid_xy_m[1] + o[1]) / 2.0], 0.0, false)
            }
            GoalKind::GoLeftOf => (offset_point([-view[1], view[0]]), 0.0, false),
            GoalKind::GoRightOf => (offset_point([view[1], -view[0]]), 0.0, false),
            GoalKind::GoInFrontOf => (offset_point([-view[0], -view[1]]), 0.0, false),
            GoalKind::GoBehind => (offset_point(view), 0.0, false),
            GoalKind::Face => return self.face(start.pose, target),
        };
        let pick = |standoff: f64| {
            self.nearest_cell(target_xy, None, |i| {
                reachable(i) && (standoff <= 0.0 || fp.distance_m(g.cell_center_m(g.cell_of_index(i))) >= standoff)
            })
        };
        let mut found = pick(standoff_m);
        if found.is_none() && standoff_m > 0.0 {
            found = pick(0.0);
            if found.is_some() {
                let msg = format!(
                    "no reachable cell {standoff_m:.2} m from {} #{}; standoff relaxed",
                    target.object.label, target.object.id
                );
                warn!("{msg}");
                warnings.push(msg);
            }
        }
        let describe = || match &target.other {
            Some(o) => {
                format!("{} {} #{} and {} #{}", target.kind, target.object.label, target.object.id, o.label, o.id)
            }
            None => format!("{} {} #{}", target.kind, target.object.label, target.object.id),
        };
        let (goal_i, goal_to_target_m) = found.ok_or_else(|| {
            PlanError::Unreachable(format!(
                "{}: no free cell reachable from the robot ({reachable_cells} reachable cells)",
                describe()
            ))
        })?;
        let goal_cell = g.cell_of_index(goal_i);
        let goal_xy = g.cell_center_m(goal_cell);
        let goal_to_footprint_m = fp.distance_m(goal_xy);
        let (gap_m, allowed_m) = if footprint_goal {
            (goal_to_footprint_m, standoff_m.max(0.0) + p.max_goal_distance_m)
        } else {
            (goal_to_target_m, p.max_goal_distance_m)
        };
        if gap_m > allowed_m {
            return Err(PlanError::Unreachable(format!(
                "{}: the nearest reachable free cell is {gap_m:.2} m from the target (limit {allowed_m:.2} m)",
                describe()
            )));
        }
        let travel = unit([goal_xy[0] - start_xy[0], goal_xy[1] - start_xy[1]]);
        let yaw_rad = match (target.kind, other.as_ref()) {
            (GoalKind::GoBetween, Some(o)) => {
                let ab = [o.centroid_xy_m[0] - fp.centroid_xy_m[0], o.centroid_xy_m[1] - fp.centroid_xy_m[1]];
                match unit([-ab[1], ab[0]]) {
                    Some(n) => {
                        let t = travel.unwrap_or(n);
                        let s = if n[0] * t[0] + n[1] * t[1] >= 0.0 { 1.0 } else { -1.0 };
                        (s * n[1]).atan2(s * n[0])
                    }
                    None => travel.map_or(start.pose.yaw_rad, |t| t[1].atan2(t[0])),
                }
            }
            _ => unit([fp.centroid_xy_m[0] - goal_xy[0], fp.centroid_xy_m[1] - goal_xy[1]])
                .or(travel)
                .map_or(start.pose.yaw_rad, |d| d[1].atan2(d[0])),
        };
        let mut path_cells = start.lead_in.clone();
        path_cells.extend(path(goal_i)?);
        let path_length_m = path_length_m(&path_cells, g.resolution_m());
        Ok(GoalPlan {
            kind: target.kind,
            instance_ids: target.ids(),
            goal: Pose2D::new(goal_xy[0], goal_xy[1], yaw_rad),
            target_xy_m: target_xy,
            goal_to_target_m,
            goal_to_footprint_m,
            path_length_m,
            path_cells,
            start_cell: start.lead_in.first().copied().unwrap_or(start.cell),
            goal_cell,
            warnings,
        })
    }
}

/// Length of an 8-connected cell path: `resolution_m` per straight step, √2× per diagonal, m.
pub fn path_length_m(cells: &[[u32; 2]], resolution_m: f64) -> f64 {
    cells
        .windows(2)
        .map(|s| {
            let diag = s[0][0] != s[1][0] && s[0][1] != s[1][1];
            if diag {
                std::f64::consts::SQRT_2 * resolution_m
            } else {
                resolution_m
            }
        })
        .sum()
}

impl<'a> TargetObject<'a> {
    /// The target view of a map instance (its centroid and points).
    pub fn from_instance(instance: &'a o3dsim_msgs::map::MapInstance) -> Self {
        let c = instance.centroid_m;
        Self {
            id: instance.id,
            label: &instance.label,
            centroid_m: [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])],
            points_m: &instance.points_m,
        }
    }
}
