//! Top-down picture of a grid with a planned path and goal (for the CLI's `--png` and reports).

use image::{Rgb, RgbImage};

use crate::{CellState, GoalPlan, Grid, Pose2D};

/// A labelled point to draw on top of the grid (e.g. instance centroids).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderMark {
    /// Map-frame position, m.
    pub xy_m: [f64; 2],
    /// Colour.
    pub rgb: [u8; 3],
}

const UNKNOWN: Rgb<u8> = Rgb([150, 150, 150]);
const FREE: Rgb<u8> = Rgb([245, 245, 245]);
const INFLATED: Rgb<u8> = Rgb([250, 205, 180]);
const OCCUPIED: Rgb<u8> = Rgb([25, 25, 25]);
const PATH: Rgb<u8> = Rgb([30, 90, 230]);
const START: Rgb<u8> = Rgb([20, 170, 40]);
const GOAL: Rgb<u8> = Rgb([220, 20, 30]);
const TARGET: Rgb<u8> = Rgb([200, 0, 200]);

/// Draws the grid (unknown grey, free white, inflated peach, occupied black) with +y up,
/// `pixels_per_cell` pixels per cell, then the path (blue), start (green), target point
/// (magenta), goal (red disc with a heading line) and `marks`.
pub fn render_top_down(grid: &Grid, plan: Option<&GoalPlan>, marks: &[RenderMark], pixels_per_cell: u32) -> RgbImage {
    let s = pixels_per_cell.max(1);
    let (w, h) = (grid.width_cells(), grid.height_cells());
    let mut img = RgbImage::from_pixel(w * s, h * s, UNKNOWN);
    for row in 0..h {
        for col in 0..w {
            let i = grid.index([col, row]);
            let c = cell_colour(grid, i);
            fill_cell(&mut img, grid, [col, row], s, c);
        }
    }
    // Pixel coordinates (x right, y down) of a map point.
    let to_px = |xy: [f64; 2]| {
        let o = grid.origin_xy_m();
        let r = grid.resolution_m();
        let px = (xy[0] - o[0]) / r * f64::from(s);
        let py = f64::from(h * s) - (xy[1] - o[1]) / r * f64::from(s);
        (px, py)
    };
    let disc_r = (f64::from(s) * 2.5).max(3.0);
    if let Some(p) = plan {
        for c in &p.path_cells {
            fill_cell(&mut img, grid, *c, s, PATH);
        }
        draw_disc(&mut img, to_px(grid.cell_center_m(p.start_cell)), disc_r, START);
        draw_cross(&mut img, to_px(p.target_xy_m), disc_r, TARGET);
        let g = to_px([p.goal.x_m, p.goal.y_m]);
        draw_disc(&mut img, g, disc_r, GOAL);
        let len = disc_r * 3.0;
        let tip = (g.0 + len * p.goal.yaw_rad.cos(), g.1 - len * p.goal.yaw_rad.sin());
        draw_line(&mut img, g, tip, GOAL);
    }
    for m in marks {
        draw_cross(&mut img, to_px(m.xy_m), disc_r * 0.8, Rgb(m.rgb));
    }
    img
}

fn fill_cell(img: &mut RgbImage, grid: &Grid, cell: [u32; 2], s: u32, c: Rgb<u8>) {
    let top = (grid.height_cells() - 1 - cell[1]) * s;
    for dy in 0..s {
        for dx in 0..s {
            img.put_pixel(cell[0] * s + dx, top + dy, c);
        }
    }
}

fn put(img: &mut RgbImage, x: f64, y: f64, c: Rgb<u8>) {
    if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn draw_disc(img: &mut RgbImage, (cx, cy): (f64, f64), r: f64, c: Rgb<u8>) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= r * r {
                put(img, cx + dx as f64, cy + dy as f64, c);
            }
        }
    }
}

fn draw_line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        for (ox, oy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)] {
            put(img, x + ox, y + oy, c);
        }
    }
}

fn draw_cross(img: &mut RgbImage, (cx, cy): (f64, f64), r: f64, c: Rgb<u8>) {
    draw_line(img, (cx - r, cy - r), (cx + r, cy + r), c);
    draw_line(img, (cx - r, cy + r), (cx + r, cy - r), c);
}

// ---------------------------------------------------------------------------------------------
// The readable map picture shared by `o3dsim map render` and `o3dsim goal --png`.

