//! The map_server node's ROS 2 parameters and sim time, met by independent Cyclone DDS peers
//! (PyPI `cyclonedds`, types written from the rcl_interfaces and rosgraph_msgs definitions):
//! `tests/dds/param_client.py` asks `~/list_parameters`, `~/get_parameters`,
//! `~/get_parameter_types`, `~/describe_parameters` and `~/set_parameters` (ros2-client serves
//! them in the enhanced mapping), and `tests/dds/clock_publisher.py` publishes `/clock`.
//! Opens DDS: `../shared/tools/netns-lo cargo test --workspace --exclude o3dsim_fuzz --test dds_params`.

#[path = "dds_common.rs"]
mod dds_common;

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use dds_common::*;
use o3dsim_msgs::{InstanceArray, OccupancyGrid};

/// `tests/dds/<name>` of this repository.
fn script(name: &str) -> PathBuf {
    repo_root().join("tests/dds").join(name)
}

/// `param_client.py --domain DOMAIN ARGS...`: the reply's JSON object; panics (with the
/// script's output) when it gets no reply.
fn param(domain: u16, args: &[&str]) -> serde_json::Value {
    let out = Command::new("python3")
        .arg(script("param_client.py"))
        .args(["--domain", &domain.to_string(), "--timeout-s", "30"])
        .args(args)
        .output()
        .expect("python3 tests/dds/param_client.py (pip install cyclonedds)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "param_client.py {args:?} failed ({}):\n{stdout}\n{stderr}", out.status);
    let line = stdout.lines().last().unwrap_or_else(|| panic!("param_client.py {args:?} printed nothing"));
    let v: serde_json::Value =
        serde_json::from_str(line).unwrap_or_else(|e| panic!("param_client.py line {line:?}: {e}"));
    eprintln!("param_client {args:?}: {v}");
    v
}

/// The one result of a `set` reply: (successful, reason).
fn set_result(v: &serde_json::Value) -> (bool, String) {
    let r = &v["results"][0];
    (
        r["successful"].as_bool().unwrap_or_else(|| panic!("no result in {v}")),
        r["reason"].as_str().unwrap_or_default().to_string(),
    )
}

/// `{"type": t, "value": v}` of parameter `name` in a `get` reply.
fn got(v: &serde_json::Value, name: &str) -> (u64, serde_json::Value) {
    let p = &v["values"][name];
    (p["type"].as_u64().unwrap_or_else(|| panic!("{name} in {v}")), p["value"].clone())
}

/// map_server on `domain` serving a 4-instance test map, with `extra` `-p` arguments.
fn start_map_server(domain: u16, map: &std::path::Path, extra: &[&str]) -> ChildGuard {
    let mut args = vec![
        "--params-file".to_string(),
        repo_root().join("params/map_server.yaml").display().to_string(),
        "-p".into(),
        format!("map_path:={}", map.display()),
    ];
    for e in extra {
        args.push("-p".into());
        args.push((*e).to_string());
    }
    spawn_node(env!("CARGO_BIN_EXE_map_server"), "map_server", domain, &args)
}

#[test]
fn independent_client_lists_gets_and_sets_parameters() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(14);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let mut server = start_map_server(domain, &map, &[]);
    let mut t = TestNode::new("param_test_listener", domain);
    let instances = t.sub::<InstanceArray>("/o3dsim/instances", latched());
    let grids = t.sub::<OccupancyGrid>(map_server::GRID_TOPIC, latched());
    let first = wait_for(&instances, Duration::from_secs(20), |_| true).expect("the map served");
    assert_eq!(first.header.frame_id, "map");

    // list: every field of MapServerParams, flat, plus the given service_mapping and use_sim_time.
    let l = param(domain, &["list"]);
    let names: Vec<&str> = l["names"].as_array().expect("names").iter().filter_map(|n| n.as_str()).collect();
    for n in [
        "map_path",
        "maps_dir",
        "max_map_bytes",
        "frame_id",
        "publish_inflated_grid",
        "markers.box_alpha",
        "grid.resolution_m",
        "grid.min_obstacle_points",
        "grid.occupy_instance_footprints",
        "service_mapping",
        "use_sim_time",
    ] {
        assert!(names.contains(&n), "{n} not listed: {names:?}");
    }
    let prefixes: Vec<&str> = l["prefixes"].as_array().expect("prefixes").iter().filter_map(|n| n.as_str()).collect();
    assert!(prefixes.contains(&"grid") && prefixes.contains(&"markers"), "{prefixes:?}");

    // get and types: each with its ROS type (rcl_interfaces/ParameterType) and effective value.
    let g = param(
        domain,
        &["get", "frame_id", "grid.resolution_m", "grid.min_obstacle_points", "publish_inflated_grid", "use_sim_time"],
    );
    assert_eq!(got(&g, "frame_id"), (4, serde_json::json!("map")));
    assert_eq!(got(&g, "grid.resolution_m"), (3, serde_json::json!(0.05)));
    assert_eq!(got(&g, "grid.min_obstacle_points"), (2, serde_json::json!(1)));
    assert_eq!(got(&g, "publish_inflated_grid"), (1, serde_json::json!(false)));
    assert_eq!(got(&g, "use_sim_time"), (1, serde_json::json!(false)));
    let ty = param(domain, &["types", "frame_id", "grid.resolution_m", "no_such_param"]);
    assert_eq!(ty["types"], serde_json::json!({"frame_id": 4, "grid.resolution_m": 3, "no_such_param": 0}));
    let d = param(domain, &["describe", "grid.resolution_m"]);
    assert_eq!(d["descriptors"][0]["name"], "grid.resolution_m");
    assert_eq!(d["descriptors"][0]["type"], 3);

    // A safe set is accepted, reads back, and the map is served again built with it.
    let s = param(domain, &["set", "frame_id", "world"]);
    assert_eq!(set_result(&s), (true, String::new()), "{s}");
    assert_eq!(got(&param(domain, &["get", "frame_id"]), "frame_id"), (4, serde_json::json!("world")));
    let again = wait_for(&instances, Duration::from_secs(20), |m| m.header.frame_id == "world")
        .expect("the map served again in frame 'world'");
    assert_eq!(again.instances.len(), 4);
    let s = param(domain, &["set", "grid.resolution_m", "0.1"]);
    assert_eq!(set_result(&s), (true, String::new()), "{s}");
    let g = wait_for(&grids, Duration::from_secs(20), |g| (g.info.resolution - 0.1).abs() < 1e-6)
        .expect("a grid at the new resolution");
    assert_eq!(g.header.frame_id, "world");

    // Read at start only: refused with the reason, value unchanged.
    let s = param(domain, &["set", "map_path", "other.o3dsim"]);
    let (ok, why) = set_result(&s);
    assert!(!ok && why.contains("read-only") && why.contains("map_path"), "{s}");
    let want = map.display().to_string();
    assert_eq!(got(&param(domain, &["get", "map_path"]), "map_path"), (4, serde_json::json!(want)));
    // A settable name with a value its field cannot hold: refused by type, or by the struct.
    let (ok, why) = set_result(&param(domain, &["set", "grid.resolution_m", "fine"]));
    assert!(!ok && why.to_lowercase().contains("type"), "{why}");
    let (ok, why) = set_result(&param(domain, &["set", "grid.min_obstacle_points", "-1"]));
    assert!(!ok && why.contains("grid.min_obstacle_points"), "{why}");
    assert_eq!(got(&param(domain, &["get", "grid.min_obstacle_points"]), "grid.min_obstacle_points").1, 1);
    // Unknown: refused.
    let (ok, why) = set_result(&param(domain, &["set", "no_such_param", "1"]));
    assert!(!ok && why.contains("no_such_param"), "{why}");

    assert!(server.0.try_wait().expect("map_server status").is_none(), "map_server exited");
    assert!(server.terminate(), "map_server did not exit on SIGTERM");
}

