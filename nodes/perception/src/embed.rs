//! Image-embedding roles: CLIP image tower and DINOv2 (CLS), on box crops, L2-normalised.

use std::path::Path;

use image::RgbImage;
use ndarray::{Array4, Axis, Ix2, Ix3};

use crate::error::Result;
use crate::preprocess::{
    l2_normalise, resize_shortest_center_crop, to_nchw_normalised, CLIP_MEAN, CLIP_STD, IMAGENET_MEAN, IMAGENET_STD,
};
use crate::runtime::{take, InputArray, OrtModel, PortSpec, SessionOptions};

/// Embeds image crops into one embedding space.
pub trait ImageEmbedder: Send + Sync {
    /// One unit-norm vector per crop.
    fn embed_crops(&self, crops: &[RgbImage]) -> Result<Vec<Vec<f32>>>;
    /// Embedding space name ("clip", "dinov2").
    fn space(&self) -> &str;
}

/// Crop geometry of an image tower: shortest side resized to `resize_px`, then a centre
/// crop of `crop_px`; a static input size in the graph overrides the configured crop.
fn crop_geometry(model: &OrtModel, resize_px: u32, crop_px: u32) -> (u32, u32) {
    let side = model.input_shape("pixel_values").and_then(|s| s.get(3).copied()).unwrap_or(-1);
    if side > 0 && side as u32 != crop_px && crop_px > 0 {
        let s = side as u32;
        let r = ((resize_px as f64 * s as f64 / crop_px as f64).round() as u32).max(s);
        (r, s)
    } else if side > 0 {
        (resize_px.max(side as u32), side as u32)
    } else {
        (resize_px.max(crop_px).max(1), crop_px.max(1))
    }
}

fn batch_dynamic(model: &OrtModel) -> bool {
    model.input_shape("pixel_values").and_then(|s| s.first().copied()).unwrap_or(-1) <= 0
}

fn rows(a: ndarray::ArrayView2<'_, f32>) -> Vec<Vec<f32>> {
    a.outer_iter()
        .map(|r| {
            let mut v = r.to_vec();
            l2_normalise(&mut v);
            v
        })
        .collect()
}

/// CLIP image tower as exported by transformers: `pixel_values` `[N,3,S,S]` → `image_embeds`
/// `[N,D]`. Crops: bicubic resize of the shortest side + centre crop, CLIP mean/std.
#[derive(Debug)]
pub struct ClipImageEmbedder {
    model: OrtModel,
    resize_px: u32,
    crop_px: u32,
}

impl ClipImageEmbedder {
    /// Opens the tower.
    pub fn open(path: &Path, resize_px: u32, crop_px: u32, session: impl Into<SessionOptions> + Copy) -> Result<Self> {
        let model = OrtModel::open(
            "clip_image",
            path,
            &[PortSpec::new("pixel_values", 4)],
            &[PortSpec::new("image_embeds", 2)],
            session,
        )?;
        let (resize_px, crop_px) = crop_geometry(&model, resize_px, crop_px);
        Ok(Self { model, resize_px, crop_px })
    }

    /// The preprocessed tensor for crops.
    pub fn prepare(&self, crops: &[RgbImage]) -> Array4<f32> {
        let prepared: Vec<RgbImage> =
            crops.iter().map(|c| resize_shortest_center_crop(c, self.resize_px, self.crop_px)).collect();
        to_nchw_normalised(&prepared, CLIP_MEAN, CLIP_STD)
    }

    /// Embeds a prepared `[N,3,S,S]` tensor (unit-norm rows).
    pub fn embed_tensor(&self, pixels: Array4<f32>) -> Result<Vec<Vec<f32>>> {
        let mut out = self.model.run(vec![("pixel_values", InputArray::F32(pixels.into_dyn()))], &["image_embeds"])?;
        let e = take(&mut out, &self.model, "image_embeds")?;
        let e = e.into_dimensionality::<Ix2>().map_err(|err| self.model.mismatch(format!("image_embeds: {err}")))?;
        Ok(rows(e.view()))
    }
}