/// Everything a [`render_map`] picture shows besides the grid.
#[derive(Debug, Clone, Copy, Default)]
pub struct MapPicture<'a> {
    /// The map: its instances (outlined, labelled "label #id") and sensor trajectory.
    pub map: Option<&'a o3dsim_msgs::map::Map>,
    /// A planned goal: path, goal pose and target point.
    pub plan: Option<&'a GoalPlan>,
    /// The robot's start pose (drawn with its heading).
    pub start: Option<Pose2D>,
    /// Lines written at the top of the side panel (e.g. the map file and the command).
    pub title: &'a [String],
}

/// Sizes of a [`render_map`] picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PictureOptions {
    /// Pixels per grid cell (raised for small grids to reach `min_map_side_px`).
    pub pixels_per_cell: u32,
    /// The map part's longer side is scaled up to at least this many pixels (small maps).
    pub min_map_side_px: u32,
    /// The map part's longer side is at most this many pixels (the scale shrinks to fit).
    pub max_map_side_px: u32,
    /// Text scale (1 = 8 px glyphs).
    pub text_scale: u32,
}

impl Default for PictureOptions {
    fn default() -> Self {
        Self { pixels_per_cell: 4, min_map_side_px: 800, max_map_side_px: 4000, text_scale: 2 }
    }
}

const TRAJECTORY: Rgb<u8> = Rgb([0, 150, 165]);
const PANEL: Rgb<u8> = Rgb([255, 255, 255]);
const INK: Rgb<u8> = Rgb([20, 20, 20]);

/// The picture colour of grid cell `i`: unknown, occupied, free, or inflated (free but within
/// the robot radius of an obstacle).
fn cell_colour(grid: &Grid, i: usize) -> Rgb<u8> {
    match grid.cells()[i] {
        CellState::Unknown => UNKNOWN,
        CellState::Occupied => OCCUPIED,
        CellState::Free if grid.traversable_at(i) => FREE,
        CellState::Free => INFLATED,
    }
}

/// The colour of instance `id`, the same as the map server's RViz markers.
pub use o3dsim_msgs::viz::instance_rgb;

/// A label's box in picture pixels: left, top, width, height.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PxRect {
    x: i32,
    y: i32,
    w: i32,
    h: i32,
}

impl PxRect {
    #[cfg(test)]
    fn overlaps(&self, o: &PxRect) -> bool {
        self.x < o.x + o.w && o.x < self.x + self.w && self.y < o.y + o.h && o.y < self.y + self.h
    }
    fn inside(&self, o: &PxRect) -> bool {
        self.x >= o.x && self.y >= o.y && self.x + self.w <= o.x + o.w && self.y + self.h <= o.y + o.h
    }
    fn overlap_area(&self, o: &PxRect) -> i64 {
        let w = (self.x + self.w).min(o.x + o.w) - self.x.max(o.x);
        let h = (self.y + self.h).min(o.y + o.h) - self.y.max(o.y);
        if w > 0 && h > 0 {
            i64::from(w) * i64::from(h)
        } else {
            0
        }
    }
    /// The point of the rectangle's border nearest `p`.
    fn nearest_point(&self, p: (f64, f64)) -> (f64, f64) {
        let (x0, x1) = (f64::from(self.x), f64::from(self.x + self.w));
        let (y0, y1) = (f64::from(self.y), f64::from(self.y + self.h));
        (p.0.clamp(x0, x1), p.1.clamp(y0, y1))
    }
}