#[test]
fn under_use_sim_time_the_map_is_stamped_with_the_played_clock() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(15);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 2);
    // Sim time 1000.25 s: far from the wall clock (2020s: ~1.7e9 s).
    const SIM_NS: i64 = 1_000_250_000_000;
    let clock = Command::new("python3")
        .arg(script("clock_publisher.py"))
        .args(["--domain", &domain.to_string(), "--sec", "1000", "--nanosec", "250000000", "--duration-s", "120"])
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("python3 tests/dds/clock_publisher.py (pip install cyclonedds)");
    let mut clock = ChildGuard(clock, "clock_publisher");
    let mut server = start_map_server(domain, &map, &["use_sim_time:=true"]);
    let mut t = TestNode::new("sim_time_listener", domain);
    let instances = t.sub::<InstanceArray>("/o3dsim/instances", latched());
    let grids = t.sub::<OccupancyGrid>(map_server::GRID_TOPIC, latched());
    assert_eq!(got(&param(domain, &["get", "use_sim_time"]), "use_sim_time"), (1, serde_json::json!(true)));

    let stamp_ns = |s: &o3dsim_msgs::Time| i64::from(s.sec) * 1_000_000_000 + i64::from(s.nanosec);
    // The map served at start may precede the first /clock message (then stamped 0, as rclcpp
    // does). Serve it again (a frame_id change) until a version is stamped after the clock came:
    // every stamp is 0 or the sim time, never the wall clock.
    let mut stamped = None;
    for i in 0..10 {
        let frame = format!("sim{i}");
        let (ok, why) = set_result(&param(domain, &["set", "frame_id", &frame]));
        assert!(ok, "{why}");
        let m = wait_for(&instances, Duration::from_secs(20), |m| m.header.frame_id == frame)
            .unwrap_or_else(|| panic!("the map served again in frame {frame}"));
        let ns = stamp_ns(&m.header.stamp);
        assert!(ns == 0 || ns == SIM_NS, "stamp {ns} ns is neither 0 (no clock yet) nor the sim time {SIM_NS}");
        if ns == SIM_NS {
            stamped = Some(frame);
            break;
        }
    }
    let frame = stamped.expect("no map stamped with the /clock time after 10 versions");
    let g = wait_for(&grids, Duration::from_secs(20), |g| g.header.frame_id == frame).expect("grid of that version");
    assert_eq!(stamp_ns(&g.header.stamp), SIM_NS);

    assert!(server.0.try_wait().expect("map_server status").is_none(), "map_server exited");
    assert!(clock.0.try_wait().expect("clock_publisher status").is_none(), "clock_publisher exited");
    assert!(server.terminate(), "map_server did not exit on SIGTERM");
}
