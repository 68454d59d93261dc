//! A small fixed room of box furniture, for the fusion tests, the fusion benchmark and
//! `o3dsim map synth`: posed RGB-D frames with instance ids without writing a bag. It is a
//! [`Layout`] like the generated rooms and is rendered by the same [`Renderer`] (one scene
//! model, one ray caster); only its furniture list and camera orbit are fixed.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use o3dsim_msgs::frame::{Intrinsics, PosedFrame};

use crate::layout::{Layout, LayoutObject, Part, Shape, Texture};
use crate::render::Renderer;
use crate::SynthConfig;

/// One box of the room (yawed about +z), as the tests check points against it.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxObject {
    /// Ground-truth instance id (> 0), the value in the instance-id image.
    pub id: u32,
    /// Class label.
    pub label: String,
    /// Box centre in the world, m.
    pub center_m: [f64; 3],
    /// Half side lengths, m.
    pub half_extents_m: [f64; 3],
    /// Rotation about +z, rad.
    pub yaw_rad: f64,
}

impl BoxObject {
    /// True when world point `p` lies inside the box grown by `margin_m`.
    pub fn contains(&self, p: &[f32; 3], margin_m: f64) -> bool {
        let d = Vector3::new(
            p[0] as f64 - self.center_m[0],
            p[1] as f64 - self.center_m[1],
            p[2] as f64 - self.center_m[2],
        );
        let (s, c) = self.yaw_rad.sin_cos();
        let l = [c * d.x + s * d.y, -s * d.x + c * d.y, d.z];
        (0..3).all(|k| l[k].abs() <= self.half_extents_m[k] + margin_m)
    }
}

/// The fixed box room (see the module doc).
pub struct BoxRoom {
    /// The room as a layout (floor and walls are labelled objects too, so detections of them
    /// exercise the fusion's background rule).
    pub layout: Layout,
    boxes: Vec<BoxObject>,
    renderer: Renderer,
}

/// Structure classes of the room (detected like objects; fusion drops them as background).
const STRUCTURE: [&str; 2] = ["floor", "wall"];

impl BoxRoom {
    /// A 6 x 5 m living room: floor, four walls, and `n_objects` (1..=10) pieces of furniture
    /// around the room's edge.
    pub fn living_room(n_objects: usize) -> Self {
        let mut boxes: Vec<(BoxObject, [u8; 3])> = Vec::new();
        let mut add = |label: &str, center_m: [f64; 3], half_extents_m: [f64; 3], yaw_rad: f64, rgb: [u8; 3]| {
            let id = boxes.len() as u32 + 1;
            boxes.push((BoxObject { id, label: label.into(), center_m, half_extents_m, yaw_rad }, rgb));
        };
        add("floor", [0.0, 0.0, -0.05], [3.0, 2.5, 0.05], 0.0, [150, 130, 110]);
        add("wall", [3.05, 0.0, 1.25], [0.05, 2.5, 1.25], 0.0, [220, 220, 210]);
        add("wall", [-3.05, 0.0, 1.25], [0.05, 2.5, 1.25], 0.0, [210, 220, 220]);
        add("wall", [0.0, 2.55, 1.25], [3.0, 0.05, 1.25], 0.0, [220, 210, 220]);
        add("wall", [0.0, -2.55, 1.25], [3.0, 0.05, 1.25], 0.0, [215, 215, 215]);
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
        for (label, xy, h, yaw, rgb) in furniture.into_iter().take(n_objects.clamp(1, 10)) {
            let z = if label == "tv" { 1.1 } else { h[2] };
            add(label, [xy[0], xy[1], z], h, yaw, rgb);
        }
        let linear = |c: u8| (c as f32 / 255.0).powf(2.2);
        let parts: Vec<Part> = boxes
            .iter()
            .map(|(b, rgb)| Part {
                shape: Shape::Box { half_m: b.half_extents_m },
                center_m: b.center_m,
                yaw_rad: b.yaw_rad,
                object_id: b.id,
                albedo: rgb.map(linear),
                texture: Texture::Plain,
                obstacle: b.label != "floor",
            })
            .collect();
        let objects = boxes
            .iter()
            .enumerate()
            .map(|(k, (b, _))| LayoutObject { id: b.id, label: b.label.clone(), front_yaw_rad: None, parts: vec![k] })
            .collect();
        let layout = Layout {
            seed: 0,
            room_size_m: [6.0, 5.0],
            wall_height_m: 2.5,
            mirrored: false,
            parts,
            objects,
            doorways: Vec::new(),
            start_xy_yaw: [0.0, 0.0, 0.0],
        };
        let renderer = Renderer::new(&layout);
        Self { layout, boxes: boxes.into_iter().map(|(b, _)| b).collect(), renderer }
    }

