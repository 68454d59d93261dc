//! Grid building, inflation, flood, goal selection and export on synthetic clouds and grids.

use goal_planner::*;

const RES: f64 = 0.05;

/// Floor points at every cell centre of [0, w_m) x [0, h_m) at z = 0.
fn floor(w_m: f64, h_m: f64) -> Vec<[f32; 3]> {
    let mut pts = Vec::new();
    let (nx, ny) = ((w_m / RES).round() as u32, (h_m / RES).round() as u32);
    for i in 0..nx {
        for j in 0..ny {
            pts.push([(0.025 + RES * f64::from(i)) as f32, (0.025 + RES * f64::from(j)) as f32, 0.0]);
        }
    }
    pts
}

/// Obstacle points filling the cells of [x0, x1) x [y0, y1), heights 0.2..0.8 m.
fn block(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<[f32; 3]> {
    let mut pts = Vec::new();
    let mut x = x0 + 0.025;
    while x < x1 {
        let mut y = y0 + 0.025;
        while y < y1 {
            for z in [0.2f32, 0.5, 0.8] {
                pts.push([x as f32, y as f32, z]);
            }
            y += RES;
        }
        x += RES;
    }
    pts
}

fn exact_params(robot_radius_m: f64) -> GridParams {
    GridParams { padding_m: 0.0, hole_fill_iterations: 0, robot_radius_m, ..GridParams::default() }
}

fn object<'a>(id: u32, label: &'a str, pts: &'a [[f32; 3]]) -> TargetObject<'a> {
    let n = pts.len().max(1) as f64;
    let mut c = [0.0; 3];
    for p in pts {
        for k in 0..3 {
            c[k] += f64::from(p[k]) / n;
        }
    }
    TargetObject { id, label, centroid_m: c, points_m: pts }
}

#[test]
fn grid_from_floor_and_box() {
    let mut pts = floor(4.0, 3.0);
    let bx = block(1.5, 1.0, 2.0, 1.5);
    pts.extend_from_slice(&bx);
    pts.push([0.525, 0.525, 0.07]); // between floor tolerance and band: ignored
    pts.push([0.525, 0.575, 2.5]); // ceiling: ignored
    let g = Grid::from_points(&pts, &exact_params(0.0)).unwrap();
    assert_eq!((g.width_cells(), g.height_cells()), (80, 60));
    assert!(g.floor_z_m().abs() < 1e-6);
    assert_eq!(g.origin_xy_m(), [0.0, 0.0]);
    assert_eq!(g.state([35, 25]), CellState::Occupied);
    assert_eq!(g.state([30, 20]), CellState::Occupied);
    assert_eq!(g.state([29, 20]), CellState::Free);
    assert_eq!(g.state([40, 25]), CellState::Free);
    assert_eq!(g.state([10, 10]), CellState::Free);
    assert_eq!(g.stats().cells_occupied, 100);
    assert_eq!(g.stats().cells_free, 80 * 60 - 100);
    assert_eq!(g.stats().points_ignored, 2);
    assert_eq!(g.stats().points_obstacle, 300);

    // With padding the border is unknown, and the origin snaps to the resolution.
    let g = Grid::from_points(&pts, &GridParams { padding_m: 0.5, hole_fill_iterations: 0, ..GridParams::default() })
        .unwrap();
    assert_eq!((g.width_cells(), g.height_cells()), (100, 80));
    assert_eq!(g.state([0, 0]), CellState::Unknown);
    assert_eq!(g.cell_of(1.75, 1.25).map(|c| g.state(c)), Some(CellState::Occupied));

    // ROS grid: -1/0/100, row-major from the origin.
    let msg = g.to_occupancy_grid(o3dsim_msgs::Header::new(1, "map"), OccupancyLayer::Raw);
    assert_eq!(msg.data.len(), 100 * 80);
    assert_eq!(msg.info.width, 100);
    assert!((msg.info.origin.position.x + 0.5).abs() < 1e-9);
    let c = g.cell_of(1.75, 1.25).unwrap();
    assert_eq!(msg.data[(c[1] * 100 + c[0]) as usize], 100);
    assert_eq!(msg.data[0], -1);
    let f = g.cell_of(0.3, 0.3).unwrap();
    assert_eq!(msg.data[(f[1] * 100 + f[0]) as usize], 0);
    let inflated = g.to_occupancy_grid(o3dsim_msgs::Header::new(1, "map"), OccupancyLayer::Inflated);
    let near = g.cell_of(1.4, 1.25).unwrap();
    assert_eq!(msg.data[(near[1] * 100 + near[0]) as usize], 0);
    assert_eq!(inflated.data[(near[1] * 100 + near[0]) as usize], 100);
}

#[test]
fn floor_percentile_is_robust_and_fixed_floor_works() {
    let mut pts: Vec<[f32; 3]> = floor(2.0, 2.0).into_iter().map(|p| [p[0], p[1], 0.3]).collect();
    pts.push([1.0, 1.0, -3.0]); // one stray point far below the floor
    pts.extend(block(0.5, 0.5, 1.0, 1.0).into_iter().map(|p| [p[0], p[1], p[2] + 0.3]));
    let g = Grid::from_points(&pts, &exact_params(0.0)).unwrap();
    assert!((g.floor_z_m() - 0.3).abs() < 1e-6, "floor {}", g.floor_z_m());
    assert_eq!(g.state([15, 15]), CellState::Occupied);
    let fixed = GridParams { estimate_floor: false, floor_z_m: 0.3, ..exact_params(0.0) };
    let g2 = Grid::from_points(&pts, &fixed).unwrap();
    assert_eq!(g2.cells(), g.cells());
}

#[test]
fn inflation_radius() {
    let (w, h) = (41u32, 41u32);
    let mut cells = vec![CellState::Free; (w * h) as usize];
    cells[(20 * w + 20) as usize] = CellState::Occupied;
    let g = Grid::from_cells(w, h, RES, [0.0, 0.0], cells, 0.25).unwrap();
    assert!(!g.is_traversable([20, 20]));
    assert!(!g.is_traversable([25, 20]), "5 cells = 0.25 m is inside the radius");
    assert!(g.is_traversable([26, 20]));
    assert!(!g.is_traversable([23, 24]), "(3,4) cells = 0.25 m");
    assert!(g.is_traversable([24, 24]), "(4,4) cells = 0.283 m");
    assert!((g.clearance_m([26, 20]) - 0.30).abs() < 1e-5);
    // Disc of radius 5 cells: 81 lattice points with dx²+dy² <= 25.
    assert_eq!(g.stats().cells_inflated, 80);
    let mut g = g;
    g.set_robot_radius_m(0.1);
    assert!(g.is_traversable([23, 20]));
    assert!(!g.is_traversable([22, 20]));
}

/// A 6 m x 4 m room, wall at x in [3.0, 3.2) with a 0.8 m door at y in [1.6, 2.4).
fn room_with_door(door: bool) -> Vec<[f32; 3]> {
    let mut pts = floor(6.0, 4.0);
    pts.extend(block(-0.2, -0.2, 6.2, 0.0));
    pts.extend(block(-0.2, 4.0, 6.2, 4.2));
    pts.extend(block(-0.2, 0.0, 0.0, 4.0));
    pts.extend(block(6.0, 0.0, 6.2, 4.0));
    if door {
        pts.extend(block(3.0, 0.0, 3.2, 1.6));
        pts.extend(block(3.0, 2.4, 3.2, 4.0));
    } else {
        pts.extend(block(3.0, 0.0, 3.2, 4.0));
    }
    pts
}

#[test]
fn flood_goes_around_through_the_door_not_through_walls() {
    let tv = block(5.3, 0.4, 5.7, 0.6);
    let mut pts = room_with_door(true);
    pts.extend_from_slice(&tv);
    let grid = Grid::from_points(&pts, &GridParams { padding_m: 0.2, ..exact_params(0.25) }).unwrap();
    let planner = GoalPlanner::new(grid, PlannerParams::default()).unwrap();
    let start = Pose2D::new(1.0, 0.5, 0.0);
    let plan = planner.plan(Some(start), &Target::go_to(object(4, "tv", &tv))).unwrap();
    let g = planner.grid();
    // Path stays on traversable cells, passes the door, and is longer than the straight line.
    assert!(plan.path_cells.iter().all(|c| g.is_traversable(*c)));
    assert!(plan.path_xy_m(g).iter().any(|p| p[0] > 3.0 && p[0] < 3.2 && p[1] > 1.6 && p[1] < 2.4));
    assert!(plan.path_length_m > 5.0, "path {:.2} m, straight line ~4.5 m", plan.path_length_m);
    assert!((plan.path_length_m - path_length_m(&plan.path_cells, RES)).abs() < 1e-9);
    // Goal: right of the wall, next to the tv, facing it.
    assert!(plan.goal.x_m > 3.2);
    assert!(plan.goal_to_footprint_m > 0.25 && plan.goal_to_footprint_m < 0.45, "{}", plan.goal_to_footprint_m);
    let to_tv = (0.5 - plan.goal.y_m).atan2(5.5 - plan.goal.x_m);
    assert!((plan.goal.yaw_rad - to_tv).abs() < 1e-5);
    assert_eq!(plan.instance_ids, vec![4]);
    let ps = plan.goal_pose_stamped(42);
    assert_eq!(ps.header.frame_id, "map");
    assert!((Pose2D::from_pose(&ps.pose).yaw_rad - plan.goal.yaw_rad).abs() < 1e-9);

    // Same room without the door: the nearest reachable cell is on the wrong side → unreachable.
    let mut pts = room_with_door(false);
    pts.extend_from_slice(&tv);
    let grid = Grid::from_points(&pts, &GridParams { padding_m: 0.2, ..exact_params(0.25) }).unwrap();
    let planner = GoalPlanner::new(grid, PlannerParams::default()).unwrap();
    let err = planner.plan(Some(start), &Target::go_to(object(4, "tv", &tv))).unwrap_err();
    assert!(matches!(err, PlanError::Unreachable(_)), "{err}");
}

#[test]
fn straight_path_length_and_no_corner_cutting() {
    let (w, h) = (30u32, 30u32);
    let mut cells = vec![CellState::Free; (w * h) as usize];
    // One-cell diagonal wall from corner to corner: 8-connected moves must not slip through.
    for i in 0..w {
        cells[(i * w + i) as usize] = CellState::Occupied;
    }
    let grid = Grid::from_cells(w, h, RES, [0.0, 0.0], cells, 0.0).unwrap();
    let planner =
        GoalPlanner::new(grid, PlannerParams { max_goal_distance_m: 0.1, ..PlannerParams::default() }).unwrap();
    let pts = [[1.225f32, 0.225, 0.5]];
    let target =
        Target::go_to(TargetObject { id: 1, label: "box", centroid_m: [1.225, 0.225, 0.5], points_m: &pts[..0] });
    // Start below the diagonal (x > y), target below: reachable; straight along +x.
    let plan = planner.plan(Some(Pose2D::new(0.525, 0.225, 0.0)), &target).unwrap();
    assert_eq!(plan.path_cells.len(), 15);
    assert!((plan.path_length_m - 0.70).abs() < 1e-9);
    // Start above the diagonal: the target is unreachable.
    let err = planner.plan(Some(Pose2D::new(0.225, 1.225, 0.0)), &target).unwrap_err();
    assert!(matches!(err, PlanError::Unreachable(_)), "{err}");
    let _ = pts;
}

#[test]
fn enclosed_target_is_unreachable() {
    let mut pts = floor(6.0, 6.0);
    // A closed 2 m x 2 m box of walls around a chair at (4, 4).
    pts.extend(block(3.0, 3.0, 5.0, 3.1));
    pts.extend(block(3.0, 4.9, 5.0, 5.0));
    pts.extend(block(3.0, 3.1, 3.1, 4.9));
    pts.extend(block(4.9, 3.1, 5.0, 4.9));
    let chair = block(3.8, 3.8, 4.2, 4.2);
    pts.extend_from_slice(&chair);
    let grid = Grid::from_points(&pts, &exact_params(0.25)).unwrap();
    let planner = GoalPlanner::new(grid, PlannerParams::default()).unwrap();
    let err = planner.plan(Some(Pose2D::new(1.0, 1.0, 0.0)), &Target::go_to(object(3, "chair", &chair))).unwrap_err();
    match err {
        PlanError::Unreachable(m) => assert!(m.contains("chair #3"), "{m}"),
        e => panic!("expected Unreachable, got {e}"),
    }
    // From inside the enclosure it works.
    let plan = planner.plan(Some(Pose2D::new(3.5, 3.5, 0.0)), &Target::go_to(object(3, "chair", &chair))).unwrap();
    assert!(plan.goal_to_footprint_m < 0.5);
}

#[test]
fn start_inside_inflation_searches_outward() {
    let mut pts = floor(4.0, 4.0);
    let bx = block(1.0, 1.0, 2.0, 2.0);
    pts.extend_from_slice(&bx);
    let lamp = block(3.4, 3.4, 3.6, 3.6);
    pts.extend_from_slice(&lamp);
    let grid = Grid::from_points(&pts, &exact_params(0.25)).unwrap();
    let planner = GoalPlanner::new(grid, PlannerParams::default()).unwrap();
    let target = Target::go_to(object(8, "lamp", &lamp));
    // 0.1 m left of the box: inside the 0.25 m inflation.
    let start = Pose2D::new(0.9, 1.5, 0.0);
    assert!(!planner.grid().is_traversable(planner.grid().cell_of(0.9, 1.5).unwrap()));
    let plan = planner.plan(Some(start), &target).unwrap();
    assert_eq!(plan.warnings.len(), 1, "{:?}", plan.warnings);
    let sc = planner.grid().cell_center_m(plan.start_cell);
    assert!(planner.grid().is_traversable(plan.start_cell));
    assert!((sc[0] - 0.725).abs() < 1e-9 && (sc[1] - 1.525).abs() < 0.06, "{sc:?}");
    // Deep inside the box, beyond the search radius.
    let tight = GoalPlanner::new(
        planner.grid().clone(),
        PlannerParams { start_search_radius_m: 0.3, ..PlannerParams::default() },
    )
    .unwrap();
    assert!(matches!(tight.plan(Some(Pose2D::new(1.5, 1.5, 0.0)), &target), Err(PlanError::StartBlocked { .. })));
    assert!(matches!(planner.plan(None, &target), Err(PlanError::RobotPoseUnknown)));
    assert!(matches!(planner.plan(Some(Pose2D::new(9.0, 1.0, 0.0)), &target), Err(PlanError::StartOutsideMap { .. })));
}

#[test]
fn nan_points_are_skipped_or_rejected() {
    let mut pts = floor(2.0, 2.0);
    pts.push([f32::NAN, 1.0, 0.0]);
    pts.push([1.0, f32::INFINITY, 0.0]);
    pts.push([1.0, 1.0, f32::NAN]);
    let g = Grid::from_points(&pts, &exact_params(0.0)).unwrap();
    assert_eq!(g.stats().points_non_finite, 3);
    assert_eq!((g.width_cells(), g.height_cells()), (40, 40));
    let all_nan = vec![[f32::NAN; 3]; 5];
    assert!(matches!(
        Grid::from_points(&all_nan, &GridParams::default()),
        Err(PlanError::AllPointsNonFinite { count: 5 })
    ));
    assert!(matches!(Grid::from_points(&[], &GridParams::default()), Err(PlanError::EmptyMap(_))));
    assert!(matches!(
        Grid::from_points(&pts, &GridParams { resolution_m: 0.0, ..GridParams::default() }),
        Err(PlanError::InvalidParam(_))
    ));
    let far = vec![[0.0f32, 0.0, 0.0], [1.0e5, 1.0e5, 0.0], [1.0e5, 0.0, 0.0]];
    let wide = GridParams { max_extent_m: 1.0e6, ..GridParams::default() };
    assert!(matches!(Grid::from_points(&far, &wide), Err(PlanError::GridTooLarge { .. })));
}

#[test]
fn an_outlier_point_does_not_stretch_or_collapse_the_grid() {
    // One bad pose (x = 1e30) used to saturate the cell count, wrap to 0 and give a 1-cell grid.
    let clean = Grid::from_points(&floor(2.0, 2.0), &exact_params(0.0)).unwrap();
    for outlier in [[1.0e30f32, 0.0, 0.5], [-1.0e30, 1.0e30, 0.0], [3.0e38, -3.0e38, 1.0], [500.0, 1.0, 0.5]] {
        let mut pts = floor(2.0, 2.0);
        pts.push(outlier);
        let g = Grid::from_points(&pts, &exact_params(0.0)).unwrap();
        assert_eq!((g.width_cells(), g.height_cells()), (clean.width_cells(), clean.height_cells()), "{outlier:?}");
        assert_eq!(g.origin_xy_m(), clean.origin_xy_m(), "{outlier:?}");
        assert_eq!(g.stats().points_outlier, 1, "{outlier:?}");
    }
    let bad = GridParams { max_extent_m: f64::INFINITY, ..GridParams::default() };
    assert!(matches!(Grid::from_points(&floor(2.0, 2.0), &bad), Err(PlanError::InvalidParam(_))));
}

#[test]
fn yaml_and_pgm_export_are_readable() {
    let mut pts = floor(2.0, 1.0);
    pts.extend(block(0.0, 0.0, 0.1, 0.1));
    let g = Grid::from_points(&pts, &GridParams { padding_m: 0.1, hole_fill_iterations: 0, ..GridParams::default() })
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let files = write_map_server_files(&g, &dir.path().join("room.yaml"), OccupancyLayer::Raw).unwrap();
    let raw = std::fs::read(&files.pgm_path).unwrap();
    assert!(raw.starts_with(b"P5\n"));
    let pgm = read_pgm(&files.pgm_path).unwrap();
    assert_eq!((pgm.width, pgm.height, pgm.max_value), (g.width_cells(), g.height_cells(), 255));
    assert_eq!(pgm.pixels.len(), (g.width_cells() * g.height_cells()) as usize);
    let px = |cell: [u32; 2]| pgm.pixels[((g.height_cells() - 1 - cell[1]) * g.width_cells() + cell[0]) as usize];
    assert_eq!(px(g.cell_of(0.025, 0.025).unwrap()), PGM_OCCUPIED);
    assert_eq!(px(g.cell_of(1.0, 0.5).unwrap()), PGM_FREE);
    assert_eq!(px([0, 0]), PGM_UNKNOWN);
    // The top-left pixel is the highest-y, lowest-x cell.
    assert_eq!(pgm.pixels[0], PGM_UNKNOWN);
    let yaml: serde_norway::Value =
        serde_norway::from_str(&std::fs::read_to_string(&files.yaml_path).unwrap()).unwrap();
    assert_eq!(yaml["image"].as_str(), Some("room.pgm"));
    assert_eq!(yaml["mode"].as_str(), Some("trinary"));
    assert_eq!(yaml["resolution"].as_f64(), Some(0.05));
    assert_eq!(yaml["negate"].as_i64(), Some(0));
    let origin: Vec<f64> = yaml["origin"].as_sequence().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!((origin[0] - g.origin_xy_m()[0]).abs() < 1e-12 && (origin[1] - g.origin_xy_m()[1]).abs() < 1e-12);
    // map_server's trinary rule reproduces the grid: occ = 1 - p/255.
    let (occ_t, free_t) = (yaml["occupied_thresh"].as_f64().unwrap(), yaml["free_thresh"].as_f64().unwrap());
    for (v, want) in [(PGM_FREE, 0i8), (PGM_OCCUPIED, 100), (PGM_UNKNOWN, -1)] {
        let occ = 1.0 - f64::from(v) / 255.0;
        let got = if occ > occ_t {
            100
        } else if occ < free_t {
            0
        } else {
            -1
        };
        assert_eq!(got, want, "pixel {v}");
    }
}

#[test]
fn language_primitives() {
    let mut pts = floor(6.0, 6.0);
    let chair = block(2.9, 2.9, 3.1, 3.1);
    let sofa = block(4.4, 2.4, 4.6, 3.6);
    pts.extend_from_slice(&chair);
    pts.extend_from_slice(&sofa);
    let grid = Grid::from_points(&pts, &exact_params(0.25)).unwrap();
    let planner = GoalPlanner::new(grid, PlannerParams::default()).unwrap();
    let start = Pose2D::new(1.0, 3.0, 0.0); // looking along +x at the chair
    let chair_o = object(1, "chair", &chair);
    let sofa_o = object(2, "sofa", &sofa);
    let reach = planner.flood(Some(start)).unwrap();
    assert!(reach.is_reachable(planner.grid().index(reach.start_cell())));
    assert!(!reach.is_reachable(planner.grid().index(planner.grid().cell_of(3.0, 3.0).unwrap())));
    assert!(reach.reachable_cells() > 100 * 100);
    let go = |kind: GoalKind, objs: &[TargetObject<'_>]| {
        planner.plan_from(&reach, &Target::new(kind, objs).unwrap()).unwrap()
    };

    let left = go(GoalKind::GoLeftOf, &[chair_o]);
    assert!(left.goal.y_m > 3.4 && (left.goal.x_m - 3.0).abs() < 0.2, "{:?}", left.goal);
    let right = go(GoalKind::GoRightOf, &[chair_o]);
    assert!(right.goal.y_m < 2.6 && (right.goal.x_m - 3.0).abs() < 0.2, "{:?}", right.goal);
    let front = go(GoalKind::GoInFrontOf, &[chair_o]);
    assert!(front.goal.x_m < 2.6 && (front.goal.y_m - 3.0).abs() < 0.2, "{:?}", front.goal);
    let behind = go(GoalKind::GoBehind, &[chair_o]);
    assert!(behind.goal.x_m > 3.4 && behind.goal.x_m < 4.2, "{:?}", behind.goal);
    for p in [&left, &right, &front, &behind] {
        let want = (3.0 - p.goal.y_m).atan2(3.0 - p.goal.x_m);
        assert!((p.goal.yaw_rad - want).abs() < 1e-5, "faces the chair");
    }
    let between = go(GoalKind::GoBetween, &[chair_o, sofa_o]);
    assert!(between.goal_to_target_m < 0.1, "{:?}", between);
    assert!((between.target_xy_m[0] - 3.75).abs() < 1e-6);
    assert!(between.goal.yaw_rad.sin().abs() > 0.99, "faces across the chair-sofa line");
    let near = go(GoalKind::GoNear, &[chair_o]);
    assert!(near.goal_to_footprint_m >= 0.5 - 1e-9 && near.goal_to_footprint_m < 0.6, "{}", near.goal_to_footprint_m);
    let goto = go(GoalKind::GoTo, &[chair_o]);
    assert!(goto.goal_to_footprint_m < near.goal_to_footprint_m);
    let face =
        planner.plan(Some(Pose2D::new(1.0, 1.0, 0.0)), &Target::new(GoalKind::Face, &[chair_o]).unwrap()).unwrap();
    assert_eq!((face.goal.x_m, face.goal.y_m), (1.0, 1.0));
    assert!((face.goal.yaw_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-5);
    assert_eq!(face.path_length_m, 0.0);
    assert!(Target::new(GoalKind::GoBetween, &[chair_o]).is_err());
    assert_eq!("in_front_of".parse::<GoalKind>().unwrap(), GoalKind::GoInFrontOf);
    let json = serde_norway::to_string(&goto).unwrap();
    assert!(json.contains("go_to"));
}

#[test]
fn params_yaml_matches_defaults() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../params/goal_planner.yaml")).unwrap();
    let p = GoalPlannerNodeParams::from_ros_yaml(&text, "goal_planner").unwrap();
    assert_eq!(p, GoalPlannerNodeParams::default());
}

/// splitmix64: a tiny seeded generator, so the random grids are the same on every run.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        z ^ (z >> 31)
    }
    /// Uniform in lo..hi (hi exclusive).
    fn range(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next_u64() % (hi - lo) as u64) as i64
    }
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A random `n` x `n` grid: rooms split by walls with random doors, random furniture blocks,
/// unknown patches and single-cell noise.
fn random_grid(rng: &mut Rng, n: u32, robot_radius_m: f64) -> Grid {
    let ni = i64::from(n);
    let mut cells = vec![CellState::Free; (n * n) as usize];
    let set = |c: i64, r: i64, s: CellState, cells: &mut Vec<CellState>| {
        if c >= 0 && r >= 0 && c < ni && r < ni {
            cells[(r * ni + c) as usize] = s;
        }
    };
    // Walls along x and y with 0..3 doors each.
    for _ in 0..rng.range(1, 5) {
        let vertical = rng.range(0, 2) == 0;
        let at = rng.range(10, ni - 10);
        let doors: Vec<(i64, i64)> = (0..rng.range(0, 4)).map(|_| (rng.range(0, ni), rng.range(4, 25))).collect();
        for t in 0..ni {
            if doors.iter().any(|(d, len)| t >= *d && t < d + len) {
                continue;
            }
            let (c, r) = if vertical { (at, t) } else { (t, at) };
            set(c, r, CellState::Occupied, &mut cells);
        }
    }
    for _ in 0..rng.range(5, 30) {
        let (c0, r0, cw, rh) = (rng.range(0, ni), rng.range(0, ni), rng.range(1, 25), rng.range(1, 25));
        let state = if rng.range(0, 5) == 0 { CellState::Unknown } else { CellState::Occupied };
        for r in r0..r0 + rh {
            for c in c0..c0 + cw {
                set(c, r, state, &mut cells);
            }
        }
    }
    for _ in 0..rng.range(0, 200) {
        let (c, r) = (rng.range(0, ni), rng.range(0, ni));
        set(c, r, CellState::Occupied, &mut cells);
    }
    Grid::from_cells(n, n, RES, [-1.0, 2.0], cells, robot_radius_m).unwrap()
}

