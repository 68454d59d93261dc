//! Synchronizer and frames_from_bag behaviour, including bad input (no DDS).

mod common;

use common::tf;
use o3dsim_kit::bag::{BagReader, BagWriter, RecordedQos};
use o3dsim_msgs::{CameraInfo, CompressedImage, Header, Image};
use rgbd_ingest::compressed_depth::{encode_16uc1_mm, encode_32fc1_m};
use rgbd_ingest::{collect_frames, SyncConfig, SyncInput, Synchronizer, WarningKind};

const W: u32 = 8;
const H: u32 = 6;
const MS: i64 = 1_000_000;

fn color(stamp_ns: i64) -> Image {
    let data: Vec<u8> = (0..W * H).flat_map(|i| [i as u8, 10, 20, 255]).collect();
    Image {
        header: Header::new(stamp_ns, "rgb_camera_link"),
        width: W,
        height: H,
        encoding: "bgra8".into(),
        is_bigendian: 0,
        step: W * 4,
        data,
    }
}

fn depth(stamp_ns: i64, mm: u16) -> Image {
    let data: Vec<u8> = (0..W * H).flat_map(|_| mm.to_le_bytes()).collect();
    Image {
        header: Header::new(stamp_ns, "rgb_camera_link"),
        width: W,
        height: H,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: W * 2,
        data,
    }
}

fn info() -> CameraInfo {
    CameraInfo::pinhole(Header::new(0, "rgb_camera_link"), W, H, 5.0, 5.0, 4.0, 3.0)
}

fn sync() -> Synchronizer {
    let mut s = Synchronizer::new(SyncConfig::default());
    s.push(SyncInput::CameraInfo(info()));
    s.push(SyncInput::TfStatic(tf(0, "base_link", "rgb_camera_link", 0.1)));
    s
}

/// Pushes one complete frame's messages (TF after images, as a driver may).
fn feed(s: &mut Synchronizer, stamp_ns: i64, x: f64) -> usize {
    let mut n = s.push(SyncInput::Color(color(stamp_ns))).len();
    n += s.push(SyncInput::Depth(depth(stamp_ns + 2 * MS, 1500))).len();
    n += s.push(SyncInput::Tf(tf(stamp_ns, "map", "base_link", x))).len();
    n
}

#[test]
fn pairs_and_poses() {
    let mut s = sync();
    let mut frames = Vec::new();
    for i in 0..5 {
        let st = 1_000 * MS + i * 33 * MS;
        frames.extend(s.push(SyncInput::Color(color(st))));
        frames.extend(s.push(SyncInput::Depth(depth(st + 2 * MS, 1500))));
        frames.extend(s.push(SyncInput::Tf(tf(st, "map", "base_link", i as f64))));
    }
    frames.extend(s.finish());
    assert_eq!(frames.len(), 5, "{:?}", s.stats());
    for (i, f) in frames.iter().enumerate() {
        assert!((f.world_from_camera.translation.x - (i as f64 + 0.1)).abs() < 1e-9);
        assert_eq!(f.color_rgb8[..3], [20, 10, 0]);
        assert!((f.depth_m[0] - 1.5).abs() < 1e-6);
        assert_eq!(f.intrinsics.fx, 5.0);
        assert_eq!(f.world_frame_id, "map");
    }
    assert_eq!(s.stats().total_warnings(), 0, "{:?}", s.stats());
}

#[test]
fn interpolates_pose_between_tf_samples() {
    let mut s = sync();
    s.push(SyncInput::Tf(tf(0, "map", "base_link", 0.0)));
    s.push(SyncInput::Tf(tf(100 * MS, "map", "base_link", 1.0)));
    s.push(SyncInput::Color(color(25 * MS)));
    let f = s.push(SyncInput::Depth(depth(25 * MS, 1000)));
    assert_eq!(f.len(), 1);
    assert!((f[0].world_from_camera.translation.x - 0.35).abs() < 1e-9);
}

#[test]
fn unknown_encoding_is_counted() {
    let mut s = sync();
    let mut c = color(0);
    c.encoding = "yuv422_yuy2".into();
    s.push(SyncInput::Tf(tf(0, "map", "base_link", 0.0)));
    s.push(SyncInput::Color(c));
    let mut d = depth(0, 1000);
    d.encoding = "8UC3".into();
    assert!(s.push(SyncInput::Depth(depth(0, 1000))).is_empty());
    s.push(SyncInput::Color(color(40 * MS)));
    s.push(SyncInput::Tf(tf(40 * MS, "map", "base_link", 0.0)));
    assert!(s.push(SyncInput::Depth(d)).is_empty());
    s.finish();
    assert_eq!(s.stats().warning(WarningKind::UnknownEncoding), 1, "{:?}", s.stats());
    assert_eq!(s.stats().frames_out, 0);
}

