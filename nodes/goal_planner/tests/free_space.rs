//! Grids from what the map builder observed (ray-carved free space, sensor trajectory) and
//! starts as Nav2 takes them: a start in unknown space is allowed, one in an obstacle is moved
//! to the nearest free cell with a warning stating the distance.

use goal_planner::*;
use o3dsim_msgs::map::{FreeSpaceGrid, Map, SceneCloud, TrajectoryPose};

const RES: f64 = 0.05;

/// A `w` x `h` grid of `Free` cells with the cells of `unknown` and `occupied` rectangles
/// (`[x0, y0, x1, y1]` in m, origin at 0) set.
fn cells(w: u32, h: u32, unknown: &[[f64; 4]], occupied: &[[f64; 4]]) -> Vec<CellState> {
    let mut out = vec![CellState::Free; (w * h) as usize];
    for (rects, state) in [(unknown, CellState::Unknown), (occupied, CellState::Occupied)] {
        for r in rects {
            for row in 0..h {
                for col in 0..w {
                    let (x, y) = ((f64::from(col) + 0.5) * RES, (f64::from(row) + 0.5) * RES);
                    if x >= r[0] && x < r[2] && y >= r[1] && y < r[3] {
                        out[(row * w + col) as usize] = state;
                    }
                }
            }
        }
    }
    out
}

fn target(pts: &[[f32; 3]]) -> TargetObject<'_> {
    TargetObject { id: 4, label: "chair", centroid_m: [3.0, 1.0, 0.4], points_m: pts }
}

/// A 4 x 2 m grid: the left metre unknown, an occupied 0.2 m block at (2.0..2.2, 0.0..0.2).
fn room() -> Grid {
    let c = cells(80, 40, &[[0.0, 0.0, 1.0, 2.0]], &[[2.0, 0.0, 2.2, 0.2]]);
    Grid::from_cells(80, 40, RES, [0.0, 0.0], c, 0.25).expect("grid")
}

#[test]
fn a_start_in_unknown_space_is_allowed() {
    let chair: Vec<[f32; 3]> = vec![[3.0, 1.0, 0.4], [3.1, 1.0, 0.4]];
    let planner = GoalPlanner::new(room(), PlannerParams::default()).expect("planner");
    // 0.4 m inside the unknown strip, far from any obstacle.
    let start = Pose2D::new(0.6, 1.0, 0.0);
    let robot_cell = planner.grid().cell_of(0.6, 1.0).expect("inside");
    assert_eq!(planner.grid().state(robot_cell), CellState::Unknown);
    let plan = planner.plan(Some(start), &Target::go_to(target(&chair))).expect("a goal from unknown space");
    assert!(plan.warnings.is_empty(), "an allowed start is not moved: {:?}", plan.warnings);
    assert_eq!(plan.start_cell, robot_cell, "the path starts where the robot is");
    assert_eq!(plan.path_cells.first(), Some(&robot_cell));
    assert_eq!(plan.path_cells.last(), Some(&plan.goal_cell));
    // The path crosses the unknown strip (0.4 m to x = 1 m), then only free cells.
    let first_free =
        plan.path_cells.iter().position(|c| planner.grid().state(*c) == CellState::Free).expect("reaches free space");
    assert!(plan.path_cells[..first_free].iter().all(|c| planner.grid().state(*c) == CellState::Unknown));
    assert!(plan.path_cells[first_free..].iter().all(|c| planner.grid().is_traversable(*c)));
    assert!(plan.goal_to_footprint_m < 0.5, "{plan:?}");
    assert!(plan.path_length_m > 2.0 && plan.path_length_m < 2.7, "about 2.4 m: {}", plan.path_length_m);
    // The reference planner resolves the start the same way.
    let reference = reference::plan(&planner, Some(start), &Target::go_to(target(&chair))).expect("reference");
    assert_eq!((reference.goal_cell, reference.start_cell), (plan.goal_cell, plan.start_cell));
    assert!((reference.path_length_m - plan.path_length_m).abs() < 1e-9);
    let reach = planner.flood(Some(start)).expect("reachability");
    assert_eq!(reach.lead_in().first(), Some(&robot_cell));

    // Not allowed: moved to the nearest free cell, with the distance in the warning.
    let strict =
        GoalPlanner::new(planner.grid().clone(), PlannerParams { allow_unknown_start: false, ..Default::default() })
            .expect("planner");
    let plan = strict.plan(Some(start), &Target::go_to(target(&chair))).expect("moved start");
    assert_eq!(plan.warnings.len(), 1, "{:?}", plan.warnings);
    assert!(
        plan.warnings[0].contains("unknown cell") && plan.warnings[0].contains("0.43 m away"),
        "{:?}",
        plan.warnings
    );
    let moved = strict.grid().cell_center_m(plan.start_cell);
    assert!((moved[0] - 1.025).abs() < 1e-9 && (moved[1] - 1.0).abs() < 0.03, "{moved:?}");

    // Unknown space farther than start_search_radius_m from any free cell: blocked.
    let far =
        GoalPlanner::new(planner.grid().clone(), PlannerParams { start_search_radius_m: 0.3, ..Default::default() })
            .expect("planner");
    assert!(matches!(far.plan(Some(start), &Target::go_to(target(&chair))), Err(PlanError::StartBlocked { .. })));
}