/// Where labels go: each instance's label is put at the first candidate position around its
/// footprint (above, below, right, left, then rings farther out) that overlaps no placed label,
/// no footprint, no start/goal marker and stays inside the map; when none is free, the
/// candidate with the least overlap. Returns per label its box and whether it was moved off its
/// footprint (then a leader line is drawn).
fn place_labels(sizes: &[(i32, i32)], anchors: &[PxRect], keep_out: &[PxRect], area: PxRect) -> Vec<(PxRect, bool)> {
    let mut placed: Vec<PxRect> = Vec::new();
    let mut out = Vec::new();
    for (k, (&(w, h), a)) in sizes.iter().zip(anchors).enumerate() {
        let gap = 3;
        let (cx, cy) = (a.x + a.w / 2, a.y + a.h / 2);
        let mut candidates: Vec<(PxRect, bool)> = vec![
            (PxRect { x: cx - w / 2, y: a.y - h - gap, w, h }, false),
            (PxRect { x: cx - w / 2, y: a.y + a.h + gap, w, h }, false),
            (PxRect { x: a.x + a.w + gap, y: cy - h / 2, w, h }, false),
            (PxRect { x: a.x - w - gap, y: cy - h / 2, w, h }, false),
            (PxRect { x: a.x + a.w + gap, y: a.y - h - gap, w, h }, false),
            (PxRect { x: a.x - w - gap, y: a.y - h - gap, w, h }, false),
            (PxRect { x: a.x + a.w + gap, y: a.y + a.h + gap, w, h }, false),
            (PxRect { x: a.x - w - gap, y: a.y + a.h + gap, w, h }, false),
        ];
        for ring in 1..=12 {
            let d = ring * (h + gap);
            for step in 0..16 {
                let t = std::f64::consts::TAU * f64::from(step) / 16.0;
                let (dx, dy) = ((f64::from(a.w / 2 + d)) * t.cos(), (f64::from(a.h / 2 + d)) * -t.sin());
                let (x, y) = (cx + dx as i32 - w / 2, cy + dy as i32 - h / 2);
                candidates.push((PxRect { x, y, w, h }, true));
            }
        }
        // Inside the area; then no overlap with labels, footprints (others' and its own) or markers.
        let others: Vec<PxRect> = anchors.iter().enumerate().filter(|(j, _)| *j != k).map(|(_, r)| *r).collect();
        let cost = |r: &PxRect| -> i64 {
            let labels: i64 = placed.iter().map(|p| r.overlap_area(p)).sum();
            let marks: i64 = keep_out.iter().map(|p| r.overlap_area(p)).sum();
            let shapes: i64 = others.iter().chain(std::iter::once(a)).map(|p| r.overlap_area(p)).sum();
            labels * 100 + marks * 10 + shapes
        };
        let inside: Vec<&(PxRect, bool)> = candidates.iter().filter(|(r, _)| r.inside(&area)).collect();
        let pick = inside
            .iter()
            .find(|(r, _)| cost(r) == 0)
            .or_else(|| inside.iter().min_by_key(|(r, _)| cost(r)))
            .map(|c| **c)
            .unwrap_or_else(|| {
                // Nothing fits inside (a tiny map): clamp the first candidate into the area.
                let r = candidates[0].0;
                let x = r.x.clamp(area.x, (area.x + area.w - w).max(area.x));
                let y = r.y.clamp(area.y, (area.y + area.h - h).max(area.y));
                (PxRect { x, y, w, h }, true)
            });
        placed.push(pick.0);
        out.push(pick);
    }
    out
}

/// Width and height in pixels of `text` drawn by [`draw_text`] at `scale`.
fn text_size(text: &str, scale: u32) -> (i32, i32) {
    let s = scale.max(1) as i32;
    (text.chars().count() as i32 * 8 * s, 8 * s)
}

/// Draws `text` with the 8x8 bitmap font (scaled by `scale`), top-left at `(x, y)`: the
/// labels of every map picture.
pub fn draw_text(img: &mut RgbImage, x: i32, y: i32, text: &str, color: Rgb<u8>, scale: u32) {
    use font8x8::UnicodeFonts;
    let s = scale.max(1) as i32;
    for (k, ch) in text.chars().enumerate() {
        let glyph = font8x8::BASIC_FONTS.get(ch).or_else(|| font8x8::BASIC_FONTS.get('?')).unwrap_or([0; 8]);
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 {
                    fill_rect(img, x + (k as i32 * 8 + col) * s, y + row as i32 * s, s, s, color);
                }
            }
        }
    }
}

fn fill_rect(img: &mut RgbImage, x: i32, y: i32, w: i32, h: i32, c: Rgb<u8>) {
    for py in y.max(0)..(y + h).min(img.height() as i32) {
        for px in x.max(0)..(x + w).min(img.width() as i32) {
            img.put_pixel(px as u32, py as u32, c);
        }
    }
}

fn blend(img: &mut RgbImage, x: i32, y: i32, c: [u8; 3], alpha: f32) {
    if x < 0 || y < 0 || x >= img.width() as i32 || y >= img.height() as i32 {
        return;
    }
    let p = img.get_pixel_mut(x as u32, y as u32);
    for k in 0..3 {
        p.0[k] = (f32::from(p.0[k]) * (1.0 - alpha) + f32::from(c[k]) * alpha).round() as u8;
    }
}

