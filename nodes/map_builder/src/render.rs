//! Top-down PNG of a map: an occupancy-like view of the scene cloud, every instance's points and
//! gravity-aligned box footprint in a distinct colour, and its id and label.

use font8x8::UnicodeFonts;
use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_rect_mut, draw_line_segment_mut};
use imageproc::rect::Rect;
use o3dsim_msgs::map::Map;

/// Options of [`render_top_down`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Scale, pixels per metre.
    pub px_per_m: f32,
    /// Border around the map's extent, m.
    pub margin_m: f32,
    /// Scene points below this height are drawn as free floor, m.
    pub floor_max_z_m: f32,
    /// Scene points above this height (ceiling) are left out, m.
    pub obstacle_max_z_m: f32,
    /// Text scale (1 = 8 px glyphs).
    pub text_scale: u32,
    /// Largest image side, pixels (the scale shrinks to fit).
    pub max_side_px: u32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            px_per_m: 100.0,
            margin_m: 0.3,
            floor_max_z_m: 0.1,
            obstacle_max_z_m: 2.0,
            text_scale: 2,
            max_side_px: 4000,
        }
    }
}

/// Distinct colour `k` of a palette (golden-ratio hues, saturated, mid brightness).
pub fn palette(k: usize) -> [u8; 3] {
    let h = (k as f32 * 0.618_034).fract() * 6.0;
    let (s, v) = (0.85f32, 0.85f32);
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
    [r, g, b].map(|t| ((t + m) * 255.0) as u8)
}

/// Draws `text` with the 8x8 bitmap font at `(x, y)` (top-left), on a white box.
pub fn draw_label(img: &mut RgbImage, x: i32, y: i32, text: &str, color: Rgb<u8>, scale: u32) {
    let s = scale.max(1) as i32;
    let w = (text.chars().count() as i32 * 8 * s + 4).max(1) as u32;
    draw_filled_rect_mut(img, Rect::at(x - 2, y - 2).of_size(w, (8 * s + 4) as u32), Rgb([255, 255, 255]));
    for (k, ch) in text.chars().enumerate() {
        let glyph = font8x8::BASIC_FONTS.get(ch).or_else(|| font8x8::BASIC_FONTS.get('?')).unwrap_or([0; 8]);
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 {
                    let (px, py) = (x + (k as i32 * 8 + col) * s, y + row as i32 * s);
                    draw_filled_rect_mut(img, Rect::at(px, py).of_size(s as u32, s as u32), color);
                }
            }
        }
    }
}

/// Renders the map seen from above (x right, y up) as an RGB image.
pub fn render_top_down(map: &Map, opts: &RenderOptions) -> RgbImage {
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    let all = map.scene.points_m.iter().chain(map.instances.iter().flat_map(|i| i.points_m.iter()));
    for p in all.filter(|p| p[2] <= opts.obstacle_max_z_m) {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if !lo[0].is_finite() {
        (lo, hi) = ([-1.0, -1.0], [1.0, 1.0]);
    }
    let (lo, hi) = (lo.map(|v| v - opts.margin_m), hi.map(|v| v + opts.margin_m));
    let extent = [(hi[0] - lo[0]).max(0.1), (hi[1] - lo[1]).max(0.1)];
    let scale = opts.px_per_m.min(opts.max_side_px as f32 / extent[0].max(extent[1]));
    let (w, h) = ((extent[0] * scale).ceil() as u32, (extent[1] * scale).ceil() as u32);
    let mut img = RgbImage::from_pixel(w.max(1), h.max(1), Rgb([255, 255, 255]));
    let to_px = |x: f32, y: f32| ((x - lo[0]) * scale, (hi[1] - y) * scale);
    let put = |img: &mut RgbImage, x: f32, y: f32, c: Rgb<u8>, r: i32| {
        let (u, v) = to_px(x, y);
        for dv in -r..=r {
            for du in -r..=r {
                let (pu, pv) = (u as i32 + du, v as i32 + dv);
                if pu >= 0 && pv >= 0 && (pu as u32) < img.width() && (pv as u32) < img.height() {
                    img.put_pixel(pu as u32, pv as u32, c);
                }
            }
        }
    };
    let cell_r = ((map.scene.voxel_size_m * scale) / 2.0).ceil() as i32;
    // Free floor first, then obstacles on top.
    for p in map.scene.points_m.iter().filter(|p| p[2] <= opts.floor_max_z_m) {
        put(&mut img, p[0], p[1], Rgb([225, 225, 225]), cell_r);
    }
    for p in map.scene.points_m.iter().filter(|p| p[2] > opts.floor_max_z_m && p[2] <= opts.obstacle_max_z_m) {
        put(&mut img, p[0], p[1], Rgb([90, 90, 90]), cell_r);
    }
    let line = |img: &mut RgbImage, a: [f32; 2], b: [f32; 2], c: Rgb<u8>| {
        let (pa, pb) = (to_px(a[0], a[1]), to_px(b[0], b[1]));
        for d in [(-1.0, 0.0), (0.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)] {
            draw_line_segment_mut(img, (pa.0 + d.0, pa.1 + d.1), (pb.0 + d.0, pb.1 + d.1), c);
        }
    };
    for (k, inst) in map.instances.iter().enumerate() {
        let c = Rgb(palette(k));
        for p in &inst.points_m {
            put(&mut img, p[0], p[1], c, 0);
        }
        let fp = inst.obb.footprint_m();
        for i in 0..4 {
            line(&mut img, fp[i], fp[(i + 1) % 4], c);
        }
    }
    for (k, inst) in map.instances.iter().enumerate() {
        let fp = inst.obb.footprint_m();
        let (u, v) = fp
            .iter()
            .map(|q| to_px(q[0], q[1]))
            .fold((f32::INFINITY, f32::INFINITY), |a, b| (a.0.min(b.0), a.1.min(b.1)));
        let text = format!("{} {}", inst.id, inst.label);
        let y = (v as i32 - 8 * opts.text_scale as i32 - 4).max(2);
        let text_w = (text.chars().count() as u32 * 8 * opts.text_scale.max(1) + 4) as i32;
        let x = (u as i32).min(img.width() as i32 - text_w).max(2);
        draw_label(&mut img, x, y, &text, Rgb(palette(k).map(|c| c / 2)), opts.text_scale);
    }
    // 1 m scale bar, bottom left.
    let (x0, y0) = (lo[0] + 0.1, lo[1] + 0.1);
    line(&mut img, [x0, y0], [x0 + 1.0, y0], Rgb([0, 0, 0]));
    let (u, v) = to_px(x0, y0);
    draw_label(&mut img, u as i32, v as i32 - 8 * opts.text_scale as i32 - 6, "1 m", Rgb([0, 0, 0]), opts.text_scale);
    img
}
