//! The online `map_builder` node end to end, in ground-truth mode: a synthetic bag played on DDS
//! (`o3dsim bag play`'s function) → `rgbd_ingest` → iceoryx2 → `map_builder`, saved through the
//! `~/save_map` service, the `~/save` topic and SIGTERM; the map must equal what
//! `o3dsim map build` makes of the same bag offline (instances, labels, centroids).
//! `/o3dsim/map_update` is read meanwhile by an independent peer, the Cyclone DDS subscriber
//! `tests/dds/topic_subscriber.py` (MapSnapshot written from its .msg): every update's bytes hash
//! to its sha256 field and decode to a map of its instance count, frames never go back, and the
//! last update is the offline map.
//! Opens DDS: `../shared/tools/netns-lo cargo test -p map_builder --features cli --test online`.
//! Needs the workspace binaries (`cargo build --workspace --bins`: `o3dsim`, `rgbd_ingest`).

#[path = "../../map_server/tests/cyclone_peer/mod.rs"]
mod cyclone_peer;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use o3dsim_kit::node::{NodeCtx, Ros};
use o3dsim_kit::params::RosArgs;
use o3dsim_kit::play::{play, PlayOptions};
use o3dsim_msgs::map::{Map, MapInstance};
use o3dsim_msgs::snapshot::sha256_hex;
use o3dsim_msgs::srv::{SaveMapRequest, SaveMapResponse};
use o3dsim_msgs::StringMsg;
use ros2_client::{Name, ServiceMapping, ServiceTypeName};

/// Frames of the synthetic bag (5 Hz): enough views for a dozen objects, a few seconds of play.
const FRAMES: usize = 30;
/// Largest centroid difference between the online and the offline map, m.
const CENTROID_TOL_M: f32 = 0.01;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().expect("repository root")
}

/// A workspace binary next to this test's `map_builder` (target/<profile>/NAME).
fn workspace_bin(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_map_builder")).with_file_name(name);
    assert!(
        p.is_file(),
        "{} is missing: build the workspace binaries first (`cargo build --workspace --bins`)",
        p.display()
    );
    p
}