#[test]
fn a_start_inside_an_obstacle_is_moved_with_a_warning() {
    let chair: Vec<[f32; 3]> = vec![[3.0, 1.0, 0.4], [3.1, 1.0, 0.4]];
    let planner = GoalPlanner::new(room(), PlannerParams::default()).expect("planner");
    let start = Pose2D::new(2.1, 0.1, 0.0);
    assert_eq!(planner.grid().state(planner.grid().cell_of(2.1, 0.1).expect("inside")), CellState::Occupied);
    let plan = planner.plan(Some(start), &Target::go_to(target(&chair))).expect("moved start");
    assert_eq!(plan.warnings.len(), 1, "{:?}", plan.warnings);
    let moved = planner.grid().cell_center_m(plan.start_cell);
    let d = (moved[0] - 2.1).hypot(moved[1] - 0.1);
    assert!(planner.grid().is_traversable(plan.start_cell));
    // The block's cells are 0.1 m from its centre; clearance 0.25 m more: about 0.35 m.
    assert!((0.3..0.45).contains(&d), "moved {d} m");
    let w = &plan.warnings[0];
    assert!(w.contains("occupied cell") && w.contains(&format!("{d:.2} m away")), "{w}");
    // In the inflation ring (free, 0.15 m from the block): moved, and said so.
    let plan = planner.plan(Some(Pose2D::new(2.1, 0.35, 0.0)), &Target::go_to(target(&chair))).expect("moved start");
    assert!(plan.warnings.len() == 1 && plan.warnings[0].contains("inflated cell"), "{:?}", plan.warnings);
}

/// Obstacle points (0.2..0.8 m high) in the cells of `[x0, y0, x1, y1]`.
fn block(r: [f64; 4]) -> Vec<[f32; 3]> {
    let mut pts = Vec::new();
    let mut x = r[0] + 0.025;
    while x < r[2] {
        let mut y = r[1] + 0.025;
        while y < r[3] {
            pts.extend([0.2f32, 0.5, 0.8].map(|z| [x as f32, y as f32, z]));
            y += RES;
        }
        x += RES;
    }
    pts
}

