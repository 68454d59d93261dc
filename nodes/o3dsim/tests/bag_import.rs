//! `o3dsim bag import|info` end to end on the real recordings in ../shared/data, checked by
//! independent readers (PyPI `mcap` and `rosbags`), plus the bad-input cases.

mod common;

use common::*;
use o3dsim_kit::bag::BagReader;
use o3dsim_msgs::{CameraInfo, CompressedImage, Image, TFMessage};
use std::path::Path;

fn copy_dir(src: &Path, dst: &Path, frames: usize) {
    std::fs::create_dir_all(dst.join("image")).unwrap();
    std::fs::create_dir_all(dst.join("depth")).unwrap();
    for i in 0..frames {
        std::fs::copy(src.join(format!("image/{i:05}.jpg")), dst.join(format!("image/{i:05}.jpg"))).unwrap();
        std::fs::copy(src.join(format!("depth/{i:05}.png")), dst.join(format!("depth/{i:05}.png"))).unwrap();
    }
    std::fs::copy(src.join("camera_primesense.json"), dst.join("camera_primesense.json")).unwrap();
}

#[test]
fn livingroom1_imports_and_independent_readers_agree() {
    let src = shared_data("livingroom1");
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("livingroom1.mcap");
    let out = o3dsim_ok(&["bag", "import", src.to_str().unwrap(), "-o", bag.to_str().unwrap()]);
    assert!(out.contains("211 frames"), "{out}");

    let info: serde_json::Value =
        serde_json::from_str(&o3dsim_ok(&["bag", "info", bag.to_str().unwrap(), "--json"])).unwrap();
    let count = |topic: &str| {
        info["topics"].as_array().unwrap().iter().find(|t| t["name"] == topic).map(|t| t["count"].as_u64().unwrap())
    };
    assert_eq!(count("/rgb/image_raw/compressed"), Some(211));
    assert_eq!(count("/depth_to_rgb/image_raw"), Some(211));
    assert_eq!(count("/rgb/camera_info"), Some(211));
    assert_eq!(count("/tf"), Some(211));
    assert!(info["end_ns"].as_u64().unwrap() > info["start_ns"].as_u64().unwrap());

    let report = python(
        "check_bag.py",
        &[
            bag.to_str().unwrap(),
            "--count",
            "/rgb/image_raw/compressed=211",
            "--count",
            "/depth_to_rgb/image_raw=211",
            "--depth-png-dir",
            src.join("depth").to_str().unwrap(),
        ],
    );
    let report: serde_json::Value = serde_json::from_str(report.trim()).unwrap();
    assert_eq!(report["depth_frames_compared"], 211);
    assert_eq!(report["decoded"], info["message_count"]);

    // Frame 0 is anchored on its true pose, in a z-up map: the true camera height (world y =
    // 0.573 m) becomes map z, and the optical y axis (image down) points along -z.
    let reader = BagReader::open(&bag).unwrap();
    let tf = reader.read_topic::<TFMessage>("/tf").unwrap();
    let t0 = &tf[0].1.transforms[0];
    assert_eq!((t0.header.frame_id.as_str(), t0.child_frame_id.as_str()), ("map", "rgb_camera_link"));
    let pose = o3dsim_kit::import::isometry_from_msg(&t0.transform);
    assert!((pose.translation.vector.z - 0.5730).abs() < 1e-3, "{pose}");
    assert!(
        (pose.translation.vector.x + 0.3106).abs() < 1e-3 && (pose.translation.vector.y + 2.1265).abs() < 1e-3,
        "{pose}"
    );
    let down = pose.rotation * nalgebra::Vector3::y();
    assert!(down.z < -0.99, "camera y axis should point down, got {down}");
    // Frames 1..4 agree with the ground truth to about a millimetre (the README's claim).
    let gt = o3dsim_kit::import::folder::read_redwood_log(&src.join("trajectory_first5_gt_world.log")).unwrap();
    for (i, gt_i) in gt.iter().enumerate() {
        let p = o3dsim_kit::import::isometry_from_msg(&tf[i].1.transforms[0].transform);
        let want = o3dsim_kit::import::map_from_y_up_world() * gt_i;
        assert!((p.translation.vector - want.translation.vector).norm() < 0.005, "frame {i}: {p} vs {want}");
    }
    let info0 = &reader.read_topic::<CameraInfo>("/rgb/camera_info").unwrap()[0].1;
    assert_eq!(info0.fx_fy_cx_cy(), [525.0, 525.0, 319.5, 239.5]);
    let img0 = &reader.read_topic::<CompressedImage>("/rgb/image_raw/compressed").unwrap()[0].1;
    assert_eq!(img0.data, std::fs::read(src.join("image/00000.jpg")).unwrap(), "JPEG passes through unchanged");
}

