//! Generation settings: camera, trajectory length, depth sensor model.

use serde::{Deserialize, Serialize};

use crate::SynthError;

/// Everything that shapes a generated scene besides the seed. Defaults give the demo: a
/// 320x240 colour camera with the Azure Kinect colour camera's field of view, depth in the
/// NFOV 2x2-binned mode's range, 72 frames at 5 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SynthConfig {
    /// Colour (and registered depth) image width, pixels.
    pub width: u32,
    /// Colour image height, pixels.
    pub height: u32,
    /// Focal length as a share of the width (Azure Kinect colour camera: about 0.477, 90° HFOV).
    pub focal_over_width: f64,
    /// Number of frames along the trajectory.
    pub num_frames: u32,
    /// Time between frames, ns (200 ms = the Kinect's 5 fps mode).
    pub frame_period_ns: u64,
    /// Stamp of the first frame, ns since the Unix epoch.
    pub start_stamp_ns: u64,
    /// Height of the colour camera above the floor, m.
    pub camera_height_m: f64,
    /// Downward pitch of the camera, rad.
    pub camera_pitch_down_rad: f64,
    /// Nearest depth the sensor reports, m (closer is a hole).
    pub min_range_m: f64,
    /// Farthest depth the sensor reports, m (farther is a hole).
    pub max_range_m: f64,
    /// Constant part of the depth noise standard deviation, m.
    pub noise_base_m: f64,
    /// Range-dependent part of the depth noise: sigma += this * depth², m per m².
    pub noise_per_m2: f64,
    /// Probability that a pixel on a depth discontinuity becomes a hole.
    pub edge_hole_probability: f64,
    /// Probability that any other pixel drops out.
    pub dropout_probability: f64,
    /// Render with all cores (rayon); output is identical either way.
    pub parallel: bool,
    /// Furniture arrangement (`standard`, the default scenes, or `clutter`).
    pub layout: crate::layout::LayoutStyle,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            focal_over_width: 0.477,
            num_frames: 72,
            frame_period_ns: 200_000_000,
            start_stamp_ns: 1_767_225_600_000_000_000,
            camera_height_m: 1.2,
            camera_pitch_down_rad: 10f64.to_radians(),
            min_range_m: 0.5,
            max_range_m: 5.46,
            noise_base_m: 0.0015,
            noise_per_m2: 0.0025,
            edge_hole_probability: 0.7,
            dropout_probability: 0.001,
            parallel: true,
            layout: crate::layout::LayoutStyle::Standard,
        }
    }
}

impl SynthConfig {
    /// A tiny configuration for tests: 160x120, 10 frames.
    pub fn tiny() -> Self {
        Self { width: 160, height: 120, num_frames: 10, ..Self::default() }
    }

    /// Checks ranges so that rendering cannot divide by zero or allocate absurdly.
    pub fn validate(&self) -> Result<(), SynthError> {
        let bad = |m: &str| Err(SynthError::Config(m.to_string()));
        if self.width < 8 || self.height < 8 || self.width > 4096 || self.height > 4096 {
            return bad("width and height must be within 8..=4096");
        }
        if !(self.focal_over_width > 0.05 && self.focal_over_width < 10.0) {
            return bad("focal_over_width must be within 0.05..10");
        }
        if self.num_frames < 2 || self.num_frames > 100_000 {
            return bad("num_frames must be within 2..=100000");
        }
        if self.frame_period_ns == 0 {
            return bad("frame_period_ns must be positive");
        }
        if !(self.min_range_m >= 0.0 && self.max_range_m > self.min_range_m && self.max_range_m < 65.0) {
            return bad("need 0 <= min_range_m < max_range_m < 65 (16-bit millimetres)");
        }
        if !(self.camera_height_m > 0.1 && self.camera_height_m < 2.4) {
            return bad("camera_height_m must be within 0.1..2.4 (below the ceiling)");
        }
        let probs = [self.edge_hole_probability, self.dropout_probability];
        if probs.iter().any(|p| !(0.0..=1.0).contains(p)) {
            return bad("probabilities must be within 0..1");
        }
        if !(self.noise_base_m >= 0.0 && self.noise_per_m2 >= 0.0) {
            return bad("noise terms must be non-negative");
        }
        Ok(())
    }

    /// Pinhole intrinsics of the colour camera (and of the registered depth).
    pub fn intrinsics(&self) -> o3dsim_msgs::frame::Intrinsics {
        let f = self.focal_over_width * self.width as f64;
        o3dsim_msgs::frame::Intrinsics {
            width: self.width,
            height: self.height,
            fx: f,
            fy: f,
            cx: (self.width as f64 - 1.0) * 0.5,
            cy: (self.height as f64 - 1.0) * 0.5,
        }
    }
}
