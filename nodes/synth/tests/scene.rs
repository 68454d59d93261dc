//! End-to-end checks of generated scenes: determinism, ground-truth consistency, query
//! correctness, bag contents, the oracle through the harness, and the demo cache.

use std::collections::BTreeMap;

use o3dsim_kit::bag::BagReader;
use synth::eval::{evaluate_scene, EvalConfig};
use synth::oracle::{back_project, read_truth_frames, OraclePipeline};
use synth::queries::QueryKind;
use synth::trajectory::{world_from_camera, BasePose};
use synth::{generate_scene, SynthConfig};

fn tiny(dir: &std::path::Path, seed: u64) -> synth::SceneOutput {
    generate_scene(seed, &SynthConfig::tiny(), dir, |_, _| {}).expect("scene generates")
}

#[test]
fn same_seed_same_bytes_and_threads_do_not_matter() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let oa = tiny(a.path(), 11);
    let ob = tiny(b.path(), 11);
    assert_eq!(oa.frames_sha256, ob.frames_sha256);
    assert_eq!(std::fs::read(&oa.bag_path).unwrap(), std::fs::read(&ob.bag_path).unwrap());
    assert_eq!(std::fs::read(&oa.scene_path).unwrap(), std::fs::read(&ob.scene_path).unwrap());
    assert_eq!(std::fs::read(&oa.queries_path).unwrap(), std::fs::read(&ob.queries_path).unwrap());
    let c = tempfile::tempdir().unwrap();
    let serial = SynthConfig { parallel: false, ..SynthConfig::tiny() };
    let oc = generate_scene(11, &serial, c.path(), |_, _| {}).unwrap();
    assert_eq!(oa.frames_sha256, oc.frames_sha256, "rayon changed the output");
    let d = tempfile::tempdir().unwrap();
    assert_ne!(tiny(d.path(), 12).frames_sha256, oa.frames_sha256, "another seed, another scene");
}

#[test]
fn bag_has_the_kinect_topics_and_counts() {
    let dir = tempfile::tempdir().unwrap();
    let out = tiny(dir.path(), 3);
    let info = BagReader::open(&out.bag_path).unwrap().info().unwrap();
    assert_eq!(info.profile, "ros2");
    let topics: BTreeMap<&str, (&str, u64)> =
        info.topics.iter().map(|t| (t.name.as_str(), (t.type_name.as_str(), t.count))).collect();
    let n = SynthConfig::tiny().num_frames as u64;
    assert_eq!(topics["/rgb/image_raw"], ("sensor_msgs/msg/Image", n));
    assert_eq!(topics["/depth_to_rgb/image_raw"], ("sensor_msgs/msg/Image", n));
    assert_eq!(topics["/semantic/instance_ids"], ("sensor_msgs/msg/Image", n));
    assert_eq!(topics["/rgb/camera_info"], ("sensor_msgs/msg/CameraInfo", n));
    assert_eq!(topics["/tf"], ("tf2_msgs/msg/TFMessage", n));
    assert_eq!(topics["/tf_static"], ("tf2_msgs/msg/TFMessage", 1));
    assert_eq!(topics["/semantic/labels"], ("o3dsim_msgs/msg/LabelTable", 1));
    assert_eq!(topics.len(), 7);
    let r = BagReader::open(&out.bag_path).unwrap();
    let color = r.read_topic::<o3dsim_msgs::Image>("/rgb/image_raw").unwrap();
    assert_eq!(color[0].1.encoding, "rgb8");
    assert_eq!(color[0].1.data.len(), 160 * 120 * 3);
    assert_eq!(color[0].1.header.frame_id, "rgb_camera_link");
    let depth = r.read_topic::<o3dsim_msgs::Image>("/depth_to_rgb/image_raw").unwrap();
    assert_eq!((depth[0].1.encoding.as_str(), depth[0].1.step), ("16UC1", 320));
    // 5 Hz stamps.
    assert_eq!(depth[1].0 - depth[0].0, 200_000_000);
    let labels = r.read_topic::<o3dsim_msgs::LabelTable>("/semantic/labels").unwrap();
    assert_eq!(labels[0].1.ids.len(), out.truth.objects.len());
    // Depth has holes but mostly measurements; every object is somewhere in the frames.
    let (frames, _) = read_truth_frames(&out.bag_path).unwrap();
    assert_eq!(frames.len() as u64, n);
    let valid = frames.iter().flat_map(|f| &f.depth_mm).filter(|d| **d > 0).count();
    let total = frames.iter().map(|f| f.depth_mm.len()).sum::<usize>();
    assert!(valid as f64 > 0.6 * total as f64 && valid < total, "{valid}/{total}");
}

#[test]
fn instance_pixels_back_project_into_their_boxes() {
    let dir = tempfile::tempdir().unwrap();
    let out = tiny(dir.path(), 5);
    let (frames, labels) = read_truth_frames(&out.bag_path).unwrap();
    let cfg = SynthConfig::tiny();
    let (mut checked, mut outside) = (0usize, 0usize);
    let mut seen = std::collections::BTreeSet::new();
    for f in &frames {
        for v in 0..f.height {
            for u in 0..f.width {
                let i = v * f.width + u;
                let (id, mm) = (f.instance_ids[i] as u32, f.depth_mm[i]);
                if id == 0 || mm == 0 {
                    continue;
                }
                let z = mm as f64 * 1e-3;
                assert!(z >= cfg.min_range_m - 0.1 && z <= cfg.max_range_m + 0.2, "depth {z} outside the sensor range");
                let o = out.truth.object(id).expect("instance id in the truth");
                assert_eq!(labels.get(&id), Some(&o.label));
                let sigma = cfg.noise_base_m + cfg.noise_per_m2 * z * z;
                checked += 1;
                seen.insert(id);
                if !o.contains_m(back_project(f, u, v, z), 4.0 * sigma + 0.01) {
                    outside += 1;
                }
            }
        }
    }
    assert!(checked > 10_000, "{checked}");
    assert!((outside as f64) < 1e-3 * checked as f64, "{outside} of {checked} pixels outside their object's box");
    assert!(seen.len() >= out.truth.objects.len() / 2, "only {} objects seen", seen.len());
}

