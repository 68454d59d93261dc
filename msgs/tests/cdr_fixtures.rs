//! CDR round trips against bytes serialised by an independent implementation (`rosbags`).
//!
//! Fixtures come from `msgs/scripts/make_fixtures.py`: for each message a `.cdr` file and the
//! values as `.json`. Rust must decode the bytes to the values and encode back to the same bytes.

#[path = "../../nodes/o3dsim/tests/figures/mod.rs"]
mod figures;

use o3dsim_msgs::*;
use std::path::PathBuf;

fn fixture(stem: &str) -> (Vec<u8>, String) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let cdr = std::fs::read(dir.join(format!("{stem}.cdr"))).expect("fixture .cdr");
    let json = std::fs::read_to_string(dir.join(format!("{stem}.json"))).expect("fixture .json");
    (cdr, json)
}

fn check<T: RosMessage + PartialEq + std::fmt::Debug>() {
    let stem = T::TYPE_NAME.replace('/', "__");
    let (cdr, json) = fixture(&stem);
    let expected: T = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{stem}.json: {e}"));
    let decoded: T = decode(&cdr).unwrap_or_else(|e| panic!("{stem}: {e}"));
    assert_eq!(decoded, expected, "{stem}: decoded value differs");
    let encoded = encode(&decoded).expect("encode");
    assert_eq!(encoded, cdr, "{stem}: re-encoded bytes differ from rosbags'");
}

#[test]
fn standard_messages_match_rosbags() {
    check::<StringMsg>();
    check::<PoseStamped>();
    check::<TransformStamped>();
    check::<TFMessage>();
    check::<Image>();
    check::<CompressedImage>();
    check::<CameraInfo>();
    check::<PointCloud2>();
    check::<OccupancyGrid>();
    check::<Odometry>();
    check::<MarkerArray>();
}

#[test]
fn nav2_action_messages_match_rosbags() {
    check::<NavigateToPoseGoal>();
    check::<NavigateToPoseResult>();
    check::<NavigateToPoseFeedback>();
}

#[test]
fn own_messages_match_rosbags() {
    check::<InstanceArray>();
    check::<QueryResult>();
    check::<CommandStatus>();
    check::<LabelTable>();
}

#[test]
fn vision_messages_match_rosbags() {
    check::<Detection3DArray>();
}

/// The README's count of message types checked against rosbags: one fixture per type, each one
/// checked by the tests above (their `check::<T>()` calls, counted in this file's source).
#[test]
fn fixture_count_is_the_readme_figure() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let fixtures = std::fs::read_dir(&dir)
        .expect("tests/fixtures")
        .filter_map(Result::ok)
        .filter(|e| e.path().extension().is_some_and(|x| x == "cdr"))
        .count();
    let source = include_str!("cdr_fixtures.rs");
    let checked = source.lines().filter(|l| l.trim_start().starts_with("check::<")).count();
    assert_eq!(checked, fixtures, "every fixture checked once: {checked} checks, {fixtures} fixtures");
    figures::check_all(&[("cdr.message_types", fixtures.to_string())]);
}

#[test]
fn definitions_name_nested_types() {
    assert!(Image::DEFINITION.contains("MSG: std_msgs/Header"));
    assert!(Image::DEFINITION.contains("MSG: builtin_interfaces/Time"));
    assert!(MarkerArray::DEFINITION.contains("MSG: visualization_msgs/Marker"));
    for nested in [
        "MSG: vision_msgs/Detection3D\n",
        "MSG: vision_msgs/ObjectHypothesisWithPose",
        "MSG: vision_msgs/ObjectHypothesis\n",
        "MSG: vision_msgs/BoundingBox3D",
        "MSG: geometry_msgs/PoseWithCovariance",
        "MSG: geometry_msgs/Vector3",
    ] {
        assert!(Detection3DArray::DEFINITION.contains(nested), "{nested}");
    }
    assert!(!Detection3D::DEFINITION.contains("source_cloud"), "vision_msgs 4.x has no source_cloud");
}

#[test]
fn truncated_buffer_is_an_error_not_a_panic() {
    let (cdr, _) = fixture("sensor_msgs__msg__Image");
    for cut in [0, 3, 4, 10, cdr.len() - 1] {
        assert!(decode::<Image>(&cdr[..cut]).is_err(), "cut at {cut} decoded");
    }
    assert!(decode::<Image>(&[0x00, 0x0a, 0, 0, 1, 2, 3, 4]).is_err());
}