/// Points of a random object footprint (cell-centre points at two heights) inside or near the grid.
fn random_object_points(rng: &mut Rng, g: &Grid) -> Vec<[f32; 3]> {
    let o = g.origin_xy_m();
    let size_m = f64::from(g.width_cells()) * RES;
    let (x0, y0) = (o[0] - 0.5 + rng.unit() * (size_m + 1.0), o[1] - 0.5 + rng.unit() * (size_m + 1.0));
    let (w, h) = (RES * rng.range(0, 20) as f64, RES * rng.range(0, 20) as f64);
    let mut pts = Vec::new();
    let mut x = x0;
    while x <= x0 + w {
        let mut y = y0;
        while y <= y0 + h {
            pts.push([x as f32, y as f32, 0.4]);
            pts.push([x as f32, y as f32, 0.9]);
            y += RES;
        }
        x += RES;
    }
    pts
}

/// Consecutive cells are 8-neighbours on traversable cells, diagonal steps cut no corner.
fn assert_valid_path(g: &Grid, plan: &GoalPlan) {
    let cells = &plan.path_cells;
    assert_eq!(cells.first(), Some(&plan.start_cell));
    assert_eq!(cells.last(), Some(&plan.goal_cell));
    for c in cells {
        assert!(g.is_traversable(*c), "path cell {c:?} not traversable");
    }
    for s in cells.windows(2) {
        let (dc, dr) = (i64::from(s[1][0]) - i64::from(s[0][0]), i64::from(s[1][1]) - i64::from(s[0][1]));
        assert!(dc.abs() <= 1 && dr.abs() <= 1 && (dc, dr) != (0, 0), "step {s:?}");
        if dc != 0 && dr != 0 {
            assert!(
                g.is_traversable([s[1][0], s[0][1]]) && g.is_traversable([s[0][0], s[1][1]]),
                "corner cut at {s:?}"
            );
        }
    }
}

