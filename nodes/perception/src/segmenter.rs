//! Segmenter role: a mask per box. SAM split as its official ONNX export (image encoder
//! once per frame, prompt decoder per box), or, without SAM, the box mask refined by depth.

use std::path::Path;

use image::{imageops, imageops::FilterType, RgbImage};
use ndarray::{Array1, Array2, Array3, Array4, ArrayD};

use crate::error::Result;
use crate::preprocess::box_rect;
use crate::runtime::{take, InputArray, OrtModel, PortSpec, SessionOptions};
use crate::types::Mask;

/// Produces one full-image mask per box.
pub trait Segmenter: Send + Sync {
    /// Masks at the image's size, one per box, in order.
    fn segment(&self, image: &RgbImage, boxes_px: &[[f32; 4]]) -> Result<Vec<Mask>>;
}

/// SAM's pixel mean (RGB, 0..255).
pub const SAM_PIXEL_MEAN: [f32; 3] = [123.675, 116.28, 103.53];
/// SAM's pixel standard deviation (RGB, 0..255).
pub const SAM_PIXEL_STD: [f32; 3] = [58.395, 57.12, 57.375];

/// SAM as two ONNX graphs: encoder `image` `[1,3,S,S]` → `image_embeddings` `[1,C,E,E]`;
/// decoder (segment-anything's `export_onnx_model.py`): `image_embeddings`, `point_coords`
/// `[1,N,2]`, `point_labels` `[1,N]`, `mask_input` `[1,1,4E,4E]`, `has_mask_input` `[1]`,
/// `orig_im_size` `[2]` → `masks` `[1,1,H,W]` (logits), `iou_predictions`, `low_res_masks`.
#[derive(Debug)]
pub struct SamSegmenter {
    encoder: OrtModel,
    decoder: OrtModel,
    input_size_px: u32,
    mask_input_px: usize,
}

impl SamSegmenter {
    /// Opens both graphs; the encoder's input side (1024 for the real SAM) comes from the
    /// graph when static, else from `input_size_px`.
    pub fn open(
        encoder_path: &Path,
        decoder_path: &Path,
        input_size_px: u32,
        session: impl Into<SessionOptions> + Copy,
    ) -> Result<Self> {
        let encoder = OrtModel::open(
            "segmenter",
            encoder_path,
            &[PortSpec::new("image", 4)],
            &[PortSpec::new("image_embeddings", 4)],
            session,
        )?;
        let decoder = OrtModel::open(
            "segmenter",
            decoder_path,
            &[
                PortSpec::new("image_embeddings", 4),
                PortSpec::new("point_coords", 3),
                PortSpec::new("point_labels", 2),
                PortSpec::new("mask_input", 4),
                PortSpec::new("has_mask_input", 1),
                PortSpec::new("orig_im_size", 1),
            ],
            &[PortSpec::new("masks", 4)],
            session,
        )?;
        let side = encoder.input_shape("image").and_then(|s| s.get(3).copied()).unwrap_or(-1);
        let input_size_px = if side > 0 { side as u32 } else { input_size_px.max(16) };
        let mi = decoder.input_shape("mask_input").and_then(|s| s.get(3).copied()).unwrap_or(-1);
        let mask_input_px = if mi > 0 { mi as usize } else { (input_size_px / 4) as usize };
        Ok(Self { encoder, decoder, input_size_px, mask_input_px })
    }

    /// Long side of the encoder frame in pixels.
    pub fn input_size_px(&self) -> u32 {
        self.input_size_px
    }

    /// SAM preprocessing: resize the long side to S (bilinear), normalise with SAM's
    /// mean/std, pad bottom/right with zeros to `S x S`.
    pub fn prepare(&self, image: &RgbImage) -> Array4<f32> {
        let s = self.input_size_px;
        let scale = s as f32 / image.width().max(image.height()).max(1) as f32;
        let nw = ((image.width() as f32 * scale).round() as u32).clamp(1, s);
        let nh = ((image.height() as f32 * scale).round() as u32).clamp(1, s);
        let resized = imageops::resize(image, nw, nh, FilterType::Triangle);
        let mut t = Array4::<f32>::zeros((1, 3, s as usize, s as usize));
        for (x, y, p) in resized.enumerate_pixels() {
            for c in 0..3 {
                t[[0, c, y as usize, x as usize]] = (f32::from(p.0[c]) - SAM_PIXEL_MEAN[c]) / SAM_PIXEL_STD[c];
            }
        }
        t
    }

    /// Runs the image encoder on a prepared tensor.
    pub fn encode_tensor(&self, image: Array4<f32>) -> Result<ArrayD<f32>> {
        let mut out = self.encoder.run(vec![("image", InputArray::F32(image.into_dyn()))], &["image_embeddings"])?;
        take(&mut out, &self.encoder, "image_embeddings")
    }

