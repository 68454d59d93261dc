//! `o3dsim bag play` (the kit's play function) of a bag → rgbd_ingest → iceoryx2 consumer:
//! one frame per colour/depth pair, with the right pose. Opens DDS: run under
//! `../shared/tools/netns-lo cargo test -p rgbd_ingest`.

mod common;

use std::time::Duration;

use common::*;
use o3dsim_kit::bag::{BagWriter, RecordedQos};
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::params::RosArgs;
use o3dsim_kit::play::{play, PlayOptions};
use o3dsim_msgs::{
    CameraInfo, CompressedImage, Header, Image, Quaternion, TFMessage, Transform, TransformStamped, Vector3,
};

const W: u32 = 64;
const H: u32 = 48;
const T0: i64 = 1_700_000_000_000_000_000;
const PERIOD_NS: i64 = 33_333_333;

fn tf(stamp_ns: i64, parent: &str, child: &str, x: f64, yaw: f64) -> TFMessage {
    TFMessage {
        transforms: vec![TransformStamped {
            header: Header::new(stamp_ns, parent),
            child_frame_id: child.into(),
            transform: Transform { translation: Vector3 { x, y: 0.0, z: 0.0 }, rotation: Quaternion::from_yaw(yaw) },
        }],
    }
}

/// Kinect-like bag as `o3dsim bag import` writes it: JPEG colour, 16UC1 depth, /tf per frame.
fn write_bag(path: &std::path::Path, frames: i64) {
    let mut w = BagWriter::create(path).unwrap();
    w.write("/tf_static", T0 as u64, &tf(T0, "base_link", "rgb_camera_link", 0.25, 0.0)).unwrap();
    let info = CameraInfo::pinhole(Header::new(0, "rgb_camera_link"), W, H, 50.0, 50.0, 32.0, 24.0);
    for i in 0..frames {
        let st = T0 + i * PERIOD_NS;
        let t = st as u64;
        let rgb = image::RgbImage::from_fn(W, H, |x, _| image::Rgb([(x * 4) as u8, 100, 200]));
        let mut jpeg = Vec::new();
        rgb.write_to(&mut std::io::Cursor::new(&mut jpeg), image::ImageFormat::Jpeg).unwrap();
        let mut ci = info.clone();
        ci.header = Header::new(st, "rgb_camera_link");
        w.write_with_qos("/rgb/camera_info", t, &ci, RecordedQos::SensorData).unwrap();
        let c = CompressedImage { header: Header::new(st, "rgb_camera_link"), format: "jpeg".into(), data: jpeg };
        w.write_with_qos("/rgb/image_raw/compressed", t, &c, RecordedQos::SensorData).unwrap();
        let mm = 2000u16 + i as u16;
        let d = Image {
            header: Header::new(st, "rgb_camera_link"),
            width: W,
            height: H,
            encoding: "16UC1".into(),
            is_bigendian: 0,
            step: W * 2,
            data: (0..W * H).flat_map(|_| mm.to_le_bytes()).collect(),
        };
        w.write_with_qos("/depth_to_rgb/image_raw", t, &d, RecordedQos::SensorData).unwrap();
        w.write("/tf", t, &tf(st, "map", "base_link", 0.2 * i as f64, 0.1 * i as f64)).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn bag_play_to_ingest_to_iceoryx() {
    o3dsim_kit::testing::require_netns();
    let domain = o3dsim_kit::testing::test_domain_id();
    // NodeCtx reads the domain from the environment; this binary holds this one test only.
    std::env::set_var("ROS_DOMAIN_ID", domain.to_string());
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("kinect.mcap");
    let frames = 15usize;
    write_bag(&bag, frames as i64);

    let service = service_name("play");
    let frames_rx = collector(&service, frames, Duration::from_secs(60));
    // The bag recorded the images as sensor data (best effort): the node subscribes best effort.
    let mut node = spawn_ingest(domain, &service, &["-p", "compressed_color:=true"]);

    let mut ctx = NodeCtx::new("test_bag_player", RosArgs::default()).expect("player node");
    let opts = PlayOptions {
        rate: 1.0,
        clock: true,
        wait_for_subscribers: Duration::from_secs(20),
        start_delay: Duration::from_millis(800),
        ..PlayOptions::default()
    };
    let shutdown = o3dsim_kit::node::Shutdown::manual();
    let stats = play(&mut ctx, &bag, &opts, &shutdown).expect("bag play");
    assert_eq!(stats.published as usize, 1 + frames * 4, "{stats:?}");
    assert!(stats.clock_messages > 0);

    let got = frames_rx.join().expect("collector");
    assert!(node.terminate(), "rgbd_ingest did not exit on SIGTERM");
    assert_eq!(got.len(), frames, "frames received: {:?}", got.iter().map(|r| r.frame.stamp_ns).collect::<Vec<_>>());
    for (i, r) in got.iter().enumerate() {
        let f = &r.frame;
        assert_eq!(f.stamp_ns, T0 + i as i64 * PERIOD_NS);
        assert!((f.depth_m[0] - (2.0 + i as f32 * 1e-3)).abs() < 1e-6);
        // world_from_camera = map_from_base(x = 0.2 i, yaw = 0.1 i) * base_from_camera(x = 0.25)
        let yaw = 0.1 * i as f64;
        let t = f.world_from_camera.translation.vector;
        assert!((t.x - (0.2 * i as f64 + 0.25 * yaw.cos())).abs() < 1e-9, "frame {i}: {t}");
        assert!((t.y - 0.25 * yaw.sin()).abs() < 1e-9, "frame {i}: {t}");
        assert!((f.world_from_camera.rotation.angle() - yaw).abs() < 1e-9);
        assert_eq!(f.intrinsics.fx, 50.0);
        assert_eq!(f.color_rgb8.len(), (W * H * 3) as usize);
    }
}
