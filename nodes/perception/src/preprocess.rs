//! Image preparation shared by the roles: wrapping raw RGB8 buffers, box crops, CLIP/DINOv2
//! style resize + centre crop, and normalised NCHW tensors.

use image::{imageops, imageops::FilterType, RgbImage};
use ndarray::Array4;

use crate::error::{PerceptionError, Result};

/// CLIP's per-channel pixel mean (RGB, on 0..1 values).
pub const CLIP_MEAN: [f32; 3] = [0.481_454_66, 0.457_827_5, 0.408_210_73];
/// CLIP's per-channel pixel standard deviation (RGB, on 0..1 values), as published.
#[allow(clippy::excessive_precision)]
pub const CLIP_STD: [f32; 3] = [0.268_629_54, 0.261_302_58, 0.275_777_11];
/// ImageNet mean used by DINOv2 and RAM (RGB, on 0..1 values).
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet standard deviation used by DINOv2 and RAM (RGB, on 0..1 values).
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// Wraps a row-major RGB8 buffer as an image, checking its length against `width * height * 3`.
pub fn rgb_image(rgb: &[u8], width: u32, height: u32) -> Result<RgbImage> {
    let need = width as usize * height as usize * 3;
    if rgb.len() != need || width == 0 || height == 0 {
        return Err(PerceptionError::BadInput(format!(
            "RGB8 buffer of {} bytes for a {width}x{height} image (need {need})",
            rgb.len()
        )));
    }
    RgbImage::from_raw(width, height, rgb.to_vec())
        .ok_or_else(|| PerceptionError::BadInput("RGB8 buffer does not fit the image size".into()))
}

/// Integer pixel rectangle `(x, y, w, h)` covering a float box, clamped to the image, at
/// least one pixel wide and high.
pub fn box_rect(bbox_px: [f32; 4], width: u32, height: u32) -> (u32, u32, u32, u32) {
    let clamp = |v: f32, hi: u32| -> u32 {
        if v.is_finite() {
            v.max(0.0).min(hi as f32) as u32
        } else {
            0
        }
    };
    let x0 = clamp(bbox_px[0].floor(), width.saturating_sub(1));
    let y0 = clamp(bbox_px[1].floor(), height.saturating_sub(1));
    let x1 = clamp(bbox_px[2].ceil(), width).max(x0 + 1);
    let y1 = clamp(bbox_px[3].ceil(), height).max(y0 + 1);
    (x0, y0, x1 - x0, y1 - y0)
}

/// Crops the box out of the image (the paper embeds box crops, not masked crops).
pub fn crop_box(image: &RgbImage, bbox_px: [f32; 4]) -> RgbImage {
    let (x, y, w, h) = box_rect(bbox_px, image.width(), image.height());
    imageops::crop_imm(image, x, y, w, h).to_image()
}

/// Resizes so the shortest side is `resize_px` (bicubic, like PIL's BICUBIC used by the
/// CLIP and DINOv2 processors), then centre-crops a `crop_px` square.
pub fn resize_shortest_center_crop(image: &RgbImage, resize_px: u32, crop_px: u32) -> RgbImage {
    let (w, h) = (image.width().max(1), image.height().max(1));
    let scale = resize_px as f64 / w.min(h) as f64;
    let (nw, nh) = if w <= h {
        (resize_px, ((h as f64 * scale).round() as u32).max(resize_px))
    } else {
        (((w as f64 * scale).round() as u32).max(resize_px), resize_px)
    };
    let resized = imageops::resize(image, nw, nh, FilterType::CatmullRom);
    let left = (nw.saturating_sub(crop_px)) / 2;
    let top = (nh.saturating_sub(crop_px)) / 2;
    let cropped = imageops::crop_imm(&resized, left, top, crop_px.min(nw), crop_px.min(nh)).to_image();
    if cropped.width() == crop_px && cropped.height() == crop_px {
        cropped
    } else {
        imageops::resize(&cropped, crop_px, crop_px, FilterType::CatmullRom)
    }
}

/// Converts images to a `[N, 3, H, W]` tensor of `(v / 255 - mean) / std` (all images must
/// share one size).
pub fn to_nchw_normalised(images: &[RgbImage], mean: [f32; 3], std: [f32; 3]) -> Array4<f32> {
    let (w, h) = images.first().map(|i| (i.width() as usize, i.height() as usize)).unwrap_or((0, 0));
    let mut out = Array4::<f32>::zeros((images.len(), 3, h, w));
    for (n, img) in images.iter().enumerate() {
        for (x, y, p) in img.enumerate_pixels() {
            let (x, y) = (x as usize, y as usize);
            if x >= w || y >= h {
                continue;
            }
            for c in 0..3 {
                out[[n, c, y, x]] = (p.0[c] as f32 / 255.0 - mean[c]) / std[c];
            }
        }
    }
    out
}