#[test]
fn queries_are_correct_by_construction() {
    let dir = tempfile::tempdir().unwrap();
    for seed in [5u64, 7, 8] {
        let out = synth::truth::SceneTruth::from_layout(&synth::layout::generate_layout(seed), 1.2, 1, [1, 1]);
        let qs = synth::generate_queries(&out);
        let kinds: std::collections::BTreeSet<QueryKind> = qs.queries.iter().map(|q| q.kind).collect();
        for k in [
            QueryKind::Plain,
            QueryKind::Synonym,
            QueryKind::Ordinal,
            QueryKind::Between,
            QueryKind::On,
            QueryKind::Closest,
            QueryKind::MultiStep,
        ] {
            assert!(
                kinds.contains(&k),
                "seed {seed}: no {k:?} query in {:#?}",
                qs.queries.iter().map(|q| &q.text).collect::<Vec<_>>()
            );
        }
        assert!(
            qs.queries.iter().any(|q| q.text.ends_with("the chair between the table and the sofa")
                || q.text.ends_with("the chair between the sofa and the table")),
            "seed {seed}"
        );
        // Ordinals: rank of the target by image column in the start view.
        let cfg = SynthConfig::default();
        let intr = cfg.intrinsics();
        let s = out.start;
        let cam = world_from_camera(
            &BasePose { x_m: s.position[0], y_m: s.position[1], yaw_rad: s.yaw_rad },
            s.position[2],
            cfg.camera_pitch_down_rad,
        );
        let column = |p: [f64; 3]| {
            let c = cam.inverse() * nalgebra::Point3::new(p[0], p[1], p[2]);
            assert!(c.z > 0.0, "ordinal object behind the start camera");
            intr.fx * c.x / c.z + intr.cx
        };
        let mut n_ordinal = 0;
        for q in qs.queries.iter().filter(|q| q.kind == QueryKind::Ordinal) {
            let step = &q.steps[0];
            let mut cols: Vec<(f64, u32)> =
                out.truth_objects_of(&step.label).iter().map(|o| (column(o.center), o.id)).collect();
            cols.sort_by(|a, b| a.0.total_cmp(&b.0));
            let words = ["leftmost", "second", "third"];
            let rank = if step.phrase.contains("leftmost") {
                0
            } else if step.phrase.contains("rightmost") {
                cols.len() - 1
            } else {
                let k = words.iter().position(|w| step.phrase.contains(w)).expect("ordinal word");
                if step.phrase.ends_with("from the left") {
                    k
                } else {
                    cols.len() - 1 - k
                }
            };
            assert_eq!(cols[rank].1, step.target_ids[0], "seed {seed}: {}", q.text);
            n_ordinal += 1;
        }
        assert!(n_ordinal >= 5, "seed {seed}");
        let _ = dir.path();
    }
}

trait ObjectsOf {
    fn truth_objects_of(&self, label: &str) -> Vec<&synth::TruthObject>;
}

impl ObjectsOf for synth::SceneTruth {
    fn truth_objects_of(&self, label: &str) -> Vec<&synth::TruthObject> {
        self.objects.iter().filter(|o| o.label == label).collect()
    }
}

#[test]
fn oracle_scores_perfectly_through_the_harness() {
    let dir = tempfile::tempdir().unwrap();
    tiny(dir.path(), 7);
    let report = evaluate_scene(&OraclePipeline::default(), dir.path(), &EvalConfig::default()).unwrap();
    assert!(report.overall.n >= 15, "{}", report.overall.n);
    let failed: Vec<_> = report.queries.iter().filter(|q| !q.success).map(|q| (&q.text, &q.steps)).collect();
    assert!(failed.is_empty(), "{failed:#?}");
    // Selection can only fail for targets the 10 tiny frames never saw.
    let missed: Vec<u32> = report.mapping.missed.iter().filter_map(|m| m.split(':').next()?.parse().ok()).collect();
    for q in &report.queries {
        for s in &q.steps {
            assert!(s.selection_correct || s.expected_ids.iter().all(|t| missed.contains(t)), "{}: {s:?}", q.text);
        }
    }
    let unmatched: Vec<_> = report.mapping.instances.iter().filter(|m| !m.matched).collect();
    assert!(unmatched.is_empty(), "{unmatched:?}");
    assert_eq!(report.mapping.precision, 1.0);
    assert!(report.mapping.recall >= 0.6, "{:?}", report.mapping.missed);
}

#[test]
fn ensure_scene_caches() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = SynthConfig { num_frames: 3, ..SynthConfig::tiny() };
    let bag = synth::demo::ensure_scene(dir.path(), 2, &cfg).unwrap();
    let t1 = std::fs::metadata(&bag).unwrap().modified().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    let again = synth::demo::ensure_scene(dir.path(), 2, &cfg).unwrap();
    assert_eq!(bag, again);
    assert_eq!(t1, std::fs::metadata(&bag).unwrap().modified().unwrap(), "regenerated a fresh cache");
    std::fs::remove_file(dir.path().join("queries.json")).unwrap();
    synth::demo::ensure_scene(dir.path(), 2, &cfg).unwrap();
    assert!(dir.path().join("queries.json").is_file());
    assert!(dir.path().join(".gitignore").is_file());
}
