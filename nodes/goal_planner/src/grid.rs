//! 2D occupancy grid built from the 3D scene cloud, with an exact Euclidean distance transform
//! (Felzenszwalb–Huttenlocher) that gives every cell its clearance to the nearest obstacle, so
//! robot-radius inflation is a threshold and the radius can change without rebuilding.

use o3dsim_msgs::map::{FreeSpaceGrid, MapInstance, TrajectoryPose};
use o3dsim_msgs::{Header, MapMetaData, OccupancyGrid, Point, Pose, Quaternion};
use serde::{Deserialize, Serialize};
use tracing::{debug, warn};

use crate::{GridParams, PlanError};

/// Clearances within this of the robot radius count as inside it (f32 storage rounding), m.
const RADIUS_EPS_M: f64 = 1e-6;

/// Occupancy of one cell, from the scene points that fall into it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CellState {
    /// No floor and no obstacle point.
    Unknown,
    /// Floor points and (fewer than `min_obstacle_points`) obstacle points.
    Free,
    /// At least `min_obstacle_points` points in the obstacle height band.
    Occupied,
}

/// Which cells count as occupied when converting to a ROS grid or an image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum OccupancyLayer {
    /// Occupied cells only (what Nav2's map_server expects; Nav2 inflates by itself).
    Raw,
    /// Occupied cells plus free cells within the robot radius of one (what this planner uses).
    Inflated,
}

/// Counts gathered while building a grid, for logs and reports.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GridStats {
    /// Points in the input cloud.
    pub points_total: usize,
    /// Points skipped because a coordinate was NaN or infinite.
    pub points_non_finite: usize,
    /// Finite points skipped because they lie beyond `max_extent_m / 2` of the cloud's median.
    pub points_outlier: usize,
    /// Points classified as floor.
    pub points_floor: usize,
    /// Points in the obstacle height band.
    pub points_obstacle: usize,
    /// Points neither floor nor obstacle (low clutter, ceiling, below the floor).
    pub points_ignored: usize,
    /// Unknown cells turned free by hole filling.
    pub cells_hole_filled: usize,
    /// Cells without floor points made free by the map's depth rays (observed free space).
    pub cells_ray_free: usize,
    /// Cells without floor points or rays made free by the sensor trajectory (where it travelled).
    pub cells_trajectory_free: usize,
    /// Trajectory poses used (inside the grid's extent).
    pub trajectory_poses: usize,
    /// Cells made occupied by instance footprints (gravity-aligned boxes in the obstacle band).
    pub cells_footprint_occupied: usize,
    /// Free cells.
    pub cells_free: usize,
    /// Occupied cells.
    pub cells_occupied: usize,
    /// Unknown cells.
    pub cells_unknown: usize,
    /// Free cells that the robot radius makes non-traversable.
    pub cells_inflated: usize,
}

/// A 2D occupancy grid in the `map` frame (REP 103: x forward/east, y left/north, z up).
/// Cell `[col, row]` covers `origin + [col, row] * resolution` .. `+ resolution`; storage is
/// row-major from the origin (row along +y), as in `nav_msgs/OccupancyGrid`.
#[derive(Debug, Clone)]
pub struct Grid {
    width_cells: u32,
    height_cells: u32,
    resolution_m: f64,
    origin_xy_m: [f64; 2],
    floor_z_m: f64,
    robot_radius_m: f64,
    cells: Vec<CellState>,
    clearance_m: Vec<f32>,
    stats: GridStats,
}

/// Median x and y of the points (None when there are none): the centre the grid's extent is
/// bounded around.
fn median_xy<'a>(points_m: impl Iterator<Item = &'a [f32; 3]>) -> Option<[f64; 2]> {
    let (mut xs, mut ys): (Vec<f32>, Vec<f32>) = points_m.map(|p| (p[0], p[1])).unzip();
    if xs.is_empty() {
        return None;
    }
    let mid = xs.len() / 2;
    let (_, x, _) = xs.select_nth_unstable_by(mid, f32::total_cmp);
    let (_, y, _) = ys.select_nth_unstable_by(mid, f32::total_cmp);
    Some([f64::from(*x), f64::from(*y)])
}