#[test]
fn tum_folder_pairs_by_stamp_and_scales_depth() {
    let dir = tempfile::tempdir().unwrap();
    let tum = dir.path().join("tum");
    std::fs::create_dir_all(tum.join("rgb")).unwrap();
    std::fs::create_dir_all(tum.join("depth")).unwrap();
    let (w, h) = (8u32, 6u32);
    let mut rgb_txt = String::from("# color images\n# timestamp filename\n");
    let mut depth_txt = String::from("# depth maps\n");
    let mut gt_txt = String::from("# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n");
    for i in 0..4u32 {
        let t = 1305031102.0 + i as f64 * 0.1;
        image::RgbImage::from_pixel(w, h, image::Rgb([i as u8 * 10, 20, 30]))
            .save(tum.join(format!("rgb/{i}.png")))
            .unwrap();
        rgb_txt += &format!("{t:.6} rgb/{i}.png\n");
        // Frame 3 has no depth within 0.02 s: it must be skipped.
        if i != 3 {
            image::ImageBuffer::<image::Luma<u16>, _>::from_pixel(w, h, image::Luma([5000 * (i as u16 + 1)]))
                .save(tum.join(format!("depth/{i}.png")))
                .unwrap();
            depth_txt += &format!("{:.6} depth/{i}.png\n", t + 0.011);
        }
        gt_txt += &format!("{:.4} {} 0.5 1.5 0 0 0 1\n", t - 0.003, i as f64 * 0.25);
    }
    std::fs::write(tum.join("rgb.txt"), rgb_txt).unwrap();
    std::fs::write(tum.join("depth.txt"), depth_txt).unwrap();
    std::fs::write(tum.join("groundtruth.txt"), gt_txt).unwrap();
    let bag = dir.path().join("tum.mcap");
    o3dsim_ok(&["bag", "import", tum.to_str().unwrap(), "-o", bag.to_str().unwrap(), "--intrinsics", "10,11,4,3"]);
    let reader = BagReader::open(&bag).unwrap();
    let depth = reader.read_topic::<Image>("/depth_to_rgb/image_raw").unwrap();
    assert_eq!(depth.len(), 3, "the colour frame without depth is skipped");
    for (i, (_, d)) in depth.iter().enumerate() {
        let mm = u16::from_le_bytes([d.data[0], d.data[1]]);
        assert_eq!(mm, 1000 * (i as u16 + 1), "5000 units per metre become millimetres");
    }
    let info = &reader.read_topic::<CameraInfo>("/rgb/camera_info").unwrap()[1].1;
    assert_eq!(info.fx_fy_cx_cy(), [10.0, 11.0, 4.0, 3.0]);
    let tf = reader.read_topic::<TFMessage>("/tf").unwrap();
    assert!((tf[2].1.transforms[0].transform.translation.x - 0.5).abs() < 1e-9);
    assert_eq!(tf[1].1.transforms[0].header.stamp.as_nanos(), 1_305_031_102_100_000_000);
}

