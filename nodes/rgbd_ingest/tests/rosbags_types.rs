//! The o3dsim_msgs types (InstanceArray, CommandStatus, QueryResult, MapSnapshot, LabelTable)
//! and vision_msgs Detection3DArray round-tripped through rosbag2 MCAP against an independent
//! implementation, `rosbags` (`tests/python/rosbags_types.py`, types from the ROS interface files
//! in `msgs/ros/`): a bag rosbags writes is read by our bag reader and CDR decoders into exactly
//! the sample values, and a bag our `BagWriter` writes is decoded by rosbags into the same
//! values. The samples here mirror `SAMPLES` in the script.
//! No DDS: `cargo test --workspace --exclude o3dsim_fuzz --test rosbags_types`.

mod common;

use std::f64::consts::PI;
use std::process::Command;

use common::repo_root;
use o3dsim_kit::bag::{BagReader, BagWriter};
use o3dsim_msgs::snapshot::sha256_hex;
use o3dsim_msgs::{
    BoundingBox3D, CommandStatus, Detection3D, Detection3DArray, Header, Instance, InstanceArray, LabelTable,
    MapSnapshot, ObjectHypothesis, ObjectHypothesisWithPose, Point, Pose, PoseStamped, PoseWithCovariance, Quaternion,
    QueryResult, Vector3,
};

const STAMP_NS: i64 = 1_700_000_000_123_456_789;

fn pose(x: f64, y: f64, z: f64, qz: f64, qw: f64) -> Pose {
    Pose { position: Point { x, y, z }, orientation: Quaternion { x: 0.0, y: 0.0, z: qz, w: qw } }
}

/// 45 degrees about z, as the script computes it.
fn q45() -> (f64, f64) {
    ((PI / 8.0).sin(), (PI / 8.0).cos())
}

#[allow(clippy::too_many_arguments)]
fn instance(
    id: u32,
    label: &str,
    conf: f32,
    c: [f64; 3],
    half: [f64; 3],
    q: (f64, f64),
    npts: u32,
    ndet: u32,
) -> Instance {
    let p = |s: f64| Point { x: c[0] + s * half[0], y: c[1] + s * half[1], z: c[2] + s * half[2] };
    Instance {
        id,
        label: label.into(),
        label_confidence: conf,
        centroid: p(0.0),
        aabb_min: Point { x: c[0] - half[0], y: c[1] - half[1], z: c[2] - half[2] },
        aabb_max: p(1.0),
        obb_pose: pose(c[0], c[1], c[2], q.0, q.1),
        obb_size: Vector3 { x: 2.0 * half[0], y: 2.0 * half[1], z: 2.0 * half[2] },
        num_points: npts,
        num_detections: ndet,
    }
}

fn instances() -> InstanceArray {
    InstanceArray {
        header: Header::new(STAMP_NS, "map"),
        instances: vec![
            instance(3, "sofa", 0.75, [4.5, 1.0, 0.5], [0.8, 0.4, 0.3], q45(), 1234, 7),
            instance(7, "chaise longue é", 0.5, [-1.0, 2.5, 0.25], [0.2, 0.2, 0.25], (0.0, 1.0), 1, 2),
        ],
    }
}

fn command_status() -> CommandStatus {
    let (qz, qw) = q45();
    CommandStatus {
        header: Header::new(STAMP_NS, "map"),
        command_id: 42,
        command: "go to the sofa".into(),
        state: 2,
        program: r#"{"steps":[{"go_near":"sofa"}]}"#.into(),
        step: 1,
        num_steps: 2,
        instance_id: -1,
        instance_label: String::new(),
        goal: PoseStamped { header: Header::new(STAMP_NS + 5, "map"), pose: pose(1.5, -2.25, 0.0, qz, qw) },
        message: "going to sofa #3".into(),
    }
}

fn query_result() -> QueryResult {
    QueryResult {
        header: Header::new(STAMP_NS, "map"),
        query: "the sofa".into(),
        embedding_space: "text".into(),
        ids: vec![3, 1],
        scores: vec![0.9, 0.25],
        labels: vec!["sofa".into(), "chair".into()],
        matched: true,
        message: String::new(),
    }
}

