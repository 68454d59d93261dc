//! ROS 2 Jazzy message types in exact field order, plus o3dsim_msgs (see `msgs/ros/o3dsim_msgs`).

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

use crate::RosMessage;

macro_rules! ros_message {
    ($ty:ty, $name:literal, $file:literal) => {
        impl RosMessage for $ty {
            const TYPE_NAME: &'static str = $name;
            const DEFINITION: &'static str = include_str!(concat!("../definitions/", $file, ".msg"));
        }
    };
}

/// builtin_interfaces/Time: seconds and nanoseconds since the epoch (or the bag's clock).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, 0..1e9.
    pub nanosec: u32,
}

impl Time {
    /// Builds a stamp from nanoseconds (saturating outside the i32 seconds range).
    pub fn from_nanos(ns: i64) -> Self {
        let sec = ns.div_euclid(1_000_000_000);
        let nanosec = ns.rem_euclid(1_000_000_000) as u32;
        Self { sec: sec.clamp(i32::MIN as i64, i32::MAX as i64) as i32, nanosec }
    }
    /// The stamp in nanoseconds.
    pub fn as_nanos(&self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }
}
ros_message!(Time, "builtin_interfaces/msg/Time", "builtin_interfaces__msg__Time");

/// builtin_interfaces/Duration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}
ros_message!(Duration, "builtin_interfaces/msg/Duration", "builtin_interfaces__msg__Duration");

impl Duration {
    /// A duration from seconds (non-negative).
    pub fn from_secs_f64(s: f64) -> Self {
        let t = Time::from_nanos((s * 1e9) as i64);
        Self { sec: t.sec, nanosec: t.nanosec }
    }
}

/// std_msgs/Header: stamp and coordinate frame of the data.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// Coordinate frame (`map`, `rgb_camera_link`, ...).
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub frame_id: String,
}
ros_message!(Header, "std_msgs/msg/Header", "std_msgs__msg__Header");

impl Header {
    /// A header with a stamp in nanoseconds and a frame id.
    pub fn new(stamp_ns: i64, frame_id: impl Into<String>) -> Self {
        Self { stamp: Time::from_nanos(stamp_ns), frame_id: frame_id.into() }
    }
}

/// std_msgs/String.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub data: String,
}
ros_message!(StringMsg, "std_msgs/msg/String", "std_msgs__msg__String");

/// std_msgs/ColorRGBA, components 0..1.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Alpha (1 = opaque).
    pub a: f32,
}
ros_message!(ColorRGBA, "std_msgs/msg/ColorRGBA", "std_msgs__msg__ColorRGBA");

/// geometry_msgs/Point, metres.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// z, m.
    pub z: f64,
}
ros_message!(Point, "geometry_msgs/msg/Point", "geometry_msgs__msg__Point");

/// geometry_msgs/Vector3.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}
ros_message!(Vector3, "geometry_msgs/msg/Vector3", "geometry_msgs__msg__Vector3");

/// geometry_msgs/Quaternion (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w (1 for the identity).
    pub w: f64,
}
ros_message!(Quaternion, "geometry_msgs/msg/Quaternion", "geometry_msgs__msg__Quaternion");

impl Default for Quaternion {
    fn default() -> Self {
        Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

impl Quaternion {
    /// A rotation of `yaw_rad` about +z.
    pub fn from_yaw(yaw_rad: f64) -> Self {
        let h = 0.5 * yaw_rad;
        Self { x: 0.0, y: 0.0, z: h.sin(), w: h.cos() }
    }
}

/// geometry_msgs/Pose.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}
ros_message!(Pose, "geometry_msgs/msg/Pose", "geometry_msgs__msg__Pose");

/// geometry_msgs/PoseStamped.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and frame of the pose.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}
ros_message!(PoseStamped, "geometry_msgs/msg/PoseStamped", "geometry_msgs__msg__PoseStamped");

/// geometry_msgs/Transform: `parent_from_child`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation, m.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}
ros_message!(Transform, "geometry_msgs/msg/Transform", "geometry_msgs__msg__Transform");

/// geometry_msgs/TransformStamped: `header.frame_id` from `child_frame_id`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub child_frame_id: String,
    /// parent_from_child.
    pub transform: Transform,
}
ros_message!(TransformStamped, "geometry_msgs/msg/TransformStamped", "geometry_msgs__msg__TransformStamped");

/// geometry_msgs/Twist.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}
ros_message!(Twist, "geometry_msgs/msg/Twist", "geometry_msgs__msg__Twist");

/// geometry_msgs/PoseWithCovariance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6x6 covariance (x, y, z, rot x, rot y, rot z).
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

ros_message!(PoseWithCovariance, "geometry_msgs/msg/PoseWithCovariance", "geometry_msgs__msg__PoseWithCovariance");

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self { pose: Pose::default(), covariance: [0.0; 36] }
    }
}

