//! Ground-truth reachability: the floor plan rasterised from the obstacle footprints, inflated by
//! the robot radius, flood-filled from the start.
//!
//! The evaluation uses it to judge a goal "reachable" independently of the pipeline under test.

use std::collections::VecDeque;

use crate::truth::SceneTruth;

/// A boolean free-space grid with the cells reachable from the start.
#[derive(Debug, Clone)]
pub struct FloorPlan {
    origin_xy_m: [f64; 2],
    cell_m: f64,
    cols: usize,
    rows: usize,
    reachable: Vec<bool>,
}

impl FloorPlan {
    /// Rasterises `truth` at `cell_m` with obstacles grown by a disk of `robot_radius_m`; cells connected to
    /// the start cell (4-neighbours) are reachable. A start inside an obstacle reaches nothing.
    pub fn new(truth: &SceneTruth, cell_m: f64, robot_radius_m: f64) -> Self {
        let cell_m = cell_m.max(0.01);
        let margin = 1.0;
        let [[x0, y0], [x1, y1]] = truth.room_xy_m;
        let origin = [x0 - margin, y0 - margin];
        let cols = (((x1 - x0) + 2.0 * margin) / cell_m).ceil().clamp(1.0, 4000.0) as usize;
        let rows = (((y1 - y0) + 2.0 * margin) / cell_m).ceil().clamp(1.0, 4000.0) as usize;
        let mut blocked = vec![false; cols * rows];
        for [lo, hi] in &truth.obstacles_xy_m {
            let c0 = ((lo[0] - robot_radius_m - origin[0]) / cell_m).floor().max(0.0) as usize;
            let r0 = ((lo[1] - robot_radius_m - origin[1]) / cell_m).floor().max(0.0) as usize;
            let c1 = (((hi[0] + robot_radius_m - origin[0]) / cell_m).ceil().max(0.0) as usize).min(cols);
            let r1 = (((hi[1] + robot_radius_m - origin[1]) / cell_m).ceil().max(0.0) as usize).min(rows);
            // A round robot of this radius: a cell is blocked when any of it lies within the
            // radius of the box (the box grown by a disk, not by a square: corners are round).
            for r in r0..r1 {
                for c in c0..c1 {
                    let (cx0, cy0) = (origin[0] + c as f64 * cell_m, origin[1] + r as f64 * cell_m);
                    let dx = (lo[0] - (cx0 + cell_m)).max(cx0 - hi[0]).max(0.0);
                    let dy = (lo[1] - (cy0 + cell_m)).max(cy0 - hi[1]).max(0.0);
                    if dx.hypot(dy) <= robot_radius_m {
                        blocked[r * cols + c] = true;
                    }
                }
            }
        }
        let mut plan = Self { origin_xy_m: origin, cell_m, cols, rows, reachable: vec![false; cols * rows] };
        let start = [truth.start.position[0], truth.start.position[1]];
        if let Some(s) = plan.index(start) {
            if !blocked[s] {
                let mut queue = VecDeque::from([s]);
                plan.reachable[s] = true;
                while let Some(i) = queue.pop_front() {
                    let (r, c) = (i / cols, i % cols);
                    let mut push = |j: usize| {
                        if !blocked[j] && !plan.reachable[j] {
                            plan.reachable[j] = true;
                            queue.push_back(j);
                        }
                    };
                    if c > 0 {
                        push(i - 1);
                    }
                    if c + 1 < cols {
                        push(i + 1);
                    }
                    if r > 0 {
                        push(i - cols);
                    }
                    if r + 1 < rows {
                        push(i + cols);
                    }
                }
            }
        }
        plan
    }

    fn index(&self, xy: [f64; 2]) -> Option<usize> {
        let c = (xy[0] - self.origin_xy_m[0]) / self.cell_m;
        let r = (xy[1] - self.origin_xy_m[1]) / self.cell_m;
        if !(c >= 0.0 && r >= 0.0) || c >= self.cols as f64 || r >= self.rows as f64 {
            return None;
        }
        Some(r as usize * self.cols + c as usize)
    }

    /// Whether a robot at the start can drive to `xy` without touching an obstacle.
    pub fn is_reachable(&self, xy: [f64; 2]) -> bool {
        xy.iter().all(|v| v.is_finite()) && self.index(xy).is_some_and(|i| self.reachable[i])
    }

    /// Share of the room's cells that are reachable (a sanity figure for tests).
    pub fn reachable_fraction(&self) -> f64 {
        self.reachable.iter().filter(|r| **r).count() as f64 / self.reachable.len().max(1) as f64
    }
}