/// Per output index of a 1-D triangle-filter resample of `src` samples to `dst`: the first
/// source index and its normalised weights (`image`'s `FilterType::Triangle`: bilinear when
/// enlarging, a tent widened to the scale when shrinking, so that every source pixel counts).
fn triangle_taps(src: usize, dst: usize) -> Vec<(usize, Vec<f32>)> {
    let ratio = src as f32 / dst as f32;
    let sratio = ratio.max(1.0);
    let support = sratio;
    (0..dst)
        .map(|o| {
            let centre = (o as f32 + 0.5) * ratio;
            let left = ((centre - support).floor() as i64).clamp(0, src as i64 - 1) as usize;
            let right = ((centre + support).ceil() as i64).clamp(left as i64 + 1, src as i64) as usize;
            let centre = centre - 0.5;
            let mut ws: Vec<f32> =
                (left..right).map(|i| (1.0 - ((i as f32 - centre) / sratio).abs()).max(0.0)).collect();
            let sum: f32 = ws.iter().sum();
            if sum > 0.0 {
                ws.iter_mut().for_each(|w| *w /= sum);
            }
            (left, ws)
        })
        .collect()
}

/// Resizes a row-major RGB8 image straight into an `[out_h, out_w, 3]` (NHWC without the
/// batch axis) float slice of 0..255 values, in one separable triangle-filter pass (vertical,
/// then horizontal), the values rounded to whole numbers as an 8-bit resize would give them:
/// the same numbers as `imageops::resize(.., FilterType::Triangle)` followed by a u8 -> f32
/// copy, without the intermediate images.
pub fn resize_rgb8_to_hwc_f32(
    rgb: &[u8],
    width: usize,
    height: usize,
    out_w: usize,
    out_h: usize,
    out: &mut [f32],
) -> Result<()> {
    if width == 0 || height == 0 || rgb.len() != width * height * 3 || out.len() != out_w * out_h * 3 {
        return Err(PerceptionError::BadInput(format!(
            "resize of a {width}x{height} RGB8 buffer of {} bytes into {out_w}x{out_h}x3 floats ({} given)",
            rgb.len(),
            out.len()
        )));
    }
    let vt = triangle_taps(height, out_h);
    let ht = triangle_taps(width, out_w);
    let row_len = width * 3;
    let mut row = vec![0f32; row_len];
    for (oy, (top, ws)) in vt.iter().enumerate() {
        row.iter_mut().for_each(|v| *v = 0.0);
        for (k, w) in ws.iter().enumerate() {
            let src = &rgb[(top + k) * row_len..(top + k + 1) * row_len];
            for (acc, &v) in row.iter_mut().zip(src) {
                *acc += w * f32::from(v);
            }
        }
        let dst = &mut out[oy * out_w * 3..(oy + 1) * out_w * 3];
        for (px, (left, ws)) in dst.chunks_exact_mut(3).zip(&ht) {
            let (mut r, mut g, mut b) = (0f32, 0f32, 0f32);
            for (k, w) in ws.iter().enumerate() {
                let i = (left + k) * 3;
                r += w * row[i];
                g += w * row[i + 1];
                b += w * row[i + 2];
            }
            // Non-negative: adding a half and truncating is `round` (one instruction, no libm call).
            px[0] = (r.clamp(0.0, 255.0) + 0.5) as u32 as f32;
            px[1] = (g.clamp(0.0, 255.0) + 0.5) as u32 as f32;
            px[2] = (b.clamp(0.0, 255.0) + 0.5) as u32 as f32;
        }
    }
    Ok(())
}

/// Scales a vector to unit L2 norm in place (left as is when its norm is zero).
pub fn l2_normalise(v: &mut [f32]) {
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if norm > 0.0 && norm.is_finite() {
        v.iter_mut().for_each(|x| *x /= norm);
    }
}

/// The deterministic test pattern the export script also generates: value of flat index `i`
/// is `((i * 7919) % 1000) / 500 - 1`. Used by the parity tests.
pub fn test_pattern(len: usize) -> Vec<f32> {
    (0..len).map(|i| ((i as u64 * 7919) % 1000) as f32 / 500.0 - 1.0).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direct_resize_matches_the_image_crate_triangle_resize() {
        for &(w, h, ow, oh) in &[(640usize, 480usize, 512usize, 512usize), (37, 23, 16, 40), (5, 5, 5, 5), (1, 1, 3, 2)]
        {
            let rgb: Vec<u8> = (0..w * h * 3).map(|i| ((i * 7919 + i / 5) % 251) as u8).collect();
            let img = rgb_image(&rgb, w as u32, h as u32).expect("image");
            let want = imageops::resize(&img, ow as u32, oh as u32, FilterType::Triangle);
            let mut got = vec![0f32; ow * oh * 3];
            resize_rgb8_to_hwc_f32(&rgb, w, h, ow, oh, &mut got).expect("resize");
            let worst = want.as_raw().iter().zip(&got).map(|(&a, &b)| (f32::from(a) - b).abs()).fold(0f32, f32::max);
            // Same taps and weights; only the summation order of the floats may differ by a rounding step.
            assert!(worst <= 1.0, "{w}x{h} -> {ow}x{oh}: worst difference {worst}");
            let off = want.as_raw().iter().zip(&got).filter(|(&a, &b)| f32::from(a) != b).count();
            assert!(off * 100 <= got.len(), "{w}x{h} -> {ow}x{oh}: {off} of {} values differ", got.len());
        }
    }

    #[test]
    fn direct_resize_refuses_wrong_sizes() {
        let mut out = vec![0f32; 12];
        assert!(resize_rgb8_to_hwc_f32(&[0; 11], 2, 2, 2, 2, &mut out).is_err());
        assert!(resize_rgb8_to_hwc_f32(&[0; 12], 2, 2, 2, 3, &mut out).is_err());
        assert!(resize_rgb8_to_hwc_f32(&[], 0, 0, 2, 2, &mut out).is_err());
    }
}
