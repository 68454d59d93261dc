//! `o3dsim bag play` (the kit's play function) between two independent ends: a rosbag2 MCAP
//! written by `rosbags` (`tests/python/write_sensor_bag.py`: Kinect-like images, camera info,
//! TF, with offered QoS profiles) is played, and the Cyclone DDS subscriber
//! `tests/dds/topic_subscriber.py` (types from the ROS 2 .msg definitions) reads
//! `/rgb/image_raw`, `/depth_to_rgb/image_raw`, `/rgb/camera_info` (best effort, as recorded),
//! `/tf`, `/tf_static` (transient local, as recorded) and `/clock`, checking every field.
//! Opens DDS: `../shared/tools/netns-lo cargo test --workspace --exclude o3dsim_fuzz --test dds_cyclone_bag_play`.

mod common;

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::params::RosArgs;
use o3dsim_kit::play::{play, PlayOptions};
use o3dsim_msgs::snapshot::sha256_hex;

const FRAMES: i64 = 5;
const W: u32 = 8;
const H: u32 = 6;
/// First stamp and frame period of write_sensor_bag.py.
const T0: i64 = 1_700_000_000_000_000_000;
const PERIOD_NS: i64 = 100_000_000;

/// Fields of one received message: dotted path → value (strings unquoted).
type Fields = BTreeMap<String, String>;

/// Parses topic_subscriber.py's `--flat` lines: the messages of each topic, in arrival order.
fn parse_flat(stdout: &str) -> BTreeMap<String, Vec<Fields>> {
    let mut out: BTreeMap<String, Vec<Fields>> = BTreeMap::new();
    for line in stdout.lines().filter(|l| !l.starts_with("MATCHED ")) {
        let parts: Vec<&str> = line.splitn(4, '\t').collect();
        let [topic, n, path, value] = parts[..] else { panic!("topic_subscriber.py line {line:?}") };
        let n: usize = n.parse().unwrap_or_else(|e| panic!("message index in {line:?}: {e}"));
        let msgs = out.entry(topic.to_string()).or_default();
        if msgs.len() <= n {
            msgs.resize_with(n + 1, Fields::new);
        }
        msgs[n].insert(path.to_string(), value.to_string());
    }
    out
}

fn field<'a>(m: &'a Fields, path: &str) -> &'a str {
    m.get(path).unwrap_or_else(|| panic!("no field {path} in {m:?}"))
}

fn float(m: &Fields, path: &str) -> f64 {
    field(m, path).parse().unwrap_or_else(|e| panic!("{path} = {:?}: {e}", field(m, path)))
}

fn int(m: &Fields, path: &str) -> i64 {
    field(m, path).parse().unwrap_or_else(|e| panic!("{path} = {:?}: {e}", field(m, path)))
}

/// The stamp at `prefix` (`header.stamp`, `clock`), ns.
fn stamp_ns(m: &Fields, prefix: &str) -> i64 {
    int(m, &format!("{prefix}.sec")) * 1_000_000_000 + int(m, &format!("{prefix}.nanosec"))
}

/// The frame index of a message stamped by write_sensor_bag.py.
fn frame_of(m: &Fields) -> i64 {
    let t = stamp_ns(m, "header.stamp") - T0;
    assert!(t >= 0 && t % PERIOD_NS == 0 && t / PERIOD_NS < FRAMES, "stamp {t} ns after T0");
    t / PERIOD_NS
}

fn floats(m: &Fields, prefix: &str, n: usize) -> Vec<f64> {
    assert!(!m.contains_key(&format!("{prefix}.{n}")), "{prefix} has more than {n} values");
    (0..n).map(|k| float(m, &format!("{prefix}.{k}"))).collect()
}

