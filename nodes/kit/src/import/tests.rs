//! Issue 13 import checks: files are read by their real codec, images are bounded before they
//! are decoded, and non-finite, outlier or non-rigid poses are errors naming the file and line.

use std::io::Cursor;
use std::path::Path;

use nalgebra::{Matrix4, Vector3};

use super::*;
use crate::bag::BagReader;

fn encoded(format: image::ImageFormat, w: u32, h: u32) -> Vec<u8> {
    let rgb = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([x as u8 * 20, y as u8 * 20, 90]));
    let mut out = Cursor::new(Vec::new());
    rgb.write_to(&mut out, format).unwrap();
    out.into_inner()
}

fn depth_png(w: u32, h: u32) -> Vec<u8> {
    let d = image::ImageBuffer::<image::Luma<u16>, _>::from_pixel(w, h, image::Luma([5000u16]));
    let mut out = Cursor::new(Vec::new());
    d.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

#[test]
fn codecs_are_sniffed_from_magic_bytes() {
    assert_eq!(ImageCodec::sniff(&encoded(image::ImageFormat::Jpeg, 4, 4)), Some(ImageCodec::Jpeg));
    assert_eq!(ImageCodec::sniff(&encoded(image::ImageFormat::Png, 4, 4)), Some(ImageCodec::Png));
    assert_eq!(ImageCodec::sniff(b"GIF89a"), None);
    assert_eq!(ImageCodec::sniff(&[0xFF, 0xD8]), None);
    assert_eq!(ImageCodec::from_extension(Path::new("a/B.JPG")), Some(ImageCodec::Jpeg));
    assert_eq!(ImageCodec::from_extension(Path::new("a/b.tiff")), None);
}

#[test]
fn decode_image_uses_the_real_codec_and_bounds_the_size() {
    let jpeg = encoded(image::ImageFormat::Jpeg, 8, 6);
    let (codec, img) = decode_image(Path::new("frame.png"), &jpeg, None).unwrap();
    assert_eq!((codec, img.width(), img.height()), (ImageCodec::Jpeg, 8, 6));
    let e = decode_image(Path::new("frame.png"), &jpeg, Some((640, 480))).unwrap_err().to_string();
    assert!(e.contains("frame.png") && e.contains("image is 8x6, expected 640x480"), "{e}");
    let e = decode_image(Path::new("notes.png"), b"hello world", None).unwrap_err().to_string();
    assert!(e.contains("notes.png") && e.contains("not a JPEG or PNG image (first bytes 68 65 6C 6C)"), "{e}");
    // A PNG whose header claims more than the import limit (a 1x1 PNG with its IHDR patched to
    // 20000x20000 and its CRC fixed): refused from the header, before the pixels.
    let mut png = encoded(image::ImageFormat::Png, 1, 1);
    png[16..20].copy_from_slice(&20_000u32.to_be_bytes());
    png[20..24].copy_from_slice(&20_000u32.to_be_bytes());
    let crc = crc32(&png[12..29]);
    png[29..33].copy_from_slice(&crc.to_be_bytes());
    let e = decode_image(Path::new("huge.png"), &png, None).unwrap_err().to_string();
    assert!(e.contains("huge.png") && e.contains("image 20000x20000 exceeds"), "{e}");
}

/// CRC-32 (IEEE) as PNG chunks use it.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

#[test]
fn rigid_matrices_are_checked() {
    let p = Path::new("traj.log");
    let mut m = Matrix4::<f64>::identity();
    m[(0, 3)] = 2.5;
    let iso = rigid_from_matrix(p, "pose 0", &m).unwrap();
    assert_eq!(iso.translation.vector, Vector3::new(2.5, 0.0, 0.0));

    let mut far = m;
    far[(0, 3)] = 1e30;
    let e = rigid_from_matrix(p, "pose 3 (lines 16-20)", &far).unwrap_err().to_string();
    assert!(e.contains("traj.log") && e.contains("pose 3 (lines 16-20)") && e.contains("beyond"), "{e}");
    let mut nan = m;
    nan[(1, 1)] = f64::NAN;
    assert!(rigid_from_matrix(p, "pose 0", &nan).unwrap_err().to_string().contains("non-finite"));
    let scaled = m * 2.0;
    assert!(rigid_from_matrix(p, "pose 0", &scaled).is_err(), "scaled matrix (and last row 0 0 0 2)");
    let mut scaled_rot = m;
    scaled_rot[(0, 0)] = 1.1;
    let e = rigid_from_matrix(p, "pose 0", &scaled_rot).unwrap_err().to_string();
    assert!(e.contains("not a rotation"), "{e}");
    let mut mirror = m;
    mirror[(2, 2)] = -1.0;
    assert!(rigid_from_matrix(p, "pose 0", &mirror).unwrap_err().to_string().contains("det = -1"));
    let mut projective = m;
    projective[(3, 0)] = 0.5;
    assert!(rigid_from_matrix(p, "pose 0", &projective).unwrap_err().to_string().contains("0 0 0 1"));
}

#[test]
#[allow(clippy::approx_constant)] // 0.7071: a quaternion printed with 4 decimals, as logs do
fn tum_poses_are_checked() {
    let p = Path::new("groundtruth.txt");
    let ok = rigid_from_tum(p, "line 3", &[1.0, 2.0, 3.0, 0.0, 0.0, 0.7071, 0.7071]).unwrap();
    assert!((ok.rotation.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-3);
    let e = rigid_from_tum(p, "line 9", &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0]).unwrap_err().to_string();
    assert!(e.contains("groundtruth.txt") && e.contains("line 9") && e.contains("quaternion norm"), "{e}");
    assert!(rigid_from_tum(p, "line 9", &[0.0; 7]).is_err(), "zero quaternion");
    assert!(rigid_from_tum(p, "line 9", &[f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).is_err());
    assert!(rigid_from_tum(p, "line 9", &[0.0, -2e4, 0.0, 0.0, 0.0, 0.0, 1.0]).is_err());
}

/// A TUM folder of `n` frames of 8x6; `color` gives each colour file's (name, bytes).
fn tum_folder(
    dir: &Path,
    n: usize,
    color: impl Fn(usize) -> (String, Vec<u8>),
    gt_line: impl Fn(usize, f64) -> String,
) {
    std::fs::create_dir_all(dir.join("rgb")).unwrap();
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    let (mut rgb, mut depth) = (String::new(), String::new());
    let mut gt = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for i in 0..n {
        let t = 1305031102.0 + i as f64 * 0.1;
        let (name, bytes) = color(i);
        std::fs::write(dir.join("rgb").join(&name), bytes).unwrap();
        std::fs::write(dir.join(format!("depth/{i}.png")), depth_png(8, 6)).unwrap();
        rgb += &format!("{t:.6} rgb/{name}\n");
        depth += &format!("{t:.6} depth/{i}.png\n");
        gt += &gt_line(i, t);
    }
    std::fs::write(dir.join("rgb.txt"), rgb).unwrap();
    std::fs::write(dir.join("depth.txt"), depth).unwrap();
    std::fs::write(dir.join("groundtruth.txt"), gt).unwrap();
}

fn unit_pose(_: usize, t: f64) -> String {
    format!("{t:.4} 0.5 0 1 0 0 0 1\n")
}

#[test]
fn jpeg_named_png_is_imported_as_jpeg() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    let jpeg = encoded(image::ImageFormat::Jpeg, 8, 6);
    let png = encoded(image::ImageFormat::Png, 8, 6);
    // Frame 0 is a JPEG named .png, frame 1 a real PNG.
    tum_folder(&src, 2, |i| (format!("{i}.png"), if i == 0 { jpeg.clone() } else { png.clone() }), unit_pose);
    let out = dir.path().join("out.mcap");
    let summary = import(&src, &out, &ImportOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!(summary.frames, 2);
    let colors = BagReader::open(&out).unwrap().read_topic::<m::CompressedImage>(topics::COLOR_COMPRESSED).unwrap();
    let formats: Vec<&str> = colors.iter().map(|(_, c)| c.format.as_str()).collect();
    assert_eq!(formats, ["jpeg", "png"]);
    assert_eq!(colors[0].1.data, jpeg, "the JPEG passes through unchanged");
}

#[test]
fn non_image_colour_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    tum_folder(&src, 1, |i| (format!("{i}.png"), b"not an image at all".to_vec()), unit_pose);
    let out = dir.path().join("out.mcap");
    let e = import(&src, &out, &ImportOptions::default(), &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("0.png") && e.contains("not a JPEG or PNG"), "{e}");
    assert!(!out.exists());
}

#[test]
fn bad_tum_poses_name_their_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &str); 4] = [
        ("nan", "nan 0 0 0 0 0 1"),
        ("far", "1e30 0 0 0 0 0 1"),
        ("scaled_q", "0 0 0 0 0 0 1.5"),
        ("short", "0 0 0 0 0 1"),
    ];
    for (name, pose) in cases {
        let src = dir.path().join(name);
        // Frame 1's pose (line 3 of groundtruth.txt, after the comment) is the bad one.
        tum_folder(
            &src,
            3,
            |i| (format!("{i}.png"), encoded(image::ImageFormat::Png, 8, 6)),
            |i, t| {
                if i == 1 {
                    format!("{t:.4} {pose}\n")
                } else {
                    unit_pose(i, t)
                }
            },
        );
        let out = dir.path().join(format!("{name}.mcap"));
        let e = import(&src, &out, &ImportOptions::default(), &mut |_, _| {}).unwrap_err().to_string();
        assert!(e.contains("groundtruth.txt") && e.contains("line 3"), "{name}: {e}");
        assert!(!out.exists(), "{name}: output written");
    }
    // A timestamp that does not fit i64 nanoseconds.
    let src = dir.path().join("late");
    tum_folder(&src, 1, |i| (format!("{i}.png"), encoded(image::ImageFormat::Png, 8, 6)), unit_pose);
    std::fs::write(src.join("rgb.txt"), "1e300 rgb/0.png\n").unwrap();
    let e = import(&src, &dir.path().join("late.mcap"), &ImportOptions::default(), &mut |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("rgb.txt") && e.to_string().contains("line 1: timestamp"), "{e}");
}