/// What the map builder observed besides the points: the free space its depth rays crossed and
/// the path the sensor travelled.
#[derive(Debug, Clone, Copy, Default)]
pub struct Observations<'a> {
    /// Ray-carved free space of the map, if recorded.
    pub free_space: Option<&'a FreeSpaceGrid>,
    /// Sensor trajectory of the map (camera poses), possibly empty.
    pub trajectory: &'a [TrajectoryPose],
    /// The map's object instances: their gravity-aligned box footprints are obstacles (the
    /// observed free space reaches objects' far sides, whose faces are sampled sparsely).
    pub instances: &'a [MapInstance],
}

impl Observations<'_> {
    fn is_empty(&self) -> bool {
        self.free_space.is_none() && self.trajectory.is_empty()
    }
}

impl Grid {
    /// Builds the grid from the scene cloud (map frame, z up): floor-band points make cells free,
    /// obstacle-band points make them occupied, NaN points are skipped and counted.
    pub fn from_points(points_m: &[[f32; 3]], params: &GridParams) -> Result<Self, PlanError> {
        Self::from_observations(points_m, Observations::default(), params)
    }

    /// [`Grid::from_points`] plus what the map builder observed: the grid also covers the
    /// trajectory and the ray-carved free space; a cell is occupied where points lie in the
    /// obstacle band or inside an instance's box footprint reaching into it, free where floor
    /// points lie, where rays crossed it in the robot's height band in at least
    /// `min_free_ray_frames` frames, or within `trajectory_free_radius_m` of a trajectory pose,
    /// unknown otherwise. Without free space and trajectory this is [`Grid::from_points`].
    pub fn from_observations(
        points_m: &[[f32; 3]],
        observed: Observations<'_>,
        params: &GridParams,
    ) -> Result<Self, PlanError> {
        params.validate()?;
        if points_m.is_empty() {
            return Err(PlanError::EmptyMap("the scene cloud has no points".into()));
        }
        let finite = |p: &[f32; 3]| p.iter().all(|v| v.is_finite());
        let mut stats = GridStats { points_total: points_m.len(), ..GridStats::default() };
        stats.points_non_finite = points_m.iter().filter(|p| !finite(p)).count();
        // The grid spans at most max_extent_m around the median of the cloud, so one outlier
        // (a bad pose at x = 1e30) cannot stretch it; every cast below is of a bounded value.
        let centre_xy = median_xy(points_m.iter().filter(|p| finite(p)));
        let half_m = params.max_extent_m / 2.0;
        let inside = |p: &[f32; 3]| {
            finite(p) && centre_xy.is_some_and(|c| (0..2).all(|k| (f64::from(p[k]) - c[k]).abs() <= half_m))
        };
        let mut min_xy = [f64::INFINITY; 2];
        let mut max_xy = [f64::NEG_INFINITY; 2];
        let inside_xy = |xy: [f64; 2]| {
            let near = |c: [f64; 2]| (0..2).all(|k| (xy[k] - c[k]).abs() <= half_m);
            xy.iter().all(|v| v.is_finite()) && centre_xy.is_some_and(near)
        };
        // The trajectory and the observed free space widen the extent (within the same window).
        let ray_free_ok = |n: u16| params.min_free_ray_frames > 0 && u32::from(n) >= params.min_free_ray_frames;
        let trajectory_xy: Vec<[f64; 2]> =
            observed.trajectory.iter().map(TrajectoryPose::xy_m).filter(|xy| inside_xy(*xy)).collect();
        stats.trajectory_poses = trajectory_xy.len();
        let mut grow = |xy: [f64; 2], r: f64| {
            for k in 0..2 {
                min_xy[k] = min_xy[k].min(xy[k] - r);
                max_xy[k] = max_xy[k].max(xy[k] + r);
            }
        };
        if params.trajectory_free_radius_m > 0.0 {
            trajectory_xy.iter().for_each(|xy| grow(*xy, params.trajectory_free_radius_m));
        }
        if let Some(f) = observed.free_space {
            for (i, n) in f.free_frames.iter().enumerate() {
                let w = f.width_cells.max(1) as usize;
                let xy = f.cell_center_m([(i % w) as u32, (i / w) as u32]);
                if ray_free_ok(*n) && inside_xy(xy) {
                    grow(xy, 0.0);
                }
            }
        }
        let mut zs: Vec<f32> = Vec::with_capacity(if params.estimate_floor { points_m.len() } else { 0 });
        for p in points_m {
            if !finite(p) {
                continue;
            }
            if !inside(p) {
                stats.points_outlier += 1;
                continue;
            }
            for k in 0..2 {
                min_xy[k] = min_xy[k].min(f64::from(p[k]));
                max_xy[k] = max_xy[k].max(f64::from(p[k]));
            }
            if params.estimate_floor {
                zs.push(p[2]);
            }
        }
        let finite_count = stats.points_total - stats.points_non_finite;
        if finite_count == 0 {
            return Err(PlanError::AllPointsNonFinite { count: stats.points_total });
        }
        if stats.points_non_finite > 0 {
            warn!(skipped = stats.points_non_finite, total = stats.points_total, "skipping non-finite map points");
        }
        if stats.points_outlier == finite_count {
            return Err(PlanError::EmptyMap(format!(
                "all {finite_count} finite points lie beyond max_extent_m / 2 ({} m) of the cloud's median",
                params.max_extent_m / 2.0
            )));
        }
        if stats.points_outlier > 0 {
            warn!(
                skipped = stats.points_outlier,
                total = stats.points_total,
                max_extent_m = params.max_extent_m,
                "skipping map points far outside the room (beyond max_extent_m / 2 of the median)"
            );
        }
        let floor_z_m = if params.estimate_floor {
            let idx = ((params.floor_percentile / 100.0) * (zs.len() - 1) as f64).round() as usize;
            let idx = idx.min(zs.len() - 1);
            let (_, z, _) = zs.select_nth_unstable_by(idx, |a, b| a.total_cmp(b));
            f64::from(*z)
        } else {
            params.floor_z_m
        };
        drop(zs);

        let res = params.resolution_m;
        // Snapped to whole cells (grids of one map line up across reloads), rounded to 1 µm so
        // the YAML origin reads -0.6 rather than -0.6000000000000001.
        let snap = |v: f64| ((v / res).floor() * res * 1e6).round() / 1e6;
        let origin_xy_m = [snap(min_xy[0] - params.padding_m), snap(min_xy[1] - params.padding_m)];
        // Bounded by (max_extent_m + 2 padding_m) / res + 2, finite: the casts cannot saturate.
        let cells_along = |k: usize| ((max_xy[k] + params.padding_m - origin_xy_m[k]) / res).floor().max(0.0) + 1.0;
        let (w_f, h_f) = (cells_along(0), cells_along(1));
        if !(w_f.is_finite() && h_f.is_finite()) || w_f > f64::from(u32::MAX) || h_f > f64::from(u32::MAX) {
            return Err(PlanError::GridTooLarge {
                width_cells: u64::MAX,
                height_cells: u64::MAX,
                max_cells: params.max_cells,
            });
        }
        let (w, h) = (w_f as u64, h_f as u64);
        if w.saturating_mul(h) > params.max_cells {
            return Err(PlanError::GridTooLarge { width_cells: w, height_cells: h, max_cells: params.max_cells });
        }
        let (wu, hu) = (w as usize, h as usize);
        let mut floor_count = vec![0u16; wu * hu];
        let mut obstacle_count = vec![0u16; wu * hu];
        let (band_lo, band_hi) = (floor_z_m + params.obstacle_min_height_m, floor_z_m + params.obstacle_max_height_m);
        for p in points_m.iter().filter(|p| inside(p)) {
            let col = (((f64::from(p[0]) - origin_xy_m[0]) / res).floor().max(0.0) as usize).min(wu - 1);
            let row = (((f64::from(p[1]) - origin_xy_m[1]) / res).floor().max(0.0) as usize).min(hu - 1);
            let i = row * wu + col;
            let z = f64::from(p[2]);
            if (z - floor_z_m).abs() <= params.floor_tolerance_m {
                floor_count[i] = floor_count[i].saturating_add(1);
                stats.points_floor += 1;
            } else if z >= band_lo && z <= band_hi {
                obstacle_count[i] = obstacle_count[i].saturating_add(1);
                stats.points_obstacle += 1;
            } else {
                stats.points_ignored += 1;
            }
        }
        let min_obs = params.min_obstacle_points.max(1).min(u32::from(u16::MAX)) as u16;
        let mut cells: Vec<CellState> = floor_count
            .iter()
            .zip(&obstacle_count)
            .map(|(&f, &o)| {
                if o >= min_obs {
                    CellState::Occupied
                } else if f > 0 {
                    CellState::Free
                } else {
                    CellState::Unknown
                }
            })
            .collect();
        drop((floor_count, obstacle_count));
        if !observed.is_empty() {
            let cell_center = |i: usize| {
                let (col, row) = (i % wu, i / wu);
                [origin_xy_m[0] + (col as f64 + 0.5) * res, origin_xy_m[1] + (row as f64 + 0.5) * res]
            };
            // Objects are obstacles over their whole box footprint where the box reaches into
            // the obstacle band (a sparsely sampled far side or top leaves no holes).
            if params.occupy_instance_footprints {
                for inst in observed.instances {
                    let o = &inst.obb;
                    let z0 = f64::from(o.center_m[2] - o.half_extents_m[2]);
                    let z1 = f64::from(o.center_m[2] + o.half_extents_m[2]);
                    let finite =
                        o.center_m.iter().chain(&o.half_extents_m).all(|v| v.is_finite()) && o.yaw_rad.is_finite();
                    if !finite || z1 < band_lo || z0 > band_hi {
                        continue;
                    }
                    let (sy, cy) = f64::from(o.yaw_rad).sin_cos();
                    let (hx, hy) = (f64::from(o.half_extents_m[0]), f64::from(o.half_extents_m[1]));
                    let reach = hx.hypot(hy);
                    let (ox, oy) = (f64::from(o.center_m[0]), f64::from(o.center_m[1]));
                    let cell = |v: f64, k: usize| ((v - origin_xy_m[k]) / res).floor();
                    let (c0, c1) = (cell(ox - reach, 0).max(0.0), cell(ox + reach, 0).min(wu as f64 - 1.0));
                    let (r0, r1) = (cell(oy - reach, 1).max(0.0), cell(oy + reach, 1).min(hu as f64 - 1.0));
                    if c0 > c1 || r0 > r1 {
                        continue;
                    }
                    for row in r0 as usize..=r1 as usize {
                        for col in c0 as usize..=c1 as usize {
                            let i = row * wu + col;
                            let [x, y] = cell_center(i);
                            let (dx, dy) = (x - ox, y - oy);
                            let inside = (cy * dx + sy * dy).abs() <= hx && (-sy * dx + cy * dy).abs() <= hy;
                            if inside && cells[i] != CellState::Occupied {
                                cells[i] = CellState::Occupied;
                                stats.cells_footprint_occupied += 1;
                            }
                        }
                    }
                }
            }
            // Rays crossed the cell at robot height: free (points in the band still win).
            if let Some(f) = observed.free_space {
                for (i, c) in cells.iter_mut().enumerate() {
                    let xy = cell_center(i);
                    let crossed = f.cell_of(xy[0], xy[1]).is_some_and(|fc| {
                        let j = fc[1] as usize * f.width_cells as usize + fc[0] as usize;
                        f.free_frames.get(j).is_some_and(|n| ray_free_ok(*n))
                    });
                    if crossed && *c == CellState::Unknown {
                        *c = CellState::Free;
                        stats.cells_ray_free += 1;
                    }
                }
            }
            // The sensor travelled here: a disc of free cells around each pose.
            let r = params.trajectory_free_radius_m;
            if r > 0.0 {
                let reach = (r / res).ceil() as i64 + 1;
                for xy in &trajectory_xy {
                    let pc = ((xy[0] - origin_xy_m[0]) / res).floor() as i64;
                    let pr = ((xy[1] - origin_xy_m[1]) / res).floor() as i64;
                    for row in (pr - reach).max(0)..=(pr + reach).min(hu as i64 - 1) {
                        for col in (pc - reach).max(0)..=(pc + reach).min(wu as i64 - 1) {
                            let i = row as usize * wu + col as usize;
                            let c = cell_center(i);
                            if cells[i] == CellState::Unknown && (c[0] - xy[0]).hypot(c[1] - xy[1]) <= r {
                                cells[i] = CellState::Free;
                                stats.cells_trajectory_free += 1;
                            }
                        }
                    }
                }
            }
        }
        stats.cells_hole_filled =
            fill_holes(&mut cells, wu, hu, params.hole_fill_iterations, params.hole_fill_min_free_neighbors);
        let grid = Self::assemble(w as u32, h as u32, res, origin_xy_m, floor_z_m, params.robot_radius_m, cells, stats);
        debug!(
            width = grid.width_cells,
            height = grid.height_cells,
            floor_z_m,
            free = grid.stats.cells_free,
            occupied = grid.stats.cells_occupied,
            "built occupancy grid"
        );
        Ok(grid)
    }

