//! What every picture and RViz view of a map shares: one colour per instance id (the PNG
//! renderer, the map server's markers and the instance cloud use the same hue for the same
//! instance) and the map's point clouds as `PointCloud2`.

use crate::map::Map;
use crate::ros::{ColorRGBA, Header, PointCloud2};

/// The colour of instance `id`: golden-ratio hue steps, saturation 0.85, value 0.95 (distinct
/// for neighbouring ids, stable across runs), as 8-bit RGB.
pub fn instance_rgb(id: u32) -> [u8; 3] {
    instance_rgb_f64(id).map(|t| (t * 255.0).round().clamp(0.0, 255.0) as u8)
}

/// [`instance_rgb`] as an RViz/Foxglove colour with opacity `alpha`.
pub fn instance_rgba(id: u32, alpha: f32) -> ColorRGBA {
    let [r, g, b] = instance_rgb_f64(id).map(|t| t as f32);
    ColorRGBA { r, g, b, a: alpha }
}

fn instance_rgb_f64(id: u32) -> [f64; 3] {
    let h = (f64::from(id) * 0.618_033_988_749_895).fract() * 6.0;
    let (s, v) = (0.85, 0.95);
    let c = v * s;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

/// The scene cloud as an XYZRGB `PointCloud2` (non-finite points dropped, so `is_dense` holds;
/// a point without a colour is grey).
pub fn scene_cloud(map: &Map, header: Header) -> PointCloud2 {
    let s = &map.scene;
    let (pts, cols): (Vec<[f32; 3]>, Vec<[u8; 3]>) = s
        .points_m
        .iter()
        .enumerate()
        .filter(|(_, p)| p.iter().all(|v| v.is_finite()))
        .map(|(i, p)| (*p, s.colors_rgb8.get(i).copied().unwrap_or([200, 200, 200])))
        .unzip();
    PointCloud2::xyz_rgb(header, &pts, &cols)
}

/// Every instance's points as one XYZRGB `PointCloud2`, each instance in its
/// [`instance_rgb`] colour (`true_color = false`) or its measured colours; non-finite points
/// dropped.
pub fn instances_cloud(map: &Map, header: Header, true_color: bool) -> PointCloud2 {
    let mut pts = Vec::new();
    let mut cols = Vec::new();
    for inst in &map.instances {
        let own = instance_rgb(inst.id);
        for (i, p) in inst.points_m.iter().enumerate() {
            if p.iter().all(|v| v.is_finite()) {
                pts.push(*p);
                cols.push(if true_color { inst.colors_rgb8.get(i).copied().unwrap_or(own) } else { own });
            }
        }
    }
    PointCloud2::xyz_rgb(header, &pts, &cols)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_colour_per_id_in_both_forms() {
        for id in [0, 1, 7, 21, u32::MAX] {
            let [r, g, b] = instance_rgb(id);
            let c = instance_rgba(id, 0.5);
            for (byte, f) in [(r, c.r), (g, c.g), (b, c.b)] {
                assert!((f64::from(byte) - f64::from(f) * 255.0).abs() <= 0.5, "id {id}");
            }
            assert_eq!(c.a, 0.5);
        }
        assert_ne!(instance_rgb(1), instance_rgb(2), "neighbouring ids differ");
    }
}