#[test]
fn bad_options_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    tum_folder(&src, 1, |i| (format!("{i}.png"), encoded(image::ImageFormat::Png, 8, 6)), unit_pose);
    for opts in [
        ImportOptions { depth_scale: Some(0.0), ..Default::default() },
        ImportOptions { depth_scale: Some(f64::NAN), ..Default::default() },
        ImportOptions { intrinsics: Some([f64::NAN, 1.0, 1.0, 1.0]), ..Default::default() },
        ImportOptions { intrinsics: Some([-5.0, 5.0, 1.0, 1.0]), ..Default::default() },
    ] {
        let out = dir.path().join("o.mcap");
        let e = import(&src, &out, &opts, &mut |_, _| {}).unwrap_err().to_string();
        assert!(e.contains("depth scale") || e.contains("intrinsics"), "{opts:?}: {e}");
        assert!(!out.exists());
    }
}

fn log_block(k: usize, m: &Matrix4<f64>) -> String {
    let mut s = format!("{k} {k} {}\n", k + 1);
    for r in 0..4 {
        s += &format!("{} {} {} {}\n", m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)]);
    }
    s
}

#[test]
fn bad_redwood_poses_name_their_lines() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("traj.log");
    let id = Matrix4::<f64>::identity();
    let mut far = id;
    far[(1, 3)] = -1e30;
    // A blank line between the poses: line numbers count it.
    std::fs::write(&path, format!("{}\n{}", log_block(0, &id), log_block(1, &far))).unwrap();
    let e = folder::read_redwood_log(&path).unwrap_err().to_string();
    assert!(e.contains("traj.log") && e.contains("pose 1 (lines 7-11)") && e.contains("translation"), "{e}");
    let mut sheared = id;
    sheared[(0, 1)] = 0.3;
    std::fs::write(&path, log_block(0, &sheared)).unwrap();
    let e = folder::read_redwood_log(&path).unwrap_err().to_string();
    assert!(e.contains("pose 0 (lines 1-5)") && e.contains("not a rotation"), "{e}");
    std::fs::write(&path, log_block(0, &id) + &log_block(1, &id)).unwrap();
    assert_eq!(folder::read_redwood_log(&path).unwrap().len(), 2);
}

