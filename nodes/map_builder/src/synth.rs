//! A synthetic RGB-D scene (a room with box-shaped furniture) rendered by pinhole ray casting,
//! with ground-truth instance masks turned into detections. Used by the accuracy tests, the
//! fusion benchmark and `o3dsim map synth`; no networks or bags needed.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use o3dsim_msgs::frame::{Intrinsics, PosedFrame};
use perception::types::{Detection, Mask};

/// One box-shaped object of the scene (yawed about +z).
#[derive(Debug, Clone, PartialEq)]
pub struct SynthBox {
    /// Ground-truth instance id (> 0).
    pub id: u32,
    /// Class label.
    pub label: String,
    /// Box centre in the world, m.
    pub center_m: [f64; 3],
    /// Half side lengths, m.
    pub half_extents_m: [f64; 3],
    /// Rotation about +z, radians.
    pub yaw_rad: f64,
    /// Surface colour.
    pub color_rgb8: [u8; 3],
}

impl SynthBox {
    /// True when world point `p` lies inside the box grown by `margin_m`.
    pub fn contains(&self, p: &[f32; 3], margin_m: f64) -> bool {
        let l = self.to_local(&Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64));
        (0..3).all(|k| l[k].abs() <= self.half_extents_m[k] + margin_m)
    }

    fn to_local(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = self.yaw_rad.sin_cos();
        let d = p - Vector3::from(self.center_m);
        Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z)
    }

    /// Ray parameter of the first hit of `origin + t * dir` (t > 0), slab method in box coordinates.
    fn hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        let o = self.to_local(origin);
        let (s, c) = self.yaw_rad.sin_cos();
        let d = Vector3::new(c * dir.x + s * dir.y, -s * dir.x + c * dir.y, dir.z);
        let (mut t0, mut t1) = (1e-6f64, f64::INFINITY);
        for k in 0..3 {
            let h = self.half_extents_m[k];
            if d[k].abs() < 1e-12 {
                if o[k].abs() > h {
                    return None;
                }
                continue;
            }
            let (a, b) = ((-h - o[k]) / d[k], (h - o[k]) / d[k]);
            let (a, b) = if a < b { (a, b) } else { (b, a) };
            t0 = t0.max(a);
            t1 = t1.min(b);
            if t0 > t1 {
                return None;
            }
        }
        Some(t0)
    }
}

