//! The path the robot drives while recording: look around at the start, drive to two viewpoints
//! in the room and turn a full circle at each.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::TAU;

use crate::layout::Layout;

/// A robot pose on the floor: x, y in m, heading in rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BasePose {
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Heading about z, rad (unwrapped, may exceed π).
    pub yaw_rad: f64,
}

/// Key poses of the recording for a layout.
pub fn keyframes(layout: &Layout) -> Vec<BasePose> {
    let [w, d] = layout.room_size_m;
    let [sx, sy, syaw] = layout.start_xy_yaw;
    let k = |x: f64, y: f64, yaw: f64| BasePose { x_m: x, y_m: y, yaw_rad: yaw };
    // The viewpoints are symmetric in x, so mirroring the layout keeps them clear of furniture.
    let left = (0.37 * w, 0.5 * d);
    let right = (0.63 * w, 0.46 * d);
    let (first, second) = if layout.mirrored { (right, left) } else { (left, right) };
    vec![
        k(sx, sy, syaw),
        k(sx, sy, syaw + 0.6),
        k(sx, sy, syaw - 0.6),
        k(sx, sy, syaw),
        k(first.0, first.1, syaw),
        k(first.0, first.1, syaw + TAU),
        k(second.0, second.1, syaw + TAU),
        k(second.0, second.1, syaw + 2.0 * TAU),
        k(sx, sy + 0.6, syaw + 2.0 * TAU),
    ]
}

/// `n` base poses spread along the keyframes at constant "effort" (metres at 0.3 m per unit,
/// radians at 0.35 rad per unit), so turns and drives get frames in proportion to their length.
pub fn base_poses(layout: &Layout, n: u32) -> Vec<BasePose> {
    let keys = keyframes(layout);
    let cost: Vec<f64> = keys
        .windows(2)
        .map(|p| {
            let dist = (p[1].x_m - p[0].x_m).hypot(p[1].y_m - p[0].y_m);
            (dist / 0.3).max((p[1].yaw_rad - p[0].yaw_rad).abs() / 0.35).max(1e-6)
        })
        .collect();
    let total: f64 = cost.iter().sum();
    let n = n.max(2);
    (0..n)
        .map(|i| {
            let mut s = total * i as f64 / (n - 1) as f64;
            for (seg, c) in cost.iter().enumerate() {
                if s <= *c || seg + 1 == cost.len() {
                    let t = (s / c).clamp(0.0, 1.0);
                    let (a, b) = (keys[seg], keys[seg + 1]);
                    return BasePose {
                        x_m: a.x_m + (b.x_m - a.x_m) * t,
                        y_m: a.y_m + (b.y_m - a.y_m) * t,
                        yaw_rad: a.yaw_rad + (b.yaw_rad - a.yaw_rad) * t,
                    };
                }
                s -= c;
            }
            keys[0]
        })
        .collect()
}

/// Pose of the colour camera's optical frame (z forward, x right, y down) in the map frame for
/// a robot pose, a camera height and a downward pitch.
pub fn world_from_camera(base: &BasePose, height_m: f64, pitch_down_rad: f64) -> Isometry3<f64> {
    let (sy, cy) = base.yaw_rad.sin_cos();
    let (sp, cp) = pitch_down_rad.sin_cos();
    let z = Vector3::new(cy * cp, sy * cp, -sp);
    let x = Vector3::new(sy, -cy, 0.0);
    let y = z.cross(&x);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(Translation3::new(base.x_m, base.y_m, height_m), UnitQuaternion::from_rotation_matrix(&rot))
}

/// Pose of the robot base (`base_link`, x forward, z up) on the floor.
pub fn world_from_base(base: &BasePose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(base.x_m, base.y_m, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), base.yaw_rad),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::generate_layout;

    #[test]
    fn optical_frame_looks_along_the_heading() {
        let b = BasePose { x_m: 1.0, y_m: 2.0, yaw_rad: std::f64::consts::FRAC_PI_2 };
        let t = world_from_camera(&b, 1.2, 0.0);
        let fwd = t.rotation * Vector3::z();
        let right = t.rotation * Vector3::x();
        let down = t.rotation * Vector3::y();
        assert!((fwd - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-9);
        assert!((right - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-9);
        assert!((down - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
    }

    #[test]
    fn trajectory_starts_at_the_start_and_stays_in_the_room() {
        let layout = generate_layout(5);
        let poses = base_poses(&layout, 40);
        assert_eq!(poses.len(), 40);
        assert!((poses[0].x_m - layout.start_xy_yaw[0]).abs() < 1e-9);
        for p in &poses {
            assert!(p.x_m > 0.5 && p.x_m < layout.room_size_m[0] - 0.5);
            assert!(p.y_m > 0.5 && p.y_m < layout.room_size_m[1] - 0.5);
        }
    }
}
