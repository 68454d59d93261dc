//! The in-memory posed RGB-D frame every stage after ingestion works on.

use nalgebra::Isometry3;

/// Pinhole intrinsics of an image, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

/// One synchronised, posed RGB-D frame with depth registered to the colour image.
///
/// `depth_m` has the colour image's size; 0 or NaN means no measurement.
#[derive(Debug, Clone)]
pub struct PosedFrame {
    /// Header stamp of the colour image, nanoseconds since the Unix epoch (or bag start).
    pub stamp_ns: i64,
    /// Frame id of the camera optical frame (`rgb_camera_link`, REP 103 optical: z forward, x right, y down).
    pub camera_frame_id: String,
    /// Frame id of the world (`map`, z up).
    pub world_frame_id: String,
    /// Intrinsics of the colour image (and of the registered depth).
    pub intrinsics: Intrinsics,
    /// Colour pixels, RGB8, row-major, `width * height * 3` bytes.
    pub color_rgb8: Vec<u8>,
    /// Depth in metres per colour pixel, row-major, `width * height` values.
    pub depth_m: Vec<f32>,
    /// Pose of the camera optical frame in the world: `p_world = world_from_camera * p_camera`.
    pub world_from_camera: Isometry3<f64>,
    /// Ground-truth instance id per colour pixel (0 = none), from a simulator, when present.
    pub instance_ids: Option<Vec<u32>>,
}