/// A line `width` pixels thick (round caps).
fn thick_line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), width: f64, c: Rgb<u8>) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    let r = (width / 2.0).max(0.5);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        draw_disc(img, (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)), r, c);
    }
}

fn ring(img: &mut RgbImage, centre: (f64, f64), r: f64, width: f64, c: Rgb<u8>) {
    let steps = ((r * 8.0).ceil() as usize).max(16);
    for k in 0..steps {
        let at = |j: usize| {
            let t = std::f64::consts::TAU * j as f64 / steps as f64;
            (centre.0 + r * t.cos(), centre.1 + r * t.sin())
        };
        thick_line(img, at(k), at(k + 1), width, c);
    }
}

/// A disc with a heading arrow (pose marker), outlined in white so it reads on any cell.
fn pose_marker(img: &mut RgbImage, p: (f64, f64), yaw_rad: f64, r: f64, c: Rgb<u8>) {
    let tip = (p.0 + 2.6 * r * yaw_rad.cos(), p.1 - 2.6 * r * yaw_rad.sin());
    thick_line(img, p, tip, (r * 0.7).max(2.0) + 2.0, Rgb([255, 255, 255]));
    thick_line(img, p, tip, (r * 0.7).max(2.0), c);
    draw_disc(img, p, r + 1.5, Rgb([255, 255, 255]));
    draw_disc(img, p, r, c);
}

/// A nice scale-bar length (1, 2 or 5 times a power of ten metres) drawn near `target_px`.
fn scale_bar_m(px_per_m: f64, target_px: f64) -> f64 {
    let raw = target_px / px_per_m.max(1e-9);
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].iter().map(|k| k * p).filter(|v| *v <= raw * 1.01).fold(p, f64::max)
}