/// geometry_msgs/TwistWithCovariance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major 6x6 covariance.
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self { twist: Twist::default(), covariance: [0.0; 36] }
    }
}

/// sensor_msgs/Image: uncompressed pixels.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Stamp and optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// `rgb8`, `bgra8`, `16UC1`, `32FC1`, ...
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub encoding: String,
    /// 1 when multi-byte pixels are big-endian.
    pub is_bigendian: u8,
    /// Row length in bytes.
    pub step: u32,
    /// Pixels, `step * height` bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}
ros_message!(Image, "sensor_msgs/msg/Image", "sensor_msgs__msg__Image");

/// sensor_msgs/CompressedImage (`format`: `jpeg`, `png`, ...).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Stamp and optical frame.
    pub header: Header,
    /// Codec name.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub format: String,
    /// Encoded bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}
ros_message!(CompressedImage, "sensor_msgs/msg/CompressedImage", "sensor_msgs__msg__CompressedImage");

/// sensor_msgs/RegionOfInterest.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Leftmost pixel.
    pub x_offset: u32,
    /// Topmost pixel.
    pub y_offset: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Whether to rectify the region.
    pub do_rectify: bool,
}

/// sensor_msgs/CameraInfo: calibration of a camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Stamp and optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial`, ...
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Row-major intrinsic matrix.
    pub k: [f64; 9],
    /// Rectification rotation.
    pub r: [f64; 9],
    /// Row-major 3x4 projection matrix.
    pub p: [f64; 12],
    /// Binning along x (0 = none).
    pub binning_x: u32,
    /// Binning along y (0 = none).
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}
ros_message!(CameraInfo, "sensor_msgs/msg/CameraInfo", "sensor_msgs__msg__CameraInfo");

impl Default for CameraInfo {
    fn default() -> Self {
        Self {
            header: Header::default(),
            height: 0,
            width: 0,
            distortion_model: String::new(),
            d: Vec::new(),
            k: [0.0; 9],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [0.0; 12],
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest::default(),
        }
    }
}

impl CameraInfo {
    /// An undistorted pinhole calibration (`plumb_bob` with zero coefficients).
    pub fn pinhole(header: Header, width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self {
            header,
            width,
            height,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            ..Self::default()
        }
    }
    /// fx, fy, cx, cy from `k`.
    pub fn fx_fy_cx_cy(&self) -> [f64; 4] {
        [self.k[0], self.k[4], self.k[2], self.k[5]]
    }
}

/// sensor_msgs/PointField: one field of a PointCloud2 point.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointField {
    /// `x`, `y`, `z`, `rgb`, ...
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub name: String,
    /// Byte offset within the point.
    pub offset: u32,
    /// One of the `PointField::*` datatype constants.
    pub datatype: u8,
    /// Elements in the field.
    pub count: u32,
}
ros_message!(PointField, "sensor_msgs/msg/PointField", "sensor_msgs__msg__PointField");

impl PointField {
    /// int8
    pub const INT8: u8 = 1;
    /// uint8
    pub const UINT8: u8 = 2;
    /// int16
    pub const INT16: u8 = 3;
    /// uint16
    pub const UINT16: u8 = 4;
    /// int32
    pub const INT32: u8 = 5;
    /// uint32
    pub const UINT32: u8 = 6;
    /// float32
    pub const FLOAT32: u8 = 7;
    /// float64
    pub const FLOAT64: u8 = 8;
}

/// sensor_msgs/PointCloud2.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointCloud2 {
    /// Stamp and frame of the points.
    pub header: Header,
    /// Rows (1 for unordered clouds).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// Layout of a point.
    pub fields: Vec<PointField>,
    /// Byte order of the data.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// Packed points.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
    /// True when no point is invalid.
    pub is_dense: bool,
}
ros_message!(PointCloud2, "sensor_msgs/msg/PointCloud2", "sensor_msgs__msg__PointCloud2");

