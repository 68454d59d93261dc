//! Free space and goals on a real map: livingroom1 (211 frames, `o3dsim bag import`) built with
//! the real CenterNet detector (`o3dsim map build --detector`). The map keeps the camera
//! trajectory and the free space its depth rays crossed, so the robot standing anywhere it
//! recorded gets a goal: from every 10th pose of the trajectory, "the chair" and "the tv" each
//! get a reachable goal within 1 m of the object's footprint, and no start is moved more than
//! 0.1 m. `o3dsim goal` without `--start` starts from the last pose; `o3dsim map render`
//! draws the picture. Needs the ONNX Runtime library (`ORT_DYLIB_PATH`) and the MiniLM model
//! (`O3DSIM_MINILM_DIR`), both set up by `scripts/test.sh`. What it counts is also the README's
//! free-space figures.

mod common;
mod figures;

use common::*;
use goal_planner::Grid;
use o3dsim_msgs::map::Map;
use serde_json::Value;

/// Runs `o3dsim goal` for `phrase` (from `start`, or the default start) and returns its JSON.
fn goal(map: &str, phrase: &str, start: Option<[f64; 3]>) -> Value {
    let s = start.map(|p| format!("{},{},{}", p[0], p[1], p[2]));
    let mut args = vec!["goal", map, phrase, "--json"];
    if let Some(s) = &s {
        args.extend(["--start", s.as_str()]);
    }
    let out = o3dsim(&args);
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("goal {args:?}: no JSON ({e}):\n{text}\n{}", String::from_utf8_lossy(&out.stderr)))
}