/// The readable top-down picture of a map (x right, y up, REP 103): the occupancy grid (free
/// white, unknown grey, occupied black, inflated peach), the sensor trajectory, each instance's
/// footprint outlined in its colour with its label and id (labels placed without overlap, with
/// a leader line when moved off the object), the path, the start and goal poses with their
/// headings and the target point; a side panel holds the title, a legend and a scale bar. Small
/// grids are scaled up (`min_map_side_px`).
pub fn render_map(grid: &Grid, picture: &MapPicture<'_>, opts: &PictureOptions) -> RgbImage {
    let (w, h) = (grid.width_cells(), grid.height_cells());
    let longest = w.max(h).max(1);
    let want = opts.pixels_per_cell.max(1).max(opts.min_map_side_px.div_ceil(longest));
    let s = want.min((opts.max_map_side_px / longest).max(1));
    let ts = opts.text_scale.max(1);
    let (line_h, pad) = (8 * ts as i32 + 6, 8 * ts as i32);
    let margin = 2 * pad;
    let (map_w, map_h) = ((w * s) as i32, (h * s) as i32);

    // The side panel's lines.
    let map = picture.map;
    let n_instances = map.map_or(0, |m| m.instances.len());
    let mut legend: Vec<(&str, Rgb<u8>, u8)> = vec![
        ("free", FREE, 0),
        ("unknown", UNKNOWN, 0),
        ("occupied", OCCUPIED, 0),
        ("inflated (robot radius)", INFLATED, 0),
    ];
    if map.is_some_and(|m| !m.trajectory.is_empty()) {
        legend.push(("sensor trajectory", TRAJECTORY, 1));
    }
    if n_instances > 0 {
        legend.push(("object: label #id", Rgb(instance_rgb(0)), 2));
    }
    if picture.plan.is_some() {
        legend.push(("path", PATH, 1));
    }
    if picture.start.is_some() || picture.plan.is_some() {
        legend.push(("start (robot)", START, 3));
    }
    if picture.plan.is_some() {
        legend.push(("goal", GOAL, 3));
        legend.push(("target point", TARGET, 4));
    }
    let text_w = |t: &str| text_size(t, ts).0;
    let swatch = 3 * pad;
    let legend_w = legend.iter().map(|(t, _, _)| swatch + pad / 2 + text_w(t)).max().unwrap_or(0);
    let title_w = picture.title.iter().map(|t| text_w(t)).max().unwrap_or(0);
    let panel_w = legend_w.max(title_w.min(60 * 8 * ts as i32)).max(text_w("scale: 10 m")) + 2 * pad;
    let panel_lines = picture.title.len() as i32 + 1 + legend.len() as i32 + 4;
    let panel_h = panel_lines * line_h + 2 * pad;
    let (img_w, img_h) = (margin + map_w + margin + panel_w, (margin + map_h + margin).max(panel_h));
    let mut img = RgbImage::from_pixel(img_w.max(1) as u32, img_h.max(1) as u32, PANEL);
    let (ox, oy) = (margin, margin);

    // Grid cells.
    for row in 0..h {
        for col in 0..w {
            let i = grid.index([col, row]);
            let c = cell_colour(grid, i);
            fill_rect(&mut img, ox + (col * s) as i32, oy + ((h - 1 - row) * s) as i32, s as i32, s as i32, c);
        }
    }
    let frame = PxRect { x: ox, y: oy, w: map_w, h: map_h };
    let res = grid.resolution_m();
    let o = grid.origin_xy_m();
    let px_per_m = f64::from(s) / res;
    let to_px = |xy: [f64; 2]| {
        (f64::from(ox) + (xy[0] - o[0]) * px_per_m, f64::from(oy) + f64::from(map_h) - (xy[1] - o[1]) * px_per_m)
    };
    let lw = (f64::from(s) * 0.35).clamp(2.0, 6.0);
    let marker_r = (f64::from(s) * 1.2).clamp(5.0, 14.0);

    // Instances: points tinted, footprint outlined.
    let mut anchors = Vec::new();
    if let Some(m) = map {
        for inst in &m.instances {
            let c = instance_rgb(inst.id);
            for p in &inst.points_m {
                let (x, y) = to_px([f64::from(p[0]), f64::from(p[1])]);
                blend(&mut img, x as i32, y as i32, c, 0.5);
            }
        }
        for inst in &m.instances {
            let c = Rgb(instance_rgb(inst.id));
            let fp = inst.obb.footprint_m().map(|q| to_px([f64::from(q[0]), f64::from(q[1])]));
            for k in 0..4 {
                thick_line(&mut img, fp[k], fp[(k + 1) % 4], lw + 2.0, Rgb([255, 255, 255]));
            }
            for k in 0..4 {
                thick_line(&mut img, fp[k], fp[(k + 1) % 4], lw, c);
            }
            let (x0, y0) = fp.iter().fold((f64::INFINITY, f64::INFINITY), |a, p| (a.0.min(p.0), a.1.min(p.1)));
            let (x1, y1) = fp.iter().fold((f64::NEG_INFINITY, f64::NEG_INFINITY), |a, p| (a.0.max(p.0), a.1.max(p.1)));
            let (w, h) = ((x1 - x0).ceil() as i32 + 1, (y1 - y0).ceil() as i32 + 1);
            anchors.push(PxRect { x: x0 as i32, y: y0 as i32, w, h });
        }
        // Trajectory: a polyline with a dot every 10th pose.
        let pts: Vec<(f64, f64)> = m.trajectory.iter().map(|t| to_px(t.xy_m())).collect();
        for seg in pts.windows(2) {
            thick_line(&mut img, seg[0], seg[1], (lw * 0.6).max(2.0), TRAJECTORY);
        }
        for p in pts.iter().step_by(10) {
            draw_disc(&mut img, *p, (lw * 0.9).max(2.5), TRAJECTORY);
        }
    }

    // Path, target, start and goal.
    let mut keep_out = Vec::new();
    let mark_box = |p: (f64, f64), r: f64| {
        let side = (2.0 * r) as i32 + 1;
        PxRect { x: (p.0 - r) as i32, y: (p.1 - r) as i32, w: side, h: side }
    };
    if let Some(p) = picture.plan {
        let centres: Vec<(f64, f64)> = p.path_cells.iter().map(|c| to_px(grid.cell_center_m(*c))).collect();
        for seg in centres.windows(2) {
            thick_line(&mut img, seg[0], seg[1], lw + 1.0, PATH);
        }
        let t = to_px(p.target_xy_m);
        thick_line(&mut img, (t.0 - marker_r, t.1 - marker_r), (t.0 + marker_r, t.1 + marker_r), lw, TARGET);
        thick_line(&mut img, (t.0 - marker_r, t.1 + marker_r), (t.0 + marker_r, t.1 - marker_r), lw, TARGET);
        keep_out.push(mark_box(t, marker_r));
        let sc = to_px(grid.cell_center_m(p.start_cell));
        if picture.start.is_none_or(|st| {
            let q = to_px([st.x_m, st.y_m]);
            (q.0 - sc.0).hypot(q.1 - sc.1) > 1.5 * f64::from(s)
        }) {
            ring(&mut img, sc, marker_r * 0.8, lw * 0.6, START);
            keep_out.push(mark_box(sc, marker_r));
        }
        let g = to_px([p.goal.x_m, p.goal.y_m]);
        pose_marker(&mut img, g, p.goal.yaw_rad, marker_r, GOAL);
        keep_out.push(mark_box(g, 2.6 * marker_r));
    }
    if let Some(st) = picture.start {
        let q = to_px([st.x_m, st.y_m]);
        pose_marker(&mut img, q, st.yaw_rad, marker_r, START);
        keep_out.push(mark_box(q, 2.6 * marker_r));
    }

    // Labels, placed without overlap; a leader line when moved off the footprint.
    if let Some(m) = map {
        let texts: Vec<String> = m.instances.iter().map(|i| format!("{} #{}", i.label, i.id)).collect();
        let sizes: Vec<(i32, i32)> = texts.iter().map(|t| text_size(t, ts)).map(|(w, h)| (w + 8, h + 8)).collect();
        let placed = place_labels(&sizes, &anchors, &keep_out, frame);
        for (((text, inst), (r, moved)), a) in texts.iter().zip(&m.instances).zip(&placed).zip(&anchors) {
            let c = instance_rgb(inst.id);
            let dark = Rgb(c.map(|v| (f32::from(v) * 0.55) as u8));
            if *moved {
                let centre = (f64::from(a.x) + f64::from(a.w) / 2.0, f64::from(a.y) + f64::from(a.h) / 2.0);
                let from = r.nearest_point(centre);
                thick_line(&mut img, from, centre, 2.0, dark);
                draw_disc(&mut img, centre, 3.0, dark);
            }
            fill_rect(&mut img, r.x, r.y, r.w, r.h, dark);
            fill_rect(&mut img, r.x + 2, r.y + 2, r.w - 4, r.h - 4, Rgb([255, 255, 255]));
            draw_text(&mut img, r.x + 4, r.y + 4, text, dark, ts);
        }
    }
    // A thin frame around the map part.
    let edges = [
        (ox - 1, oy - 1, map_w + 2, 1),
        (ox - 1, oy + map_h, map_w + 2, 1),
        (ox - 1, oy, 1, map_h),
        (ox + map_w, oy, 1, map_h),
    ];
    for (x, y, w, h) in edges {
        fill_rect(&mut img, x, y, w, h, INK);
    }

    // Side panel: title, legend, scale bar, axes.
    let (px, mut py) = (ox + map_w + margin, pad);
    for t in picture.title {
        draw_text(&mut img, px, py, t, INK, ts);
        py += line_h;
    }
    py += line_h / 2;
    for (text, c, kind) in &legend {
        let (sx, sy, sw, sh) = (px, py, swatch, 8 * ts as i32);
        let mid = (f64::from(sx) + f64::from(sw) / 2.0, f64::from(sy) + f64::from(sh) / 2.0);
        match kind {
            0 => {
                fill_rect(&mut img, sx, sy, sw, sh, INK);
                fill_rect(&mut img, sx + 1, sy + 1, sw - 2, sh - 2, *c);
            }
            1 => thick_line(&mut img, (f64::from(sx), mid.1), (f64::from(sx + sw), mid.1), lw, *c),
            2 => {
                fill_rect(&mut img, sx, sy, sw, sh, *c);
                fill_rect(&mut img, sx + 3, sy + 3, sw - 6, sh - 6, Rgb([255, 255, 255]));
            }
            3 => pose_marker(&mut img, (mid.0 - f64::from(sh) / 3.0, mid.1), 0.0, f64::from(sh) / 3.0, *c),
            _ => {
                let r = f64::from(sh) / 2.5;
                thick_line(&mut img, (mid.0 - r, mid.1 - r), (mid.0 + r, mid.1 + r), 3.0, *c);
                thick_line(&mut img, (mid.0 - r, mid.1 + r), (mid.0 + r, mid.1 - r), 3.0, *c);
            }
        }
        draw_text(&mut img, sx + sw + pad / 2, sy, text, INK, ts);
        py += line_h;
    }
    py += line_h / 2;
    let bar_m = scale_bar_m(px_per_m, f64::from(panel_w - 2 * pad).min(f64::from(map_w.max(map_h)) / 3.0));
    let bar_px = bar_m * px_per_m;
    let label = if bar_m >= 1.0 { format!("scale: {bar_m:.0} m") } else { format!("scale: {:.0} cm", bar_m * 100.0) };
    draw_text(&mut img, px, py, &label, INK, ts);
    py += line_h;
    let y = f64::from(py + 4);
    thick_line(&mut img, (f64::from(px), y), (f64::from(px) + bar_px, y), 4.0, INK);
    for x in [f64::from(px), f64::from(px) + bar_px] {
        thick_line(&mut img, (x, y - 6.0), (x, y + 6.0), 2.0, INK);
    }
    py += line_h;
    // Axes of the map frame (REP 103: x right, y up in this view).
    let (ax, ay) = (f64::from(px) + 4.0, f64::from(py) + 3.0 * f64::from(line_h) - 4.0);
    let len = f64::from(line_h) * 2.0;
    thick_line(&mut img, (ax, ay), (ax + len, ay), 2.0, INK);
    thick_line(&mut img, (ax, ay), (ax, ay - len), 2.0, INK);
    draw_text(&mut img, (ax + len) as i32 + 4, ay as i32 - 4 * ts as i32, "x", INK, ts);
    draw_text(&mut img, ax as i32 - 4 * ts as i32, (ay - len) as i32 - 8 * ts as i32 - 4, "y", INK, ts);
    let note = format!("map ({res:.2} m cells)");
    let (nx, ny) = ((ax + 12.0) as i32, (ay - len / 2.0) as i32 - 4 * ts as i32);
    draw_text(&mut img, nx, ny, &note, INK, ts.saturating_sub(1).max(1));
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_do_not_overlap_and_move_with_a_leader_when_crowded() {
        // Six objects in a row, closer than a label is wide: not every label fits next to its
        // object.
        let anchors: Vec<PxRect> = (0..6).map(|k| PxRect { x: 100 + 25 * k, y: 140, w: 20, h: 20 }).collect();
        let sizes = vec![(90, 24); anchors.len()];
        let area = PxRect { x: 0, y: 0, w: 500, h: 400 };
        let marker = PxRect { x: 60, y: 100, w: 30, h: 30 };
        let placed = place_labels(&sizes, &anchors, &[marker], area);
        let gap_to = |r: &PxRect, a: &PxRect| {
            let dx = (a.x - (r.x + r.w)).max(r.x - (a.x + a.w)).max(0);
            let dy = (a.y - (r.y + r.h)).max(r.y - (a.y + a.h)).max(0);
            dx.max(dy)
        };
        for (i, (a, moved)) in placed.iter().enumerate() {
            assert!(a.inside(&area), "{a:?}");
            assert!(!a.overlaps(&marker), "label {a:?} covers the marker");
            for (b, _) in &placed[i + 1..] {
                assert!(!a.overlaps(b), "{a:?} overlaps {b:?}");
            }
            for s in &anchors {
                assert!(!a.overlaps(s), "label {a:?} covers an object {s:?}");
            }
            // Kept labels touch their object; moved ones are away from it (a leader is drawn).
            let g = gap_to(a, &anchors[i]);
            if *moved {
                assert!(g > 3, "label {i} flagged as moved but next to its object");
            } else {
                assert!(g <= 3, "label {i} is {g} px from its object without a leader line");
            }
        }
        assert!(!placed[0].1, "the first label sits next to its object");
        assert!(placed.iter().any(|(_, moved)| *moved), "six labels cannot all sit next to their objects");
    }

    #[test]
    fn scale_bar_lengths_are_round() {
        assert_eq!(scale_bar_m(100.0, 150.0), 1.0);
        assert_eq!(scale_bar_m(100.0, 250.0), 2.0);
        assert_eq!(scale_bar_m(20.0, 150.0), 5.0);
        assert!((scale_bar_m(1000.0, 150.0) - 0.1).abs() < 1e-12);
    }
}