#[test]
fn mismatched_sizes_are_counted() {
    let mut s = sync();
    s.push(SyncInput::Tf(tf(0, "map", "base_link", 0.0)));
    let mut d = depth(0, 1000);
    d.width = 4;
    d.step = 8;
    s.push(SyncInput::Color(color(0)));
    assert!(s.push(SyncInput::Depth(d)).is_empty());
    let mut c = color(33 * MS);
    c.data.truncate(10);
    s.push(SyncInput::Color(c));
    assert!(s.push(SyncInput::Depth(depth(33 * MS, 1000))).is_empty());
    s.push(SyncInput::CameraInfo(CameraInfo::pinhole(Header::default(), 16, 12, 5.0, 5.0, 8.0, 6.0)));
    s.push(SyncInput::Color(color(66 * MS)));
    s.push(SyncInput::Tf(tf(66 * MS, "map", "base_link", 0.0)));
    assert!(s.push(SyncInput::Depth(depth(66 * MS, 1000))).is_empty());
    s.finish();
    assert_eq!(s.stats().warning(WarningKind::SizeMismatch), 3, "{:?}", s.stats());
}

#[test]
fn missing_camera_info_drops_frames() {
    let mut s = Synchronizer::new(SyncConfig::default());
    s.push(SyncInput::TfStatic(tf(0, "map", "rgb_camera_link", 0.0)));
    for i in 0..3 {
        assert_eq!(feed(&mut s, i * 33 * MS, 0.0), 0);
    }
    assert!(s.finish().is_empty());
    assert_eq!(s.stats().warning(WarningKind::MissingCameraInfo), 3, "{:?}", s.stats());
    // Calibration arriving late unblocks what is still queued.
    let mut s = Synchronizer::new(SyncConfig::default());
    s.push(SyncInput::TfStatic(tf(0, "map", "rgb_camera_link", 0.0)));
    feed(&mut s, 0, 0.0);
    assert_eq!(s.push(SyncInput::CameraInfo(info())).len(), 1);
}

#[test]
fn stamps_going_backwards_reset() {
    let mut s = sync();
    let mut n = 0;
    for i in 0..4 {
        n += feed(&mut s, 5_000 * MS + i * 33 * MS, 1.0);
    }
    // Bag loop: time goes back 5 s, TF too.
    for i in 0..4 {
        n += feed(&mut s, i * 33 * MS, 2.0);
    }
    n += s.finish().len();
    assert_eq!(n, 8, "{:?}", s.stats());
    assert!(s.stats().warning(WarningKind::StampBackwards) >= 1);
    // The image jump already dropped the previous pass's TF, so /tf itself never looks backwards.
    assert_eq!(s.stats().warning(WarningKind::TfMissing), 0, "{:?}", s.stats());
}

#[test]
fn all_zero_depth_is_dropped() {
    let mut s = sync();
    s.push(SyncInput::Tf(tf(0, "map", "base_link", 0.0)));
    s.push(SyncInput::Color(color(0)));
    assert!(s.push(SyncInput::Depth(depth(0, 0))).is_empty());
    assert_eq!(s.stats().warning(WarningKind::EmptyDepth), 1);
}

#[test]
fn tf_missing_drops_frames() {
    let mut s = sync();
    for i in 0..3 {
        s.push(SyncInput::Color(color(i * 33 * MS)));
        s.push(SyncInput::Depth(depth(i * 33 * MS, 1000)));
    }
    assert!(s.finish().is_empty());
    assert_eq!(s.stats().warning(WarningKind::TfMissing), 3, "{:?}", s.stats());
    // A bad transform is skipped and counted.
    let mut bad = tf(0, "map", "base_link", f64::NAN);
    bad.transforms[0].transform.rotation.w = 0.0;
    s.push(SyncInput::Tf(bad));
    assert_eq!(s.stats().warning(WarningKind::InvalidTransform), 1);
}

#[test]
fn unpaired_images_are_dropped() {
    let mut s = sync();
    s.push(SyncInput::Tf(tf(0, "map", "base_link", 0.0)));
    s.push(SyncInput::Tf(tf(500 * MS, "map", "base_link", 0.0)));
    s.push(SyncInput::Color(color(0)));
    // Depth 100 ms later: the colour cannot pair.
    s.push(SyncInput::Depth(depth(100 * MS, 1000)));
    s.push(SyncInput::Color(color(100 * MS)));
    assert_eq!(s.stats().warning(WarningKind::Unpaired), 1, "{:?}", s.stats());
    assert_eq!(s.stats().frames_out, 1);
}