impl PointCloud2 {
    /// An unordered XYZRGB cloud (float32 x, y, z and the packed float32 `rgb` of PCL/RViz).
    pub fn xyz_rgb(header: Header, points: &[[f32; 3]], colors_rgb8: &[[u8; 3]]) -> Self {
        let field =
            |name: &str, offset| PointField { name: name.into(), offset, datatype: PointField::FLOAT32, count: 1 };
        let mut data = Vec::with_capacity(points.len() * 16);
        for (i, p) in points.iter().enumerate() {
            for v in p {
                data.extend_from_slice(&v.to_le_bytes());
            }
            let [r, g, b] = colors_rgb8.get(i).copied().unwrap_or([200, 200, 200]);
            let packed = (u32::from(r) << 16) | (u32::from(g) << 8) | u32::from(b);
            data.extend_from_slice(&packed.to_le_bytes());
        }
        Self {
            header,
            height: 1,
            width: points.len() as u32,
            fields: vec![field("x", 0), field("y", 4), field("z", 8), field("rgb", 12)],
            is_bigendian: false,
            point_step: 16,
            row_step: 16 * points.len() as u32,
            data,
            is_dense: true,
        }
    }
}

/// tf2_msgs/TFMessage: a batch of transforms (`/tf`, `/tf_static`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}
ros_message!(TFMessage, "tf2_msgs/msg/TFMessage", "tf2_msgs__msg__TFMessage");

/// nav_msgs/MapMetaData.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    /// When the map was loaded.
    pub map_load_time: Time,
    /// Cell size, m.
    pub resolution: f32,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// Pose of cell (0, 0)'s corner in the map frame.
    pub origin: Pose,
}
ros_message!(MapMetaData, "nav_msgs/msg/MapMetaData", "nav_msgs__msg__MapMetaData");

/// nav_msgs/OccupancyGrid: -1 unknown, 0 free, 100 occupied; row-major from the origin.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Stamp and frame (`map`).
    pub header: Header,
    /// Geometry of the grid.
    pub info: MapMetaData,
    /// Cells.
    pub data: Vec<i8>,
}
ros_message!(OccupancyGrid, "nav_msgs/msg/OccupancyGrid", "nav_msgs__msg__OccupancyGrid");

/// nav_msgs/Odometry.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp and pose frame (`odom`).
    pub header: Header,
    /// Twist frame (`base_link`).
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub child_frame_id: String,
    /// Pose in header.frame_id.
    pub pose: PoseWithCovariance,
    /// Twist in child_frame_id.
    pub twist: TwistWithCovariance,
}
ros_message!(Odometry, "nav_msgs/msg/Odometry", "nav_msgs__msg__Odometry");

/// visualization_msgs/UVCoordinate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// u.
    pub u: f32,
    /// v.
    pub v: f32,
}

/// visualization_msgs/MeshFile.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    /// File name (extension gives the format).
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub filename: String,
    /// File contents.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// visualization_msgs/Marker (Jazzy layout).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp and frame.
    pub header: Header,
    /// Namespace.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Shape, `Marker::CUBE` etc.
    #[serde(rename = "type")]
    pub marker_type: i32,
    /// `Marker::ADD`, `DELETE`, `DELETEALL`.
    pub action: i32,
    /// Pose.
    pub pose: Pose,
    /// Size, m.
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRGBA,
    /// Lifetime (0 = forever).
    pub lifetime: Duration,
    /// Re-transform every frame.
    pub frame_locked: bool,
    /// Points for lists and strips.
    pub points: Vec<Point>,
    /// Per-point colours.
    pub colors: Vec<ColorRGBA>,
    /// Texture resource.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub texture_resource: String,
    /// Texture image.
    pub texture: CompressedImage,
    /// Texture coordinates.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text of TEXT_VIEW_FACING markers.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub text: String,
    /// Mesh resource.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub mesh_resource: String,
    /// Embedded mesh file.
    pub mesh_file: MeshFile,
    /// Use the mesh's own materials.
    pub mesh_use_embedded_materials: bool,
}
ros_message!(Marker, "visualization_msgs/msg/Marker", "visualization_msgs__msg__Marker");

impl Marker {
    /// Arrow shape.
    pub const ARROW: i32 = 0;
    /// Box shape.
    pub const CUBE: i32 = 1;
    /// Sphere shape.
    pub const SPHERE: i32 = 2;
    /// Line strip.
    pub const LINE_STRIP: i32 = 4;
    /// Line list.
    pub const LINE_LIST: i32 = 5;
    /// Text that faces the viewer.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// Add or modify.
    pub const ADD: i32 = 0;
    /// Delete one marker.
    pub const DELETE: i32 = 2;
    /// Delete all markers.
    pub const DELETEALL: i32 = 3;
}

/// visualization_msgs/MarkerArray.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}
ros_message!(MarkerArray, "visualization_msgs/msg/MarkerArray", "visualization_msgs__msg__MarkerArray");