    /// Runs the prompt decoder for one box given in image pixels; returns the mask logits
    /// `[H, W]` at the original image size.
    pub fn decode_box(
        &self,
        embeddings: &ArrayD<f32>,
        bbox_px: [f32; 4],
        width: u32,
        height: u32,
    ) -> Result<Array2<f32>> {
        let scale = self.input_size_px as f32 / width.max(height).max(1) as f32;
        let coords = Array3::from_shape_vec(
            (1, 2, 2),
            vec![bbox_px[0] * scale, bbox_px[1] * scale, bbox_px[2] * scale, bbox_px[3] * scale],
        )
        .map_err(|e| self.decoder.mismatch(e.to_string()))?;
        let labels =
            Array2::from_shape_vec((1, 2), vec![2.0f32, 3.0]).map_err(|e| self.decoder.mismatch(e.to_string()))?;
        let m = self.mask_input_px;
        let mut out = self.decoder.run(
            vec![
                ("image_embeddings", InputArray::F32(embeddings.clone())),
                ("point_coords", InputArray::F32(coords.into_dyn())),
                ("point_labels", InputArray::F32(labels.into_dyn())),
                ("mask_input", InputArray::F32(Array4::<f32>::zeros((1, 1, m, m)).into_dyn())),
                ("has_mask_input", InputArray::F32(Array1::from_vec(vec![0.0f32]).into_dyn())),
                ("orig_im_size", InputArray::F32(Array1::from_vec(vec![height as f32, width as f32]).into_dyn())),
            ],
            &["masks"],
        )?;
        let masks = take(&mut out, &self.decoder, "masks")?;
        let shape = masks.shape().to_vec();
        if shape.len() != 4 || shape[2] != height as usize || shape[3] != width as usize {
            return Err(self.decoder.mismatch(format!("masks shape {shape:?}, expected [1, 1, {height}, {width}]")));
        }
        Ok(Array2::from_shape_fn((shape[2], shape[3]), |(y, x)| masks[[0, 0, y, x]]))
    }
}

impl Segmenter for SamSegmenter {
    fn segment(&self, image: &RgbImage, boxes_px: &[[f32; 4]]) -> Result<Vec<Mask>> {
        if boxes_px.is_empty() {
            return Ok(Vec::new());
        }
        let emb = self.encode_tensor(self.prepare(image))?;
        let (w, h) = (image.width(), image.height());
        boxes_px
            .iter()
            .map(|b| {
                let logits = self.decode_box(&emb, *b, w, h)?;
                Ok(Mask { width: w, height: h, bits: logits.iter().map(|v| *v > 0.0).collect() })
            })
            .collect()
    }
}

/// The box as a mask; with depth (metres, row-major, same size; 0 or non-finite = none),
/// only pixels whose depth lies within `band_m` of the box's median valid depth. Falls back
/// to the plain box when the box has no valid depth.
pub fn depth_box_mask(bbox_px: [f32; 4], width: u32, height: u32, depth_m: Option<&[f32]>, band_m: f32) -> Mask {
    let (x0, y0, bw, bh) = box_rect(bbox_px, width, height);
    let (w, h) = (width as usize, height as usize);
    let mut bits = vec![false; w * h];
    let valid = |d: f32| d.is_finite() && d > 0.0;
    let depth = depth_m.filter(|d| d.len() == w * h);
    let median = depth.and_then(|d| {
        let mut vals: Vec<f32> = Vec::new();
        for y in y0..y0 + bh {
            for x in x0..x0 + bw {
                let v = d[y as usize * w + x as usize];
                if valid(v) {
                    vals.push(v);
                }
            }
        }
        if vals.is_empty() {
            return None;
        }
        let mid = vals.len() / 2;
        vals.select_nth_unstable_by(mid, f32::total_cmp);
        Some(vals[mid])
    });
    for y in y0..y0 + bh {
        for x in x0..x0 + bw {
            let i = y as usize * w + x as usize;
            bits[i] = match (depth, median) {
                (Some(d), Some(m)) => valid(d[i]) && (d[i] - m).abs() <= band_m,
                _ => true,
            };
        }
    }
    Mask { width, height, bits }
}

/// The box-and-depth fallback as a [`Segmenter`] (depth is passed per call by the pipeline,
/// so this one only knows the band).
#[derive(Debug, Clone, Copy)]
pub struct DepthBoxSegmenter {
    /// Depth band in metres around the median.
    pub band_m: f32,
}

impl DepthBoxSegmenter {
    /// Masks for boxes with optional depth.
    pub fn segment_with_depth(
        &self,
        width: u32,
        height: u32,
        boxes_px: &[[f32; 4]],
        depth_m: Option<&[f32]>,
    ) -> Vec<Mask> {
        boxes_px.iter().map(|b| depth_box_mask(*b, width, height, depth_m, self.band_m)).collect()
    }
}

impl Segmenter for DepthBoxSegmenter {
    fn segment(&self, image: &RgbImage, boxes_px: &[[f32; 4]]) -> Result<Vec<Mask>> {
        Ok(self.segment_with_depth(image.width(), image.height(), boxes_px, None))
    }
}
