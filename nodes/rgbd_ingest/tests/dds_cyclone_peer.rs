//! An independent Cyclone DDS peer (tests/dds/kinect_peer.py) publishes Azure-Kinect-style
//! topics; the rgbd_ingest node must emit the expected posed frames over iceoryx2.
//! Opens DDS: run under `../shared/tools/netns-lo cargo test -p rgbd_ingest`.

mod common;

use std::process::Command;
use std::time::Duration;

use common::*;

#[test]
fn cyclone_kinect_peer_to_iceoryx_frames() {
    o3dsim_kit::testing::require_netns();
    let domain = o3dsim_kit::testing::test_domain_id();
    let service = service_name("cyclone");
    let frames_rx = collector(&service, 12, Duration::from_secs(60));
    let mut node = spawn_ingest(domain, &service, &["-p", "reliable_images:=true"]);
    let frames = 12usize;
    let (w, h) = (64u32, 48u32);
    let peer = Command::new("python3")
        .arg(repo_root().join("tests/dds/kinect_peer.py"))
        .args(["--frames", &frames.to_string(), "--width", &w.to_string(), "--height", &h.to_string(), "--rate", "15"])
        .args(["--domain", &domain.to_string()])
        .spawn()
        .expect("python3 tests/dds/kinect_peer.py (pip install cyclonedds)");
    let mut peer = ChildGuard(peer, "kinect_peer");
    let got = frames_rx.join().expect("collector");
    let status = peer.0.wait().expect("peer exit status");
    assert!(status.success(), "kinect_peer.py failed: {status}");
    assert!(node.terminate(), "rgbd_ingest did not exit on SIGTERM");
    assert!(got.len() >= frames - 1, "only {} of {frames} frames arrived", got.len());
    for r in &got {
        let f = &r.frame;
        // Frame index from the depth value (1000 + i mm).
        let i = ((f.depth_m[0] - 1.0) * 1000.0).round() as usize;
        assert!(i < frames, "depth {}", f.depth_m[0]);
        assert_eq!(f.stamp_ns, 1_700_000_000_000_000_000 + i as i64 * 33_333_333);
        assert_eq!((f.intrinsics.width, f.intrinsics.height), (w, h));
        assert!((f.intrinsics.fx - w as f64 * 0.8).abs() < 1e-9);
        let t = f.world_from_camera.translation.vector;
        assert!((t.x - 0.1 * i as f64).abs() < 1e-9 && t.y.abs() < 1e-9 && (t.z - 0.5).abs() < 1e-9, "frame {i}: {t}");
        // colour pixel (x=5, y=7) = RGB (5, 7, i)
        let o = (7 * w as usize + 5) * 3;
        assert_eq!(f.color_rgb8[o..o + 3], [5, 7, i as u8]);
        assert_eq!(f.camera_frame_id, "rgb_camera_link");
        assert_eq!(f.world_frame_id, "map");
    }
}