/// The fast planner (component labels + rings around the target + A*) against the reference
/// full-flood planner on 50 seeded random 200x200 grids: same goals, warnings, errors, path
/// costs and path lengths; valid paths.
#[test]
fn fast_planner_matches_reference_on_random_grids() {
    let mut rng = Rng(0x5eed_0007);
    let (mut ok, mut errors, mut unreachable, mut detours, mut moved_starts, mut standoffs) = (0, 0, 0, 0, 0, 0);
    for grid_no in 0..50 {
        let radius = [0.0, 0.05, 0.1, 0.25][grid_no % 4];
        let grid = random_grid(&mut rng, 200, radius);
        let params = PlannerParams {
            standoff_m: if rng.range(0, 2) == 0 { 0.0 } else { 0.3 },
            max_goal_distance_m: 0.2 + rng.unit() * 2.0,
            ..PlannerParams::default()
        };
        let planner = GoalPlanner::new(grid, params).unwrap();
        let g = planner.grid();
        let size_m = f64::from(g.width_cells()) * RES;
        // Reachability: the same cells as the full flood.
        let o = g.origin_xy_m();
        let start0 = Pose2D::new(o[0] + rng.unit() * size_m, o[1] + rng.unit() * size_m, 0.0);
        match (reference::flood(&planner, Some(start0)), planner.flood(Some(start0))) {
            (Ok(a), Ok(b)) => {
                assert_eq!(a.start_cell(), b.start_cell());
                assert_eq!(a.reachable_cells(), b.reachable_cells(), "grid {grid_no}");
                let n = (g.width_cells() * g.height_cells()) as usize;
                assert!(
                    (0..n).all(|i| a.is_reachable(i) == b.is_reachable(i)),
                    "grid {grid_no}: reachable sets differ"
                );
            }
            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
            (a, b) => panic!("grid {grid_no}: flood {a:?} vs {b:?}"),
        }
        for q in 0..12 {
            // Starts slightly outside the grid now and then (both must fail the same way).
            let start = Pose2D::new(
                o[0] - 0.2 + rng.unit() * (size_m + 0.4),
                o[1] - 0.2 + rng.unit() * (size_m + 0.4),
                rng.unit() * 6.0 - 3.0,
            );
            let (pa, pb) = (random_object_points(&mut rng, g), random_object_points(&mut rng, g));
            let (a, b) = (object(1, "a", &pa), object(2, "b", &pb));
            let kind = GoalKind::ALL[rng.range(0, 8) as usize];
            let objs: Vec<TargetObject<'_>> = if kind == GoalKind::GoBetween { vec![a, b] } else { vec![a] };
            let target = Target::new(kind, &objs).unwrap();
            let want = reference::plan(&planner, Some(start), &target);
            let got = planner.plan(Some(start), &target);
            match (&want, &got) {
                (Ok(w), Ok(p)) => {
                    let ctx = format!("grid {grid_no} query {q} {kind}");
                    assert_eq!(p.goal, w.goal, "{ctx}");
                    assert_eq!(p.goal_cell, w.goal_cell, "{ctx}");
                    assert_eq!(p.start_cell, w.start_cell, "{ctx}");
                    assert_eq!(p.target_xy_m, w.target_xy_m, "{ctx}");
                    assert_eq!(p.goal_to_target_m, w.goal_to_target_m, "{ctx}");
                    assert_eq!(p.goal_to_footprint_m, w.goal_to_footprint_m, "{ctx}");
                    assert_eq!(p.warnings, w.warnings, "{ctx}");
                    assert_eq!(reference::path_cost(&p.path_cells), reference::path_cost(&w.path_cells), "{ctx}");
                    assert!(
                        (p.path_length_m - w.path_length_m).abs() < 1e-9,
                        "{ctx}: {} vs {}",
                        p.path_length_m,
                        w.path_length_m
                    );
                    if kind != GoalKind::Face {
                        assert_valid_path(g, p);
                        let (s, e) = (p.start_cell, p.goal_cell);
                        let (dc, dr) = (s[0].abs_diff(e[0]), s[1].abs_diff(e[1]));
                        let free_space = 70 * u64::from(dc.max(dr)) + 29 * u64::from(dc.min(dr));
                        if reference::path_cost(&p.path_cells) > free_space {
                            detours += 1;
                        }
                        if p.warnings.iter().any(|w| w.contains("robot at")) {
                            moved_starts += 1;
                        }
                        if kind == GoalKind::GoNear || (kind == GoalKind::GoTo && planner.params().standoff_m > 0.0) {
                            standoffs += 1;
                        }
                    }
                    ok += 1;
                }
                (Err(w), Err(p)) => {
                    assert_eq!(p.to_string(), w.to_string(), "grid {grid_no} query {q}");
                    if matches!(p, PlanError::Unreachable(_)) {
                        unreachable += 1;
                    }
                    errors += 1;
                }
                (w, p) => panic!("grid {grid_no} query {q} {kind}: reference {w:?}, fast {p:?}"),
            }
        }
    }
    // The comparison exercised every branch (a generator change that made everything fail or
    // everything trivial would not pass silently).
    assert!(ok >= 200, "{ok} plans");
    assert!(unreachable >= 20, "{unreachable} unreachable");
    assert!(errors > unreachable, "other errors (start outside/blocked) too: {errors}");
    assert!(detours >= 50, "{detours} paths around obstacles");
    assert!(moved_starts >= 5, "{moved_starts} starts moved out of obstacles");
    assert!(standoffs >= 20, "{standoffs} plans with a standoff");
    println!("{ok} plans ({detours} detours, {moved_starts} moved starts, {standoffs} with a standoff), {errors} errors ({unreachable} unreachable)");
}

