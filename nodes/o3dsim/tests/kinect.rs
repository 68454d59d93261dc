//! Issue 21: the real Azure Kinect recording (../shared/data/azure_kinect/recording.mkv) end to
//! end. An `.mkv` has no poses: `perceive` runs without them, `map build` names the import
//! options that give one, and each option gives the driver's TF tree a pose in `map`:
//! `--static-pose` (perceive and map build agree: same labels, map centroids inside the
//! detector's boxes), `--trajectory` (TUM, matched with a tolerance, gaps are errors) and
//! `--tf-from` (a TF bag written by `rosbags`, an independent writer).
//! The perception test needs the ONNX Runtime library (`ORT_DYLIB_PATH`) and the MiniLM model
//! (`O3DSIM_MINILM_DIR`), both set up by `scripts/test.sh`.

mod common;

use common::*;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use o3dsim_kit::bag::BagReader;
use o3dsim_kit::import::{azure, isometry_from_msg};
use o3dsim_msgs::{CameraInfo, TFMessage};
use serde_json::Value;
use std::path::Path;

/// The recording's only capture is stamped 0.463945 s after the start of the recording.
const FRAME_STAMP_NS: i64 = 463_945_000;

fn mkv() -> String {
    shared_data("azure_kinect/recording.mkv").display().to_string()
}

/// The `/tf_static` edges of a bag: (parent, child, parent_from_child).
fn static_edges(bag: &str) -> Vec<(String, String, Isometry3<f64>)> {
    let reader = BagReader::open(bag).expect("open bag");
    let mut out = Vec::new();
    for (_, m) in reader.read_topic::<TFMessage>("/tf_static").expect("/tf_static") {
        for t in m.transforms {
            out.push((t.header.frame_id, t.child_frame_id, isometry_from_msg(&t.transform)));
        }
    }
    out
}

fn edge(edges: &[(String, String, Isometry3<f64>)], parent: &str, child: &str) -> Isometry3<f64> {
    let found = edges.iter().find(|(p, c, _)| p == parent && c == child);
    found.unwrap_or_else(|| panic!("no /tf_static {parent} → {child} in {edges:?}")).2
}

/// `rgb_camera_link` in `camera_base` from the factory calibration (PV0's Rt is colour from
/// depth, D0 the identity) and the driver's mount transform.
fn camera_base_from_rgb() -> Isometry3<f64> {
    let text = std::fs::read_to_string(shared_data("azure_kinect/calibration.json")).unwrap();
    let cal: Value = serde_json::from_str(&text).unwrap();
    let cams = cal["CalibrationInformation"]["Cameras"].as_array().unwrap();
    let pv = cams.iter().find(|c| c["Location"] == "CALIBRATION_CameraLocationPV0").unwrap();
    let nums = |v: &Value| v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<f64>>();
    let (r, t) = (nums(&pv["Rt"]["Rotation"]), nums(&pv["Rt"]["Translation"]));
    let r = nalgebra::Matrix3::from_row_slice(&r);
    let rot = nalgebra::Rotation3::from_matrix_eps(&r, 1e-9, 100, nalgebra::Rotation3::identity());
    let color_from_depth =
        Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), UnitQuaternion::from_rotation_matrix(&rot));
    azure::camera_base_from_depth_camera() * color_from_depth.inverse()
}

/// The single posed frame of a bag, through rgbd_ingest's synchroniser (map build's reader).
fn ingested_pose(bag: &str) -> Isometry3<f64> {
    let reader = BagReader::open(bag).expect("open bag");
    let (frames, stats) = rgbd_ingest::collect_frames(&reader, &rgbd_ingest::SyncConfig::default()).expect("frames");
    assert_eq!(frames.len(), 1, "one posed frame: {stats:?}");
    let ids = (frames[0].world_frame_id.as_str(), frames[0].camera_frame_id.as_str());
    assert_eq!(ids, ("map", "rgb_camera_link"));
    frames[0].world_from_camera
}

fn close(a: &Isometry3<f64>, b: &Isometry3<f64>, tol: f64) -> bool {
    (a.translation.vector - b.translation.vector).norm() < tol && a.rotation.angle_to(&b.rotation) < tol
}

/// The perceive JSON line of each frame.
fn perceive_json(bag: &str, perception: &str) -> (Vec<Value>, String) {
    let out = o3dsim(&["perceive", bag, "--perception", perception, "--json"]);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr).into_owned());
    assert!(out.status.success(), "perceive failed:\n{stdout}\n{stderr}");
    let json_lines = stdout.lines().filter(|l| l.starts_with('{'));
    let lines = json_lines.map(|l| serde_json::from_str(l).expect("perceive JSON")).collect();
    (lines, stderr)
}

