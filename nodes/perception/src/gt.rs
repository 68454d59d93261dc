//! Ground-truth mode for simulators: detections straight from an instance-id image.

use std::collections::{BTreeMap, HashMap};

use crate::error::{PerceptionError, Result};
use crate::text::TextEncoder;
use crate::types::{Detection, Mask};

/// Per instance id of a `w`-wide id image (0 = none): pixel count and bounding box
/// `(count, x0, y0, x1, y1)`, inclusive.
fn id_boxes(instance_ids: &[u32], w: usize) -> BTreeMap<u32, (usize, usize, usize, usize, usize)> {
    let mut stats: BTreeMap<u32, (usize, usize, usize, usize, usize)> = BTreeMap::new();
    for (i, &id) in instance_ids.iter().enumerate() {
        if id == 0 {
            continue;
        }
        let (x, y) = (i % w, i / w);
        let e = stats.entry(id).or_insert((0, x, y, x, y));
        e.0 += 1;
        e.1 = e.1.min(x);
        e.2 = e.2.min(y);
        e.3 = e.3.max(x);
        e.4 = e.4.max(y);
    }
    stats
}

/// Turns an instance-id image (`u32` per pixel, row-major, 0 = no object) and a label table
/// (id → label) into detections: mask = the id's pixels, box = the mask's extent, score 1,
/// `gt_instance_id` set, and the label's text embedding when `text` is given. Ids with
/// fewer than `min_mask_px` pixels, and ids absent from the table, are skipped.
pub fn detections_from_instance_ids(
    instance_ids: &[u32],
    width: u32,
    height: u32,
    labels: &HashMap<u32, String>,
    min_mask_px: usize,
    text: Option<&dyn TextEncoder>,
) -> Result<Vec<Detection>> {
    let (w, h) = (width as usize, height as usize);
    if instance_ids.len() != w * h {
        return Err(PerceptionError::BadInput(format!(
            "instance image of {} pixels for {width}x{height}",
            instance_ids.len()
        )));
    }
    let stats = id_boxes(instance_ids, w);
    let mut out = Vec::new();
    for (id, (count, x0, y0, x1, y1)) in stats {
        if count < min_mask_px.max(1) {
            continue;
        }
        let Some(label) = labels.get(&id) else {
            tracing::debug!(id, "instance id without a label; skipped");
            continue;
        };
        let bits = instance_ids.iter().map(|&v| v == id).collect();
        out.push(Detection {
            label: label.trim().to_lowercase(),
            score: 1.0,
            bbox_px: [x0 as f32, y0 as f32, (x1 + 1) as f32, (y1 + 1) as f32],
            mask: Mask { width, height, bits },
            clip: None,
            dino: None,
            text: None,
            gt_instance_id: Some(id),
        });
    }
    if let Some(enc) = text {
        let mut unique: Vec<&str> = out.iter().map(|d| d.label.as_str()).collect();
        unique.sort_unstable();
        unique.dedup();
        let vecs = enc.embed(&unique)?;
        let table: HashMap<String, Vec<f32>> = unique.iter().map(|s| s.to_string()).zip(vecs).collect();
        for d in &mut out {
            d.text = table.get(&d.label).cloned();
        }
    }
    Ok(out)
}

/// How box-mode perception turns the true boxes into a closed-set detector's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxModeParams {
    /// Smallest visible object (instance-id pixels) that gets a box, pixels.
    pub min_visible_px: usize,
    /// Probability that a visible object is not detected in a frame (0 = never missed).
    pub miss_rate: f32,
    /// Standard deviation of each box edge's shift, as a share of the box's width (x edges) or
    /// height (y edges).
    pub jitter_frac: f32,
    /// Scores are `1 - score_noise * u`, u uniform in 0..1.
    pub score_noise: f32,
    /// How masks are made from depth inside the box.
    pub mask: BoxMask,
    /// Seed of the miss / jitter / score draws (combined with the frame stamp and the id).
    pub seed: u64,
}

impl Default for BoxModeParams {
    fn default() -> Self {
        Self {
            min_visible_px: 50,
            miss_rate: 0.0,
            jitter_frac: 0.0,
            score_noise: 0.0,
            mask: BoxMask::Component { edge_abs_m: 0.03, edge_rel: 0.03 },
            seed: 0,
        }
    }
}

