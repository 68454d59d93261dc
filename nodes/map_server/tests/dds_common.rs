//! Shared helpers of the query-side DDS tests (map_server, clip_query, goal_planner,
//! llm_bridge): a small test map, node processes that die with the test, and a test-side DDS
//! node on its own domain. Included by the other crates' `tests/dds*.rs` with
//! `#[path = "../../map_server/tests/dds_common.rs"] mod dds_common;`.
//! Everything here opens DDS only inside tests that first call `require_netns()`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use o3dsim_kit::qos;
use o3dsim_msgs::map::{Aabb3, Map, MapInstance, Obb3, SceneCloud};
use o3dsim_msgs::RosMessage;
use ros2_client::{Context, ContextOptions, Name, NodeName, NodeOptions};

/// ros2-client's `Message` for an o3dsim serde type (a local newtype, for the orphan rule).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
pub struct Ros<T>(pub T);
impl<T: serde::Serialize + serde::de::DeserializeOwned> ros2_client::Message for Ros<T> {}

/// Repository root.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A distinct domain per test of this process (`offset` 0..20).
pub fn domain(offset: u16) -> u16 {
    let base = o3dsim_kit::testing::test_domain_id();
    10 + (base.saturating_sub(10) + offset * 7) % 220
}

const RES: f32 = 0.05;

/// Points filling a box footprint at heights 0.2..0.8 m.
fn block(cx: f32, cy: f32, hx: f32, hy: f32) -> Vec<[f32; 3]> {
    let mut pts = Vec::new();
    let mut x = cx - hx + 0.025;
    while x < cx + hx {
        let mut y = cy - hy + 0.025;
        while y < cy + hy {
            for z in [0.2f32, 0.5, 0.8] {
                pts.push([x, y, z]);
            }
            y += RES;
        }
        x += RES;
    }
    pts
}

/// One instance: a 0.4 m (0.8 m for the sofa) box of points.
fn instance(id: u32, label: &str, cx: f32, cy: f32, hx: f32, hy: f32) -> MapInstance {
    let points_m = block(cx, cy, hx, hy);
    MapInstance {
        id,
        label: label.into(),
        label_histogram: [(label.to_string(), 4)].into_iter().collect(),
        num_detections: 4,
        colors_rgb8: vec![[200, 50, 50]; points_m.len()],
        points_m,
        centroid_m: [cx, cy, 0.5],
        aabb: Aabb3 { min_m: [cx - hx, cy - hy, 0.2], max_m: [cx + hx, cy + hy, 0.8] },
        obb: Obb3 { center_m: [cx, cy, 0.5], half_extents_m: [hx, hy, 0.3], yaw_rad: 0.0 },
        embeddings: Default::default(),
        sources: Vec::new(),
    }
}

/// A 6 m x 5 m room, floor at z = 0, with two chairs, a sofa and a table (no embeddings, so
/// phrases are matched by label words). Instance 1: chair at (1, 4); 2: chair at (4, 4);
/// 3: sofa at (4.5, 1); 4: table at (2, 2).
pub fn test_map(n_instances: usize) -> Map {
    let all = vec![
        instance(1, "chair", 1.0, 4.0, 0.2, 0.2),
        instance(2, "chair", 4.0, 4.0, 0.2, 0.2),
        instance(3, "sofa", 4.5, 1.0, 0.8, 0.4),
        instance(4, "table", 2.0, 2.0, 0.4, 0.3),
    ];
    let instances: Vec<MapInstance> = all.into_iter().take(n_instances).collect();
    let mut scene = SceneCloud { voxel_size_m: RES, ..SceneCloud::default() };
    for i in 0..120 {
        for j in 0..100 {
            scene.points_m.push([0.025 + RES * i as f32, 0.025 + RES * j as f32, 0.0]);
            scene.colors_rgb8.push([120, 120, 120]);
        }
    }
    for inst in &instances {
        scene.points_m.extend_from_slice(&inst.points_m);
        scene.colors_rgb8.extend_from_slice(&inst.colors_rgb8);
    }
    Map { instances, scene, ..Map::default() }
}

/// Writes `test_map(n)` to `dir/name`.
pub fn write_map(dir: &Path, name: &str, n: usize) -> PathBuf {
    let p = dir.join(name);
    test_map(n).save_atomic(&p).expect("writing the test map");
    p
}