/// A map whose scene cloud holds a little floor and one block, whose rays carved
/// `[0, 0]..[3, 2]` m (block included) and whose camera travelled along y = 2.2 m, at the edge
/// of both.
fn observed_map() -> Map {
    let mut points = block([1.0, 1.0, 1.3, 1.3]);
    points.extend([[0.025f32, 0.025, 0.0], [2.975, 1.975, 0.0]]);
    let colors = vec![[0u8; 3]; points.len()];
    let (w, h) = (60u32, 40u32);
    let free = FreeSpaceGrid {
        resolution_m: 0.05,
        origin_xy_m: [0.0, 0.0],
        width_cells: w,
        height_cells: h,
        floor_z_m: 0.0,
        band_min_height_m: 0.05,
        band_max_height_m: 1.8,
        free_frames: vec![3; (w * h) as usize],
        hit_frames: vec![0; (w * h) as usize],
    };
    let pose = |x: f32| TrajectoryPose {
        frame_index: 0,
        stamp_ns: 0,
        map_from_camera_translation_m: [x, 2.2, 1.0],
        map_from_camera_rotation_xyzw: [0.5, -0.5, 0.5, -0.5],
    };
    Map {
        scene: SceneCloud { voxel_size_m: 0.05, points_m: points, colors_rgb8: colors },
        trajectory: (0..=10).map(|k| pose(0.5 + 0.2 * k as f32)).collect(),
        free_space: Some(free),
        ..Map::default()
    }
}

#[test]
fn grid_from_a_map_has_the_observed_free_space_and_the_trajectory() {
    let map = observed_map();
    let params = GridParams { padding_m: 0.0, ..GridParams::default() };
    let g = Grid::from_map(&map, &params).expect("grid");
    let state = |x: f64, y: f64| g.cell_of(x, y).map(|c| g.state(c));
    // Rays crossed the room: free; the block's points still make it occupied.
    assert_eq!(state(0.5, 0.5), Some(CellState::Free));
    assert_eq!(state(2.5, 1.5), Some(CellState::Free));
    assert_eq!(state(1.15, 1.15), Some(CellState::Occupied));
    // The trajectory at y = 2.2 m lies beyond rays and points: the grid covers it, with a disc
    // of free cells around every pose; beyond the last pose's disc it is unknown.
    assert_eq!(state(1.5, 2.4), Some(CellState::Free));
    assert_eq!(state(2.5, 2.4), Some(CellState::Free));
    assert_eq!(state(2.9, 2.4), Some(CellState::Unknown));
    let s = g.stats();
    assert_eq!(s.trajectory_poses, 11);
    assert!(s.cells_ray_free > 2000 && s.cells_trajectory_free > 100, "{s:?}");
    // The robot standing on its last pose is in free space and gets a goal.
    let last = map.trajectory.last().expect("pose");
    let planner = GoalPlanner::new(g, PlannerParams::default()).expect("planner");
    let blk = block([1.0, 1.0, 1.3, 1.3]);
    let obj = TargetObject { id: 1, label: "box", centroid_m: [1.15, 1.15, 0.5], points_m: &blk };
    let xy = last.xy_m();
    let plan =
        planner.plan(Some(Pose2D::new(xy[0], xy[1], last.heading_yaw_rad())), &Target::go_to(obj)).expect("goal");
    assert!(plan.warnings.is_empty(), "{:?}", plan.warnings);
    assert!(plan.goal_to_footprint_m < 0.5);

    // Without the observations (a map of format 1.0): the scene cloud's grid, as before.
    let old = Map { trajectory: Vec::new(), free_space: None, ..map.clone() };
    let g_old = Grid::from_map(&old, &params).expect("grid");
    let g_points = Grid::from_points(&old.scene.points_m, &params).expect("grid");
    assert_eq!(g_old.cells(), g_points.cells());
    assert_eq!((g_old.width_cells(), g_old.height_cells()), (g_points.width_cells(), g_points.height_cells()));
    assert!(g_old.cell_of(1.5, 2.4).is_none(), "the old grid does not reach the trajectory");
    // Switched off by the parameters: the same.
    let off = GridParams { min_free_ray_frames: 0, trajectory_free_radius_m: 0.0, ..params.clone() };
    assert_eq!(Grid::from_map(&map, &off).expect("grid").stats().cells_ray_free, 0);
    // More frames required than observed: no ray-carved cells.
    let strict = GridParams { min_free_ray_frames: 4, ..params };
    assert_eq!(Grid::from_map(&map, &strict).expect("grid").stats().cells_ray_free, 0);
}