#[test]
fn instance_ids_match_by_stamp() {
    let mut s = sync();
    s.push(SyncInput::Tf(tf(0, "map", "base_link", 0.0)));
    s.push(SyncInput::Tf(tf(200 * MS, "map", "base_link", 0.0)));
    let ids = |st: i64, v: i32| Image {
        header: Header::new(st, "rgb_camera_link"),
        width: W,
        height: H,
        encoding: "32SC1".into(),
        is_bigendian: 0,
        step: W * 4,
        data: (0..W * H).flat_map(|_| v.to_le_bytes()).collect(),
    };
    s.push(SyncInput::InstanceIds(ids(0, 3)));
    s.push(SyncInput::Color(color(0)));
    let f = s.push(SyncInput::Depth(depth(0, 1000)));
    assert_eq!(f.len(), 1);
    assert_eq!(f[0].instance_ids.as_ref().map(|v| v[0]), Some(3));
    // Waits for the ids of the next frame.
    s.push(SyncInput::Color(color(33 * MS)));
    assert!(s.push(SyncInput::Depth(depth(33 * MS, 1000))).is_empty());
    let f = s.push(SyncInput::InstanceIds(ids(33 * MS, 4)));
    assert_eq!(f.len(), 1);
    assert_eq!(f[0].instance_ids.as_ref().map(|v| v[7]), Some(4));
}

#[test]
fn compressed_depth_pairs_like_raw_depth_and_bad_png_is_counted() {
    let mut s = sync();
    let header = |st: i64| Header::new(st, "rgb_camera_link");
    // 16UC1 in mm: exact; 32FC1 in m: within the inverse-depth quantisation step (d^2 / 1100).
    let mm = vec![1234u16; (W * H) as usize];
    s.push(SyncInput::Tf(tf(0, "map", "base_link", 0.0)));
    s.push(SyncInput::Color(color(0)));
    let f = s.push(SyncInput::CompressedDepth(encode_16uc1_mm(header(0), W, H, &mm).unwrap()));
    assert_eq!(f.len(), 1, "{:?}", s.stats());
    assert!(f[0].depth_m.iter().all(|d| (d - 1.234).abs() < 1e-6));
    let metres = vec![2.5f32; (W * H) as usize];
    let c32 = encode_32fc1_m(header(33 * MS), W, H, &metres, 10.0, 100.0).unwrap();
    s.push(SyncInput::Tf(tf(33 * MS, "map", "base_link", 0.0)));
    s.push(SyncInput::Color(color(33 * MS)));
    let f = s.push(SyncInput::CompressedDepth(c32));
    assert_eq!(f.len(), 1, "{:?}", s.stats());
    assert!(f[0].depth_m.iter().all(|d| (d - 2.5).abs() <= 2.5 * 2.5 / 1100.0), "{:?}", &f[0].depth_m[..3]);
    // A cut PNG and an RVL image: counted, no frame, no panic.
    let mut cut = encode_16uc1_mm(header(66 * MS), W, H, &mm).unwrap();
    cut.data.truncate(30);
    s.push(SyncInput::Tf(tf(66 * MS, "map", "base_link", 0.0)));
    s.push(SyncInput::Color(color(66 * MS)));
    assert!(s.push(SyncInput::CompressedDepth(cut)).is_empty());
    let mut rvl = encode_16uc1_mm(header(99 * MS), W, H, &mm).unwrap();
    rvl.format = "16UC1; compressedDepth rvl".into();
    s.push(SyncInput::Tf(tf(99 * MS, "map", "base_link", 0.0)));
    s.push(SyncInput::Color(color(99 * MS)));
    assert!(s.push(SyncInput::CompressedDepth(rvl)).is_empty());
    s.finish();
    let st = s.stats();
    assert_eq!((st.frames_out, st.depth_in), (2, 4));
    assert_eq!((st.warning(WarningKind::CodecError), st.warning(WarningKind::UnknownEncoding)), (1, 1), "{st:?}");
}