fn snapshot() -> MapSnapshot {
    let data: Vec<u8> = (0..3).flat_map(|_| 0..=255u8).collect();
    MapSnapshot {
        header: Header::new(STAMP_NS, "map"),
        version: 5,
        sha256: sha256_hex(&data),
        source: "room.o3dsim".into(),
        num_instances: 2,
        data,
    }
}

fn labels() -> LabelTable {
    LabelTable {
        header: Header::new(STAMP_NS, "camera"),
        ids: vec![1, 2, 40000],
        labels: vec!["chair".into(), "sofa".into(), String::new()],
    }
}

fn detections() -> Detection3DArray {
    let (qz, qw) = q45();
    let centre = pose(4.5, 1.0, 0.5, qz, qw);
    Detection3DArray {
        header: Header::new(STAMP_NS, "map"),
        detections: vec![Detection3D {
            header: Header::new(STAMP_NS, "map"),
            results: vec![ObjectHypothesisWithPose {
                hypothesis: ObjectHypothesis { class_id: "sofa".into(), score: 0.75 },
                pose: PoseWithCovariance { pose: centre, covariance: std::array::from_fn(|k| 0.5 * k as f64) },
            }],
            bbox: BoundingBox3D { center: centre, size: Vector3 { x: 1.6, y: 0.8, z: 0.6 } },
            id: "3".into(),
        }],
    }
}

fn script(args: &[&str]) -> String {
    let out = Command::new("python3")
        .arg(repo_root().join("tests/python/rosbags_types.py"))
        .args(args)
        .output()
        .expect("python3 tests/python/rosbags_types.py (pip install rosbags mcap)");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "rosbags_types.py {args:?} failed ({}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// The one message on `topic`, decoded by our reader.
fn one<T: o3dsim_msgs::RosMessage>(bag: &BagReader, topic: &str) -> T {
    let mut msgs = bag.read_topic::<T>(topic).unwrap_or_else(|e| panic!("{topic}: {e}"));
    assert_eq!(msgs.len(), 1, "{topic}: one message");
    msgs.remove(0).1
}

#[test]
fn rosbags_written_bag_decodes_to_the_samples() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("rosbags_types");
    script(&["write", &out.display().to_string()]);
    let bag = BagReader::open(&out).expect("our reader opens the rosbags folder");
    assert_eq!(one::<InstanceArray>(&bag, "/o3dsim/instances"), instances());
    assert_eq!(one::<CommandStatus>(&bag, "/o3dsim/command_status"), command_status());
    assert_eq!(one::<QueryResult>(&bag, "/o3dsim/query_result"), query_result());
    let s = one::<MapSnapshot>(&bag, "/o3dsim/map_snapshot");
    assert_eq!(s.sha256, sha256_hex(&s.data), "rosbags' sha256 of the data = ours");
    assert_eq!(s, snapshot());
    assert_eq!(one::<LabelTable>(&bag, "/semantic/labels"), labels());
    assert_eq!(one::<Detection3DArray>(&bag, "/o3dsim/detections"), detections());
    let info = bag.info().expect("bag info");
    assert_eq!(info.topics.len(), 6, "{info:?}");
}

#[test]
fn our_bag_writer_decodes_in_rosbags_to_the_samples() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("ours.mcap");
    let mut w = BagWriter::create(&path).expect("bag writer");
    let t = STAMP_NS as u64;
    w.write("/o3dsim/instances", t, &instances()).expect("write");
    w.write("/o3dsim/command_status", t + 1, &command_status()).expect("write");
    w.write("/o3dsim/query_result", t + 2, &query_result()).expect("write");
    w.write("/o3dsim/map_snapshot", t + 3, &snapshot()).expect("write");
    w.write("/semantic/labels", t + 4, &labels()).expect("write");
    w.write("/o3dsim/detections", t + 5, &detections()).expect("write");
    let written = w.finish().expect("finish the bag");
    let said = script(&["check", &written.display().to_string()]);
    assert!(said.contains("6 messages equal the samples"), "{said}");
}
