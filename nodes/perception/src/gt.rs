//! Ground-truth mode for simulators: detections straight from an instance-id image.

use std::collections::{BTreeMap, HashMap};

use crate::error::{PerceptionError, Result};
use crate::text::TextEncoder;
use crate::types::{Detection, Mask};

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
    // id -> (pixel count, x0, y0, x1, y1)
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