    /// Builds a grid from given cell states (row-major from the origin), e.g. for tests,
    /// benchmarks, or a grid loaded from a map_server PGM.
    pub fn from_cells(
        width_cells: u32,
        height_cells: u32,
        resolution_m: f64,
        origin_xy_m: [f64; 2],
        cells: Vec<CellState>,
        robot_radius_m: f64,
    ) -> Result<Self, PlanError> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(PlanError::InvalidParam("resolution_m must be > 0".into()));
        }
        if !(robot_radius_m.is_finite() && robot_radius_m >= 0.0) {
            return Err(PlanError::InvalidParam("robot_radius_m must be >= 0".into()));
        }
        if width_cells == 0 || height_cells == 0 || cells.len() != width_cells as usize * height_cells as usize {
            return Err(PlanError::EmptyMap(format!(
                "{} cells given for a {width_cells}x{height_cells} grid",
                cells.len()
            )));
        }
        Ok(Self::assemble(
            width_cells,
            height_cells,
            resolution_m,
            origin_xy_m,
            0.0,
            robot_radius_m,
            cells,
            GridStats::default(),
        ))
    }

    #[allow(clippy::too_many_arguments)]
    fn assemble(
        width_cells: u32,
        height_cells: u32,
        resolution_m: f64,
        origin_xy_m: [f64; 2],
        floor_z_m: f64,
        robot_radius_m: f64,
        cells: Vec<CellState>,
        mut stats: GridStats,
    ) -> Self {
        let (w, h) = (width_cells as usize, height_cells as usize);
        let sq = squared_edt(w, h, |i| cells[i] == CellState::Occupied);
        let clearance_m = sq.iter().map(|&d| (f64::from(d).sqrt() * resolution_m) as f32).collect();
        stats.cells_free = cells.iter().filter(|c| **c == CellState::Free).count();
        stats.cells_occupied = cells.iter().filter(|c| **c == CellState::Occupied).count();
        stats.cells_unknown = cells.len() - stats.cells_free - stats.cells_occupied;
        let mut grid = Self {
            width_cells,
            height_cells,
            resolution_m,
            origin_xy_m,
            floor_z_m,
            robot_radius_m,
            cells,
            clearance_m,
            stats,
        };
        grid.recount_inflated();
        grid
    }

    fn recount_inflated(&mut self) {
        let r = self.robot_radius_m;
        self.stats.cells_inflated = self
            .cells
            .iter()
            .zip(&self.clearance_m)
            .filter(|(c, d)| **c == CellState::Free && f64::from(**d) <= r + RADIUS_EPS_M)
            .count();
    }

    /// Changes the inflation radius (cheap: clearance is stored per cell), m.
    pub fn set_robot_radius_m(&mut self, robot_radius_m: f64) {
        self.robot_radius_m = robot_radius_m.max(0.0);
        self.recount_inflated();
    }

    /// Cells along x.
    pub fn width_cells(&self) -> u32 {
        self.width_cells
    }
    /// Cells along y.
    pub fn height_cells(&self) -> u32 {
        self.height_cells
    }
    /// Cell size, m.
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }
    /// Map-frame position of the corner of cell `[0, 0]`, m.
    pub fn origin_xy_m(&self) -> [f64; 2] {
        self.origin_xy_m
    }
    /// Floor height used for the height bands (estimated or the parameter), m.
    pub fn floor_z_m(&self) -> f64 {
        self.floor_z_m
    }
    /// Inflation radius, m.
    pub fn robot_radius_m(&self) -> f64 {
        self.robot_radius_m
    }
    /// Counts from building.
    pub fn stats(&self) -> &GridStats {
        &self.stats
    }
    /// All cell states, row-major from the origin.
    pub fn cells(&self) -> &[CellState] {
        &self.cells
    }
    /// Row-major index of `[col, row]` (no bounds check beyond the debug assert).
    pub fn index(&self, cell: [u32; 2]) -> usize {
        debug_assert!(cell[0] < self.width_cells && cell[1] < self.height_cells);
        cell[1] as usize * self.width_cells as usize + cell[0] as usize
    }
    /// `[col, row]` of a row-major index.
    pub fn cell_of_index(&self, index: usize) -> [u32; 2] {
        let w = self.width_cells as usize;
        [(index % w) as u32, (index / w) as u32]
    }
    /// The cell containing a map-frame point, if it is inside the grid.
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<[u32; 2]> {
        let c = ((x_m - self.origin_xy_m[0]) / self.resolution_m).floor();
        let r = ((y_m - self.origin_xy_m[1]) / self.resolution_m).floor();
        if c.is_finite()
            && r.is_finite()
            && c >= 0.0
            && r >= 0.0
            && c < f64::from(self.width_cells)
            && r < f64::from(self.height_cells)
        {
            Some([c as u32, r as u32])
        } else {
            None
        }
    }
    /// Map-frame centre of a cell, m.
    pub fn cell_center_m(&self, cell: [u32; 2]) -> [f64; 2] {
        [
            self.origin_xy_m[0] + (f64::from(cell[0]) + 0.5) * self.resolution_m,
            self.origin_xy_m[1] + (f64::from(cell[1]) + 0.5) * self.resolution_m,
        ]
    }
    /// State of a cell.
    pub fn state(&self, cell: [u32; 2]) -> CellState {
        self.cells[self.index(cell)]
    }
    /// Distance from the cell centre to the nearest occupied cell centre (infinite if none), m.
    pub fn clearance_m(&self, cell: [u32; 2]) -> f32 {
        self.clearance_m[self.index(cell)]
    }
    /// Whether the robot centre may stand in the cell: free and farther than the robot radius
    /// from every occupied cell centre.
    pub fn is_traversable(&self, cell: [u32; 2]) -> bool {
        self.traversable_at(self.index(cell))
    }
    pub(crate) fn traversable_at(&self, i: usize) -> bool {
        self.cells[i] == CellState::Free && f64::from(self.clearance_m[i]) > self.robot_radius_m + RADIUS_EPS_M
    }
    /// Traversability of every cell, row-major.
    pub fn traversable_mask(&self) -> Vec<bool> {
        (0..self.cells.len()).map(|i| self.traversable_at(i)).collect()
    }
    /// ROS occupancy value of a cell: -1 unknown, 0 free, 100 occupied (inflated free cells are
    /// 100 in the `Inflated` layer).
    pub fn ros_value(&self, index: usize, layer: OccupancyLayer) -> i8 {
        match self.cells[index] {
            CellState::Unknown => -1,
            CellState::Occupied => 100,
            CellState::Free => {
                if layer == OccupancyLayer::Inflated && !self.traversable_at(index) {
                    100
                } else {
                    0
                }
            }
        }
    }

    /// Converts to `nav_msgs/OccupancyGrid` (frame from `header`, origin at cell `[0, 0]`'s corner,
    /// identity orientation, -1/0/100, row-major from the origin).
    pub fn to_occupancy_grid(&self, header: Header, layer: OccupancyLayer) -> OccupancyGrid {
        let data = (0..self.cells.len()).map(|i| self.ros_value(i, layer)).collect();
        OccupancyGrid {
            info: MapMetaData {
                map_load_time: header.stamp,
                resolution: self.resolution_m as f32,
                width: self.width_cells,
                height: self.height_cells,
                origin: Pose {
                    position: Point { x: self.origin_xy_m[0], y: self.origin_xy_m[1], z: 0.0 },
                    orientation: Quaternion::default(),
                },
            },
            header,
            data,
        }
    }
}

