//! Latency benchmark across processes: a command published on `/o3dsim/command` → the goal
//! received on `/goal_pose` (llm_bridge node in `topic` mode: parse, resolve, grid planning,
//! publish), p50 / p99 over `O3DSIM_BENCH_N` (default 200) commands. Prints the figures.
//! Opens DDS: `../shared/tools/netns-lo cargo test --release -p llm_bridge --test dds_bench -- --nocapture`.

#[path = "../../map_server/tests/dds_common.rs"]
mod dds_common;

use std::time::{Duration, Instant};

use dds_common::*;
use o3dsim_msgs::{PoseStamped, StringMsg};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

#[test]
fn command_to_goal_latency() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(5);
    let n: usize = std::env::var("O3DSIM_BENCH_N").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let mut bridge = spawn_node(
        env!("CARGO_BIN_EXE_llm_bridge"),
        "llm_bridge",
        domain,
        &[
            "--params-file".into(),
            repo_root().join("params/llm_bridge.yaml").display().to_string(),
            "-p".into(),
            format!("map_path:={}", map.display()),
            "-p".into(),
            "use_tf_start:=false".into(),
            "-p".into(),
            "start_pose:=[3.0, 3.0, 0.0]".into(),
            "-p".into(),
            "nav2_mode:=topic".into(),
        ],
    );
    let mut t = TestNode::new("bench", domain);
    let goals = t.sub::<PoseStamped>("/goal_pose", reliable());
    let cmd = t.publisher::<StringMsg>("/o3dsim/command", reliable());
    assert!(t.wait_matched(&cmd, Duration::from_secs(20)), "llm_bridge never subscribed /o3dsim/command");
    std::thread::sleep(Duration::from_millis(1000));
    let commands = ["go to the sofa", "go to the table", "go near the sofa", "face the table"];
    let mut ms = Vec::with_capacity(n);
    for k in 0..n + 5 {
        let t0 = Instant::now();
        cmd.publish(StringMsg { data: commands[k % commands.len()].into() }).expect("publish");
        wait_for(&goals, Duration::from_secs(5), |_| true).unwrap_or_else(|| panic!("no goal for command {k}"));
        if k >= 5 {
            ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    ms.sort_by(f64::total_cmp);
    let (p50, p99, max) = (percentile(&ms, 0.5), percentile(&ms, 0.99), ms[ms.len() - 1]);
    println!("command -> /goal_pose over DDS (llm_bridge, topic mode), n = {n}: p50 {p50:.2} ms, p99 {p99:.2} ms, max {max:.2} ms");
    assert!(p99 < 1000.0, "p99 {p99:.1} ms");
    assert!(bridge.terminate(), "llm_bridge did not exit on SIGTERM");
}