/// One reachability reused for several targets plans the same as planning each from scratch.
#[test]
fn reachability_is_reusable_across_targets() {
    let mut rng = Rng(42);
    let grid = random_grid(&mut rng, 120, 0.1);
    let planner = GoalPlanner::new(grid, PlannerParams::default()).unwrap();
    let o = planner.grid().origin_xy_m();
    let start = Some(Pose2D::new(o[0] + 3.0, o[1] + 3.0, 0.0));
    let reach = planner.flood(start).unwrap();
    assert!(reach.reachable_cells() > 0 && reach.reachable_cells() < 120 * 120);
    assert!(planner.component_count() >= 1);
    let mut compared = 0;
    for _ in 0..20 {
        let pts = random_object_points(&mut rng, planner.grid());
        let t = Target::go_to(object(5, "box", &pts));
        match (planner.plan_from(&reach, &t), planner.plan(start, &t)) {
            (Ok(a), Ok(b)) => {
                assert_eq!(a, b);
                compared += 1;
            }
            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
            (a, b) => panic!("{a:?} vs {b:?}"),
        }
    }
    assert!(compared >= 5, "{compared}");
}

/// A closet too small for go_near's standoff: both planners relax it the same way.
#[test]
fn relaxed_standoff_matches_reference() {
    let (w, h) = (30u32, 30u32);
    let mut cells = vec![CellState::Free; (w * h) as usize];
    // Walls of a 12x12 box around cells 10..22 (interior 10x10 cells = 0.5 m square).
    for t in 9..=22 {
        for (c, r) in [(9, t), (22, t), (t, 9), (t, 22)] {
            cells[(r * w + c) as usize] = CellState::Occupied;
        }
    }
    let grid = Grid::from_cells(w, h, RES, [0.0, 0.0], cells, 0.0).unwrap();
    let planner = GoalPlanner::new(grid, PlannerParams::default()).unwrap();
    let pts = [[0.8f32, 0.8, 0.5]];
    let target = Target::new(GoalKind::GoNear, &[object(3, "cup", &pts)]).unwrap();
    let start = Some(Pose2D::new(0.6, 0.6, 0.0));
    let got = planner.plan(start, &target).unwrap();
    let want = reference::plan(&planner, start, &target).unwrap();
    assert!(got.warnings.iter().any(|w| w.contains("standoff relaxed")), "{:?}", got.warnings);
    assert_eq!(got.warnings, want.warnings);
    assert_eq!(got.goal, want.goal);
    assert!((got.path_length_m - want.path_length_m).abs() < 1e-9);
    assert!(got.goal_to_footprint_m < 0.5);
    // Outside the closet the standoff holds (and the closet interior is another component).
    let outside = Some(Pose2D::new(0.2, 0.2, 0.0));
    assert!(planner.flood(outside).unwrap().reachable_cells() < 30 * 30 - 100);
    let far = Target::new(GoalKind::GoNear, &[object(4, "cup", &[[1.3f32, 0.2, 0.5]])]).unwrap();
    let p = planner.plan(outside, &far).unwrap();
    assert!(p.warnings.is_empty() && p.goal_to_footprint_m >= 0.5, "{p:?}");
    assert_eq!(p.goal, reference::plan(&planner, outside, &far).unwrap().goal);
}