// ---- Issue 21: poses for recordings without them (static pose, trajectory file, TF bag). ----

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use pose::PoseSource;

/// The `/tf_static` edges of a bag: (parent, child) → parent_from_child.
fn statics(bag: &Path) -> Vec<(String, String, Isometry3<f64>)> {
    let reader = BagReader::open(bag).unwrap();
    let mut out = Vec::new();
    for (_, msg) in reader.read_topic::<m::TFMessage>(topics::TF_STATIC).unwrap() {
        for t in msg.transforms {
            out.push((t.header.frame_id.clone(), t.child_frame_id.clone(), isometry_from_msg(&t.transform)));
        }
    }
    out
}

/// The `/tf` transforms of a bag: (stamp ns, parent, child, parent_from_child).
fn dynamic_tf(bag: &Path) -> Vec<(i64, String, String, Isometry3<f64>)> {
    let reader = BagReader::open(bag).unwrap();
    let mut out = Vec::new();
    for (_, msg) in reader.read_topic::<m::TFMessage>(topics::TF).unwrap() {
        for t in msg.transforms {
            let stamp = t.header.stamp.as_nanos();
            out.push((stamp, t.header.frame_id.clone(), t.child_frame_id.clone(), isometry_from_msg(&t.transform)));
        }
    }
    out
}