/// How far the planner moved the start (from its warnings; 0 when not moved), m.
fn moved_m(plan: &Value) -> f64 {
    plan["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .filter_map(|w| w.as_str())
        .filter_map(|w| w.split(" m away").next().filter(|_| w.contains(" m away")))
        .filter_map(|head| head.rsplit(' ').next().and_then(|d| d.parse::<f64>().ok()))
        .fold(0.0, f64::max)
}

/// Checks one answer: a goal for the expected label, within 1 m of the footprint, a path from
/// the start to it, the start moved by at most 0.1 m. Returns a description of the failure.
fn check(answer: &Value, label: &str) -> Result<(), String> {
    let plan = &answer["plan"];
    if plan.is_null() {
        return Err(format!("no goal: {}", answer["error"]));
    }
    let best = &answer["queries"][0]["ranked"][0];
    if best["label"] != label {
        return Err(format!("ranked {} first", best["label"]));
    }
    let fp = plan["goal_to_footprint_m"].as_f64().unwrap_or(f64::INFINITY);
    if fp > 1.0 {
        return Err(format!("goal {fp:.2} m from the footprint"));
    }
    let cells = plan["path_cells"].as_array().map_or(0, Vec::len);
    if cells == 0 || plan["path_cells"][cells - 1] != plan["goal_cell"] {
        return Err("no path to the goal cell".into());
    }
    let moved = moved_m(plan);
    if moved > 0.1 {
        return Err(format!("start moved {moved:.2} m: {}", plan["warnings"]));
    }
    Ok(())
}

#[test]
fn livingroom1_every_trajectory_pose_gets_goals_for_the_chair_and_the_tv() {
    let src = shared_data("livingroom1");
    let root = repo_root();
    let perception = root.join("params/perception.yaml").display().to_string();
    let params = root.join("params/map_builder.yaml").display().to_string();
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("livingroom1.mcap").display().to_string();
    let map_path = dir.path().join("livingroom1.o3dsim").display().to_string();
    o3dsim_ok(&["bag", "import", src.to_str().expect("utf-8 path"), "-o", &bag]);
    o3dsim_ok(&["map", "build", &bag, "-o", &map_path, "--detector", "--perception", &perception, "--params", &params]);

    let map = Map::load(&map_path).expect("map");
    assert_eq!((map.header.format_major, map.header.format_minor), (1, 1));
    assert_eq!(map.trajectory.len(), 211, "one pose per fused frame");
    let free = map.free_space.as_ref().expect("ray-carved free space");
    let carved = free.free_frames.iter().filter(|n| **n > 0).count();
    assert!(carved > 1000, "only {carved} cells carved");

    // The grid with and without what the map builder observed (the latter: a 1.0 map).
    let gp = goal_planner::GoalPlannerNodeParams::from_ros_yaml(
        &std::fs::read_to_string(root.join("params/goal_planner.yaml")).expect("params"),
        "goal_planner",
    )
    .expect("goal_planner params");
    let grid = Grid::from_map(&map, &gp.grid).expect("grid");
    let before = Grid::from_points(&map.scene.points_m, &gp.grid).expect("grid");
    let (a, b) = (grid.stats(), before.stats());
    println!(
        "grid before: {}x{} cells, {} free, {} unknown, {} occupied; after: {}x{} cells, {} free ({} by rays, {} by \
         the trajectory), {} unknown, {} occupied ({} by footprints)",
        before.width_cells(),
        before.height_cells(),
        b.cells_free,
        b.cells_unknown,
        b.cells_occupied,
        grid.width_cells(),
        grid.height_cells(),
        a.cells_free,
        a.cells_ray_free,
        a.cells_trajectory_free,
        a.cells_unknown,
        a.cells_occupied,
        a.cells_footprint_occupied
    );
    assert!(a.cells_free > b.cells_free + 500, "observed free space adds too little");
    // Rays never clear an obstacle: every cell occupied before is occupied after.
    for i in (0..before.cells().len()).filter(|i| before.cells()[*i] == goal_planner::CellState::Occupied) {
        let xy = before.cell_center_m(before.cell_of_index(i));
        let cell = grid.cell_of(xy[0], xy[1]).expect("the grid only grew");
        assert_eq!(grid.state(cell), goal_planner::CellState::Occupied, "({:.2}, {:.2}) cleared", xy[0], xy[1]);
    }
    let mut traversable = 0;
    for (k, p) in map.trajectory.iter().enumerate() {
        let xy = p.xy_m();
        let cell = grid.cell_of(xy[0], xy[1]).unwrap_or_else(|| panic!("pose {k} outside the grid"));
        assert_ne!(grid.state(cell), goal_planner::CellState::Occupied, "pose {k} in an obstacle");
        traversable += usize::from(grid.is_traversable(cell));
    }
    println!("{traversable} of {} trajectory poses stand on traversable cells", map.trajectory.len());

    // From every 10th pose, both objects.
    let mut failures = Vec::new();
    let mut n = 0;
    for (k, p) in map.trajectory.iter().enumerate().step_by(10) {
        let xy = p.xy_m();
        for (phrase, label) in [("the chair", "chair"), ("the tv", "tv")] {
            n += 1;
            let answer = goal(&map_path, phrase, Some([xy[0], xy[1], p.heading_yaw_rad()]));
            if let Err(e) = check(&answer, label) {
                failures.push(format!("pose {k} ({:.2}, {:.2}) \"{phrase}\": {e}", xy[0], xy[1]));
            }
        }
    }
    println!("{} of {n} queries from every 10th pose get a goal, the start moved at most 0.1 m", n - failures.len());
    assert!(failures.is_empty(), "{} of {n} failed:\n{}", failures.len(), failures.join("\n"));
    figures::check_all(&[
        ("free_space.grid_before", format!("{}x{}", before.width_cells(), before.height_cells())),
        ("free_space.grid_after", format!("{}x{}", grid.width_cells(), grid.height_cells())),
        ("free_space.free_before", b.cells_free.to_string()),
        ("free_space.free_after", a.cells_free.to_string()),
        ("free_space.free_by_rays", a.cells_ray_free.to_string()),
        ("free_space.free_by_trajectory", a.cells_trajectory_free.to_string()),
        ("free_space.unknown_before", b.cells_unknown.to_string()),
        ("free_space.unknown_after", a.cells_unknown.to_string()),
        ("free_space.traversable_poses", format!("{traversable}/{}", map.trajectory.len())),
        ("free_space.goals", format!("{}/{n}", n - failures.len())),
    ]);

    // Without --start: the last trajectory pose, not (0, 0).
    let answer = goal(&map_path, "the chair", None);
    assert_eq!(answer["start_source"], "the map's last trajectory pose");
    let last = map.trajectory.last().expect("pose").xy_m();
    let start =
        [answer["start"]["x_m"].as_f64().unwrap_or(f64::NAN), answer["start"]["y_m"].as_f64().unwrap_or(f64::NAN)];
    assert!((start[0] - last[0]).abs() < 1e-6 && (start[1] - last[1]).abs() < 1e-6, "{start:?} vs {last:?}");
    check(&answer, "chair").unwrap_or_else(|e| panic!("default start: {e}"));

    // The picture: `map render` and `goal --png`, scaled up for this small map.
    let png = dir.path().join("top.png");
    let out = o3dsim_ok(&["map", "render", &map_path, "-o", png.to_str().expect("utf-8")]);
    let img = image::open(&png).expect("png").to_rgb8();
    assert!(img.width().max(img.height()) >= 800, "{out}");
    let goal_png = dir.path().join("goal.png");
    o3dsim_ok(&["goal", &map_path, "the tv", "--png", goal_png.to_str().expect("utf-8")]);
    let img = image::open(&goal_png).expect("png").to_rgb8();
    assert!(img.pixels().any(|p| p.0 == [220, 20, 30]), "no goal marker in the picture");
}