/// The mask step of box mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BoxMask {
    /// The CenterNet path's step: pixels within `band_m` of the box's median depth
    /// ([`crate::segmenter::depth_box_mask`]).
    Band {
        /// Depth band around the median, m.
        band_m: f32,
    },
    /// The box's object surface, the frame's boxes together ([`depth_component_masks`]).
    Component {
        /// Depth step between 4-neighbours that still joins them, m, at zero range.
        edge_abs_m: f32,
        /// Added per metre of range, m/m (noise and grazing surfaces grow with range).
        edge_rel: f32,
    },
}

/// A small deterministic generator (SplitMix64), so box mode needs no RNG crate.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    /// Standard normal (Box-Muller).
    fn normal(&mut self) -> f32 {
        let u1 = self.unit().max(1e-7);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
    }
}

/// Box-mode perception for simulators: the true boxes and labels of the visible objects (from
/// the instance-id image and the label table), each missed with `miss_rate`, its edges jittered
/// and its score noised (all seeded by `params.seed`, `frame_key` and the id, so a run is
/// repeatable), and masks made from `depth_m` inside the box as a detector without SAM makes
/// them. `gt_instance_id` is left unset: fusion treats these like detector output.
pub fn detections_from_instance_boxes(
    instance_ids: &[u32],
    width: u32,
    height: u32,
    labels: &HashMap<u32, String>,
    depth_m: &[f32],
    frame_key: u64,
    params: &BoxModeParams,
) -> Result<Vec<Detection>> {
    let (w, h) = (width as usize, height as usize);
    if instance_ids.len() != w * h || depth_m.len() != w * h {
        return Err(PerceptionError::BadInput(format!(
            "instance image of {} and depth of {} pixels for {width}x{height}",
            instance_ids.len(),
            depth_m.len()
        )));
    }
    let stats = id_boxes(instance_ids, w);
    let mut boxes: Vec<(String, f32, [f32; 4])> = Vec::new();
    for (id, (count, x0, y0, x1, y1)) in stats {
        if count < params.min_visible_px.max(1) {
            continue;
        }
        let Some(label) = labels.get(&id) else { continue };
        let mut rng = SplitMix(params.seed ^ frame_key.rotate_left(17) ^ (u64::from(id) << 40));
        if rng.unit() < params.miss_rate {
            continue;
        }
        let (bw, bh) = ((x1 + 1 - x0) as f32, (y1 + 1 - y0) as f32);
        let j = params.jitter_frac;
        let mut b = [
            x0 as f32 + j * bw * rng.normal(),
            y0 as f32 + j * bh * rng.normal(),
            (x1 + 1) as f32 + j * bw * rng.normal(),
            (y1 + 1) as f32 + j * bh * rng.normal(),
        ];
        b[0] = b[0].clamp(0.0, width as f32 - 1.0);
        b[1] = b[1].clamp(0.0, height as f32 - 1.0);
        b[2] = b[2].clamp(b[0] + 1.0, width as f32);
        b[3] = b[3].clamp(b[1] + 1.0, height as f32);
        let score = (1.0 - params.score_noise * rng.unit()).clamp(0.0, 1.0);
        boxes.push((label.trim().to_lowercase(), score, b));
    }
    let masks = match params.mask {
        BoxMask::Band { band_m } => boxes
            .iter()
            .map(|(_, _, b)| crate::segmenter::depth_box_mask(*b, width, height, Some(depth_m), band_m))
            .collect(),
        BoxMask::Component { edge_abs_m, edge_rel } => {
            let rects: Vec<[f32; 4]> = boxes.iter().map(|(_, _, b)| *b).collect();
            depth_component_masks(&rects, width, height, depth_m, edge_abs_m, edge_rel, frame_key)
        }
    };
    Ok(boxes
        .into_iter()
        .zip(masks)
        .map(|((label, score, bbox_px), mask)| Detection {
            label,
            score,
            bbox_px,
            mask,
            clip: None,
            dino: None,
            text: None,
            gt_instance_id: None,
        })
        .collect())
}

/// Depth step between 4-neighbours that still joins them at depth `d_m`, m (also the floor
/// test's tolerance): `edge_abs_m + edge_rel * d_m`.
fn edge_tol_m(edge_abs_m: f32, edge_rel: f32, d_m: f32) -> f32 {
    edge_abs_m + edge_rel * d_m
}