/// A scene: boxes (objects and structure) and the label vocabulary of its detections.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthScene {
    /// All boxes, structure (floor, walls) included.
    pub boxes: Vec<SynthBox>,
    /// Label vocabulary; the one-hot text embedding of a label is its index here.
    pub vocabulary: Vec<String>,
}

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Deterministic pseudo-random number in [-1, 1) from a seed.
fn noise(seed: u64) -> f64 {
    (splitmix(seed) >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

impl SynthScene {
    /// A 6 x 5 m living room: floor, four walls, and `n_objects` (1..=10) pieces of furniture.
    pub fn living_room(n_objects: usize) -> Self {
        let mut boxes = Vec::new();
        let structure = |id, label: &str, c: [f64; 3], h: [f64; 3], col| SynthBox {
            id,
            label: label.into(),
            center_m: c,
            half_extents_m: h,
            yaw_rad: 0.0,
            color_rgb8: col,
        };
        boxes.push(structure(1, "floor", [0.0, 0.0, -0.05], [3.0, 2.5, 0.05], [150, 130, 110]));
        boxes.push(structure(2, "wall", [3.05, 0.0, 1.25], [0.05, 2.5, 1.25], [220, 220, 210]));
        boxes.push(structure(3, "wall", [-3.05, 0.0, 1.25], [0.05, 2.5, 1.25], [210, 220, 220]));
        boxes.push(structure(4, "wall", [0.0, 2.55, 1.25], [3.0, 0.05, 1.25], [220, 210, 220]));
        boxes.push(structure(5, "wall", [0.0, -2.55, 1.25], [3.0, 0.05, 1.25], [215, 215, 215]));
        // (label, centre xy, half extents, yaw, colour): on the floor, around the room's edge.
        let furniture: [(&str, [f64; 2], [f64; 3], f64, [u8; 3]); 10] = [
            ("sofa", [-2.1, 0.0], [0.45, 1.0, 0.4], 0.0, [160, 40, 40]),
            ("table", [0.0, 0.0], [0.6, 0.4, 0.375], 0.3, [120, 80, 40]),
            ("chair", [1.5, 1.4], [0.25, 0.25, 0.45], 0.5, [40, 120, 40]),
            ("tv", [2.85, 0.0], [0.05, 0.6, 0.35], 0.0, [20, 20, 20]),
            ("cabinet", [0.0, 2.2], [0.6, 0.25, 0.5], 0.0, [90, 60, 160]),
            ("chair", [1.5, -1.4], [0.25, 0.25, 0.45], -0.4, [40, 160, 90]),
            ("plant", [-2.4, 2.0], [0.2, 0.2, 0.6], 0.0, [30, 200, 30]),
            ("lamp", [2.5, 2.0], [0.15, 0.15, 0.8], 0.0, [240, 200, 60]),
            ("bed", [-1.6, -1.7], [0.9, 0.5, 0.3], 0.0, [200, 160, 200]),
            ("box", [0.6, -1.95], [0.3, 0.3, 0.3], 0.8, [200, 120, 40]),
        ];
        for (k, (label, xy, h, yaw, col)) in furniture.iter().take(n_objects.clamp(1, 10)).enumerate() {
            let z = if *label == "tv" { 1.1 } else { h[2] };
            boxes.push(SynthBox {
                id: 10 + k as u32,
                label: label.to_string(),
                center_m: [xy[0], xy[1], z],
                half_extents_m: *h,
                yaw_rad: *yaw,
                color_rgb8: *col,
            });
        }
        let mut vocabulary: Vec<String> = boxes.iter().map(|b| b.label.clone()).collect();
        vocabulary.sort();
        vocabulary.dedup();
        Self { boxes, vocabulary }
    }

    /// The object boxes (structure classes `floor` and `wall` left out).
    pub fn objects(&self) -> impl Iterator<Item = &SynthBox> {
        self.boxes.iter().filter(|b| b.label != "floor" && b.label != "wall")
    }

    /// Camera pose `i` of `n` on an ellipse inside the room at 1.3 m height, looking at the
    /// room's centre region, slightly downwards.
    pub fn orbit_pose(i: usize, n: usize) -> Isometry3<f64> {
        let a = std::f64::consts::TAU * i as f64 / n.max(1) as f64;
        let eye = Vector3::new(1.6 * a.cos(), 1.2 * a.sin(), 1.3);
        let target = Vector3::new(-1.5 * a.cos(), -1.2 * a.sin(), 0.4);
        look_at(&eye, &target)
    }

    /// Renders the RGB-D frame seen from `world_from_camera` (depth = optical z, GT instance ids,
    /// flat colours with a little shading, depth noise of about `depth_noise_m`).
    pub fn render(
        &self,
        intr: &Intrinsics,
        world_from_camera: &Isometry3<f64>,
        stamp_ns: i64,
        depth_noise_m: f64,
    ) -> PosedFrame {
        let (w, h) = (intr.width as usize, intr.height as usize);
        let mut depth_m = vec![0f32; w * h];
        let mut color_rgb8 = vec![0u8; 3 * w * h];
        let mut ids = vec![0u32; w * h];
        let origin = world_from_camera.translation.vector;
        let rot = world_from_camera.rotation;
        for v in 0..h {
            for u in 0..w {
                let d_cam = Vector3::new((u as f64 - intr.cx) / intr.fx, (v as f64 - intr.cy) / intr.fy, 1.0);
                let dir = rot * d_cam;
                let mut best: Option<(f64, usize)> = None;
                for (k, b) in self.boxes.iter().enumerate() {
                    if let Some(t) = b.hit(&origin, &dir) {
                        if best.is_none_or(|(bt, _)| t < bt) {
                            best = Some((t, k));
                        }
                    }
                }
                if let Some((t, k)) = best {
                    let idx = v * w + u;
                    let b = &self.boxes[k];
                    let z = t + depth_noise_m * noise((stamp_ns as u64) ^ ((idx as u64) << 20));
                    depth_m[idx] = z as f32;
                    ids[idx] = b.id;
                    let shade = 0.85 + 0.15 * (t * 3.0).sin();
                    for c in 0..3 {
                        color_rgb8[3 * idx + c] = (b.color_rgb8[c] as f64 * shade).clamp(0.0, 255.0) as u8;
                    }
                }
            }
        }
        PosedFrame {
            stamp_ns,
            camera_frame_id: "rgb_camera_link".into(),
            world_frame_id: "map".into(),
            intrinsics: *intr,
            color_rgb8,
            depth_m,
            world_from_camera: *world_from_camera,
            instance_ids: Some(ids),
        }
    }

    /// Frames along [`Self::orbit_pose`], rendered lazily (one in memory at a time).
    pub fn frames(&self, n: usize, intr: Intrinsics, depth_noise_m: f64) -> impl Iterator<Item = PosedFrame> + '_ {
        (0..n).map(move |i| self.render(&intr, &Self::orbit_pose(i, n), i as i64 * 33_333_333, depth_noise_m))
    }

    /// The one-hot text embedding of `label` over the vocabulary (None when unknown).
    pub fn text_embedding(&self, label: &str) -> Option<Vec<f32>> {
        let k = self.vocabulary.iter().position(|l| l == label)?;
        let mut v = vec![0f32; self.vocabulary.len()];
        v[k] = 1.0;
        Some(v)
    }

    /// Detections from the frame's ground-truth instance masks: one per visible box with at
    /// least `min_area_px` pixels, with a one-hot text embedding of its label (structure
    /// classes included, the fusion drops them).
    pub fn gt_detections(&self, frame: &PosedFrame, min_area_px: usize) -> Vec<Detection> {
        let Some(ids) = frame.instance_ids.as_ref() else { return Vec::new() };
        let w = frame.intrinsics.width as usize;
        let mut out = Vec::new();
        for b in &self.boxes {
            let bits: Vec<bool> = ids.iter().map(|&i| i == b.id).collect();
            let mut n = 0usize;
            let mut bbox = [f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY];
            for (idx, _) in bits.iter().enumerate().filter(|(_, on)| **on) {
                n += 1;
                let (x, y) = ((idx % w) as f32, (idx / w) as f32);
                bbox = [bbox[0].min(x), bbox[1].min(y), bbox[2].max(x), bbox[3].max(y)];
            }
            if n < min_area_px.max(1) {
                continue;
            }
            out.push(Detection {
                label: b.label.clone(),
                score: 0.9,
                bbox_px: bbox,
                mask: Mask { width: frame.intrinsics.width, height: frame.intrinsics.height, bits },
                clip: None,
                dino: None,
                text: self.text_embedding(&b.label),
                gt_instance_id: Some(b.id),
            });
        }
        out
    }
}

/// Pose of a camera optical frame (z forward, x right, y down) at `eye` looking at `target`,
/// world z up.
pub fn look_at(eye: &Vector3<f64>, target: &Vector3<f64>) -> Isometry3<f64> {
    let f = (target - eye).normalize();
    let up = Vector3::z();
    let right = f.cross(&up).normalize();
    let down = f.cross(&right);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, f]));
    Isometry3::from_parts(Translation3::from(*eye), UnitQuaternion::from_rotation_matrix(&rot))
}

/// Projects a world point into pixel coordinates of a camera (None when behind it).
pub fn project(intr: &Intrinsics, world_from_camera: &Isometry3<f64>, p_world: &Point3<f64>) -> Option<[f64; 2]> {
    let p = world_from_camera.inverse_transform_point(p_world);
    (p.z > 0.0).then(|| [intr.fx * p.x / p.z + intr.cx, intr.fy * p.y / p.z + intr.cy])
}
