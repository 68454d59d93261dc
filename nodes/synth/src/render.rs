//! Ray-cast rendering of a layout into colour, registered depth and instance-id images.
//!
//! Every primitive goes into one parry3d [`Compound`] (its BVH does the culling); a pixel's ray
//! returns the nearest part, which gives the instance id, and its normal, which gives Lambert
//! shading under a fixed sky light plus a weak headlight. Depth is the optical-frame z of the hit
//! (what a depth camera reports, not the ray length), then degraded with the Azure Kinect's
//! noise model: Gaussian noise with sigma = base + k * z², holes outside the operating range,
//! holes on depth discontinuities (mixed pixels the sensor invalidates), and rare dropouts.
//!
//! Rows are rendered in parallel with rayon; each row draws its noise from its own ChaCha stream
//! (seed, frame, row), so the output does not depend on the number of threads.

use nalgebra::{Isometry3, Vector3};
use o3dsim_msgs::frame::Intrinsics;
use parry3d::math::{Pose, Vector};
use parry3d::query::Ray;
use parry3d::shape::{CompositeShapeRef, Compound, SharedShape};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::config::SynthConfig;
use crate::layout::{Layout, Part, Shape, Texture};

/// One rendered frame, all images row-major at the colour resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedFrame {
    /// Colour, RGB8, `width * height * 3` bytes.
    pub color_rgb8: Vec<u8>,
    /// Registered depth with sensor noise and holes, mm (0 = no measurement).
    pub depth_mm: Vec<u16>,
    /// Noise-free optical-frame depth of the nearest surface, m (0 = nothing hit).
    pub true_depth_m: Vec<f32>,
    /// Ground-truth instance id per pixel (0 = structure), noise-free.
    pub instance_ids: Vec<u16>,
}

/// A layout prepared for ray casting.
pub struct Renderer {
    compound: Compound,
    parts: Vec<Part>,
}

fn shape_and_pose(p: &Part) -> (Pose, SharedShape) {
    let t = Vector::new(p.center_m[0] as f32, p.center_m[1] as f32, p.center_m[2] as f32);
    match p.shape {
        Shape::Box { half_m } => (
            Pose::new(t, Vector::new(0.0, 0.0, p.yaw_rad as f32)),
            SharedShape::cuboid(half_m[0] as f32, half_m[1] as f32, half_m[2] as f32),
        ),
        // parry's cylinders stand along y; a quarter turn about x stands them along z.
        Shape::Cylinder { radius_m, half_height_m } => (
            Pose::new(t, Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0)),
            SharedShape::cylinder(half_height_m as f32, radius_m as f32),
        ),
        Shape::Ball { radius_m } => (Pose::from_translation(t), SharedShape::ball(radius_m as f32)),
    }
}

fn hash3(x: i64, y: i64, z: i64) -> f32 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

fn texture_factor(texture: Texture, p: [f64; 3]) -> f32 {
    match texture {
        Texture::Plain => 1.0,
        Texture::Checker { cell_m } => {
            let s = (p[0] / cell_m).floor() as i64 + (p[1] / cell_m).floor() as i64 + (p[2] / cell_m).floor() as i64;
            if s.rem_euclid(2) == 0 {
                1.0
            } else {
                0.82
            }
        }
        Texture::Planks { width_m } => {
            let row = (p[1] / width_m).floor() as i64;
            let frac = p[1] / width_m - row as f64;
            let seam_x = (p[0] + hash3(row, 7, 1) as f64 * 3.0) / 1.2;
            let board = seam_x.floor() as i64;
            let seam = frac < 0.04 || seam_x - (board as f64) < 0.01;
            let tone = 0.82 + 0.3 * hash3(row, board, 3);
            if seam {
                tone * 0.6
            } else {
                tone
            }
        }
        Texture::Stripes { period_m } => {
            if (((p[0] + p[1]) / period_m).floor() as i64).rem_euclid(2) == 0 {
                1.0
            } else {
                0.92
            }
        }
        Texture::Speckle { cell_m } => {
            let c = |v: f64| (v / cell_m).floor() as i64;
            0.75 + 0.4 * hash3(c(p[0]), c(p[1]), c(p[2]))
        }
    }
}

fn to_srgb8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0 + 0.5) as u8
}

impl Renderer {
    /// Builds the compound shape and its BVH from the layout's parts.
    pub fn new(layout: &Layout) -> Self {
        let shapes = layout.parts.iter().map(shape_and_pose).collect();
        Self { compound: Compound::new(shapes), parts: layout.parts.clone() }
    }

    /// Casts one ray (map frame); returns the hit distance along the unit direction, the part
    /// index and the surface normal facing the ray.
    fn cast(&self, origin: [f64; 3], dir_unit: [f64; 3], max_m: f64) -> Option<(f64, usize, [f64; 3])> {
        let ray = Ray::new(
            Vector::new(origin[0] as f32, origin[1] as f32, origin[2] as f32),
            Vector::new(dir_unit[0] as f32, dir_unit[1] as f32, dir_unit[2] as f32),
        );
        let (sub, hit) = CompositeShapeRef(&self.compound).cast_local_ray_and_get_normal(&ray, max_m as f32, true)?;
        let mut n = [hit.normal.x as f64, hit.normal.y as f64, hit.normal.z as f64];
        if n[0] * dir_unit[0] + n[1] * dir_unit[1] + n[2] * dir_unit[2] > 0.0 {
            n = [-n[0], -n[1], -n[2]];
        }
        Some((hit.time_of_impact as f64, sub as usize, n))
    }