fn depth_ok(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

/// The floor of a depth image as the plane `1 / z = a u + b v + c` (any plane is affine in
/// inverse depth, so no intrinsics are needed): RANSAC over a grid of the image's lower half,
/// hypotheses kept when nearer at the bottom (`b > 0`, as a horizontal plane below an upright
/// camera is), rolled less than 45° (`|a| <= b`) and with the horizon `v = -c / b` within one
/// image height of the image's top; the one with the most samples within half
/// the edge tolerance, refitted by least squares on them. `None` when no plane holds a tenth of
/// the samples.
fn fit_floor(depth_m: &[f32], w: usize, h: usize, edge_abs_m: f32, edge_rel: f32, seed: u64) -> Option<[f64; 3]> {
    const STRIDE: usize = 4;
    const HYPOTHESES: usize = 128;
    let samples: Vec<[f64; 3]> = (h / 2..h)
        .step_by(STRIDE)
        .flat_map(|v| (0..w).step_by(STRIDE).map(move |u| (u, v)))
        .filter_map(|(u, v)| {
            let d = *depth_m.get(v * w + u)?;
            depth_ok(d).then_some([u as f64, v as f64, d as f64])
        })
        .collect();
    if samples.len() < 30 {
        return None;
    }
    let inliers = |pl: &[f64; 3]| -> Vec<usize> {
        (0..samples.len())
            .filter(|&i| {
                let [u, v, d] = samples[i];
                let q = pl[0] * u + pl[1] * v + pl[2];
                q > 0.0 && (d - 1.0 / q).abs() <= 0.5 * edge_tol_m(edge_abs_m, edge_rel, d as f32) as f64
            })
            .collect()
    };
    // Nearer at the bottom, rolled less than 45°, and its horizon (where the inverse depth
    // reaches 0) at most one image height above the image (the camera looks less than about
    // 60° down): a surface facing the camera has an inverse depth nearly constant down the
    // image, i.e. a horizon far away.
    let floor_like = |pl: &[f64; 3]| pl[1] > 0.0 && pl[0].abs() <= pl[1] && (-pl[2] / pl[1]).abs() <= h as f64;
    let mut rng = SplitMix(seed ^ 0xF100_4F17);
    let mut hyps: Vec<(usize, [f64; 3])> = Vec::new();
    for _ in 0..HYPOTHESES {
        let pick = |rng: &mut SplitMix| samples[(rng.next_u64() % samples.len() as u64) as usize];
        let (p, q, r) = (pick(&mut rng), pick(&mut rng), pick(&mut rng));
        let Some(pl) =
            solve3([[p[0], p[1], 1.0], [q[0], q[1], 1.0], [r[0], r[1], 1.0]], [1.0 / p[2], 1.0 / q[2], 1.0 / r[2]])
        else {
            continue;
        };
        if !floor_like(&pl) {
            continue;
        }
        hyps.push((inliers(&pl).len(), pl));
    }
    let best = hyps.iter().map(|h| h.0).max()?;
    if best * 10 < samples.len() {
        return None;
    }
    let (_, pl) = hyps.iter().find(|h| h.0 == best)?;
    // Least squares on the inliers (normal equations in inverse depth).
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for i in inliers(pl) {
        let [u, v, d] = samples[i];
        let row = [u, v, 1.0];
        for r in 0..3 {
            for c in 0..3 {
                ata[r][c] += row[r] * row[c];
            }
            atb[r] += row[r] / d;
        }
    }
    Some(solve3(ata, atb).filter(|f| floor_like(f)).unwrap_or(*pl))
}

/// Solves the 3x3 system `m x = y` (Cramer's rule); `None` when (nearly) singular.
fn solve3(m: [[f64; 3]; 3], y: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    let scale: f64 = m.iter().flatten().map(|x| x.abs()).fold(0.0, f64::max).powi(3);
    if !d.is_finite() || d.abs() <= 1e-12 * scale.max(1e-300) {
        return None;
    }
    let mut x = [0.0; 3];
    for (k, xk) in x.iter_mut().enumerate() {
        let mut mk = m;
        for r in 0..3 {
            mk[r][k] = y[r];
        }
        *xk = det(&mk) / d;
    }
    Some(x)
}

/// A detector box clamped to the image, as pixel ranges `x0..x1`, `y0..y1`.
#[derive(Debug, Clone, Copy)]
struct PxRect {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl PxRect {
    fn of(b: [f32; 4], w: usize, h: usize) -> Self {
        let x0 = (b[0].floor().max(0.0) as usize).min(w.saturating_sub(1));
        let y0 = (b[1].floor().max(0.0) as usize).min(h.saturating_sub(1));
        let x1 = (b[2].ceil().max(0.0) as usize).clamp(x0 + 1, w.max(x0 + 1));
        let y1 = (b[3].ceil().max(0.0) as usize).clamp(y0 + 1, h.max(y0 + 1));
        Self { x0, y0, x1, y1 }
    }
    fn area(&self) -> usize {
        (self.x1 - self.x0) * (self.y1 - self.y0)
    }
    fn contains(&self, x: usize, y: usize) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }
    fn intersection(&self, o: &Self) -> usize {
        let (x0, y0, x1, y1) = (self.x0.max(o.x0), self.y0.max(o.y0), self.x1.min(o.x1), self.y1.min(o.y1));
        x1.saturating_sub(x0) * y1.saturating_sub(y0)
    }
}

/// The object's component inside one box (see [`depth_component_masks`]): a flag per box pixel.
fn box_object_component(
    r: &PxRect,
    w: usize,
    h: usize,
    depth_m: &[f32],
    usable: &[bool],
    tol: impl Fn(f32) -> f32,
) -> Vec<bool> {
    let (bw, bh) = (r.x1 - r.x0, r.y1 - r.y0);
    let mut comp = vec![u32::MAX; bw * bh];
    struct Comp {
        count: usize,
        touch: [bool; 4],
        on: [u32; 4],
        cont: [u32; 4],
    }
    let mut comps: Vec<Comp> = Vec::new();
    let tol_x = (0.03 * bw as f32).ceil() as usize + 1;
    let tol_y = (0.03 * bh as f32).ceil() as usize + 1;
    let mut stack: Vec<(usize, usize)> = Vec::new();
    let mut valid_total = 0usize;
    // Whether the image pixel (gx, gy) outside the box continues the surface of depth d.
    let continues = |gx: Option<usize>, gy: Option<usize>, d: f32| match (gx, gy) {
        (Some(x), Some(y)) if x < w && y < h => usable[y * w + x] && (depth_m[y * w + x] - d).abs() <= tol(d),
        _ => false,
    };
    for sy in 0..bh {
        for sx in 0..bw {
            let g = (r.y0 + sy) * w + r.x0 + sx;
            if comp[sy * bw + sx] != u32::MAX || !usable[g] {
                continue;
            }
            let k = comps.len() as u32;
            let mut c = Comp { count: 0, touch: [false; 4], on: [0; 4], cont: [0; 4] };
            comp[sy * bw + sx] = k;
            stack.push((sx, sy));
            while let Some((x, y)) = stack.pop() {
                let (gx, gy) = (r.x0 + x, r.y0 + y);
                let d = depth_m[gy * w + gx];
                c.count += 1;
                c.touch[0] |= x < tol_x;
                c.touch[1] |= y < tol_y;
                c.touch[2] |= x + tol_x >= bw;
                c.touch[3] |= y + tol_y >= bh;
                // On the box's outermost lines: does the surface go on outside the box?
                let sides = [
                    (x == 0, gx.checked_sub(1), Some(gy)),
                    (y == 0, Some(gx), gy.checked_sub(1)),
                    (x + 1 == bw, Some(gx + 1), Some(gy)),
                    (y + 1 == bh, Some(gx), Some(gy + 1)),
                ];
                for (s, (on, ox, oy)) in sides.into_iter().enumerate() {
                    if on {
                        c.on[s] += 1;
                        c.cont[s] += u32::from(continues(ox, oy, d));
                    }
                }
                let t = tol(d);
                let visit = |nx: usize, ny: usize| {
                    let i = ny * bw + nx;
                    let gi = (r.y0 + ny) * w + r.x0 + nx;
                    if comp[i] == u32::MAX && usable[gi] && (depth_m[gi] - d).abs() <= t {
                        comp[i] = k;
                        stack.push((nx, ny));
                    }
                };
                for_each_neighbour4(x, y, bw, bh, visit);
            }
            valid_total += c.count;
            comps.push(c);
        }
    }
    let min_count = (valid_total / 20).max(1);
    let best = comps
        .iter()
        .enumerate()
        .filter(|(_, c)| c.count >= min_count)
        .map(|(k, c)| {
            let touched = c.touch.iter().filter(|t| **t).count() as i32;
            let crossed = (0..4).filter(|&s| c.on[s] >= 2 && 2 * c.cont[s] > c.on[s]).count() as i32;
            (k, touched - crossed, c.count)
        })
        .max_by(|a, b| a.1.cmp(&b.1).then(a.2.cmp(&b.2)))
        .map(|(k, _, _)| k as u32);
    comp.iter().map(|&c| best.is_some_and(|b| b == c)).collect()
}

/// The objects' surfaces inside the detector boxes of one frame, from depth alone (no SAM):
///
/// 1. the floor ([`fit_floor`]: the lowest large plane, affine in inverse depth) and everything
///    within the edge tolerance of it or beyond it is set aside, so objects standing on it are
///    not joined through it;
/// 2. per box, the remaining pixels are split into depth-connected components (4-neighbours join
///    when their depths differ by at most `edge_abs_m + edge_rel * depth`), and the object is
///    the component that touches the most box sides less the sides it crosses (a tight box
///    touches its object on all four, and the object ends there; what goes on outside the box
///    is background or another object), the larger on ties, ignoring components under 5 % of
///    the box's pixels;
/// 3. a pixel two boxes' components both take (touching objects: two desks, a chair against
///    the sofa) goes to the box whose own, uncontested pixels reach it first through
///    depth-connected pixels (a box inside the other gets the shared pixels), so touching
///    neighbours are split between their boxes instead of joined.
///
/// A box without valid depth keeps its whole rectangle. `seed` makes the floor fit repeatable.
pub fn depth_component_masks(
    boxes_px: &[[f32; 4]],
    width: u32,
    height: u32,
    depth_m: &[f32],
    edge_abs_m: f32,
    edge_rel: f32,
    seed: u64,
) -> Vec<Mask> {
    let (w, h) = (width as usize, height as usize);
    let rects: Vec<PxRect> = boxes_px.iter().map(|b| PxRect::of(*b, w, h)).collect();
    let full = |r: &PxRect| {
        let mut bits = vec![false; w * h];
        for y in r.y0..r.y1 {
            bits[y * w + r.x0..y * w + r.x1].iter_mut().for_each(|b| *b = true);
        }
        Mask { width, height, bits }
    };
    if depth_m.len() != w * h || w == 0 || h == 0 {
        return rects.iter().map(full).collect();
    }
    let tol = |d: f32| edge_tol_m(edge_abs_m, edge_rel, d);
    let floor = fit_floor(depth_m, w, h, edge_abs_m, edge_rel, seed);
    let usable: Vec<bool> = depth_m
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            depth_ok(d)
                && floor.is_none_or(|f| {
                    let q = f[0] * (i % w) as f64 + f[1] * (i / w) as f64 + f[2];
                    q <= 0.0 || {
                        let zf = (1.0 / q) as f32;
                        d < zf - tol(zf)
                    }
                })
        })
        .collect();
    let comps: Vec<Vec<bool>> = rects.iter().map(|r| box_object_component(r, w, h, depth_m, &usable, tol)).collect();
    let claims = |k: usize, x: usize, y: usize| {
        let r = &rects[k];
        r.contains(x, y) && comps[k][(y - r.y0) * (r.x1 - r.x0) + x - r.x0]
    };
    // Claims per pixel; owner of contested pixels by a multi-source search from the boxes'
    // uncontested pixels.
    let mut count = vec![0u16; w * h];
    for (k, r) in rects.iter().enumerate() {
        let bw = r.x1 - r.x0;
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                if comps[k][(y - r.y0) * bw + x - r.x0] {
                    count[y * w + x] = count[y * w + x].saturating_add(1);
                }
            }
        }
    }
    let n = rects.len();
    // inner[k][j]: box k lies (90 %) inside the larger box j.
    let inner: Vec<Vec<bool>> = (0..n)
        .map(|k| {
            (0..n)
                .map(|j| {
                    j != k
                        && rects[k].area() < rects[j].area()
                        && 10 * rects[k].intersection(&rects[j]) >= 9 * rects[k].area()
                })
                .collect()
        })
        .collect();
    let mut owner = vec![u32::MAX; w * h];
    let mut queue: std::collections::VecDeque<usize> = std::collections::VecDeque::new();
    for (k, r) in rects.iter().enumerate() {
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                let i = y * w + x;
                if owner[i] != u32::MAX || !claims(k, x, y) {
                    continue;
                }
                let seed_here = count[i] == 1 || {
                    // Contested: k seeds it when its box lies inside every other claimant's.
                    (0..n).all(|j| j == k || !claims(j, x, y) || inner[k][j])
                };
                if seed_here {
                    owner[i] = k as u32;
                    queue.push_back(i);
                }
            }
        }
    }
    while let Some(i) = queue.pop_front() {
        let k = owner[i] as usize;
        let (x, y) = (i % w, i / w);
        let d = depth_m[i];
        let t = tol(d);
        let visit = |nx: usize, ny: usize| {
            let ni = ny * w + nx;
            if owner[ni] == u32::MAX && count[ni] >= 2 && claims(k, nx, ny) && (depth_m[ni] - d).abs() <= t {
                owner[ni] = k as u32;
                queue.push_back(ni);
            }
        };
        for_each_neighbour4(x, y, w, h, visit);
    }
    rects
        .iter()
        .enumerate()
        .map(|(k, r)| {
            if !(r.y0..r.y1).any(|y| (r.x0..r.x1).any(|x| depth_ok(depth_m[y * w + x]))) {
                return full(r);
            }
            let mut bits = vec![false; w * h];
            for y in r.y0..r.y1 {
                for x in r.x0..r.x1 {
                    let i = y * w + x;
                    // Contested pixels no uncontested pixel reached stay with every claimant.
                    bits[i] = claims(k, x, y) && (owner[i] == k as u32 || owner[i] == u32::MAX);
                }
            }
            Mask { width, height, bits }
        })
        .collect()
}

