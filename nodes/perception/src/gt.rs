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
    /// The box's object surface ([`depth_component_mask`]).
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
    let mut out = Vec::new();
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
        let mask = match params.mask {
            BoxMask::Band { band_m } => crate::segmenter::depth_box_mask(b, width, height, Some(depth_m), band_m),
            BoxMask::Component { edge_abs_m, edge_rel } => {
                depth_component_mask(b, width, height, depth_m, edge_abs_m, edge_rel)
            }
        };
        out.push(Detection {
            label: label.trim().to_lowercase(),
            score,
            bbox_px: b,
            mask,
            clip: None,
            dino: None,
            text: None,
            gt_instance_id: None,
        });
    }
    Ok(out)
}

/// The object's surface inside a detector box, from depth alone: the box's pixels are split
/// into depth-connected components (4-neighbours join when their depths differ by at most
/// `edge_abs_m + edge_rel * depth`), and the mask is the component that touches the most box
/// sides (a tight box touches its object on all four; what lies behind or in front of it rarely
/// does), the nearest among those, ignoring components under 5 % of the box's valid pixels.
/// Unlike one depth band around the median, it follows an object over its whole depth range
/// and stops at the depth edge to the table or the chair behind it. Falls back to the box when
/// it holds no valid depth.
pub fn depth_component_mask(
    bbox_px: [f32; 4],
    width: u32,
    height: u32,
    depth_m: &[f32],
    edge_abs_m: f32,
    edge_rel: f32,
) -> Mask {
    let (w, h) = (width as usize, height as usize);
    let x0 = (bbox_px[0].floor().max(0.0) as usize).min(w.saturating_sub(1));
    let y0 = (bbox_px[1].floor().max(0.0) as usize).min(h.saturating_sub(1));
    let x1 = (bbox_px[2].ceil().max(0.0) as usize).clamp(x0 + 1, w);
    let y1 = (bbox_px[3].ceil().max(0.0) as usize).clamp(y0 + 1, h);
    let (bw, bh) = (x1 - x0, y1 - y0);
    let mut bits = vec![false; w * h];
    let valid = |d: f32| d.is_finite() && d > 0.0;
    if depth_m.len() != w * h {
        for y in y0..y1 {
            bits[y * w + x0..y * w + x1].iter_mut().for_each(|b| *b = true);
        }
        return Mask { width, height, bits };
    }
    // Component label per box pixel (u32::MAX = invalid depth / unvisited).
    let mut comp = vec![u32::MAX; bw * bh];
    struct Comp {
        count: usize,
        depth_sum: f64,
        sides: [bool; 4],
    }
    let mut comps: Vec<Comp> = Vec::new();
    let tol_x = (0.03 * bw as f32).ceil() as usize + 1;
    let tol_y = (0.03 * bh as f32).ceil() as usize + 1;
    let mut stack: Vec<(usize, usize)> = Vec::new();
    let mut valid_total = 0usize;
    for sy in 0..bh {
        for sx in 0..bw {
            let d0 = depth_m[(y0 + sy) * w + x0 + sx];
            if comp[sy * bw + sx] != u32::MAX || !valid(d0) {
                continue;
            }
            let k = comps.len() as u32;
            let mut c = Comp { count: 0, depth_sum: 0.0, sides: [false; 4] };
            comp[sy * bw + sx] = k;
            stack.push((sx, sy));
            while let Some((x, y)) = stack.pop() {
                let d = depth_m[(y0 + y) * w + x0 + x];
                c.count += 1;
                c.depth_sum += d as f64;
                c.sides[0] |= x < tol_x;
                c.sides[1] |= y < tol_y;
                c.sides[2] |= x + tol_x >= bw;
                c.sides[3] |= y + tol_y >= bh;
                let tol = edge_abs_m + edge_rel * d;
                let mut visit = |nx: usize, ny: usize| {
                    let i = ny * bw + nx;
                    if comp[i] == u32::MAX {
                        let dn = depth_m[(y0 + ny) * w + x0 + nx];
                        if valid(dn) && (dn - d).abs() <= tol {
                            comp[i] = k;
                            stack.push((nx, ny));
                        }
                    }
                };
                if x > 0 {
                    visit(x - 1, y);
                }
                if x + 1 < bw {
                    visit(x + 1, y);
                }
                if y > 0 {
                    visit(x, y - 1);
                }
                if y + 1 < bh {
                    visit(x, y + 1);
                }
            }
            valid_total += c.count;
            comps.push(c);
        }
    }
    if comps.is_empty() {
        for y in y0..y1 {
            bits[y * w + x0..y * w + x1].iter_mut().for_each(|b| *b = true);
        }
        return Mask { width, height, bits };
    }
    let min_count = (valid_total / 20).max(1);
    let best = comps
        .iter()
        .enumerate()
        .filter(|(_, c)| c.count >= min_count)
        .map(|(k, c)| (k, c.sides.iter().filter(|s| **s).count(), c.depth_sum / c.count as f64))
        .max_by(|a, b| a.1.cmp(&b.1).then(b.2.total_cmp(&a.2)))
        .map(|(k, _, _)| k as u32);
    if let Some(k) = best {
        for y in 0..bh {
            for x in 0..bw {
                if comp[y * bw + x] == k {
                    bits[(y0 + y) * w + x0 + x] = true;
                }
            }
        }
    }
    Mask { width, height, bits }
}
