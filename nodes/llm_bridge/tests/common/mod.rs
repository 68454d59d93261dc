//! A small synthetic living room shared by the integration tests.
#![allow(dead_code)]

use llm_bridge::{SceneObject, Viewpoint};

/// An object with a box of `size` centred at `center`.
pub fn obj(id: u32, label: &str, center: [f64; 3], size: [f64; 3]) -> SceneObject {
    SceneObject {
        id,
        label: label.to_string(),
        center,
        aabb_min: [center[0] - size[0] / 2.0, center[1] - size[1] / 2.0, center[2] - size[2] / 2.0],
        aabb_max: [center[0] + size[0] / 2.0, center[1] + size[1] / 2.0, center[2] + size[2] / 2.0],
        front_point: None,
        yaw_rad: None,
    }
}

/// Viewpoint at the origin looking along +x (its left is +y).
pub fn viewer() -> Viewpoint {
    Viewpoint { position: [0.0, 0.0, 1.2], yaw_rad: 0.0 }
}

/// Four chairs in a row across the view (#1 leftmost ... #4 rightmost), a sofa facing the
/// viewer, a tv, a refrigerator, two tables (a lamp on #20, a box under #21), a door, a box.
pub fn living_room() -> Vec<SceneObject> {
    let chair = [0.5, 0.5, 0.9];
    let mut sofa = obj(10, "sofa", [5.0, 0.0, 0.4], [1.0, 2.0, 0.8]);
    sofa.front_point = Some([4.5, 0.0, 0.4]);
    vec![
        obj(1, "chair", [3.0, 2.0, 0.45], chair),
        obj(2, "chair", [3.0, 0.3, 0.45], chair),
        obj(3, "chair", [3.0, -1.0, 0.45], chair),
        obj(4, "chair", [3.0, -2.5, 0.45], chair),
        sofa,
        obj(11, "tv", [5.0, 4.0, 1.0], [1.2, 0.1, 0.7]),
        obj(12, "refrigerator", [-2.0, 3.0, 0.9], [0.8, 0.8, 1.8]),
        obj(20, "table", [7.0, 2.0, 0.375], [1.0, 1.0, 0.75]),
        obj(21, "table", [7.0, -2.0, 0.375], [1.0, 1.0, 0.75]),
        obj(30, "lamp", [7.0, 2.0, 0.95], [0.3, 0.3, 0.4]),
        obj(40, "door", [8.0, -4.0, 1.0], [0.9, 0.1, 2.0]),
        obj(50, "box", [7.0, -2.0, 0.15], [0.3, 0.3, 0.3]),
        obj(51, "box", [1.0, -4.0, 0.15], [0.3, 0.3, 0.3]),
    ]
}