/// A child process killed (SIGTERM, then SIGKILL) when dropped.
pub struct ChildGuard(pub Child, pub &'static str);

impl ChildGuard {
    /// Sends SIGTERM and waits up to 5 s; returns whether it exited by itself.
    pub fn terminate(&mut self) -> bool {
        let _ = Command::new("kill").arg("-TERM").arg(self.0.id().to_string()).status();
        let end = Instant::now() + Duration::from_secs(5);
        while Instant::now() < end {
            if let Ok(Some(_)) = self.0.try_wait() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// `--ros-args` of a node serving `map` with its own `params/<params>.yaml` and the `-p`
/// overrides `overrides` (`name:=value` each).
pub fn node_args(params: &str, map: &Path, overrides: &[&str]) -> Vec<String> {
    let mut args = vec![
        "--params-file".into(),
        repo_root().join(format!("params/{params}.yaml")).display().to_string(),
        "-p".into(),
        format!("map_path:={}", map.display()),
    ];
    for o in overrides {
        args.push("-p".into());
        args.push((*o).to_string());
    }
    args
}

/// `--ros-args` of a node serving `map` in the cyclone service mapping, with its own
/// `params/<params>.yaml`.
pub fn cyclone_map_args(params: &str, map: &Path) -> Vec<String> {
    node_args(params, map, &["service_mapping:=cyclone"])
}

/// The statuses of command `id` heard on `sub` until a final state (or `timeout`).
pub fn until_final(
    sub: &ros2_client::Subscription<o3dsim_msgs::CommandStatus>,
    id: u64,
    timeout: Duration,
) -> Vec<o3dsim_msgs::CommandStatus> {
    use o3dsim_msgs::CommandStatus;
    let end = Instant::now() + timeout;
    let mut out = Vec::new();
    while let Some(s) = wait_for(sub, end.saturating_duration_since(Instant::now()), |s| s.command_id == id) {
        let done = ![CommandStatus::RECEIVED, CommandStatus::PARSED, CommandStatus::EXECUTING].contains(&s.state);
        out.push(s);
        if done {
            break;
        }
    }
    out
}

/// Starts a node binary on `domain` with `--ros-args` + `args`.
pub fn spawn_node(bin: &str, name: &'static str, domain: u16, args: &[String]) -> ChildGuard {
    let mut cmd = Command::new(bin);
    cmd.env("ROS_DOMAIN_ID", domain.to_string())
        .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "info".into()))
        .arg("--ros-args")
        .args(args)
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit());
    ChildGuard(cmd.spawn().unwrap_or_else(|e| panic!("spawning {bin}: {e}")), name)
}

/// A test-side ROS 2 node on an explicit domain.
pub struct TestNode {
    /// The ros2-client node (spinner running).
    pub node: ros2_client::Node,
    /// Its context.
    pub context: Context,
}

impl TestNode {
    /// A node named `name` on `domain`.
    pub fn new(name: &str, domain: u16) -> TestNode {
        o3dsim_kit::testing::require_netns();
        let context = Context::with_options(ContextOptions::new().domain_id(domain)).expect("DDS participant");
        let mut node =
            context.new_node(NodeName::new("/", name).expect("node name"), NodeOptions::new()).expect("node");
        let spinner = node.spinner().expect("spinner");
        std::thread::spawn(move || {
            let _ = smol::block_on(spinner.spin());
        });
        TestNode { node, context }
    }

    fn topic<T: RosMessage>(&mut self, topic: &str, q: &ros2_client::QosProfile) -> ros2_client::dds::rustdds::Topic {
        let name = Name::parse(topic).expect("topic name");
        let ty = o3dsim_kit::node::message_type_name::<T>().expect("type name");
        self.node.create_topic(&name, ty, q).expect("topic")
    }

    /// A subscription on `topic`.
    pub fn sub<T: RosMessage + 'static>(
        &mut self,
        topic: &str,
        q: ros2_client::QosProfile,
    ) -> ros2_client::Subscription<T> {
        let t = self.topic::<T>(topic, &q);
        self.node.create_subscription::<T>(&t, Some(q)).expect("subscription")
    }

    /// A publisher on `topic`.
    pub fn publisher<T: RosMessage>(&mut self, topic: &str, q: ros2_client::QosProfile) -> ros2_client::Publisher<T> {
        let t = self.topic::<T>(topic, &q);
        self.node.create_publisher::<T>(&t, Some(q)).expect("publisher")
    }

    /// Waits until `publ` has matched a subscription (discovery), up to `timeout`.
    pub fn wait_matched<T: serde::Serialize>(&self, publ: &ros2_client::Publisher<T>, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if publ.get_subscription_count(&self.node) > 0 {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }
}

/// The first message on `sub` that satisfies `pred`, within `timeout`.
pub fn wait_for<T: 'static + serde::de::DeserializeOwned>(
    sub: &ros2_client::Subscription<T>,
    timeout: Duration,
    mut pred: impl FnMut(&T) -> bool,
) -> Option<T> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        match sub.take() {
            Ok(Some((m, _))) => {
                if pred(&m) {
                    return Some(m);
                }
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(2)),
            Err(e) => panic!("subscription: {e:?}"),
        }
    }
    None
}

/// Latched (transient-local) QoS, as the map server offers.
pub fn latched() -> ros2_client::QosProfile {
    qos::latched()
}

/// Reliable QoS.
pub fn reliable() -> ros2_client::QosProfile {
    qos::reliable()
}

#[test]
fn test_map_round_trips() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write_map(dir.path(), "t.o3dsim", 4);
    let m = Map::load(&p).expect("load");
    assert_eq!(m.instances.len(), 4);
    assert_eq!(m.instances[2].label, "sofa");
    assert_eq!(m.scene.points_m.len(), 120 * 100 + m.instances.iter().map(|i| i.points_m.len()).sum::<usize>());
}