/// nav2_msgs/action/NavigateToPose goal.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigateToPoseGoal {
    /// Where to go.
    pub pose: PoseStamped,
    /// Behaviour tree XML path (empty = Nav2's default).
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub behavior_tree: String,
}
ros_message!(NavigateToPoseGoal, "nav2_msgs/action/NavigateToPose_Goal", "nav2_msgs__action__NavigateToPose_Goal");

/// nav2_msgs/action/NavigateToPose result (Jazzy: error code and message).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigateToPoseResult {
    /// 0 = none, 9000.. = Nav2 error codes.
    pub error_code: u16,
    /// Error text.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub error_msg: String,
}
ros_message!(
    NavigateToPoseResult,
    "nav2_msgs/action/NavigateToPose_Result",
    "nav2_msgs__action__NavigateToPose_Result"
);

/// nav2_msgs/action/NavigateToPose result in Humble's layout (`std_msgs/Empty result`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigateToPoseResultHumble {
    /// std_msgs/Empty carries one placeholder byte in CDR.
    pub structure_needs_at_least_one_member: u8,
}

/// nav2_msgs/action/NavigateToPose feedback.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigateToPoseFeedback {
    /// Robot pose now.
    pub current_pose: PoseStamped,
    /// Time since the goal was accepted.
    pub navigation_time: Duration,
    /// Estimate of what is left.
    pub estimated_time_remaining: Duration,
    /// Recoveries so far.
    pub number_of_recoveries: i16,
    /// Path length left, m.
    pub distance_remaining: f32,
}
ros_message!(
    NavigateToPoseFeedback,
    "nav2_msgs/action/NavigateToPose_Feedback",
    "nav2_msgs__action__NavigateToPose_Feedback"
);

/// o3dsim_msgs/Instance: one object instance of the map.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    /// Instance id, stable within a map file.
    pub id: u32,
    /// Most voted label.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub label: String,
    /// Share of detections that voted for `label`.
    pub label_confidence: f32,
    /// Centroid, m.
    pub centroid: Point,
    /// Axis-aligned box minimum corner.
    pub aabb_min: Point,
    /// Axis-aligned box maximum corner.
    pub aabb_max: Point,
    /// Oriented box centre and orientation.
    pub obb_pose: Pose,
    /// Oriented box full side lengths, m.
    pub obb_size: Vector3,
    /// Points in the instance cloud.
    pub num_points: u32,
    /// Detections fused into it.
    pub num_detections: u32,
}
ros_message!(Instance, "o3dsim_msgs/msg/Instance", "o3dsim_msgs__msg__Instance");

/// o3dsim_msgs/InstanceArray.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InstanceArray {
    /// Stamp and frame (`map`).
    pub header: Header,
    /// Instances.
    pub instances: Vec<Instance>,
}
ros_message!(InstanceArray, "o3dsim_msgs/msg/InstanceArray", "o3dsim_msgs__msg__InstanceArray");

/// o3dsim_msgs/QueryResult: ranked instances for a text, best first.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct QueryResult {
    /// Stamp and frame.
    pub header: Header,
    /// The query text.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub query: String,
    /// `clip` or `text`.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub embedding_space: String,
    /// Ranked ids.
    pub ids: Vec<u32>,
    /// Their scores.
    pub scores: Vec<f32>,
    /// Their labels.
    #[serde(deserialize_with = "crate::cdr::ros_strings")]
    pub labels: Vec<String>,
    /// False when nothing passed the absolute threshold.
    pub matched: bool,
    /// Explanation.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub message: String,
}
ros_message!(QueryResult, "o3dsim_msgs/msg/QueryResult", "o3dsim_msgs__msg__QueryResult");

/// o3dsim_msgs/CommandStatus: progress and outcome of one command.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CommandStatus {
    /// Stamp and frame.
    pub header: Header,
    /// Sequence number of the command.
    pub command_id: u64,
    /// The command text.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub command: String,
    /// One of the `CommandStatus::*` states.
    pub state: u8,
    /// The typed program as JSON.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub program: String,
    /// 1-based running step.
    pub step: u32,
    /// Steps in the program.
    pub num_steps: u32,
    /// Chosen instance or -1.
    pub instance_id: i64,
    /// Its label.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub instance_label: String,
    /// The goal sent.
    pub goal: PoseStamped,
    /// What happened, in words.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub message: String,
}
ros_message!(CommandStatus, "o3dsim_msgs/msg/CommandStatus", "o3dsim_msgs__msg__CommandStatus");

