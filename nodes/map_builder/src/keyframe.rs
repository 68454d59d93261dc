//! Keyframe selection: skip a frame whose camera barely moved since the last fused one, so a
//! robot standing still (or a slow pan) does not pay perception and fusion for views the map
//! already has.

use nalgebra::Isometry3;

/// Picks the frames worth fusing from their `world_from_camera` poses.
#[derive(Debug, Clone)]
pub struct KeyframeSelector {
    min_translation_m: f64,
    min_rotation_rad: f64,
    last: Option<Isometry3<f64>>,
    skipped: usize,
}

impl KeyframeSelector {
    /// A frame is kept when it is the first, or it moved at least `min_translation_m` or turned
    /// at least `min_rotation_deg` since the last kept frame; a threshold of 0 (or below, or not
    /// finite) is off, and with both off every frame is kept.
    pub fn new(min_translation_m: f64, min_rotation_deg: f64) -> Self {
        let on = |v: f64| if v.is_finite() && v > 0.0 { v } else { 0.0 };
        Self {
            min_translation_m: on(min_translation_m),
            min_rotation_rad: on(min_rotation_deg).to_radians(),
            last: None,
            skipped: 0,
        }
    }

    /// The selector of a fusion parameter set (`keyframe_min_translation_m`,
    /// `keyframe_min_rotation_deg`).
    pub fn from_params(p: &crate::FusionParams) -> Self {
        Self::new(f64::from(p.keyframe_min_translation_m), f64::from(p.keyframe_min_rotation_deg))
    }

    /// True when every frame is kept.
    pub fn is_off(&self) -> bool {
        self.min_translation_m == 0.0 && self.min_rotation_rad == 0.0
    }

    /// Whether the frame at `world_from_camera` is fused; remembers it when it is.
    pub fn keep(&mut self, world_from_camera: &Isometry3<f64>) -> bool {
        let keep = match &self.last {
            _ if self.is_off() => true,
            None => true,
            Some(last) => {
                let moved_m = (world_from_camera.translation.vector - last.translation.vector).norm();
                let turned_rad = last.rotation.angle_to(&world_from_camera.rotation);
                (self.min_translation_m > 0.0 && moved_m >= self.min_translation_m)
                    || (self.min_rotation_rad > 0.0 && turned_rad >= self.min_rotation_rad)
                    // A pose that is not a number cannot be compared: fuse it (fusion refuses it).
                    || !moved_m.is_finite()
                    || !turned_rad.is_finite()
            }
        };
        if keep {
            self.last = Some(*world_from_camera);
        } else {
            self.skipped += 1;
        }
        keep
    }

    /// Frames skipped so far.
    pub fn skipped(&self) -> usize {
        self.skipped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn pose(x_m: f64, yaw_deg: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x_m, 0.0, 1.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians()),
        )
    }

    #[test]
    fn off_keeps_every_frame() {
        let mut k = KeyframeSelector::new(0.0, 0.0);
        assert!(k.is_off());
        assert!((0..5).all(|_| k.keep(&pose(0.0, 0.0))));
        assert_eq!(k.skipped(), 0);
        assert!(KeyframeSelector::new(f64::NAN, -1.0).is_off());
    }

    #[test]
    fn standing_still_is_skipped_moving_or_turning_is_kept() {
        let mut k = KeyframeSelector::new(0.1, 10.0);
        assert!(k.keep(&pose(0.0, 0.0)), "the first frame");
        assert!(!k.keep(&pose(0.05, 5.0)), "moved 5 cm, turned 5°");
        assert!(!k.keep(&pose(0.09, 9.0)), "still measured from the last kept frame");
        assert!(k.keep(&pose(0.1, 0.0)), "moved 10 cm");
        assert!(k.keep(&pose(0.1, 10.5)), "turned 10.5°");
        assert!(!k.keep(&pose(0.12, 12.0)));
        assert_eq!(k.skipped(), 3);
        // Translation only: turning in place is skipped.
        let mut t = KeyframeSelector::new(0.1, 0.0);
        assert!(t.keep(&pose(0.0, 0.0)));
        assert!(!t.keep(&pose(0.0, 90.0)));
        assert!(t.keep(&pose(0.2, 90.0)));
    }
}