/// Unknown cells with at least `min_free` free 8-neighbours become free, `iterations` times.
/// Returns how many cells were filled. Fills pinholes of the floor scan (e.g. sparse voxels).
fn fill_holes(cells: &mut [CellState], w: usize, h: usize, iterations: u32, min_free: u32) -> usize {
    let mut filled = 0;
    if min_free == 0 || min_free > 8 {
        return 0;
    }
    for _ in 0..iterations {
        let mut to_fill = Vec::new();
        for row in 0..h {
            for col in 0..w {
                if cells[row * w + col] != CellState::Unknown {
                    continue;
                }
                let mut free = 0;
                for dr in -1i64..=1 {
                    for dc in -1i64..=1 {
                        if dr == 0 && dc == 0 {
                            continue;
                        }
                        let (r, c) = (row as i64 + dr, col as i64 + dc);
                        if r >= 0
                            && c >= 0
                            && (r as usize) < h
                            && (c as usize) < w
                            && cells[r as usize * w + c as usize] == CellState::Free
                        {
                            free += 1;
                        }
                    }
                }
                if free >= min_free {
                    to_fill.push(row * w + col);
                }
            }
        }
        if to_fill.is_empty() {
            break;
        }
        filled += to_fill.len();
        for i in to_fill {
            cells[i] = CellState::Free;
        }
    }
    filled
}

