//! ROS visualisation messages of a map (Foxglove / RViz): scene and instance PointCloud2s and a
//! MarkerArray with one box, one label and one centroid per instance.

use o3dsim_msgs::map::Map;
use o3dsim_msgs::ros::{ColorRGBA, Header, Marker, MarkerArray, Point, PointCloud2, Pose, Quaternion, Vector3};

use crate::render::palette;

/// The scene cloud as an XYZRGB PointCloud2 in the map frame.
pub fn scene_cloud(map: &Map, stamp_ns: i64) -> PointCloud2 {
    PointCloud2::xyz_rgb(
        Header::new(stamp_ns, map.header.frame_id.clone()),
        &map.scene.points_m,
        &map.scene.colors_rgb8,
    )
}

/// All instance points as one XYZRGB PointCloud2, each instance in its palette colour
/// (`true_color = false`) or its measured colours.
pub fn instances_cloud(map: &Map, stamp_ns: i64, true_color: bool) -> PointCloud2 {
    let mut pts = Vec::new();
    let mut cols = Vec::new();
    for (k, inst) in map.instances.iter().enumerate() {
        pts.extend_from_slice(&inst.points_m);
        if true_color {
            cols.extend_from_slice(&inst.colors_rgb8);
        } else {
            cols.extend(std::iter::repeat_n(palette(k), inst.points_m.len()));
        }
    }
    PointCloud2::xyz_rgb(Header::new(stamp_ns, map.header.frame_id.clone()), &pts, &cols)
}

/// One translucent CUBE (the gravity-aligned box), one TEXT_VIEW_FACING label ("id label") and
/// one SPHERE centroid per instance, namespaces `boxes`, `labels`, `centroids`, ids = instance ids.
pub fn instance_markers(map: &Map, stamp_ns: i64) -> MarkerArray {
    let header = Header::new(stamp_ns, map.header.frame_id.clone());
    let mut markers = vec![Marker { header: header.clone(), action: Marker::DELETEALL, ..Default::default() }];
    for (k, inst) in map.instances.iter().enumerate() {
        let [r, g, b] = palette(k).map(|c| c as f32 / 255.0);
        let c = inst.obb.center_m;
        let size = inst.obb.size_m();
        let pose = Pose {
            position: Point { x: c[0] as f64, y: c[1] as f64, z: c[2] as f64 },
            orientation: Quaternion::from_yaw(inst.obb.yaw_rad as f64),
        };
        let base =
            Marker { header: header.clone(), id: inst.id as i32, action: Marker::ADD, pose, ..Default::default() };
        markers.push(Marker {
            ns: "boxes".into(),
            marker_type: Marker::CUBE,
            scale: Vector3 { x: size[0].max(0.01) as f64, y: size[1].max(0.01) as f64, z: size[2].max(0.01) as f64 },
            color: ColorRGBA { r, g, b, a: 0.35 },
            ..base.clone()
        });
        let mut label_pose = pose;
        label_pose.position.z = (inst.aabb.max_m[2] + 0.15) as f64;
        markers.push(Marker {
            ns: "labels".into(),
            marker_type: Marker::TEXT_VIEW_FACING,
            pose: label_pose,
            scale: Vector3 { x: 0.0, y: 0.0, z: 0.15 },
            color: ColorRGBA { r, g, b, a: 1.0 },
            text: format!("{} {}", inst.id, inst.label),
            ..base.clone()
        });
        let m = inst.centroid_m;
        markers.push(Marker {
            ns: "centroids".into(),
            marker_type: Marker::SPHERE,
            pose: Pose {
                position: Point { x: m[0] as f64, y: m[1] as f64, z: m[2] as f64 },
                orientation: Quaternion::default(),
            },
            scale: Vector3 { x: 0.08, y: 0.08, z: 0.08 },
            color: ColorRGBA { r, g, b, a: 1.0 },
            ..base
        });
    }
    MarkerArray { markers }
}
