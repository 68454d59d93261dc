//! Command → goal latency (issue 7, item 7), side by side:
//! - **baseline** (what the paper's code does per query): rebuild the top-down occupancy grid
//!   from the map's cloud and plan from scratch for every command, in process;
//! - **o3dsim, in process**: grid and planner prepared once, then parse → resolve → plan;
//! - **o3dsim over DDS**: `ros2 topic pub`-style command on `/o3dsim/command` → the goal received
//!   on `/goal_pose` from the real llm_bridge node (topic mode), across processes.
//!
//! Maps: a small test room, the demo map (`bags/demo/demo.o3dsim`, made by `./scripts/demo.sh`)
//! and any `O3DSIM_BENCH_MAPS=path=cmd1;cmd2,...` given. Opens DDS, so:
//! `cargo test -p llm_bridge --benches --no-run && ../shared/tools/netns-lo target/debug/deps/command_latency-*`
//! (or `cargo bench -p llm_bridge --bench command_latency` under netns-lo). `O3DSIM_BENCH_N`
//! (default 200) commands per map.

#[path = "../../map_server/tests/dds_common.rs"]
mod dds_common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use dds_common::*;
use goal_planner::{GoalPlanner, GoalPlannerNodeParams, Grid};
use llm_bridge::{
    CancelToken, ExecConfig, GridGoals, NavError, NavGoal, NavOutcome, Navigator, Resolver, RuleParser, StepContext,
    Viewpoint,
};
use o3dsim_msgs::map::Map;
use o3dsim_msgs::{CommandStatus, PoseStamped, StringMsg};

/// Percentile `p` (0..1) of sorted samples.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Median, p99 of `ms` (sorted in place).
fn stats(ms: &mut [f64]) -> (f64, f64) {
    ms.sort_by(f64::total_cmp);
    (percentile(ms, 0.5), percentile(ms, 0.99))
}

/// Arrives at once: the bench times goal generation, not driving.
struct Arrive;
impl Navigator for Arrive {
    fn navigate(&mut self, _g: &NavGoal, _c: &StepContext) -> Result<NavOutcome, NavError> {
        Ok(NavOutcome::Succeeded)
    }
}

/// One command through parse → resolve → plan; `Ok` when it produced a goal.
fn run(map: &Map, planner: &GoalPlanner, text: &str, viewer: &Viewpoint) -> bool {
    let (objects, _) = llm_bridge::scene_objects(map);
    let goals = GridGoals { planner: Some(planner), map, geometric: Default::default() };
    let cfg = ExecConfig { step_timeout_s: 5.0, update_viewer: true };
    llm_bridge::run_command(
        text,
        &RuleParser::default(),
        &objects,
        viewer,
        &Resolver::default(),
        &goals,
        &mut Arrive,
        &CancelToken::new(),
        &cfg,
        &mut |_| {},
    )
    .is_ok()
}

