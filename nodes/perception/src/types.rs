//! Plain data types that perception produces and the 3D fusion consumes.

/// A binary object mask over a whole image, row-major, `true` = object pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// `width * height` flags, row-major.
    pub bits: Vec<bool>,
}

impl Mask {
    /// Number of object pixels.
    pub fn count(&self) -> usize {
        self.bits.iter().filter(|b| **b).count()
    }
}

/// One object found in one colour image by the perception front end.
#[derive(Debug, Clone)]
pub struct Detection {
    /// Class or open-set tag, lower case ("chair", "tv").
    pub label: String,
    /// Detector confidence in 0..1.
    pub score: f32,
    /// Box in colour-image pixels: `[x_min, y_min, x_max, y_max]`.
    pub bbox_px: [f32; 4],
    /// Object mask at the colour image's size.
    pub mask: Mask,
    /// L2-normalised CLIP image embedding of the box crop, when a CLIP image tower is configured.
    pub clip: Option<Vec<f32>>,
    /// L2-normalised DINOv2 CLS embedding of the box crop, when DINOv2 is configured.
    pub dino: Option<Vec<f32>>,
    /// L2-normalised text embedding of `label` (CLIP text tower or MiniLM).
    pub text: Option<Vec<f32>>,
    /// Ground-truth instance id, in ground-truth mode only.
    pub gt_instance_id: Option<u32>,
}