/// An instance with a gravity-aligned box and (a few) points.
fn instance(id: u32, center_m: [f32; 3], half_extents_m: [f32; 3], yaw_rad: f32) -> o3dsim_msgs::map::MapInstance {
    o3dsim_msgs::map::MapInstance {
        id,
        label: "box".into(),
        label_histogram: Default::default(),
        num_detections: 3,
        points_m: vec![center_m],
        colors_rgb8: vec![[0; 3]],
        centroid_m: center_m,
        aabb: Default::default(),
        obb: o3dsim_msgs::map::Obb3 { center_m, half_extents_m, yaw_rad },
        embeddings: Default::default(),
        sources: Vec::new(),
    }
}

#[test]
fn instance_footprints_are_obstacles_with_the_observed_free_space() {
    let mut map = observed_map();
    // A box yawed 45 degrees in the carved area with no points of its own in the scene, and a
    // lamp hanging above the band (2.3..2.7 m): only the first is an obstacle.
    map.instances.push(instance(1, [2.2, 0.8, 0.4], [0.3, 0.1, 0.4], std::f32::consts::FRAC_PI_4));
    map.instances.push(instance(2, [0.5, 0.5, 2.5], [0.3, 0.3, 0.2], 0.0));
    let params = GridParams { padding_m: 0.0, ..GridParams::default() };
    let g = Grid::from_map(&map, &params).expect("grid");
    let state = |g: &Grid, x: f64, y: f64| g.cell_of(x, y).map(|c| g.state(c));
    assert_eq!(state(&g, 2.2, 0.8), Some(CellState::Occupied));
    // Along the box's long axis (45 degrees) 0.25 m out: inside; across it 0.15 m: outside.
    let d = 0.25 / std::f64::consts::SQRT_2;
    assert_eq!(state(&g, 2.2 + d, 0.8 + d), Some(CellState::Occupied));
    let e = 0.15 / std::f64::consts::SQRT_2;
    assert_eq!(state(&g, 2.2 - e, 0.8 + e), Some(CellState::Free));
    assert_eq!(state(&g, 0.5, 0.5), Some(CellState::Free), "above the obstacle band");
    assert!(g.stats().cells_footprint_occupied > 20, "{:?}", g.stats());
    let off = GridParams { occupy_instance_footprints: false, ..params };
    let g = Grid::from_map(&map, &off).expect("grid");
    assert_eq!(state(&g, 2.2 + d, 0.8 + d), Some(CellState::Free));
    assert_eq!(g.stats().cells_footprint_occupied, 0);
}

#[test]
fn the_map_picture_shows_grid_labels_and_panel() {
    let mut map = observed_map();
    map.instances.push(instance(7, [1.15, 1.15, 0.5], [0.15, 0.15, 0.3], 0.0));
    let g = Grid::from_map(&map, &GridParams::default()).expect("grid");
    let picture = MapPicture { map: Some(&map), title: &["test map".to_string()], ..Default::default() };
    let img = render_map(&g, &picture, &PictureOptions::default());
    // A small grid is scaled up to 800 px on its longer side, plus margins and the panel.
    let longest = g.width_cells().max(g.height_cells());
    let s = 800u32.div_ceil(longest);
    assert!(
        img.width() > g.width_cells() * s && img.height() >= g.height_cells() * s,
        "{}x{}",
        img.width(),
        img.height()
    );
    // The instance outline is drawn in its colour; the trajectory in teal.
    let has = |rgb: [u8; 3]| img.pixels().any(|p| p.0 == rgb);
    assert!(has(instance_rgb(7)), "no outline in the instance colour");
    assert!(has([0, 150, 165]), "no trajectory");
    // Free (white-ish) and unknown (grey) cells both appear.
    assert!(has([245, 245, 245]) && has([150, 150, 150]));
}
