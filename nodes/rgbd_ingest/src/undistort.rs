//! Undistortion of colour, registered depth and instance-id images to the pinhole model of the
//! same camera matrix, for camera infos whose `distortion_model` is `plumb_bob` or
//! `rational_polynomial` with non-zero coefficients (an Azure Kinect's unrectified colour
//! camera). Fusion back-projects with the pinhole model, so without this every pixel away from
//! the centre lands off its ray. Colour is interpolated bilinearly; depth and instance ids take
//! the nearest source pixel (no depths mixed across object edges). A pixel whose ray leaves the
//! source image, or lies beyond the model's valid radius, gets depth 0 (invalid) and black.

use o3dsim_msgs::CameraInfo;

/// Why a camera info's distortion cannot be undone.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UndistortError {
    /// A model other than `plumb_bob`, `rational_polynomial` (or none) with coefficients.
    #[error("distortion model {0:?} is not supported (plumb_bob, rational_polynomial)")]
    UnknownModel(String),
    /// Too few coefficients for the model, or a non-finite one.
    #[error("distortion coefficients {d:?} do not fit the {model} model")]
    BadCoefficients {
        /// The model.
        model: String,
        /// The coefficients.
        d: Vec<f64>,
    },
}

/// A precomputed remap: for each pixel of the pinhole image, where its ray meets the distorted
/// source image.
#[derive(Debug, Clone)]
pub struct Undistorter {
    /// Image width, px.
    width: u32,
    /// Image height, px.
    height: u32,
    /// Source x, y per output pixel (row-major); NaN when outside the source image.
    source_px: Vec<[f32; 2]>,
    /// The camera info's model and coefficients it was built from.
    key: (String, Vec<f64>, [f64; 4]),
}

/// k1..k6 and p1, p2 from ROS's D (plumb_bob: k1 k2 p1 p2 k3; rational: k1 k2 p1 p2 k3 k4 k5 k6).
fn coefficients(model: &str, d: &[f64]) -> Result<Option<([f64; 6], [f64; 2])>, UndistortError> {
    if d.iter().all(|c| *c == 0.0) {
        return Ok(None);
    }
    let bad = || UndistortError::BadCoefficients { model: model.to_string(), d: d.to_vec() };
    if d.iter().any(|c| !c.is_finite()) {
        return Err(bad());
    }
    let at = |i: usize| d.get(i).copied().unwrap_or(0.0);
    match model {
        "plumb_bob" if d.len() >= 4 => Ok(Some(([at(0), at(1), at(4), 0.0, 0.0, 0.0], [at(2), at(3)]))),
        "rational_polynomial" if d.len() >= 8 => Ok(Some(([at(0), at(1), at(4), at(5), at(6), at(7)], [at(2), at(3)]))),
        "plumb_bob" | "rational_polynomial" => Err(bad()),
        other => Err(UndistortError::UnknownModel(other.to_string())),
    }
}

/// Brown–Conrady distortion of a point of the z = 1 plane (OpenCV's model): `None` where the
/// rational model's denominator vanishes.
pub fn distort(k: &[f64; 6], p: &[f64; 2], x: f64, y: f64) -> Option<(f64, f64)> {
    let [k1, k2, k3, k4, k5, k6] = *k;
    let [p1, p2] = *p;
    let r2 = x * x + y * y;
    let den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6));
    if den.abs() < 1e-9 {
        return None;
    }
    let radial = (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))) / den;
    Some((
        x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
        y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
    ))
}

impl Undistorter {
    /// The remap of `ci` (`None` when its images are already pinhole: no model, or all-zero
    /// coefficients). Rays beyond `max_radius` on the z = 1 plane (where a fitted model folds
    /// back) are left out.
    pub fn from_camera_info(ci: &CameraInfo, max_radius: f64) -> Result<Option<Undistorter>, UndistortError> {
        let Some((k, p)) = coefficients(&ci.distortion_model, &ci.d)? else {
            return Ok(None);
        };
        let [fx, fy, cx, cy] = ci.fx_fy_cx_cy();
        let (w, h) = (ci.width, ci.height);
        let mut source_px = Vec::with_capacity(w as usize * h as usize);
        for v in 0..h {
            for u in 0..w {
                let (x, y) = ((f64::from(u) - cx) / fx, (f64::from(v) - cy) / fy);
                let src = if (x * x + y * y).sqrt() > max_radius {
                    None
                } else {
                    distort(&k, &p, x, y).map(|(xd, yd)| (fx * xd + cx, fy * yd + cy))
                };
                source_px.push(match src {
                    Some((su, sv)) if su > -0.5 && sv > -0.5 && su < f64::from(w) - 0.5 && sv < f64::from(h) - 0.5 => {
                        [su as f32, sv as f32]
                    }
                    _ => [f32::NAN; 2],
                });
            }
        }
        let key = (ci.distortion_model.clone(), ci.d.clone(), ci.fx_fy_cx_cy());
        Ok(Some(Undistorter { width: w, height: h, source_px, key }))
    }