/// Writes a small Azure-Kinect-style bag like `o3dsim bag import` does.
fn write_bag(path: &std::path::Path, frames: i64, compressed: bool) {
    let mut w = BagWriter::create(path).unwrap();
    w.write("/tf_static", 0, &tf(0, "base_link", "rgb_camera_link", 0.0)).unwrap();
    for i in 0..frames {
        let st = 1_700_000_000_000_000_000 + i * 33 * MS;
        let t = st as u64;
        w.write_with_qos("/rgb/camera_info", t, &info(), RecordedQos::SensorData).unwrap();
        if compressed {
            let rgb = image::RgbImage::from_fn(W, H, |x, y| image::Rgb([(x * 30) as u8, (y * 40) as u8, 128]));
            let mut jpeg = Vec::new();
            rgb.write_to(&mut std::io::Cursor::new(&mut jpeg), image::ImageFormat::Jpeg).unwrap();
            let ci = CompressedImage { header: Header::new(st, "rgb_camera_link"), format: "jpeg".into(), data: jpeg };
            w.write_with_qos("/rgb/image_raw/compressed", t, &ci, RecordedQos::SensorData).unwrap();
        } else {
            w.write_with_qos("/rgb/image_raw", t, &color(st), RecordedQos::SensorData).unwrap();
        }
        if compressed {
            // The driver's image_transport `compressedDepth` topic.
            let mm = vec![1000 + i as u16; (W * H) as usize];
            let d = encode_16uc1_mm(Header::new(st, "rgb_camera_link"), W, H, &mm).unwrap();
            w.write_with_qos("/depth_to_rgb/image_raw/compressedDepth", t, &d, RecordedQos::SensorData).unwrap();
        } else {
            w.write_with_qos("/depth_to_rgb/image_raw", t, &depth(st, 1000 + i as u16), RecordedQos::SensorData)
                .unwrap();
        }
        w.write("/tf", t, &tf(st, "map", "base_link", i as f64 * 0.5)).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn frames_from_bag_jpeg_and_raw() {
    // `compressed`: JPEG colour and compressedDepth depth, as a driver's image_transport topics.
    let dir = tempfile::tempdir().unwrap();
    for compressed in [true, false] {
        let path = dir.path().join(format!("k{compressed}.mcap"));
        write_bag(&path, 6, compressed);
        let bag = BagReader::open(&path).unwrap();
        let (frames, stats) = collect_frames(&bag, &SyncConfig::default()).unwrap();
        assert_eq!(frames.len(), 6, "{stats:?}");
        assert_eq!(stats.total_warnings(), 0, "{stats:?}");
        for (i, f) in frames.iter().enumerate() {
            assert!((f.world_from_camera.translation.x - i as f64 * 0.5).abs() < 1e-9);
            assert!((f.depth_m[5] - (1.0 + i as f32 * 1e-3)).abs() < 1e-6);
            assert_eq!(f.color_rgb8.len(), (W * H * 3) as usize);
            assert_eq!(f.camera_frame_id, "rgb_camera_link");
        }
    }
}

#[test]
fn prefetched_frames_are_the_same_frames_with_the_same_counters() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.mcap");
    write_bag(&path, 9, true);
    let bag = BagReader::open(&path).unwrap();
    let cfg = SyncConfig::default();
    let (want, want_stats) = collect_frames(&bag, &cfg).unwrap();
    for depth in [0, 1, 2, 8] {
        let mut it = rgbd_ingest::frames_from_bag_prefetched(&bag, &cfg, depth);
        let got: Vec<_> = it.by_ref().map(|f| f.unwrap()).collect();
        assert_eq!(got.len(), want.len(), "depth {depth}");
        for (g, w) in got.iter().zip(&want) {
            assert_eq!(g.stamp_ns, w.stamp_ns);
            assert_eq!(g.color_rgb8, w.color_rgb8);
            assert_eq!(g.depth_m, w.depth_m);
            assert_eq!(g.world_from_camera, w.world_from_camera);
        }
        assert_eq!(it.stats(), &want_stats, "depth {depth}");
        assert!(it.next().is_none(), "stays exhausted");
    }
    // Dropped after two frames: the worker, blocked on the full queue, stops (the drop joins it).
    let mut it = rgbd_ingest::frames_from_bag_prefetched(&bag, &cfg, 1);
    assert!(it.next().is_some_and(|f| f.is_ok()));
    assert!(it.next().is_some_and(|f| f.is_ok()));
    assert_eq!(it.stats().frames_out, 2);
    drop(it);
}

#[test]
fn prefetched_frames_of_a_truncated_bag_end_with_its_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    write_bag(&path, 9, true);
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let bag = BagReader::open(&cut).unwrap();
    let cfg = SyncConfig::default();
    let want: Vec<bool> = rgbd_ingest::frames_from_bag(&bag, &cfg).map(|f| f.is_ok()).collect();
    let got: Vec<bool> = rgbd_ingest::frames_from_bag_prefetched(&bag, &cfg, 2).map(|f| f.is_ok()).collect();
    assert_eq!(got, want);
    assert_eq!(got.last(), Some(&false), "ends with the bag's error: {got:?}");
}