#[test]
fn static_pose_map_matches_what_perceive_sees() {
    let root = repo_root();
    let perception = root.join("params/perception.yaml").display().to_string();
    let dir = tempfile::tempdir().expect("tempdir");
    let unposed = dir.path().join("unposed.mcap").display().to_string();
    let bag = dir.path().join("k4a.mcap").display().to_string();
    let map = dir.path().join("k4a.o3dsim").display().to_string();

    // Without a pose: perceive reports the frame (saying once that there is no pose), map build
    // says what is missing and names the options.
    let out = o3dsim_ok(&["bag", "import", &mkv(), "-o", &unposed]);
    assert!(out.contains("1 frames") && out.contains("--static-pose"), "{out}");
    let (unposed_frames, stderr) = perceive_json(&unposed, &perception);
    assert_eq!(unposed_frames.len(), 1, "the frame is perceived, not dropped");
    assert_eq!(unposed_frames[0]["posed"], false);
    assert_eq!(stderr.matches("no camera pose").count(), 1, "said once:\n{stderr}");
    let err = o3dsim_err(&["map", "build", &unposed, "-o", &map, "--detector", "--perception", &perception]);
    assert!(err.contains("no camera pose from TF"), "{err}");
    for option in ["--static-pose", "--trajectory", "--tf-from"] {
        assert!(err.contains(option), "map build should name {option}:\n{err}");
    }

    // camera_base 1 m above the map origin, level, looking along +x.
    o3dsim_ok(&["bag", "import", &mkv(), "-o", &bag, "--static-pose", "0,0,1.0,0,0,0"]);
    let edges = static_edges(&bag);
    let map_from_base = edge(&edges, "map", "camera_base");
    assert!((map_from_base.translation.vector - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
    let depth_from_rgb = edge(&edges, "depth_camera_link", "rgb_camera_link");
    let base_from_depth = edge(&edges, "camera_base", "depth_camera_link");
    let base_from_rgb = base_from_depth * depth_from_rgb;
    assert!(close(&base_from_rgb, &camera_base_from_rgb(), 1e-6), "driver tree from the calibration");
    // The colour camera sits ~32 mm to the side of the depth camera (its -x, image left).
    assert!((depth_from_rgb.inverse().translation.x + 0.032).abs() < 0.001, "{depth_from_rgb}");
    let map_from_rgb = ingested_pose(&bag);
    let chained = map_from_base * camera_base_from_rgb();
    assert!(close(&map_from_rgb, &chained, 1e-9), "map → rgb_camera_link via the chain");
    let forward = map_from_rgb.rotation * Vector3::z();
    assert!(forward.x > 0.99 && forward.z.abs() < 0.05, "colour camera looks about level along +x: {forward}");
    assert!((map_from_rgb.rotation * Vector3::y()).z < -0.99, "image down is map down");

    let (frames, _) = perceive_json(&bag, &perception);
    assert_eq!(frames.len(), 1);
    assert_eq!(frames[0]["posed"], true);
    assert_eq!(frames[0]["stamp_ns"], FRAME_STAMP_NS);
    assert_eq!(frames[0]["detections"], unposed_frames[0]["detections"], "a pose changes nothing perception sees");
    let dets = frames[0]["detections"].as_array().expect("detections");
    assert!(!dets.is_empty(), "the detector sees something in the recording");
    let boxes: Vec<(String, [f64; 4])> = dets
        .iter()
        .map(|d| {
            let b = d["bbox_px"].as_array().expect("bbox_px");
            (d["label"].as_str().expect("label").to_string(), [0, 1, 2, 3].map(|k| b[k].as_f64().expect("box")))
        })
        .collect();

    // One frame of a desk scene: an instance needs one detection (the default wants two); a mug
    // 0.3 m away gives ~30 voxels of 2.5 cm (the default minimum, 50, wants more views); the
    // camera sits on the desk, whose top is the lowest surface in view, and the floor filter
    // would take it for the floor (floor_clearance 0 keeps it).
    let mut params_text = std::fs::read_to_string(root.join("params/map_builder.yaml")).expect("map_builder.yaml");
    for (key, value) in [("obj_min_detections", "1"), ("obj_min_points", "20"), ("floor_clearance_m", "0.0")] {
        let line = params_text.lines().find(|l| l.trim_start().starts_with(&format!("{key}:"))).expect(key).to_string();
        let indent = &line[..line.len() - line.trim_start().len()];
        params_text = params_text.replace(&line, &format!("{indent}{key}: {value}"));
    }
    let params = dir.path().join("map_builder.yaml");
    std::fs::write(&params, params_text).unwrap();
    let params = params.display().to_string();
    let args = ["map", "build", &bag, "-o", &map, "--detector", "--perception", &perception, "--params", &params];
    let build = o3dsim_ok(&args);
    let info: Value = serde_json::from_str(&o3dsim_ok(&["map", "info", &map, "--json"])).expect("map info JSON");
    let instances = info["instances"].as_array().expect("instances");
    println!("perceive: {boxes:?}\n{build}");
    assert!(!instances.is_empty(), "the map holds the detected objects:\n{build}");

    let reader = BagReader::open(&bag).expect("open bag");
    let cam = &reader.read_topic::<CameraInfo>("/rgb/camera_info").expect("camera_info")[0].1;
    let [fx, fy, cx, cy] = cam.fx_fy_cx_cy();
    // Every detection with depth under its box is in the map (the colour camera sees wider than
    // the NFOV depth camera: detections at the image sides have no depth, hence no 3D points).
    let depth = &reader.read_topic::<o3dsim_msgs::Image>("/depth_to_rgb/image_raw").expect("depth")[0].1;
    let valid = |u: usize, v: usize| {
        let i = (v * depth.width as usize + u) * 2;
        u16::from_le_bytes([depth.data[i], depth.data[i + 1]]) > 0
    };
    let map_labels: Vec<&str> = instances.iter().map(|i| i["label"].as_str().expect("label")).collect();
    let mut with_depth = 0;
    for (label, b) in &boxes {
        let (u0, v0) = (b[0].max(0.0) as usize, b[1].max(0.0) as usize);
        let (u1, v1) = ((b[2] as usize).min(depth.width as usize - 1), (b[3] as usize).min(depth.height as usize - 1));
        let area = ((u1 - u0 + 1) * (v1 - v0 + 1)) as f64;
        let covered = (v0..=v1).flat_map(|v| (u0..=u1).map(move |u| (u, v))).filter(|&(u, v)| valid(u, v)).count();
        if covered as f64 > 0.1 * area {
            with_depth += 1;
            let in_map = map_labels.contains(&label.as_str());
            assert!(in_map, "perceive's {label} (with depth) is not in the map {map_labels:?}");
        }
    }
    assert!(with_depth > 0, "some detection has depth");
    for inst in instances {
        let label = inst["label"].as_str().expect("label");
        let centroid = inst["centroid"].as_array().expect("centroid");
        let c: Vec<f64> = centroid.iter().map(|v| v.as_f64().expect("number")).collect();
        let p = map_from_rgb.inverse() * Point3::new(c[0], c[1], c[2]);
        assert!(p.z > 0.1, "{label}: centroid behind the camera ({p})");
        // Fusion lifts registered-depth pixels with the pinhole intrinsics: project back the same way.
        let (u, v) = (fx * p.x / p.z + cx, fy * p.y / p.z + cy);
        let same_label: Vec<&[f64; 4]> = boxes.iter().filter(|(l, _)| l == label).map(|(_, b)| b).collect();
        assert!(!same_label.is_empty(), "map instance {label} is not among perceive's labels {boxes:?}");
        assert!(
            same_label.iter().any(|b| u >= b[0] && u <= b[2] && v >= b[1] && v <= b[3]),
            "{label}: centroid projects to ({u:.0}, {v:.0}), outside perceive's {label} boxes {same_label:?}"
        );
    }
}

/// The `/tf` map → camera_base transforms of a bag: (stamp ns, pose).
fn camera_base_tf(bag: &str) -> Vec<(i64, Isometry3<f64>)> {
    let reader = BagReader::open(bag).expect("open bag");
    let tf = reader.read_topic::<TFMessage>("/tf").expect("/tf");
    tf.into_iter()
        .flat_map(|(_, m)| m.transforms)
        .filter(|t| t.header.frame_id == "map" && t.child_frame_id == "camera_base")
        .map(|t| (t.header.stamp.as_nanos(), isometry_from_msg(&t.transform)))
        .collect()
}

#[test]
fn trajectory_file_is_matched_to_the_capture() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("k4a.mcap").display().to_string();
    let traj = dir.path().join("traj.txt");
    // Samples 8.9 ms before and 6.1 ms after the capture (neither on it): interpolated.
    std::fs::write(&traj, "# t tx ty tz qx qy qz qw\n0.455 1.0 0 1 0 0 0 1\n0.470 2.5 0 1 0 0 0 1\n").unwrap();
    let traj_s = traj.display().to_string();
    o3dsim_ok(&["bag", "import", &mkv(), "-o", &bag, "--trajectory", &traj_s]);
    let tf = camera_base_tf(&bag);
    assert_eq!(tf.len(), 1);
    assert_eq!(tf[0].0, FRAME_STAMP_NS, "stamped as the capture");
    let x_want = 1.0 + 1.5 * (0.463945 - 0.455) / 0.015;
    assert!((tf[0].1.translation.x - x_want).abs() < 1e-6, "{} vs {x_want}", tf[0].1);
    let want = Isometry3::translation(x_want, 0.0, 1.0) * camera_base_from_rgb();
    assert!(close(&ingested_pose(&bag), &want, 1e-6), "map build's reader finds the pose through the driver tree");

    // A gap: the nearest samples are 64 and 86 ms away.
    std::fs::write(&traj, "0.400 1.0 0 1 0 0 0 1\n0.550 2.5 0 1 0 0 0 1\n").unwrap();
    let err = o3dsim_err(&["bag", "import", &mkv(), "-o", &bag, "--trajectory", &traj_s]);
    assert!(err.contains("traj.txt") && err.contains("frame 0 at 0.463945 s has no pose within 0.02 s"), "{err}");
    assert!(err.contains("nearest pose at 0.400000 s is 0.064 s away"), "{err}");
    let err = o3dsim_err(&["bag", "import", &mkv(), "-o", &bag, "--trajectory", &traj_s, "--skip-unposed"]);
    assert!(err.contains("none of the 1 captures has a pose"), "{err}");
    o3dsim_ok(&["bag", "import", &mkv(), "-o", &bag, "--trajectory", &traj_s, "--max-time-diff-s", "0.1"]);
    // Options that contradict each other are refused by the command line.
    let both = ["bag", "import", &mkv(), "-o", &bag, "--trajectory", &traj_s, "--static-pose", "0,0,1,0,0,0"];
    let err = o3dsim_err(&both);
    assert!(err.contains("cannot be used with"), "{err}");
    let err = o3dsim_err(&["bag", "import", &mkv(), "-o", &bag, "--static-pose", "0,0,1"]);
    assert!(err.contains("six finite numbers"), "{err}");
}

/// Writes a TF recording with `rosbags` (tests/python/write_tf_bag.py) into `dir`.
fn rosbags_tf(dir: &Path, extra: &[&str]) -> String {
    let out = dir.display().to_string();
    let mut args = vec![out.as_str(), "--start-s", "1600000000.0", "--end-s", "1600000001.0", "--rate-hz", "50"];
    args.extend_from_slice(extra);
    let summary: Value = serde_json::from_str(python("write_tf_bag.py", &args).trim()).expect("summary");
    assert!(summary["tf"].as_u64().expect("tf count") > 0, "{summary}");
    out
}

#[test]
fn tf_from_a_rosbags_recording_is_matched_by_time() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("k4a.mcap").display().to_string();
    // The robot drives along +x at 0.5 m/s from 1600000000 s; the camera is mounted 0.5 m up.
    let robot = rosbags_tf(&dir.path().join("robot"), &[]);
    // The recording started at 1600000000 s on the robot's clock.
    o3dsim_ok(&["bag", "import", &mkv(), "-o", &bag, "--tf-from", &robot, "--time-offset-s", "1600000000"]);
    let edges = static_edges(&bag);
    assert!(edges.iter().any(|(p, c, _)| p == "base_link" && c == "camera_base"), "the robot's /tf_static is copied");
    let x = 0.5 * FRAME_STAMP_NS as f64 * 1e-9;
    let want = Isometry3::translation(x, 0.0, 0.5) * camera_base_from_rgb();
    let got = ingested_pose(&bag);
    assert!(close(&got, &want, 1e-6), "interpolated between the 50 Hz samples: {got} vs {want}");

    // Stamps on different clocks: no TF near the frame, and the error says why.
    let err = o3dsim_err(&["bag", "import", &mkv(), "-o", &bag, "--tf-from", &robot]);
    assert!(err.contains("robot") && err.contains("TF map → base_link") && err.contains("--time-offset-s"), "{err}");
    // A gap in the robot's TF around the capture.
    let gappy = rosbags_tf(&dir.path().join("gappy"), &["--gap-s", "1600000000.40", "1600000000.55"]);
    let args = ["bag", "import", &mkv(), "-o", &bag, "--tf-from", &gappy, "--time-offset-s", "1600000000"];
    let err = o3dsim_err(&args);
    assert!(err.contains("frame 0 at 1600000000.463945 s has no pose within 0.02 s"), "{err}");
    assert!(err.contains("TF map → base_link: nearest sample at 1600000000.380000 s is 0.084 s away"), "{err}");
}