/// In-process timings (baseline, prepared) in ms per command.
fn in_process(map: &Map, commands: &[String], n: usize, viewer: &Viewpoint) -> (Vec<f64>, Vec<f64>) {
    let gp = GoalPlannerNodeParams::default();
    let (mut base, mut ours) = (Vec::new(), Vec::new());
    let prepared = GoalPlanner::new(Grid::from_map(map, &gp.grid).expect("grid"), gp.planner.clone()).expect("planner");
    for k in 0..n {
        let text = &commands[k % commands.len()];
        let t0 = Instant::now();
        let planner =
            GoalPlanner::new(Grid::from_map(map, &gp.grid).expect("grid"), gp.planner.clone()).expect("planner");
        assert!(run(map, &planner, text, viewer), "baseline: no goal for {text:?}");
        base.push(t0.elapsed().as_secs_f64() * 1e3);
        let t0 = Instant::now();
        assert!(run(map, &prepared, text, viewer), "no goal for {text:?}");
        ours.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    (base, ours)
}

/// Over DDS: command published → goal received, ms per command.
fn over_dds(map_path: &Path, commands: &[String], n: usize, start: [f64; 3], domain: u16) -> Vec<f64> {
    let mut bridge = spawn_node(
        env!("CARGO_BIN_EXE_llm_bridge"),
        "llm_bridge",
        domain,
        &node_args(
            "llm_bridge",
            map_path,
            &[
                "use_tf_start:=false",
                &format!("start_pose:=[{}, {}, {}]", start[0], start[1], start[2]),
                "nav2_mode:=topic",
            ],
        ),
    );
    let mut t = TestNode::new("bench", domain);
    let goals = t.sub::<PoseStamped>("/goal_pose", reliable());
    let status = t.sub::<CommandStatus>("/o3dsim/command_status", reliable());
    let cmd = t.publisher::<StringMsg>("/o3dsim/command", reliable());
    assert!(t.wait_matched(&cmd, Duration::from_secs(30)), "llm_bridge never subscribed /o3dsim/command");
    std::thread::sleep(Duration::from_millis(1000));
    let mut ms = Vec::with_capacity(n);
    for k in 0..n + 5 {
        let text = &commands[k % commands.len()];
        let t0 = Instant::now();
        cmd.publish(StringMsg { data: text.clone() }).expect("publish");
        wait_for(&goals, Duration::from_secs(5), |_| true).unwrap_or_else(|| panic!("no goal for {text:?}"));
        if k >= 5 {
            ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        // Let the command finish and drop its later goals (multi-step), so the next command
        // is timed to its own first goal.
        wait_for(&status, Duration::from_secs(5), |s| s.command == *text && s.state == CommandStatus::SUCCEEDED)
            .unwrap_or_else(|| panic!("{text:?} did not succeed"));
        std::thread::sleep(Duration::from_millis(5));
        while let Ok(Some(_)) = goals.take() {}
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(bridge.terminate(), "llm_bridge did not exit on SIGTERM");
    ms
}

fn main() {
    o3dsim_kit::testing::require_netns();
    let n: usize = std::env::var("O3DSIM_BENCH_N").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    let dir = tempfile::tempdir().expect("tempdir");
    let strs = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<String>>();
    let mut cases: Vec<(String, PathBuf, Vec<String>, [f64; 3])> = vec![(
        "test room (4 objects)".into(),
        write_map(dir.path(), "room.o3dsim", 4),
        strs(&["go to the sofa", "go to the table", "go near the sofa", "face the table"]),
        [3.0, 3.0, 0.0],
    )];
    let demo = repo_root().join("bags/demo/demo.o3dsim");
    // The README's command → goal figure is the demo row: a run without it says so, loudly.
    let mut skipped = Vec::new();
    if demo.is_file() {
        let cmds = strs(&[
            "go to the sofa",
            "go to the second chair from the left",
            "stop between the bed and the tv",
            "go to the bed, then face the tv",
        ]);
        cases.push(("demo room (bags/demo)".into(), demo, cmds, [3.70, 0.95, std::f64::consts::FRAC_PI_2]));
    } else {
        skipped.push(format!(
            "SKIPPED the demo room row (the README's command → goal figure): {} is absent; run ./scripts/demo.sh \
             first",
            demo.display()
        ));
    }
    for s in &skipped {
        eprintln!("{s}");
    }
    for spec in std::env::var("O3DSIM_BENCH_MAPS").unwrap_or_default().split(',').filter(|s| !s.is_empty()) {
        let (path, cmds) = spec.split_once('=').expect("O3DSIM_BENCH_MAPS entries are path=cmd1;cmd2");
        cases.push((
            path.to_string(),
            PathBuf::from(path),
            cmds.split(';').map(str::to_string).collect(),
            [0.0, 0.0, 0.0],
        ));
    }
    println!("command -> goal, n = {n} per map; ms p50 / p99");
    println!(
        "{:<28} {:>22} {:>22} {:>10} {:>22}",
        "map", "baseline (grid/query)", "o3dsim in process", "ratio", "o3dsim over DDS"
    );
    for (k, (name, path, cmds, start)) in cases.iter().enumerate() {
        let map = Map::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let viewer = Viewpoint { position: [start[0], start[1], 0.0], yaw_rad: start[2] };
        let (mut base, mut ours) = in_process(&map, cmds, n.min(50), &viewer);
        let mut dds = over_dds(path, cmds, n, *start, domain(40 + k as u16));
        let ((b50, b99), (o50, o99), (d50, d99)) = (stats(&mut base), stats(&mut ours), stats(&mut dds));
        println!(
            "{:<28} {:>10.2} / {:>9.2} {:>10.3} / {:>9.3} {:>9.0}x {:>10.2} / {:>9.2}",
            name,
            b50,
            b99,
            o50,
            o99,
            b50 / o50,
            d50,
            d99
        );
    }
    for s in &skipped {
        println!("{s}");
    }
}