#[test]
fn azure_kinect_mkv_gives_a_pair_with_the_calibration() {
    let mkv = shared_data("azure_kinect/recording.mkv");
    let cal: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(shared_data("azure_kinect/calibration.json")).unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("k4a.mcap");
    o3dsim_ok(&["bag", "import", mkv.to_str().unwrap(), "-o", bag.to_str().unwrap()]);
    let reader = BagReader::open(&bag).unwrap();
    let color = reader.read_topic::<CompressedImage>("/rgb/image_raw/compressed").unwrap();
    let depth = reader.read_topic::<Image>("/depth_to_rgb/image_raw").unwrap();
    let raw_depth = reader.read_topic::<Image>("/depth/image_raw").unwrap();
    assert_eq!((color.len(), depth.len(), raw_depth.len()), (1, 1, 1));
    assert_eq!(&color[0].1.data[..2], &[0xff, 0xd8], "colour is a JPEG");
    assert_eq!((raw_depth[0].1.width, raw_depth[0].1.height), (640, 576));
    assert_eq!((depth[0].1.width, depth[0].1.height), (1280, 720));
    let valid = depth[0].1.data.chunks_exact(2).filter(|b| u16::from_le_bytes([b[0], b[1]]) > 0).count();
    assert!(valid > 100_000, "registered depth has {valid} valid pixels");

    // The SDK's mode conversion of the normalised factory parameters: colour 1280x720 scales
    // the 4096-wide sensor and crops the 4:3 image to 16:9; pixel-centre convention (-0.5).
    let cams = cal["CalibrationInformation"]["Cameras"].as_array().unwrap();
    let pv = cams.iter().find(|c| c["Location"] == "CALIBRATION_CameraLocationPV0").unwrap();
    let p: Vec<f64> =
        pv["Intrinsics"]["ModelParameters"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let (sw, sh) = (1280.0, 1280.0 * 3072.0 / 4096.0);
    let want = [p[2] * sw, p[3] * sh, p[0] * sw - 0.5, p[1] * sh - 0.5 - (sh - 720.0) / 2.0];
    let info = &reader.read_topic::<CameraInfo>("/rgb/camera_info").unwrap()[0].1;
    for (got, want) in info.fx_fy_cx_cy().iter().zip(want) {
        assert!((got - want).abs() < 1e-6, "colour intrinsics {:?} vs {want:?}", info.fx_fy_cx_cy());
    }
    assert_eq!(info.distortion_model, "rational_polynomial");
    assert_eq!(info.d.len(), 8);
    // The driver's tree: camera_base → depth_camera_link → rgb_camera_link. The calibration's
    // colour Rt is colour from depth, so the depth → rgb edge (depth from colour) is its inverse.
    let statics = reader.read_topic::<TFMessage>("/tf_static").unwrap();
    let transforms = &statics[0].1.transforms;
    let edges: Vec<(&str, &str)> =
        transforms.iter().map(|t| (t.header.frame_id.as_str(), t.child_frame_id.as_str())).collect();
    assert_eq!(edges, [("camera_base", "depth_camera_link"), ("depth_camera_link", "rgb_camera_link")]);
    let color_from_depth = o3dsim_kit::import::isometry_from_msg(&transforms[1].transform).inverse();
    let t_cal: Vec<f64> = (0..3).map(|k| pv["Rt"]["Translation"][k].as_f64().unwrap()).collect();
    let t_err = (color_from_depth.translation.vector - nalgebra::Vector3::from_column_slice(&t_cal)).norm();
    assert!(t_err < 1e-9, "{color_from_depth}");
    assert!(reader.read_topic::<TFMessage>("/tf").unwrap().is_empty(), "an .mkv has no poses unless given one");
    python("check_bag.py", &[bag.to_str().unwrap(), "--count", "/depth_to_rgb/image_raw=1"]);
}

fn assert_no_output(dir: &Path) {
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name())
        .filter(|n| n.to_string_lossy().contains("mcap") || n.to_string_lossy().contains(".part"))
        .collect();
    assert!(left.is_empty(), "partial output left behind: {left:?}");
}

