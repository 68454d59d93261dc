//! Map building accuracy on real data: `o3dsim bag import` of ../shared/data/livingroom1
//! (211 frames), `o3dsim map build` with the real CenterNet detector, `o3dsim map info --json`.
//! The scene holds one lounge chair and one TV (the data's README): the map must hold exactly one
//! instance of each, the chair of a plausible size and where the detector sees it from two views
//! about 90° apart.
//! Needs the ONNX Runtime library (`ORT_DYLIB_PATH`) and the MiniLM model (`O3DSIM_MINILM_DIR`),
//! both set up by `scripts/test.sh`. The instance counts are also the README's figures.

mod common;
mod figures;

use common::*;
use o3dsim_kit::bag::BagReader;
use o3dsim_msgs::{CameraInfo, TFMessage};
use serde_json::Value;

/// The instances of `info` with this label.
fn with_label<'a>(info: &'a Value, label: &str) -> Vec<&'a Value> {
    info["instances"].as_array().expect("instances array").iter().filter(|i| i["label"] == label).collect()
}

fn vec3(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap_or_else(|| panic!("expected [x, y, z], got {v}"));
    assert_eq!(a.len(), 3, "{v}");
    [0, 1, 2].map(|k| a[k].as_f64().unwrap_or_else(|| panic!("expected a number in {v}")))
}

/// The boxes (`[x0, y0, x1, y1]` pixels) the detector reports for `label` in frame `frame`.
fn detector_boxes(bag: &str, perception: &str, frame: usize, label: &str) -> Vec<[f64; 4]> {
    let out = o3dsim_ok(&[
        "perceive",
        bag,
        "--frames",
        &format!("{frame}..{}", frame + 1),
        "--perception",
        perception,
        "--json",
    ]);
    let line = out.lines().find(|l| l.starts_with('{')).unwrap_or_else(|| panic!("no JSON line from perceive:\n{out}"));
    let summary: Value = serde_json::from_str(line).expect("perceive JSON");
    summary["detections"]
        .as_array()
        .expect("detections array")
        .iter()
        .filter(|d| d["label"] == label)
        .map(|d| {
            let b = d["bbox_px"].as_array().expect("bbox_px");
            [0, 1, 2, 3].map(|k| b[k].as_f64().expect("box coordinate"))
        })
        .collect()
}

#[test]
fn livingroom1_map_has_one_chair_and_one_tv() {
    let src = shared_data("livingroom1");
    let root = repo_root();
    let perception = root.join("params/perception.yaml").display().to_string();
    let params = root.join("params/map_builder.yaml").display().to_string();
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("livingroom1.mcap").display().to_string();
    let map = dir.path().join("livingroom1.o3dsim").display().to_string();
    let t0 = std::time::Instant::now();
    o3dsim_ok(&["bag", "import", src.to_str().expect("utf-8 path"), "-o", &bag]);
    let build =
        o3dsim_ok(&["map", "build", &bag, "-o", &map, "--detector", "--perception", &perception, "--params", &params]);
    let build_s = t0.elapsed().as_secs_f64();
    let info: Value = serde_json::from_str(&o3dsim_ok(&["map", "info", &map, "--json"])).expect("map info JSON");
    println!("import + build {build_s:.1} s\n{build}");
    assert_eq!(info["created"]["frames"], 211, "every frame fused");
    assert!(
        info["models"].as_array().expect("models").iter().any(|m| m["role"] == "detector"),
        "built with the detector"
    );

    let chairs = with_label(&info, "chair");
    let tvs = with_label(&info, "tv");
    assert_eq!(chairs.len(), 1, "exactly one chair instance:\n{build}");
    assert_eq!(tvs.len(), 1, "exactly one tv instance:\n{build}");
    // Measured: 3 instances (chair, tv and a vase on the sideboard); a second chair or a tenth
    // instance is a regression even while one chair and one tv exist.
    let instances = info["instances"].as_array().map_or(0, Vec::len);
    assert!(instances <= 4, "{instances} instances, at most 4 expected:\n{build}");

    // The chair: fused from most of the ~150 frames that detect it, a dense cloud, the size of a
    // lounge chair (each side 0.4..1.5 m, gravity-aligned box).
    let chair = chairs[0];
    let points = chair["points"].as_u64().expect("points");
    let detections = chair["detections"].as_u64().expect("detections");
    assert!(points > 500, "chair has only {points} points");
    assert!(detections >= 100, "chair fused from only {detections} detections");
    let size = vec3(&chair["obb_size"]);
    assert!(size.iter().all(|s| (0.4..=1.5).contains(s)), "chair box {size:?} m is not chair-sized");

    // The chair centroid is where the detector sees the chair: it projects into the chair box
    // of frame 0 and of frame 170 (the camera has circled about 90° around it in between).
    let reader = BagReader::open(std::path::Path::new(&bag)).expect("open bag");
    let tf = reader.read_topic::<TFMessage>("/tf").expect("/tf");
    let cam = &reader.read_topic::<CameraInfo>("/rgb/camera_info").expect("camera_info")[0].1;
    let [fx, fy, cx, cy] = cam.fx_fy_cx_cy();
    let c = vec3(&chair["centroid"]);
    for frame in [0usize, 170] {
        let world_from_camera = o3dsim_kit::import::isometry_from_msg(&tf[frame].1.transforms[0].transform);
        let p = world_from_camera.inverse() * nalgebra::Point3::new(c[0], c[1], c[2]);
        assert!(p.z > 0.3, "frame {frame}: chair centroid behind the camera ({p})");
        let (u, v) = (fx * p.x / p.z + cx, fy * p.y / p.z + cy);
        let boxes = detector_boxes(&bag, &perception, frame, "chair");
        assert!(
            boxes.iter().any(|b| u >= b[0] && u <= b[2] && v >= b[1] && v <= b[3]),
            "frame {frame}: chair centroid projects to ({u:.0}, {v:.0}), outside the chair boxes {boxes:?}"
        );
    }

    // The TV hangs on a wall: a flat box, 0.4..1.5 m wide, above the chair's seat.
    let tv = tvs[0];
    let tv_size = vec3(&tv["obb_size"]);
    let (wide, thin) = (tv_size[0].max(tv_size[1]), tv_size[0].min(tv_size[1]));
    assert!((0.4..=1.5).contains(&wide) && thin < 0.2, "tv box {tv_size:?} m is not TV-shaped");
    assert!(vec3(&tv["centroid"])[2] > c[2] + 0.3, "tv centroid {:?} not above the chair's {c:?}", tv["centroid"]);

    // The checks hold; the README says what was counted.
    let labels: Vec<String> = info["instances"]
        .as_array()
        .expect("instances array")
        .iter()
        .map(|i| i["label"].as_str().unwrap_or("?").to_string())
        .collect();
    let of = |label: &str| labels.iter().filter(|l| *l == label).count().to_string();
    figures::check_all(&[
        ("livingroom1.instances", labels.len().to_string()),
        ("livingroom1.chairs", of("chair")),
        (
            "livingroom1.chair_detections",
            chairs.first().map_or(0, |c| c["detections"].as_u64().unwrap_or(0)).to_string(),
        ),
        ("livingroom1.tvs", of("tv")),
        ("livingroom1.vases", of("vase")),
    ]);
}