/// Exact squared Euclidean distance transform in cell units (infinite where no site exists).
/// Pass 1: per column, two sweeps; pass 2: per row, lower envelope of parabolas.
pub(crate) fn squared_edt(w: usize, h: usize, is_site: impl Fn(usize) -> bool) -> Vec<f32> {
    let mut g = vec![f32::INFINITY; w * h];
    for col in 0..w {
        let mut last: Option<usize> = None;
        for row in 0..h {
            let i = row * w + col;
            if is_site(i) {
                last = Some(row);
            }
            if let Some(l) = last {
                let d = (row - l) as f32;
                g[i] = d * d;
            }
        }
        let mut next: Option<usize> = None;
        for row in (0..h).rev() {
            let i = row * w + col;
            if is_site(i) {
                next = Some(row);
            }
            if let Some(n) = next {
                let d = (n - row) as f32;
                g[i] = g[i].min(d * d);
            }
        }
    }
    let mut f = vec![0f64; w];
    let mut v: Vec<usize> = Vec::with_capacity(w);
    let mut z: Vec<f64> = Vec::with_capacity(w + 1);
    for row in 0..h {
        let line = &mut g[row * w..(row + 1) * w];
        for (fi, gi) in f.iter_mut().zip(line.iter()) {
            *fi = f64::from(*gi);
        }
        edt_1d(&f, line, &mut v, &mut z);
    }
    g
}