impl CommandStatus {
    /// Command received.
    pub const RECEIVED: u8 = 0;
    /// Translated into a program.
    pub const PARSED: u8 = 1;
    /// A step is running.
    pub const EXECUTING: u8 = 2;
    /// All steps done.
    pub const SUCCEEDED: u8 = 3;
    /// A step failed.
    pub const FAILED: u8 = 4;
    /// The command is ambiguous; the message names the candidates.
    pub const NEEDS_CLARIFICATION: u8 = 5;
    /// Cancelled by a newer command.
    pub const CANCELED: u8 = 6;
    /// Not a valid command.
    pub const REJECTED: u8 = 7;
}

/// o3dsim_msgs/RgbdFrame: one synchronised, posed RGB-D frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RgbdFrame {
    /// Stamp (the colour image's) and camera frame.
    pub header: Header,
    /// Colour image.
    pub color: Image,
    /// Depth registered to colour.
    pub depth: Image,
    /// Colour calibration.
    pub camera_info: CameraInfo,
    /// World frame (`map`).
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub world_frame_id: String,
    /// world_from_camera.
    pub world_from_camera: Transform,
}
ros_message!(RgbdFrame, "o3dsim_msgs/msg/RgbdFrame", "o3dsim_msgs__msg__RgbdFrame");

/// o3dsim_msgs/LabelTable: label of each ground-truth instance id.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LabelTable {
    /// Stamp and frame.
    pub header: Header,
    /// Instance ids.
    pub ids: Vec<u32>,
    /// Their labels.
    #[serde(deserialize_with = "crate::cdr::ros_strings")]
    pub labels: Vec<String>,
}
ros_message!(LabelTable, "o3dsim_msgs/msg/LabelTable", "o3dsim_msgs__msg__LabelTable");

/// o3dsim_msgs/MapSnapshot: one version of the whole map as its owner serves it (latched), so
/// every query node follows the served map instead of loading a file of its own.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MapSnapshot {
    /// Stamp and frame (`map`).
    pub header: Header,
    /// Increases with every map served (0 in map_builder's updates).
    pub version: u64,
    /// Lower-case hex sha256 of `data`.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub sha256: String,
    /// Where the map came from (a name in the maps folder, or `map_builder`).
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub source: String,
    /// Instances in the map.
    pub num_instances: u32,
    /// The `.o3dsim` file bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}
ros_message!(MapSnapshot, "o3dsim_msgs/msg/MapSnapshot", "o3dsim_msgs__msg__MapSnapshot");

/// vision_msgs/ObjectHypothesis (vision_msgs 4.x): a class and its score.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHypothesis {
    /// Class name or id (o3dsim: the instance label).
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub class_id: String,
    /// Confidence, 0..1.
    pub score: f64,
}
ros_message!(ObjectHypothesis, "vision_msgs/msg/ObjectHypothesis", "vision_msgs__msg__ObjectHypothesis");

/// vision_msgs/ObjectHypothesisWithPose: a hypothesis and where the object is.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHypothesisWithPose {
    /// Class and score.
    pub hypothesis: ObjectHypothesis,
    /// Object pose in the header's frame.
    pub pose: PoseWithCovariance,
}
ros_message!(
    ObjectHypothesisWithPose,
    "vision_msgs/msg/ObjectHypothesisWithPose",
    "vision_msgs__msg__ObjectHypothesisWithPose"
);

/// vision_msgs/BoundingBox3D: an oriented box.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct BoundingBox3D {
    /// Box centre and orientation.
    pub center: Pose,
    /// Full side lengths along the box's own axes, m.
    pub size: Vector3,
}
ros_message!(BoundingBox3D, "vision_msgs/msg/BoundingBox3D", "vision_msgs__msg__BoundingBox3D");

/// vision_msgs/Detection3D (vision_msgs 4.x: no `source_cloud`): one detected object.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection3D {
    /// Stamp and frame.
    pub header: Header,
    /// Class hypotheses.
    pub results: Vec<ObjectHypothesisWithPose>,
    /// Box around the object.
    pub bbox: BoundingBox3D,
    /// Id stable across messages (o3dsim: the instance id).
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub id: String,
}
ros_message!(Detection3D, "vision_msgs/msg/Detection3D", "vision_msgs__msg__Detection3D");

/// vision_msgs/Detection3DArray: the detections of one stamp.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection3DArray {
    /// Stamp and frame (`map`).
    pub header: Header,
    /// The detections.
    pub detections: Vec<Detection3D>,
}
ros_message!(Detection3DArray, "vision_msgs/msg/Detection3DArray", "vision_msgs__msg__Detection3DArray");