/// A child process killed when dropped (a failing test leaves no node behind).
struct ChildGuard(Child, &'static str);

impl ChildGuard {
    /// SIGTERM, then wait up to `within` for the exit; the exit status when it exited.
    fn terminate(&mut self, within: Duration) -> Option<std::process::ExitStatus> {
        let _ = Command::new("kill").arg("-TERM").arg(self.0.id().to_string()).status();
        let end = Instant::now() + within;
        while Instant::now() < end {
            if let Ok(Some(status)) = self.0.try_wait() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }

    fn assert_running(&mut self) {
        if let Ok(Some(status)) = self.0.try_wait() {
            panic!("{} exited early: {status}", self.1);
        }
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

fn spawn(exe: &Path, name: &'static str, domain: u16, args: &[String]) -> ChildGuard {
    let child = Command::new(exe)
        .current_dir(repo_root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "info,rustdds=warn,ros2_client=warn".into()))
        .arg("--ros-args")
        .args(args)
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("spawning {}: {e}", exe.display()));
    ChildGuard(child, name)
}

fn o3dsim(args: &[&str]) -> String {
    let out =
        Command::new(workspace_bin("o3dsim")).current_dir(repo_root()).args(args).output().expect("running o3dsim");
    assert!(
        out.status.success(),
        "o3dsim {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Calls `/map_builder/save_map`, resending until answered (the first request may precede
/// discovery, and the node answers only once its models are loaded).
fn save_map(
    client: &ros2_client::Client<Ros<SaveMapRequest>, Ros<SaveMapResponse>>,
    path: &Path,
    timeout: Duration,
    node: &mut ChildGuard,
) -> SaveMapResponse {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        node.assert_running();
        let id = client
            .send_request(Ros(SaveMapRequest { path: path.display().to_string() }))
            .expect("send save_map request");
        let sent = Instant::now();
        while sent.elapsed() < Duration::from_secs(1) {
            if let Ok(Some((rid, Ros(resp)))) = client.receive_response() {
                if rid == id {
                    return resp;
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    panic!("no save_map response in {timeout:?}");
}

/// The online instance that stands for `off`: same label, nearest centroid.
fn counterpart<'a>(off: &MapInstance, online: &'a Map) -> Option<(&'a MapInstance, f32)> {
    online
        .instances
        .iter()
        .filter(|i| i.label == off.label)
        .map(|i| {
            let d = (0..3).map(|k| (i.centroid_m[k] - off.centroid_m[k]).powi(2)).sum::<f32>().sqrt();
            (i, d)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

fn sorted_labels(m: &Map) -> Vec<String> {
    let mut v: Vec<String> = m.instances.iter().map(|i| i.label.clone()).collect();
    v.sort();
    v
}

/// The same map as offline: instance count, labels, and every centroid within the tolerance.
fn assert_same_map(online: &Map, offline: &Map, what: &str) {
    assert_eq!(online.header.created.frames, offline.header.created.frames, "{what}: frames fused");
    assert_eq!(online.instances.len(), offline.instances.len(), "{what}: instance count");
    assert_eq!(sorted_labels(online), sorted_labels(offline), "{what}: labels");
    for off in &offline.instances {
        let (on, d) = counterpart(off, online).unwrap_or_else(|| panic!("{what}: no online {}", off.label));
        assert!(
            d <= CENTROID_TOL_M,
            "{what}: {} #{} centroid {:?} vs offline {:?} ({d:.4} m)",
            off.label,
            on.id,
            on.centroid_m,
            off.centroid_m
        );
        assert_eq!(on.num_detections, off.num_detections, "{what}: detections of {} #{}", off.label, on.id);
    }
    // The trajectory and the ray-carved free space are built online as offline.
    assert_eq!(online.trajectory.len(), offline.trajectory.len(), "{what}: trajectory poses");
    let free_cells = |m: &Map| m.free_space.as_ref().map(|f| f.free_frames.iter().filter(|n| **n > 0).count());
    let (on, off) = (free_cells(online), free_cells(offline));
    let (on, off) = (on.unwrap_or_else(|| panic!("{what}: no free space online")), off.expect("offline free space"));
    assert!(off > 0 && on.abs_diff(off) * 50 <= off, "{what}: {on} free cells online vs {off} offline");
}

/// Checks the `/o3dsim/map_update` messages the Cyclone peer heard (data saved to files) and
/// returns their maps, in order: version 0 and source `map_builder` (map_server numbers the
/// versions), frame `map`, a wall-clock stamp that never goes back, the bytes received hashing
/// to the sha256 field and decoding to a valid map of `num_instances` instances.
fn heard_updates(heard: &[cyclone_peer::Heard]) -> Vec<Map> {
    let mut maps = Vec::new();
    let mut last_stamp = (0, 0);
    for (n, h) in heard.iter().enumerate() {
        let m = &h.msg;
        assert_eq!((h.topic.as_str(), h.ty.as_str()), ("/o3dsim/map_update", "o3dsim_msgs/msg/MapSnapshot"));
        assert_eq!(m["version"].as_u64(), Some(0), "update {n}: {}", m["version"]);
        assert_eq!(m["source"].as_str(), Some("map_builder"), "update {n}");
        assert_eq!(m["header"]["frame_id"].as_str(), Some("map"), "update {n}");
        let stamp = (m["header"]["stamp"]["sec"].as_i64(), m["header"]["stamp"]["nanosec"].as_i64());
        let stamp = (stamp.0.expect("stamp.sec"), stamp.1.expect("stamp.nanosec"));
        assert!(stamp.0 > 1_600_000_000 && stamp >= last_stamp, "update {n}: stamp {stamp:?} after {last_stamp:?}");
        last_stamp = stamp;
        let file = m["data"]["file"].as_str().unwrap_or_else(|| panic!("update {n}: no data file in {}", m["data"]));
        let bytes = std::fs::read(file).unwrap_or_else(|e| panic!("update {n}: {file}: {e}"));
        let sha = sha256_hex(&bytes);
        assert_eq!(m["data"]["len"].as_u64(), Some(bytes.len() as u64), "update {n}: data length");
        assert_eq!(m["data"]["sha256"].as_str(), Some(sha.as_str()), "update {n}: the bytes the peer hashed");
        assert_eq!(m["sha256"].as_str(), Some(sha.as_str()), "update {n}: sha256 field vs the bytes received");
        let map = Map::from_bytes(&bytes, Path::new(file)).unwrap_or_else(|e| panic!("update {n}: not a map: {e}"));
        assert_eq!(m["num_instances"].as_u64(), Some(map.instances.len() as u64), "update {n}: num_instances");
        maps.push(map);
    }
    maps
}

#[test]
fn online_map_equals_offline_map_of_the_same_bag() {
    o3dsim_kit::testing::require_netns();
    let domain = o3dsim_kit::testing::test_domain_id();
    // NodeCtx reads the domain from the environment; this binary holds this one test only.
    std::env::set_var("ROS_DOMAIN_ID", domain.to_string());
    let root = repo_root();
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene");
    o3dsim(&["synth", "--seed", "3", "--frames", &FRAMES.to_string(), "-o", &scene.display().to_string()]);
    let bag = scene.join("scene.mcap");

    // Offline reference.
    let offline_path = dir.path().join("offline.o3dsim");
    let params = root.join("params/map_builder.yaml");
    let perception = root.join("params/perception.yaml");
    o3dsim(&[
        "map",
        "build",
        &bag.display().to_string(),
        "-o",
        &offline_path.display().to_string(),
        "--params",
        &params.display().to_string(),
        "--perception",
        &perception.display().to_string(),
        "--ground-truth",
    ]);
    let offline = Map::load(&offline_path).expect("offline map");
    assert!(
        offline.instances.len() >= 5,
        "the synthetic scene should give several instances, got {}",
        offline.instances.len()
    );
    assert_eq!(offline.header.created.frames as usize, FRAMES, "offline frames");

    // The map builder first (its models load; frames sent before it subscribes are lost).
    let service = format!("o3dsim/test_online_{}", std::process::id());
    let online_path = dir.path().join("online.o3dsim");
    let mut builder = spawn(
        Path::new(env!("CARGO_BIN_EXE_map_builder")),
        "map_builder",
        domain,
        &[
            "--params-file".into(),
            params.display().to_string(),
            "-p".into(),
            format!("map_path:={}", online_path.display()),
            "-p".into(),
            "ground_truth:=true".into(),
            "-p".into(),
            format!("iceoryx_service:={service}"),
            "-p".into(),
            format!("perception_params_file:={}", perception.display()),
            "-p".into(),
            "save_every_frames:=0".into(),
        ],
    );
    let mut ctx = NodeCtx::new("online_test", RosArgs::default()).expect("test node");
    let q = o3dsim_kit::qos::reliable();
    let client = ctx
        .ros_node()
        .create_client::<Ros<SaveMapRequest>, Ros<SaveMapResponse>>(
            ServiceMapping::Enhanced,
            &Name::parse("/map_builder/save_map").expect("service name"),
            &ServiceTypeName::new("o3dsim_msgs", "SaveMap"),
            q.clone(),
            q,
        )
        .expect("save_map client");
    // Readiness: the service answers once the node runs; nothing fused yet.
    let probe = dir.path().join("probe.o3dsim");
    let r = save_map(&client, &probe, Duration::from_secs(90), &mut builder);
    assert!(r.success, "{r:?}");
    let empty = Map::load(&probe).expect("probe map");
    assert_eq!((empty.instances.len(), empty.header.created.frames), (0, 0));

    // The independent peer on /o3dsim/map_update, a late joiner: the probe's update (latched)
    // first, then every update while the bag plays.
    let data_dir = dir.path().join("map_update");
    std::fs::create_dir(&data_dir).expect("peer data folder");
    let peer_args: Vec<String> = [
        "--sub",
        "/o3dsim/map_update=o3dsim_msgs/msg/MapSnapshot:latched",
        "--save-data",
        &data_dir.display().to_string(),
    ]
    .map(String::from)
    .to_vec();
    let updates = cyclone_peer::Listening::start(dir.path(), "map_update", domain, 300, &peer_args);
    let end = Instant::now() + Duration::from_secs(30);
    while updates.heard_so_far().is_empty() {
        assert!(Instant::now() < end, "the Cyclone peer heard no /o3dsim/map_update (the probe's, latched)");
        std::thread::sleep(Duration::from_millis(50));
    }

    let mut ingest = spawn(
        &workspace_bin("rgbd_ingest"),
        "rgbd_ingest",
        domain,
        &[
            "--params-file".into(),
            root.join("params/rgbd_ingest.yaml").display().to_string(),
            "-p".into(),
            format!("iceoryx_service:={service}"),
        ],
    );
    let opts = PlayOptions {
        rate: 1.0,
        wait_for_subscribers: Duration::from_secs(30),
        start_delay: Duration::from_millis(1500),
        ..PlayOptions::default()
    };
    let stats = play(&mut ctx, &bag, &opts, &o3dsim_kit::node::Shutdown::manual()).expect("bag play");
    assert_eq!(stats.skipped, 0, "{stats:?}");

    // Wait until every frame is fused (the saved map says how many).
    let end = Instant::now() + Duration::from_secs(60);
    let mut fused = 0u64;
    while Instant::now() < end {
        let r = save_map(&client, &probe, Duration::from_secs(30), &mut builder);
        assert!(r.success, "{r:?}");
        fused = Map::load(&probe).expect("probe map").header.created.frames;
        if fused as usize >= FRAMES {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    assert_eq!(fused as usize, FRAMES, "frames fused online");
    // A save request writes what the final map would be: already the offline map.
    assert_same_map(&Map::load(&probe).expect("probe map"), &offline, "save_map");
    // A bad target is refused with the reason, and the node keeps running.
    let r = save_map(&client, &dir.path().join("no/such/dir/x.o3dsim"), Duration::from_secs(30), &mut builder);
    assert!(!r.success && r.message.contains("no/such/dir"), "{r:?}");
    // Outside the maps folder (the folder of map_path), through a symlink, or with '..':
    // refused, nothing created or replaced, no temporary-file name in the reply.
    let outside = tempfile::tempdir().expect("temp dir");
    let victim = outside.path().join("victim.txt");
    std::fs::write(&victim, "keep").expect("victim");
    let link = dir.path().join("link.o3dsim");
    std::os::unix::fs::symlink(&victim, &link).expect("symlink");
    let dotdot = dir.path().join("..").join("escaped.o3dsim");
    for bad in [victim.clone(), link.clone(), dotdot.clone(), outside.path().join("new.o3dsim")] {
        let r = save_map(&client, &bad, Duration::from_secs(30), &mut builder);
        assert!(!r.success && !r.message.contains(".o3dsim-"), "{}: {r:?}", bad.display());
    }
    assert_eq!(std::fs::read_to_string(&victim).expect("victim"), "keep");
    assert!(std::fs::symlink_metadata(&link).expect("link").file_type().is_symlink());
    assert!(
        !outside.path().join("new.o3dsim").exists()
            && !dir.path().parent().expect("parent").join("escaped.o3dsim").exists()
    );

    // The ~/save topic (std_msgs/String path).
    let topic_path = dir.path().join("topic.o3dsim");
    let save_pub =
        ctx.publisher::<StringMsg>("/map_builder/save", o3dsim_kit::qos::reliable()).expect("save publisher");
    let end = Instant::now() + Duration::from_secs(20);
    while !topic_path.exists() && Instant::now() < end {
        save_pub.publish(StringMsg { data: topic_path.display().to_string() }).expect("publish save");
        std::thread::sleep(Duration::from_millis(500));
    }
    assert_same_map(&Map::load(&topic_path).expect("map saved on ~/save"), &offline, "~/save");

    // What the peer heard on /o3dsim/map_update: the probe's empty map first, updates every
    // publish_every_frames (10) while playing, frames never going back, the offline map last.
    // Under load a large last update can still be on its way (reliable, fragmented): give the
    // peer up to 60 s to hear the map of every frame before stopping it.
    let end = Instant::now() + Duration::from_secs(60);
    let heard_last = |h: &[cyclone_peer::Heard]| {
        h.last()
            .and_then(|h| h.msg["data"]["file"].as_str().map(PathBuf::from))
            .and_then(|f| Map::from_bytes(&std::fs::read(&f).ok()?, &f).ok())
            .is_some_and(|m| m.header.created.frames as usize == FRAMES)
    };
    while !heard_last(&updates.heard_so_far()) && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(500));
    }
    let heard = updates.stop();
    let maps = heard_updates(&heard);
    let frames: Vec<u64> = maps.iter().map(|m| m.header.created.frames).collect();
    eprintln!("/o3dsim/map_update heard by the Cyclone peer: frames {frames:?}");
    assert_eq!(frames.first(), Some(&0), "the probe's update first: {frames:?}");
    assert_eq!(maps[0].instances.len(), 0);
    assert!(frames.windows(2).all(|w| w[0] <= w[1]), "frames went back: {frames:?}");
    assert!(
        frames.iter().any(|f| *f > 0 && (*f as usize) < FRAMES && f % 10 == 0),
        "no update while playing: {frames:?}"
    );
    assert_eq!(frames.last(), Some(&(FRAMES as u64)), "{frames:?}");
    assert_same_map(maps.last().expect("updates"), &offline, "the last /o3dsim/map_update");

    // SIGTERM: a clean exit that writes the final map to map_path.
    let status = ingest.terminate(Duration::from_secs(10));
    assert!(status.is_some(), "rgbd_ingest did not exit on SIGTERM");
    let status = builder.terminate(Duration::from_secs(30)).expect("map_builder did not exit on SIGTERM");
    assert!(status.success(), "map_builder exit status {status}");
    let online = Map::load(&online_path).expect("final online map");
    assert_same_map(&online, &offline, "final map");
}