/// [`depth_component_masks`] for one box alone (no other box to share pixels with).
pub fn depth_component_mask(
    bbox_px: [f32; 4],
    width: u32,
    height: u32,
    depth_m: &[f32],
    edge_abs_m: f32,
    edge_rel: f32,
) -> Mask {
    depth_component_masks(&[bbox_px], width, height, depth_m, edge_abs_m, edge_rel, 0).pop().unwrap_or(Mask {
        width,
        height,
        bits: vec![false; width as usize * height as usize],
    })
}

/// Calls `visit` with each of the four neighbours of pixel `(x, y)` that lie inside a `w` x `h`
/// image: the step of every flood fill here.
fn for_each_neighbour4(x: usize, y: usize, w: usize, h: usize, mut visit: impl FnMut(usize, usize)) {
    if x > 0 {
        visit(x - 1, y);
    }
    if x + 1 < w {
        visit(x + 1, y);
    }
    if y > 0 {
        visit(x, y - 1);
    }
    if y + 1 < h {
        visit(x, y + 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 60x40 depth: a wall at 5 m above row 20, a floor below (inverse depth affine in v, 2 m at
    /// row 35), and two touching objects at 2 m standing on it (x 10..30 and 30..50, rows
    /// 8..35), whose boxes overlap by 3 px each way.
    fn scene() -> (Vec<f32>, [[f32; 4]; 2]) {
        let (w, h) = (60usize, 40usize);
        let mut depth = vec![5.0f32; w * h];
        for v in 20..h {
            for u in 0..w {
                depth[v * w + u] = 1.0 / (0.02 * (v as f32 - 10.0));
            }
        }
        for v in 8..35 {
            for u in 10..50 {
                depth[v * w + u] = 2.0;
            }
        }
        (depth, [[10.0, 8.0, 33.0, 37.0], [27.0, 8.0, 50.0, 37.0]])
    }

    #[test]
    fn touching_objects_are_split_between_their_boxes_and_the_floor_is_left_out() {
        let (depth, boxes) = scene();
        let masks = depth_component_masks(&boxes, 60, 40, &depth, 0.03, 0.03, 7);
        assert_eq!(masks.len(), 2);
        let cols = |m: &Mask| {
            let xs: Vec<usize> = (0..m.bits.len()).filter(|&i| m.bits[i]).map(|i| i % 60).collect();
            (xs.iter().copied().min().unwrap_or(0), xs.iter().copied().max().unwrap_or(0), xs.len())
        };
        let (a, b) = (cols(&masks[0]), cols(&masks[1]));
        // Each keeps its own object and at most the shared pixels up to the middle of the overlap.
        assert!(a.0 == 10 && a.1 <= 31, "left mask spans columns {a:?}");
        assert!(b.0 >= 29 && b.1 == 49, "right mask spans columns {b:?}");
        assert!(a.2 >= 20 * 25 && b.2 >= 19 * 25, "masks too small: {a:?} {b:?}");
        // Nothing of the floor (rows 35..), though it meets the objects' feet at their depth.
        for m in &masks {
            assert!((35 * 60..40 * 60).all(|i| !m.bits[i]), "floor pixels in a mask");
        }
    }

    #[test]
    fn a_box_without_depth_keeps_its_rectangle() {
        let m = depth_component_mask([2.0, 2.0, 6.0, 5.0], 10, 8, &[0.0; 80], 0.03, 0.03);
        assert_eq!(m.count(), 4 * 3);
    }
}