#[test]
fn driver_mount_transform_is_the_ros_drivers() {
    // The Azure Kinect ROS driver's camera_base → depth_camera_link rotation, computed from its
    // tf2 setEuler calls independently (numpy): (x, y, z, w) = (0.5255, -0.5255, 0.4731, -0.4731).
    let iso = azure::camera_base_from_depth_camera();
    let q = iso.rotation.quaternion();
    let want = [0.525_482_75, -0.525_482_75, 0.473_146_79, -0.473_146_79];
    let sign = if q.w * want[3] < 0.0 { -1.0 } else { 1.0 };
    for (got, want) in [q.i, q.j, q.k, q.w].iter().zip(want) {
        assert!((sign * got - want).abs() < 1e-6, "quaternion {q:?}");
    }
    assert!((iso.translation.vector - Vector3::new(0.0, 0.0, 0.0018)).norm() < 1e-12);
    // The depth camera looks forward (+x of camera_base), 6° down; image right is -y, down is -z.
    let z = iso.rotation * Vector3::z();
    let tilt = 6f64.to_radians();
    assert!((z - Vector3::new(tilt.cos(), 0.0, -tilt.sin())).norm() < 1e-9, "optical z {z}");
    assert!((iso.rotation * Vector3::x() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9);
    // A folder camera's optical frame: z forward along +x, x right (-y), y down (-z).
    let o = pose::camera_base_from_optical();
    assert!((o.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12);
    assert!((o.rotation * Vector3::x() + Vector3::y()).norm() < 1e-12);
    assert!((o.rotation * Vector3::y() + Vector3::z()).norm() < 1e-12);
}

#[test]
fn calibration_extrinsics_are_colour_from_depth() {
    let cam = |loc: &str, rot: [f64; 9], t: [f64; 3], w: u32, h: u32| {
        serde_json::json!({
            "Location": loc, "SensorWidth": w, "SensorHeight": h, "MetricRadius": 1.7,
            "Intrinsics": {"ModelParameters": [0.5, 0.5, 0.5, 0.5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]},
            "Rt": {"Rotation": rot, "Translation": t},
        })
    };
    let id = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let (c, s) = (0.1f64.cos(), 0.1f64.sin());
    let rx = [1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c];
    // Reference frame = depth camera (identity), as in factory calibrations.
    let json = serde_json::json!({"CalibrationInformation": {"Cameras": [
        cam("CALIBRATION_CameraLocationD0", id, [0.0, 0.0, 0.0], 1024, 1024),
        cam("CALIBRATION_CameraLocationPV0", rx, [-0.032, -0.002, 0.004], 4096, 3072),
    ]}});
    let bytes = serde_json::to_vec(&json).unwrap();
    let cal = azure::parse_calibration(Path::new("c.json"), &bytes, (1280, 720), (640, 576)).unwrap();
    // p_color = R p_depth + t: the depth origin lands at t in the colour frame.
    let origin = cal.color_from_depth * nalgebra::Point3::origin();
    assert!((origin.coords - Vector3::new(-0.032, -0.002, 0.004)).norm() < 1e-9, "{origin}");
    assert!((cal.color_from_depth.rotation.angle() - 0.1).abs() < 1e-9);
    // A reference frame that is not the depth camera: colour from depth = Rt(PV0) * Rt(D0)⁻¹.
    let json = serde_json::json!({"CalibrationInformation": {"Cameras": [
        cam("CALIBRATION_CameraLocationD0", id, [0.0, 0.0, 0.5], 1024, 1024),
        cam("CALIBRATION_CameraLocationPV0", id, [0.1, 0.0, 0.5], 4096, 3072),
    ]}});
    let bytes = serde_json::to_vec(&json).unwrap();
    let cal = azure::parse_calibration(Path::new("c.json"), &bytes, (1280, 720), (640, 576)).unwrap();
    assert!((cal.color_from_depth.translation.vector - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-9);
    // A non-rigid Rt is refused with the camera named.
    let json = serde_json::json!({"CalibrationInformation": {"Cameras": [
        cam("CALIBRATION_CameraLocationD0", id, [0.0, 0.0, 0.0], 1024, 1024),
        cam("CALIBRATION_CameraLocationPV0", [2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], [0.0; 3], 4096, 3072),
    ]}});
    let e = azure::parse_calibration(Path::new("c.json"), &serde_json::to_vec(&json).unwrap(), (1280, 720), (640, 576));
    let e = e.unwrap_err().to_string();
    assert!(e.contains("PV0") && e.contains("not a rotation"), "{e}");
}

#[test]
fn static_pose_is_checked() {
    let yaw = std::f64::consts::FRAC_PI_2;
    let PoseSource::Static(p) = PoseSource::static_from_xyz_rpy([1.0, 2.0, 3.0, 0.0, 0.0, yaw]).unwrap() else {
        panic!("not a static pose");
    };
    assert!((p.translation.vector - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-12);
    assert!((p.rotation * Vector3::x() - Vector3::y()).norm() < 1e-12, "yaw 90° turns +x into +y");
    let e = PoseSource::static_from_xyz_rpy([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap_err().to_string();
    assert!(e.contains("--static-pose") && e.contains("non-finite"), "{e}");
    let e = PoseSource::static_from_xyz_rpy([0.0, 0.0, 1e9, 0.0, 0.0, 0.0]).unwrap_err().to_string();
    assert!(e.contains("--static-pose") && e.contains("beyond"), "{e}");
}

/// A TUM folder of `n` frames (t_i = 1305031102.0 + 0.1 i) without `groundtruth.txt`.
fn unposed_tum(dir: &Path, n: usize) -> Vec<f64> {
    tum_folder(dir, n, |i| (format!("{i}.png"), encoded(image::ImageFormat::Png, 8, 6)), unit_pose);
    std::fs::remove_file(dir.join("groundtruth.txt")).unwrap();
    (0..n).map(|i| 1305031102.0 + i as f64 * 0.1).collect()
}

#[test]
fn folder_without_poses_names_the_options() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    unposed_tum(&src, 2);
    let out = dir.path().join("o.mcap");
    let e = import(&src, &out, &ImportOptions::default(), &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("groundtruth.txt") && e.contains("--trajectory") && e.contains("--static-pose"), "{e}");
    assert!(!out.exists());
}

#[test]
fn tum_trajectory_is_matched_with_a_tolerance_and_gaps_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    let t = unposed_tum(&src, 4);
    // Frame 0: one sample 7 ms late. Frame 1: samples 10 ms either side (interpolated).
    // Frame 2: nothing within 0.02 s (a gap: nearest sample 50 ms away). Frame 3: 4 ms early.
    let traj = dir.path().join("traj.txt");
    let lines = [
        format!("{:.6} 0.5 0 1 0 0 0 1", t[0] + 0.007),
        format!("{:.6} 1.0 0 1 0 0 0 1", t[1] - 0.010),
        format!("{:.6} 2.0 0 1 0 0 0 1", t[1] + 0.010),
        format!("{:.6} 4.0 0 1 0 0 0 1", t[2] + 0.050),
        format!("{:.6} 3.0 0 1 0 0 0 1", t[3] - 0.004),
    ];
    std::fs::write(&traj, format!("# t tx ty tz qx qy qz qw\n{}\n", lines.join("\n"))).unwrap();
    let out = dir.path().join("o.mcap");
    let opts = ImportOptions { pose: PoseSource::Trajectory(traj.clone()), ..Default::default() };
    let e = import(&src, &out, &opts, &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("traj.txt") && e.contains("frame 2 at 1305031102.200000 s"), "{e}");
    assert!(e.contains("0.050 s away"), "{e}");
    assert!(e.contains("--skip-unposed"), "{e}");
    assert!(!out.exists(), "no bag on error");

    let opts = ImportOptions { skip_unposed: true, ..opts };
    let summary = import(&src, &out, &opts, &mut |_, _| {}).unwrap();
    assert_eq!((summary.frames, summary.skipped_unposed), (3, 1));
    let tf = dynamic_tf(&out);
    let stamps: Vec<i64> = tf.iter().map(|(s, ..)| *s).collect();
    let want: Vec<i64> = [0, 1, 3].iter().map(|&i| (t[i] * 1e9).round() as i64).collect();
    assert_eq!(stamps, want, "one map → camera_base per written frame, at the frame stamp");
    assert!(tf.iter().all(|(_, p, c, _)| p == frames::MAP && c == frames::CAMERA_BASE));
    let xs: Vec<f64> = tf.iter().map(|(.., iso)| iso.translation.x).collect();
    // TUM stamps are f64 seconds: about 0.2 µs of rounding at 1.3e9 s, 1e-5 of a 20 ms span.
    for (got, want) in xs.iter().zip([0.5, 1.5, 3.0]) {
        assert!((got - want).abs() < 1e-4, "x {xs:?}");
    }
    let st = statics(&out);
    assert_eq!(st.len(), 1);
    assert_eq!((st[0].0.as_str(), st[0].1.as_str()), (frames::CAMERA_BASE, frames::RGB_CAMERA));
    // A wider tolerance takes the 50 ms sample for frame 2.
    let opts = ImportOptions { skip_unposed: false, max_time_diff_s: 0.06, ..opts };
    assert_eq!(import(&src, &out, &opts, &mut |_, _| {}).unwrap().frames, 4);
    // Tolerances that mean nothing are refused.
    for bad in [f64::NAN, -0.1, 100.0] {
        let opts = ImportOptions { max_time_diff_s: bad, ..opts.clone() };
        let e = import(&src, &out, &opts, &mut |_, _| {}).unwrap_err().to_string();
        assert!(e.contains("--max-time-diff-s"), "{bad}: {e}");
    }
}

#[test]
fn trajectory_on_another_clock_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    let t = unposed_tum(&src, 1);
    let traj = dir.path().join("traj.txt");
    std::fs::write(&traj, "0.0 0 0 1 0 0 0 1\n1.0 0 0 1 0 0 0 1\n").unwrap();
    let opts = ImportOptions { pose: PoseSource::Trajectory(traj), ..Default::default() };
    let e = import(&src, &dir.path().join("o.mcap"), &opts, &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("poses span 0.000..1.000 s") && e.contains("--time-offset-s"), "{e}");
    // Shifting the frames onto the trajectory's clock matches them.
    let opts = ImportOptions { time_offset_ns: -((t[0] - 0.5) * 1e9).round() as i64, max_time_diff_s: 0.6, ..opts };
    let out = dir.path().join("o.mcap");
    assert_eq!(import(&src, &out, &opts, &mut |_, _| {}).unwrap().frames, 1);
    assert_eq!(dynamic_tf(&out)[0].0, 500_000_000);
}

#[test]
fn redwood_trajectory_matches_by_frame_index() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    unposed_tum(&src, 3);
    let mut id = Matrix4::<f64>::identity();
    let mut log = String::new();
    for k in [0usize, 2] {
        id[(0, 3)] = k as f64;
        log += &log_block(k, &id);
    }
    let traj = dir.path().join("traj.log");
    std::fs::write(&traj, log).unwrap();
    let out = dir.path().join("o.mcap");
    let opts = ImportOptions { pose: PoseSource::Trajectory(traj), ..Default::default() };
    let e = import(&src, &out, &opts, &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("traj.log") && e.contains("no pose for frame 1") && e.contains("frames 0..=2"), "{e}");
    let summary = import(&src, &out, &ImportOptions { skip_unposed: true, ..opts }, &mut |_, _| {}).unwrap();
    assert_eq!((summary.frames, summary.skipped_unposed), (2, 1));
    let xs: Vec<f64> = dynamic_tf(&out).iter().map(|(.., iso)| iso.translation.x).collect();
    assert_eq!(xs, [0.0, 2.0]);
}

/// A bag with `/tf_static` odom → camera_base (0.5 m up) and `/tf` map → odom at `stamps_ns`
/// (x = seconds since the first stamp).
fn tf_bag(path: &Path, stamps_ns: &[i64], mount_child: &str) {
    let mut w = crate::bag::BagWriter::create(path).unwrap();
    let ts = |stamp: i64, parent: &str, child: &str, iso: &Isometry3<f64>| m::TransformStamped {
        header: m::Header::new(stamp, parent),
        child_frame_id: child.into(),
        transform: transform_msg(iso),
    };
    let mount = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.5), UnitQuaternion::identity());
    let msg = m::TFMessage { transforms: vec![ts(0, "odom", mount_child, &mount)] };
    w.write_with_qos(topics::TF_STATIC, 0, &msg, crate::bag::RecordedQos::Latched).unwrap();
    for &s in stamps_ns {
        let x = (s - stamps_ns[0]) as f64 * 1e-9;
        let iso = Isometry3::translation(x, 0.0, 0.0);
        w.write(topics::TF, s as u64, &m::TFMessage { transforms: vec![ts(s, "map", "odom", &iso)] }).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn tf_from_another_bag_is_copied_and_checked() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    let t = unposed_tum(&src, 3);
    let t_ns: Vec<i64> = t.iter().map(|s| (s * 1e9).round() as i64).collect();
    // 50 Hz TF from 2 s before the first frame to 2 s after the last, minus 150 ms around frame 1.
    let (from, to) = (t_ns[0] - 2_000_000_000, t_ns[2] + 2_000_000_000);
    let all: Vec<i64> = (0..).map(|k| from + k * 20_000_000).take_while(|s| *s <= to).collect();
    let gap: Vec<i64> = all.iter().copied().filter(|s| (s - t_ns[1]).abs() > 75_000_000).collect();
    let out = dir.path().join("o.mcap");

    let other = dir.path().join("robot.mcap");
    tf_bag(&other, &all, frames::CAMERA_BASE);
    let opts = ImportOptions { pose: PoseSource::TfFrom(other.clone()), ..Default::default() };
    assert_eq!(import(&src, &out, &opts, &mut |_, _| {}).unwrap().frames, 3);
    let tf = dynamic_tf(&out);
    let (lo, hi) = (tf.first().unwrap().0, tf.last().unwrap().0);
    assert!(lo >= t_ns[0] - 1_020_000_000 && hi <= t_ns[2] + 1_020_000_000, "copied over the frames' span only");
    assert!(tf.windows(2).all(|w| w[0].0 < w[1].0), "in time order");
    let st = statics(&out);
    assert!(st.iter().any(|(p, c, _)| p == "odom" && c == frames::CAMERA_BASE), "{st:?}");
    assert!(st.iter().any(|(p, c, _)| p == frames::CAMERA_BASE && c == frames::RGB_CAMERA), "{st:?}");
    // TF is written before the frame that needs it: the sample at each frame stamp comes first.
    let reader = BagReader::open(&out).unwrap();
    let order: Vec<(String, u64)> = reader.messages().map(|m| m.unwrap()).map(|m| (m.topic, m.log_time_ns)).collect();
    let first_color = order.iter().position(|(t, _)| t == topics::COLOR_COMPRESSED).unwrap();
    assert!(order[..first_color].iter().any(|(t, s)| t == topics::TF && *s as i64 == t_ns[0]));

    tf_bag(&other, &gap, frames::CAMERA_BASE);
    let e = import(&src, &out, &opts, &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("robot.mcap") && e.contains("frame 1") && e.contains("TF map → odom"), "{e}");
    let summary = import(&src, &out, &ImportOptions { skip_unposed: true, ..opts.clone() }, &mut |_, _| {}).unwrap();
    assert_eq!((summary.frames, summary.skipped_unposed), (2, 1));

    tf_bag(&other, &all, "base_link");
    let e = import(&src, &out, &opts, &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("no transform to camera_base") && e.contains("base_link, odom"), "{e}");
    let missing = ImportOptions { pose: PoseSource::TfFrom(dir.path().join("nope.mcap")), ..Default::default() };
    let e = import(&src, &out, &missing, &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("nope.mcap") && e.contains("no such bag"), "{e}");
}
