//! Debug pictures and per-frame summaries for the `o3dsim perceive` CLI.

use image::{Rgb, RgbImage};
use imageproc::drawing::draw_hollow_rect_mut;
use imageproc::rect::Rect;
use serde::{Deserialize, Serialize};

use crate::pipeline::RoleTimings;
use crate::types::Detection;

const PALETTE: [[u8; 3]; 8] = [
    [230, 25, 75],
    [60, 180, 75],
    [255, 225, 25],
    [0, 130, 200],
    [245, 130, 48],
    [145, 30, 180],
    [70, 240, 240],
    [240, 50, 230],
];

/// Colour used for a label (stable per label, so one class keeps one colour across frames).
pub fn label_colour(label: &str) -> [u8; 3] {
    let hash = label.bytes().fold(2166136261u32, |h, b| (h ^ u32::from(b)).wrapping_mul(16777619));
    PALETTE[hash as usize % PALETTE.len()]
}

/// Draws translucent masks and box outlines over the image (a black canvas when the buffer
/// does not match `w x h`).
pub fn draw_overlay(rgb: &[u8], w: u32, h: u32, dets: &[Detection]) -> RgbImage {
    let mut img = RgbImage::from_raw(w, h, rgb.to_vec()).unwrap_or_else(|| RgbImage::new(w, h));
    const ALPHA: f32 = 0.45;
    for d in dets {
        let colour = label_colour(&d.label);
        if d.mask.width == w && d.mask.height == h {
            for (i, on) in d.mask.bits.iter().enumerate() {
                if !*on {
                    continue;
                }
                let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
                let p = img.get_pixel_mut(x, y);
                for (ch, col) in p.0.iter_mut().zip(colour) {
                    *ch = (f32::from(*ch) * (1.0 - ALPHA) + f32::from(col) * ALPHA).round() as u8;
                }
            }
        }
        let (x0, y0) = (d.bbox_px[0].max(0.0) as i32, d.bbox_px[1].max(0.0) as i32);
        let bw = (d.bbox_px[2] - d.bbox_px[0]).max(1.0) as u32;
        let bh = (d.bbox_px[3] - d.bbox_px[1]).max(1.0) as u32;
        for t in 0..2i32 {
            let (rw, rh) = (bw.saturating_sub(2 * t as u32).max(1), bh.saturating_sub(2 * t as u32).max(1));
            draw_hollow_rect_mut(&mut img, Rect::at(x0 + t, y0 + t).of_size(rw, rh), Rgb(colour));
        }
    }
    img
}

/// One detection in a frame summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectionSummary {
    /// Label.
    pub label: String,
    /// Score in 0..1.
    pub score: f32,
    /// Box in pixels `[x_min, y_min, x_max, y_max]`.
    pub bbox_px: [f32; 4],
    /// Number of mask pixels.
    pub mask_px: usize,
    /// Ground-truth instance id, when known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gt_instance_id: Option<u32>,
}

/// What `o3dsim perceive --json` prints per frame.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct FrameSummary {
    /// Frame index in the bag.
    pub frame: usize,
    /// Detections of the frame.
    pub detections: Vec<DetectionSummary>,
    /// Time per role.
    pub timings: RoleTimings,
}

impl FrameSummary {
    /// Summarises a frame's detections.
    pub fn new(frame: usize, dets: &[Detection], timings: RoleTimings) -> Self {
        Self { frame, detections: summarize(dets), timings }
    }
}

/// Label, score, box and mask size of each detection.
pub fn summarize(dets: &[Detection]) -> Vec<DetectionSummary> {
    dets.iter()
        .map(|d| DetectionSummary {
            label: d.label.clone(),
            score: d.score,
            bbox_px: d.bbox_px,
            mask_px: d.mask.count(),
            gt_instance_id: d.gt_instance_id,
        })
        .collect()
}