    /// Whether this remap was built from `ci`'s size, model and coefficients.
    pub fn fits(&self, ci: &CameraInfo) -> bool {
        (self.width, self.height) == (ci.width, ci.height)
            && self.key.0 == ci.distortion_model
            && self.key.1 == ci.d
            && self.key.2 == ci.fx_fy_cx_cy()
    }

    /// Where output pixel (`u`, `v`) comes from in the distorted image (`None`: outside it).
    pub fn source_of(&self, u: u32, v: u32) -> Option<[f32; 2]> {
        let s = self.source_px.get(v as usize * self.width as usize + u as usize)?;
        s[0].is_finite().then_some(*s)
    }

    /// The nearest source pixel's value for every output pixel (`empty` outside the source).
    fn nearest<T: Copy>(&self, src: &[T], empty: T) -> Vec<T> {
        let w = self.width as usize;
        self.source_px
            .iter()
            .map(|s| {
                if !s[0].is_finite() {
                    return empty;
                }
                let (u, v) = (s[0].round() as usize, s[1].round() as usize);
                src.get(v * w + u).copied().unwrap_or(empty)
            })
            .collect()
    }

    /// Undistorted depth (metres, 0 = invalid), nearest neighbour.
    pub fn depth_m(&self, depth_m: &[f32]) -> Vec<f32> {
        self.nearest(depth_m, 0.0)
    }

    /// Undistorted instance ids (0 = none), nearest neighbour.
    pub fn instance_ids(&self, ids: &[u32]) -> Vec<u32> {
        self.nearest(ids, 0)
    }

    /// Undistorted RGB8 colour, bilinear.
    pub fn color_rgb8(&self, rgb: &[u8]) -> Vec<u8> {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut out = vec![0u8; w * h * 3];
        if rgb.len() < w * h * 3 {
            return out;
        }
        for (i, s) in self.source_px.iter().enumerate() {
            if !s[0].is_finite() {
                continue;
            }
            let (x, y) = (s[0].clamp(0.0, (w - 1) as f32), s[1].clamp(0.0, (h - 1) as f32));
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (ax, ay) = (x - x0 as f32, y - y0 as f32);
            for c in 0..3 {
                let px = |xx: usize, yy: usize| f32::from(rgb[(yy * w + xx) * 3 + c]);
                let top = px(x0, y0) * (1.0 - ax) + px(x1, y0) * ax;
                let bottom = px(x0, y1) * (1.0 - ax) + px(x1, y1) * ax;
                out[i * 3 + c] = (top * (1.0 - ay) + bottom * ay).round().clamp(0.0, 255.0) as u8;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(model: &str, d: Vec<f64>) -> CameraInfo {
        let mut ci = CameraInfo::pinhole(o3dsim_msgs::Header::new(0, "cam"), 64, 48, 50.0, 50.0, 31.5, 23.5);
        ci.distortion_model = model.into();
        ci.d = d;
        ci
    }

    #[test]
    fn pinhole_infos_need_no_remap_and_unknown_models_are_named() {
        assert!(Undistorter::from_camera_info(&info("plumb_bob", vec![0.0; 5]), 2.0).unwrap().is_none());
        assert!(Undistorter::from_camera_info(&info("", vec![]), 2.0).unwrap().is_none());
        let e = Undistorter::from_camera_info(&info("equidistant", vec![0.1, 0.0, 0.0, 0.0]), 2.0).unwrap_err();
        assert_eq!(e, UndistortError::UnknownModel("equidistant".into()));
        assert!(Undistorter::from_camera_info(&info("rational_polynomial", vec![0.1, 0.0]), 2.0).is_err());
        assert!(Undistorter::from_camera_info(&info("plumb_bob", vec![f64::NAN, 0.0, 0.0, 0.0, 0.0]), 2.0).is_err());
    }

    #[test]
    fn barrel_distortion_pulls_corner_rays_inwards_and_keeps_the_centre() {
        let u =
            Undistorter::from_camera_info(&info("plumb_bob", vec![-0.2, 0.0, 0.0, 0.0, 0.0]), 2.0).unwrap().unwrap();
        let c = u.source_of(31, 23).unwrap();
        assert!((c[0] - 31.0).abs() < 0.02 && (c[1] - 23.0).abs() < 0.02, "{c:?}");
        let s = u.source_of(60, 44).unwrap();
        assert!(s[0] < 60.0 && s[1] < 44.0, "a corner ray meets the barrel image nearer the centre: {s:?}");
        let depth = u.depth_m(&vec![2.0; 64 * 48]);
        assert_eq!(depth[23 * 64 + 31], 2.0);
    }
}