impl ImageEmbedder for ClipImageEmbedder {
    fn embed_crops(&self, crops: &[RgbImage]) -> Result<Vec<Vec<f32>>> {
        if crops.is_empty() {
            return Ok(Vec::new());
        }
        if batch_dynamic(&self.model) {
            return self.embed_tensor(self.prepare(crops));
        }
        let mut all = Vec::with_capacity(crops.len());
        for c in crops {
            all.extend(self.embed_tensor(self.prepare(std::slice::from_ref(c)))?);
        }
        Ok(all)
    }

    fn space(&self) -> &str {
        "clip"
    }
}

/// DINOv2 as exported by transformers: `pixel_values` → `last_hidden_state` `[N,1+P,D]`
/// (and `pooler_output` `[N,D]`, the layer-normed CLS token, used when present).
/// Crops: bicubic resize of the shortest side to 256 + centre crop 224, ImageNet mean/std.
#[derive(Debug)]
pub struct Dinov2Embedder {
    model: OrtModel,
    resize_px: u32,
    crop_px: u32,
    use_pooler: bool,
}

impl Dinov2Embedder {
    /// Opens the model.
    pub fn open(path: &Path, resize_px: u32, crop_px: u32, session: impl Into<SessionOptions> + Copy) -> Result<Self> {
        let model = OrtModel::open(
            "dinov2",
            path,
            &[PortSpec::new("pixel_values", 4)],
            &[PortSpec::new("last_hidden_state", 3)],
            session,
        )?;
        let (resize_px, crop_px) = crop_geometry(&model, resize_px, crop_px);
        let use_pooler = model.has_output("pooler_output");
        Ok(Self { model, resize_px, crop_px, use_pooler })
    }

    /// The preprocessed tensor for crops.
    pub fn prepare(&self, crops: &[RgbImage]) -> Array4<f32> {
        let prepared: Vec<RgbImage> =
            crops.iter().map(|c| resize_shortest_center_crop(c, self.resize_px, self.crop_px)).collect();
        to_nchw_normalised(&prepared, IMAGENET_MEAN, IMAGENET_STD)
    }

    /// CLS embeddings (unit-norm rows) of a prepared tensor.
    pub fn embed_tensor(&self, pixels: Array4<f32>) -> Result<Vec<Vec<f32>>> {
        if self.use_pooler {
            let mut out =
                self.model.run(vec![("pixel_values", InputArray::F32(pixels.into_dyn()))], &["pooler_output"])?;
            let e = take(&mut out, &self.model, "pooler_output")?;
            let e =
                e.into_dimensionality::<Ix2>().map_err(|err| self.model.mismatch(format!("pooler_output: {err}")))?;
            return Ok(rows(e.view()));
        }
        let mut out =
            self.model.run(vec![("pixel_values", InputArray::F32(pixels.into_dyn()))], &["last_hidden_state"])?;
        let h = take(&mut out, &self.model, "last_hidden_state")?;
        let h =
            h.into_dimensionality::<Ix3>().map_err(|err| self.model.mismatch(format!("last_hidden_state: {err}")))?;
        Ok(rows(h.index_axis(Axis(1), 0)))
    }
}

impl ImageEmbedder for Dinov2Embedder {
    fn embed_crops(&self, crops: &[RgbImage]) -> Result<Vec<Vec<f32>>> {
        if crops.is_empty() {
            return Ok(Vec::new());
        }
        if batch_dynamic(&self.model) {
            return self.embed_tensor(self.prepare(crops));
        }
        let mut all = Vec::with_capacity(crops.len());
        for c in crops {
            all.extend(self.embed_tensor(self.prepare(std::slice::from_ref(c)))?);
        }
        Ok(all)
    }

    fn space(&self) -> &str {
        "dinov2"
    }
}
