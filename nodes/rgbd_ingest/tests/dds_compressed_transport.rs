//! A driver's image_transport topics over DDS: JPEG colour on `/rgb/image_raw/compressed` and
//! `compressedDepth` (16UC1 PNG) depth on `/depth_to_rgb/image_raw/compressedDepth`, played by
//! the kit's `o3dsim bag play` → `rgbd_ingest` (`color_transport: compressed`,
//! `depth_transport: compressedDepth`) → iceoryx2 consumer: every frame, with its depth values
//! to the millimetre. Opens DDS: run under `../shared/tools/netns-lo cargo test -p rgbd_ingest`.

mod common;

use std::time::Duration;

use common::*;
use o3dsim_kit::bag::{BagWriter, RecordedQos};
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::params::RosArgs;
use o3dsim_kit::play::{play, PlayOptions};
use o3dsim_msgs::{CameraInfo, CompressedImage, Header};
use rgbd_ingest::compressed_depth::encode_16uc1_mm;

const W: u32 = 64;
const H: u32 = 48;
const T0: i64 = 1_700_000_000_000_000_000;
const PERIOD_NS: i64 = 33_333_333;

/// Depth of pixel (x, y) in frame `i`, mm: varies along both axes and between frames.
fn depth_mm(i: i64, x: u32, y: u32) -> u16 {
    (1000 + 10 * i + i64::from(x) + 100 * i64::from(y)) as u16
}

fn write_bag(path: &std::path::Path, frames: i64) {
    let mut w = BagWriter::create(path).unwrap();
    w.write("/tf_static", T0 as u64, &tf(T0, "base_link", "rgb_camera_link", 0.25)).unwrap();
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
        let mm: Vec<u16> = (0..H).flat_map(|y| (0..W).map(move |x| depth_mm(i, x, y))).collect();
        let d = encode_16uc1_mm(Header::new(st, "rgb_camera_link"), W, H, &mm).unwrap();
        w.write_with_qos("/depth_to_rgb/image_raw/compressedDepth", t, &d, RecordedQos::SensorData).unwrap();
        w.write("/tf", t, &tf(st, "map", "base_link", 0.2 * i as f64)).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn compressed_colour_and_compressed_depth_over_dds() {
    o3dsim_kit::testing::require_netns();
    let domain = o3dsim_kit::testing::test_domain_id();
    // NodeCtx reads the domain from the environment; this binary holds this one test only.
    std::env::set_var("ROS_DOMAIN_ID", domain.to_string());
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("compressed.mcap");
    let frames = 12usize;
    write_bag(&bag, frames as i64);

    let service = service_name("compressed");
    let frames_rx = collector(&service, frames, Duration::from_secs(60));
    let mut node = spawn_ingest(
        domain,
        &service,
        &["-p", "color_transport:=compressed", "-p", "depth_transport:=compressedDepth"],
    );

    let mut ctx = NodeCtx::new("test_compressed_player", RosArgs::default()).expect("player node");
    let opts = PlayOptions {
        rate: 1.0,
        wait_for_subscribers: Duration::from_secs(20),
        start_delay: Duration::from_millis(800),
        ..PlayOptions::default()
    };
    let shutdown = o3dsim_kit::node::Shutdown::manual();
    let stats = play(&mut ctx, &bag, &opts, &shutdown).expect("bag play");
    assert_eq!(stats.published as usize, 1 + frames * 4, "{stats:?}");

    let got = frames_rx.join().expect("collector");
    assert!(node.terminate(), "rgbd_ingest did not exit on SIGTERM");
    assert_eq!(got.len(), frames, "frames received: {:?}", got.iter().map(|r| r.frame.stamp_ns).collect::<Vec<_>>());
    for (i, r) in got.iter().enumerate() {
        let f = &r.frame;
        assert_eq!(f.stamp_ns, T0 + i as i64 * PERIOD_NS);
        assert_eq!(f.depth_m.len(), (W * H) as usize);
        for (p, &d) in f.depth_m.iter().enumerate() {
            let (x, y) = (p as u32 % W, p as u32 / W);
            let want = f32::from(depth_mm(i as i64, x, y)) * 1e-3;
            assert!((d - want).abs() < 1e-6, "frame {i} pixel ({x}, {y}): {d} m, sent {want} m");
        }
        let t = f.world_from_camera.translation.vector;
        assert!((t.x - (0.2 * i as f64 + 0.25)).abs() < 1e-9, "frame {i}: {t}");
        assert_eq!(f.color_rgb8.len(), (W * H * 3) as usize);
        // JPEG is lossy: the red ramp (4 per column) is kept within a few levels.
        assert!((i32::from(f.color_rgb8[3 * 40]) - 160).abs() < 12, "red at x = 40: {}", f.color_rgb8[3 * 40]);
    }

    // An unknown transport is refused at start-up, naming the parameter.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rgbd_ingest"))
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(["--ros-args", "-p", "depth_transport:=rvl", "-p", "iceoryx_service:="])
        .output()
        .expect("rgbd_ingest runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("depth_transport"), "{:?}: {stderr}", out.status);
}