#[test]
fn bad_inputs_fail_clearly_and_leave_nothing() {
    let src = shared_data("livingroom1");
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    let out = out_dir.join("x.mcap");
    let out_s = out.to_str().unwrap();

    // A folder with a missing depth frame.
    let f = dir.path().join("missing_depth");
    copy_dir(&src, &f, 4);
    std::fs::copy(src.join("trajectory_open3d_estimate_rel_frame0.log"), f.join("traj.log")).unwrap();
    std::fs::remove_file(f.join("depth/00002.png")).unwrap();
    let err = o3dsim_err(&["bag", "import", f.to_str().unwrap(), "-o", out_s]);
    assert!(err.contains("00002.png") && err.contains("missing depth frame"), "{err}");
    assert_no_output(&out_dir);

    // Fewer poses than frames.
    let f = dir.path().join("few_poses");
    copy_dir(&src, &f, 6);
    std::fs::copy(src.join("trajectory_first5_gt_world.log"), f.join("traj.log")).unwrap();
    let err = o3dsim_err(&["bag", "import", f.to_str().unwrap(), "-o", out_s]);
    assert!(err.contains("traj.log") && err.contains("fewer poses than frames: 5 poses for 6 frames"), "{err}");
    assert_no_output(&out_dir);

    // An unknown image encoding: 8-bit depth.
    let f = dir.path().join("bad_depth");
    copy_dir(&src, &f, 2);
    std::fs::copy(src.join("trajectory_open3d_estimate_rel_frame0.log"), f.join("traj.log")).unwrap();
    image::GrayImage::new(640, 480).save(f.join("depth/00001.png")).unwrap();
    let err = o3dsim_err(&["bag", "import", f.to_str().unwrap(), "-o", out_s]);
    assert!(err.contains("00001.png") && err.contains("16-bit"), "{err}");
    assert_no_output(&out_dir);

    // An MKV without calibration, and one with an unknown colour codec.
    let mkv = std::fs::read(shared_data("azure_kinect/recording.mkv")).unwrap();
    let patch = |from: &[u8], to: &[u8]| {
        let mut b = mkv.clone();
        let i = b.windows(from.len()).position(|w| w == from).expect("pattern in mkv");
        b[i..i + to.len()].copy_from_slice(to);
        b
    };
    let nocal = dir.path().join("nocal.mkv");
    std::fs::write(&nocal, patch(b"calibration.json", b"calibratioX.json")).unwrap();
    let err = o3dsim_err(&["bag", "import", nocal.to_str().unwrap(), "-o", out_s]);
    assert!(err.contains("nocal.mkv") && err.contains("no calibration.json"), "{err}");
    let nojpeg = dir.path().join("nojpeg.mkv");
    std::fs::write(&nojpeg, patch(b"MJPG", b"H264")).unwrap();
    let err = o3dsim_err(&["bag", "import", nojpeg.to_str().unwrap(), "-o", out_s]);
    assert!(err.contains("nojpeg.mkv") && err.contains("unknown colour encoding"), "{err}");
    assert_no_output(&out_dir);

    // A truncated MCAP.
    let good = dir.path().join("good.mcap");
    let f = dir.path().join("small");
    copy_dir(&src, &f, 5);
    std::fs::copy(src.join("trajectory_open3d_estimate_rel_frame0.log"), f.join("traj.log")).unwrap();
    o3dsim_ok(&["bag", "import", f.to_str().unwrap(), "-o", good.to_str().unwrap()]);
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let err = o3dsim_err(&["bag", "info", cut.to_str().unwrap()]);
    assert!(err.contains("cut.mcap") && err.contains("truncated"), "{err}");
    let err = o3dsim_err(&["bag", "import", dir.path().join("nope").to_str().unwrap(), "-o", out_s]);
    assert!(err.contains("nope") && err.contains("no such file"), "{err}");
}