    /// Renders one frame seen from `world_from_camera` (optical frame: z forward, x right, y
    /// down). `frame_index` and `noise_seed` pick the noise streams.
    pub fn render(
        &self,
        world_from_camera: &Isometry3<f64>,
        intrinsics: &Intrinsics,
        cfg: &SynthConfig,
        noise_seed: u64,
        frame_index: u32,
    ) -> RenderedFrame {
        let w = intrinsics.width as usize;
        let h = intrinsics.height as usize;
        let rot = world_from_camera.rotation;
        let o = world_from_camera.translation.vector;
        let origin = [o.x, o.y, o.z];
        let sun = Vector3::new(0.35, 0.25, 0.9).normalize();

        // Pass 1: geometry and colour, one row at a time.
        let shade_row = |v: usize, color: &mut [u8], depth: &mut [f32], ids: &mut [u16]| {
            for u in 0..w {
                let dc = Vector3::new(
                    (u as f64 - intrinsics.cx) / intrinsics.fx,
                    (v as f64 - intrinsics.cy) / intrinsics.fy,
                    1.0,
                );
                let cos_z = 1.0 / dc.norm();
                let dw = (rot * dc) * cos_z;
                let dir = [dw.x, dw.y, dw.z];
                let Some((t, part_idx, n)) = self.cast(origin, dir, 100.0) else {
                    depth[u] = 0.0;
                    ids[u] = 0;
                    color[3 * u..3 * u + 3].copy_from_slice(&[0, 0, 0]);
                    continue;
                };
                let Some(part) = self.parts.get(part_idx) else { continue };
                let p = [origin[0] + dir[0] * t, origin[1] + dir[1] * t, origin[2] + dir[2] * t];
                let nv = Vector3::new(n[0], n[1], n[2]);
                let lambert = nv.dot(&sun).max(0.0);
                let head = -(nv.dot(&dw)).min(0.0);
                let light = (0.22 + 0.5 * lambert + 0.38 * head) as f32;
                let tex = texture_factor(part.texture, p);
                for c in 0..3 {
                    color[3 * u + c] = to_srgb8(part.albedo[c] * tex * light);
                }
                depth[u] = (t * cos_z) as f32;
                ids[u] = u16::try_from(part.object_id).unwrap_or(u16::MAX);
            }
        };
        let mut color = vec![0u8; w * h * 3];
        let mut true_depth = vec![0f32; w * h];
        let mut ids = vec![0u16; w * h];
        {
            if cfg.parallel {
                color
                    .par_chunks_mut(w * 3)
                    .zip(true_depth.par_chunks_mut(w))
                    .zip(ids.par_chunks_mut(w))
                    .enumerate()
                    .for_each(|(v, ((c, d), i))| shade_row(v, c, d, i));
            } else {
                color
                    .chunks_mut(w * 3)
                    .zip(true_depth.chunks_mut(w))
                    .zip(ids.chunks_mut(w))
                    .enumerate()
                    .for_each(|(v, ((c, d), i))| shade_row(v, c, d, i));
            }
        }

        // Pass 2: the sensor model, with a noise stream per row.
        let noise_row = |v: usize, out: &mut [u16]| {
            let mut rng = ChaCha8Rng::seed_from_u64(noise_seed ^ 0x5E_ED0F_DE97);
            rng.set_stream(((frame_index as u64) << 32) | v as u64);
            for u in 0..w {
                let (r_hole, r1, r2): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
                let z = true_depth[v * w + u] as f64;
                out[u] = 0;
                if !(z >= cfg.min_range_m && z <= cfg.max_range_m) {
                    continue;
                }
                let jump = 0.03 + 0.03 * z;
                let mut edge = false;
                for (du, dv) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (nu, nv) = (u as i64 + du, v as i64 + dv);
                    if nu < 0 || nv < 0 || nu >= w as i64 || nv >= h as i64 {
                        continue;
                    }
                    let zn = true_depth[nv as usize * w + nu as usize] as f64;
                    if (zn - z).abs() > jump {
                        edge = true;
                    }
                }
                if (edge && r_hole < cfg.edge_hole_probability) || (!edge && r_hole < cfg.dropout_probability) {
                    continue;
                }
                let sigma = cfg.noise_base_m + cfg.noise_per_m2 * z * z;
                let gauss = (-2.0 * (1.0 - r1).ln()).sqrt() * (std::f64::consts::TAU * r2).cos();
                let mm = ((z + sigma * gauss) * 1000.0).round();
                out[u] = mm.clamp(1.0, 65535.0) as u16;
            }
        };
        let mut depth_mm = vec![0u16; w * h];
        if cfg.parallel {
            depth_mm.par_chunks_mut(w).enumerate().for_each(|(v, out)| noise_row(v, out));
        } else {
            depth_mm.chunks_mut(w).enumerate().for_each(|(v, out)| noise_row(v, out));
        }
        RenderedFrame { color_rgb8: color, depth_mm, true_depth_m: true_depth, instance_ids: ids }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::generate_layout;

    #[test]
    fn ray_hits_the_floor_straight_down() {
        let layout = generate_layout(3);
        let r = Renderer::new(&layout);
        let [x, y, _] = layout.start_xy_yaw;
        let (t, idx, n) = r.cast([x, y, 1.2], [0.0, 0.0, -1.0], 10.0).expect("floor below the start");
        assert!((t - 1.2).abs() < 1e-3, "{t}");
        assert_eq!(layout.parts[idx].object_id, 0);
        assert!(n[2] > 0.99);
    }
}