/// 1D squared distance transform of sampled function `f` (infinite samples are not sites).
fn edt_1d(f: &[f64], out: &mut [f32], v: &mut Vec<usize>, z: &mut Vec<f64>) {
    v.clear();
    z.clear();
    for q in 0..f.len() {
        if !f[q].is_finite() {
            continue;
        }
        let fq = f[q] + (q * q) as f64;
        loop {
            match v.last() {
                None => {
                    v.push(q);
                    z.push(f64::NEG_INFINITY);
                    break;
                }
                Some(&p) => {
                    let s = (fq - (f[p] + (p * p) as f64)) / (2.0 * (q - p) as f64);
                    if z.last().is_some_and(|&zl| s <= zl) {
                        v.pop();
                        z.pop();
                        continue;
                    }
                    v.push(q);
                    z.push(s);
                    break;
                }
            }
        }
    }
    if v.is_empty() {
        out.iter_mut().for_each(|o| *o = f32::INFINITY);
        return;
    }
    let mut k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while k + 1 < v.len() && z[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as f64 - v[k] as f64;
        *o = (d * d + f[v[k]]) as f32;
    }
}

impl Grid {
    /// Builds the grid from a map file: its scene cloud, ray-carved free space and trajectory
    /// (see [`Grid::from_observations`]); a map of format 1.0 has neither, and gives the grid
    /// of its scene cloud alone ([`Grid::from_points`]).
    pub fn from_map(map: &o3dsim_msgs::map::Map, params: &GridParams) -> Result<Self, PlanError> {
        let observed = Observations {
            free_space: map.free_space.as_ref(),
            trajectory: &map.trajectory,
            instances: &map.instances,
        };
        Self::from_observations(&map.scene.points_m, observed, params)
    }
}