    /// The furniture boxes (structure classes `floor` and `wall` left out).
    pub fn objects(&self) -> impl Iterator<Item = &BoxObject> {
        self.boxes.iter().filter(|b| !STRUCTURE.contains(&b.label.as_str()))
    }

    /// Instance id → label of every box, structure included (the room's label table).
    pub fn labels(&self) -> HashMap<u32, String> {
        self.boxes.iter().map(|b| (b.id, b.label.clone())).collect()
    }

    /// Camera pose `i` of `n` on an ellipse inside the room at 1.3 m height, looking at the
    /// room's centre region, slightly downwards.
    pub fn orbit_pose(i: usize, n: usize) -> Isometry3<f64> {
        let a = std::f64::consts::TAU * i as f64 / n.max(1) as f64;
        let eye = Vector3::new(1.6 * a.cos(), 1.2 * a.sin(), 1.3);
        let target = Vector3::new(-1.5 * a.cos(), -1.2 * a.sin(), 0.4);
        look_at(&eye, &target)
    }

    /// The RGB-D frame seen from `world_from_camera`: depth in metres at 1 mm steps with
    /// Gaussian noise of standard deviation `depth_noise_m` (seeded by the stamp), instance ids.
    pub fn render(
        &self,
        intr: &Intrinsics,
        world_from_camera: &Isometry3<f64>,
        stamp_ns: i64,
        depth_noise_m: f64,
    ) -> PosedFrame {
        let cfg = SynthConfig {
            min_range_m: 0.01,
            max_range_m: 60.0,
            noise_base_m: depth_noise_m,
            noise_per_m2: 0.0,
            edge_hole_probability: 0.0,
            dropout_probability: 0.0,
            parallel: false,
            ..SynthConfig::default()
        };
        let r = self.renderer.render(world_from_camera, intr, &cfg, stamp_ns as u64, 0);
        PosedFrame {
            stamp_ns,
            camera_frame_id: "rgb_camera_link".into(),
            world_frame_id: "map".into(),
            intrinsics: *intr,
            color_rgb8: r.color_rgb8,
            depth_m: r.depth_mm.iter().map(|&mm| mm as f32 / 1000.0).collect(),
            world_from_camera: *world_from_camera,
            instance_ids: Some(r.instance_ids.into_iter().map(u32::from).collect()),
        }
    }

    /// Frames along [`Self::orbit_pose`], rendered lazily (one in memory at a time).
    pub fn frames(&self, n: usize, intr: Intrinsics, depth_noise_m: f64) -> impl Iterator<Item = PosedFrame> + '_ {
        (0..n).map(move |i| self.render(&intr, &Self::orbit_pose(i, n), i as i64 * 33_333_333, depth_noise_m))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_room_is_seen_with_its_ids_and_depths() {
        let room = BoxRoom::living_room(3);
        assert_eq!(room.objects().map(|b| b.label.as_str()).collect::<Vec<_>>(), ["sofa", "table", "chair"]);
        let intr = Intrinsics { width: 160, height: 120, fx: 128.0, fy: 128.0, cx: 80.0, cy: 60.0 };
        let f = room.render(&intr, &BoxRoom::orbit_pose(0, 8), 0, 0.0);
        let ids = f.instance_ids.as_ref().expect("ids");
        let labels = room.labels();
        let seen: std::collections::BTreeSet<&str> =
            ids.iter().filter_map(|i| labels.get(i)).map(String::as_str).collect();
        assert!(seen.contains("floor") && seen.contains("table"), "{seen:?}");
        // Every depth pixel back-projects onto the surface of the box its id names.
        for (idx, (&id, &z)) in ids.iter().zip(&f.depth_m).enumerate().step_by(97) {
            let Some(b) = room.boxes.iter().find(|b| b.id == id) else { continue };
            let (u, v) = ((idx % 160) as f64, (idx / 160) as f64);
            let p_cam = Point3::new((u - intr.cx) / intr.fx * z as f64, (v - intr.cy) / intr.fy * z as f64, z as f64);
            let p = f.world_from_camera * p_cam;
            assert!(b.contains(&[p.x as f32, p.y as f32, p.z as f32], 0.01), "pixel {idx} off box {id}");
        }
    }
}