#[test]
fn rosbags_bag_played_to_a_cyclone_subscriber() {
    o3dsim_kit::testing::require_netns();
    let domain = o3dsim_kit::testing::test_domain_id();
    // NodeCtx reads the domain from the environment; this binary holds this one test only.
    std::env::set_var("ROS_DOMAIN_ID", domain.to_string());
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("kinect_bag");
    let w = Command::new("python3")
        .arg(repo_root().join("tests/python/write_sensor_bag.py"))
        .arg(&bag)
        .args(["--frames", &FRAMES.to_string(), "--width", &W.to_string(), "--height", &H.to_string()])
        .output()
        .expect("python3 tests/python/write_sensor_bag.py (pip install rosbags)");
    assert!(w.status.success(), "write_sensor_bag.py: {}", String::from_utf8_lossy(&w.stderr));

    let n = FRAMES.to_string();
    let subs = [
        format!("/rgb/image_raw=sensor_msgs/msg/Image:reliable:{n}"),
        format!("/depth_to_rgb/image_raw=sensor_msgs/msg/Image:reliable:{n}"),
        "/rgb/camera_info=sensor_msgs/msg/CameraInfo:sensor:1".to_string(),
        format!("/tf=tf2_msgs/msg/TFMessage:reliable:{n}"),
        "/tf_static=tf2_msgs/msg/TFMessage:latched:1".to_string(),
        "/clock=rosgraph_msgs/msg/Clock:sensor:1".to_string(),
    ];
    let mut cmd = Command::new("python3");
    cmd.arg(repo_root().join("tests/dds/topic_subscriber.py"))
        .args(["--flat", "--domain", &domain.to_string(), "--timeout-s", "90"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for s in &subs {
        cmd.arg("--sub").arg(s);
    }
    let peer = cmd.spawn().expect("python3 tests/dds/topic_subscriber.py (pip install cyclonedds)");

    let mut ctx = NodeCtx::new("test_bag_player", RosArgs::default()).expect("player node");
    let opts = PlayOptions {
        rate: 1.0,
        clock: true,
        wait_for_subscribers: Duration::from_secs(30),
        start_delay: Duration::from_millis(800),
        ..PlayOptions::default()
    };
    let shutdown = o3dsim_kit::node::Shutdown::manual();
    let stats = play(&mut ctx, &bag, &opts, &shutdown).expect("bag play");
    assert_eq!(stats.published as i64, 1 + FRAMES * 4, "{stats:?}");
    let out = peer.wait_with_output().expect("topic_subscriber.py exit");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "topic_subscriber.py failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let got = parse_flat(&stdout);

    // Colour: rgb8, pixel (x, y) of frame i = [10 x + i, 20 y, 200]; every frame, in order.
    let rgb = &got["/rgb/image_raw"];
    assert_eq!(rgb.len() as i64, FRAMES);
    for (k, m) in rgb.iter().enumerate() {
        let i = frame_of(m);
        assert_eq!(i, k as i64, "reliable colour images in order");
        assert_eq!(field(m, "header.frame_id"), "rgb_camera_link");
        assert_eq!((int(m, "width"), int(m, "height")), (i64::from(W), i64::from(H)));
        assert_eq!((field(m, "encoding"), int(m, "is_bigendian"), int(m, "step")), ("rgb8", 0, i64::from(W * 3)));
        let want: Vec<u8> = (0..H)
            .flat_map(|y| (0..W).flat_map(move |x| [((10 * x as i64 + i) % 256) as u8, ((20 * y) % 256) as u8, 200]))
            .collect();
        assert_eq!(int(m, "data.len"), want.len() as i64, "frame {i}");
        assert_eq!(field(m, "data.sha256"), sha256_hex(&want), "frame {i}: colour pixels");
    }
    // Depth: 16UC1, every pixel 1000 + i mm.
    let depth = &got["/depth_to_rgb/image_raw"];
    assert_eq!(depth.len() as i64, FRAMES);
    for (k, m) in depth.iter().enumerate() {
        let i = frame_of(m);
        assert_eq!(i, k as i64, "reliable depth images in order");
        assert_eq!((field(m, "encoding"), int(m, "step")), ("16UC1", i64::from(W * 2)));
        let want: Vec<u8> = (0..W * H).flat_map(|_| ((1000 + i) as u16).to_le_bytes()).collect();
        assert_eq!(field(m, "data.sha256"), sha256_hex(&want), "frame {i}: depth pixels");
    }
    // Camera info (recorded best effort): the pinhole model written.
    let info = &got["/rgb/camera_info"][0];
    frame_of(info);
    let fx = 0.8 * f64::from(W);
    let (cx, cy) = (f64::from(W) / 2.0, f64::from(H) / 2.0);
    assert_eq!(field(info, "header.frame_id"), "rgb_camera_link");
    assert_eq!((int(info, "width"), int(info, "height")), (i64::from(W), i64::from(H)));
    assert_eq!(field(info, "distortion_model"), "plumb_bob");
    assert_eq!(floats(info, "d", 5), [0.1, -0.2, 0.0, 0.0, 0.05]);
    assert_eq!(floats(info, "k", 9), [fx, 0.0, cx, 0.0, fx, cy, 0.0, 0.0, 1.0]);
    assert_eq!(floats(info, "r", 9), [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    assert_eq!(floats(info, "p", 12), [fx, 0.0, cx, 0.0, 0.0, fx, cy, 0.0, 0.0, 0.0, 1.0, 0.0]);
    assert_eq!(field(info, "roi.do_rectify"), "false");
    // TF: map -> base_link at x = 0.1 i, every frame, in order.
    let tf = &got["/tf"];
    assert_eq!(tf.len() as i64, FRAMES);
    for (k, m) in tf.iter().enumerate() {
        let t = "transforms.0";
        assert!(!m.contains_key("transforms.1.child_frame_id"), "one transform per message");
        assert_eq!(stamp_ns(m, &format!("{t}.header.stamp")), T0 + k as i64 * PERIOD_NS, "tf {k} in order");
        assert_eq!(
            (field(m, &format!("{t}.header.frame_id")), field(m, &format!("{t}.child_frame_id"))),
            ("map", "base_link")
        );
        let x = float(m, &format!("{t}.transform.translation.x"));
        assert_eq!(x, 0.1 * k as f64, "tf {k}");
        assert_eq!(float(m, &format!("{t}.transform.rotation.w")), 1.0);
    }
    // /tf_static, recorded transient local: a latched reader gets the mount.
    let st = &got["/tf_static"][0];
    assert_eq!(stamp_ns(st, "transforms.0.header.stamp"), T0);
    assert_eq!(
        (field(st, "transforms.0.header.frame_id"), field(st, "transforms.0.child_frame_id")),
        ("base_link", "rgb_camera_link")
    );
    let tr = ["x", "y", "z"].map(|a| float(st, &format!("transforms.0.transform.translation.{a}")));
    assert_eq!(tr, [0.1, 0.0, 0.5]);
    // /clock: the bag's time.
    let clock = stamp_ns(&got["/clock"][0], "clock");
    assert!((T0..=T0 + (FRAMES - 1) * PERIOD_NS).contains(&clock), "/clock {clock} outside the bag's time");
}
