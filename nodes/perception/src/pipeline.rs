//! The perception pipeline: RGB (+ depth) frame → tags → boxes → masks → embeddings.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::config::{DetectorKind, PerceptionParams};
use crate::detector::{nms, CenterNet, Detector, GroundingDino, RawBox};
use crate::embed::{ClipImageEmbedder, Dinov2Embedder, ImageEmbedder};
use crate::error::{PerceptionError, Result};
use crate::gt::detections_from_instance_ids;
use crate::preprocess::{box_rect, crop_box, rgb_image};
use crate::segmenter::{DepthBoxSegmenter, SamSegmenter, Segmenter};
use crate::tagger::{filter_tags, RamTagger, Tagger};
use crate::text::{default_minilm_dir, CachedTextEncoder, ClipTextEncoder, MiniLmEncoder, TextEncoder};
use crate::types::{Detection, Mask};

/// Milliseconds spent per role on one frame (0 for roles that are off).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RoleTimings {
    /// Tagger.
    pub tagger_ms: f64,
    /// Detector (including NMS).
    pub detector_ms: f64,
    /// Segmenter (SAM encoder + decoder, or depth-box masks).
    pub segmenter_ms: f64,
    /// CLIP image tower on the crops.
    pub clip_image_ms: f64,
    /// DINOv2 on the crops.
    pub dinov2_ms: f64,
    /// Label text embeddings (cached per label).
    pub text_ms: f64,
    /// Whole frame.
    pub total_ms: f64,
}

/// Sums per-role times frame by frame (the bench's and the map build's totals).
impl std::ops::AddAssign for RoleTimings {
    fn add_assign(&mut self, t: RoleTimings) {
        self.tagger_ms += t.tagger_ms;
        self.detector_ms += t.detector_ms;
        self.segmenter_ms += t.segmenter_ms;
        self.clip_image_ms += t.clip_image_ms;
        self.dinov2_ms += t.dinov2_ms;
        self.text_ms += t.text_ms;
        self.total_ms += t.total_ms;
    }
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

/// All configured roles, built once from [`PerceptionParams`].
pub struct Perceiver {
    params: PerceptionParams,
    tagger: Option<Box<dyn Tagger>>,
    detector: Option<Box<dyn Detector>>,
    sam: Option<SamSegmenter>,
    depth_segmenter: DepthBoxSegmenter,
    clip_image: Option<Box<dyn ImageEmbedder>>,
    dinov2: Option<Box<dyn ImageEmbedder>>,
    /// Cached: every role (detections, ground truth, queries) embeds each distinct text once;
    /// shared by the perceivers of one map build's workers.
    text: Option<SharedTextEncoder>,
}

impl std::fmt::Debug for Perceiver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Perceiver")
            .field("detector", &self.params.detector)
            .field("tagger", &self.tagger.is_some())
            .field("sam", &self.sam.is_some())
            .field("clip_image", &self.clip_image.is_some())
            .field("dinov2", &self.dinov2.is_some())
            .field("text", &self.text.as_ref().map(|t| t.space().to_string()))
            .finish()
    }
}

/// A text encoder with its cache that several perceivers share (one model in memory).
pub type SharedTextEncoder = std::sync::Arc<CachedTextEncoder<Box<dyn TextEncoder>>>;

impl Perceiver {
    /// Reads `params/perception.yaml`-style parameters and builds the pipeline.
    pub fn from_yaml_file(path: &Path) -> Result<Self> {
        Self::from_params(PerceptionParams::from_yaml_file(path)?)
    }

    /// Builds every configured role; a role whose model path is empty is off. Missing or
    /// mismatching models are errors.
    pub fn from_params(params: PerceptionParams) -> Result<Self> {
        Self::from_params_sharing(params, None)
    }

    /// Like [`Perceiver::from_params`], with `text` (another perceiver's
    /// [`Perceiver::shared_text`]) as the text encoder instead of loading one: the workers of a
    /// map build hold one text model and one label cache between them.
    pub fn from_params_sharing(params: PerceptionParams, text: Option<SharedTextEncoder>) -> Result<Self> {
        let threads = &params.session_options();
        let req = |role: &'static str, configured: &str| -> Result<std::path::PathBuf> {
            params.resolve(configured).ok_or_else(|| PerceptionError::Params {
                path: params.base_dir.clone(),
                message: format!("{role}: no model path configured"),
            })
        };
        let tagger: Option<Box<dyn Tagger>> = match params.resolve(&params.tagger.model_path) {
            Some(model) => {
                let tags = req("tagger tags_path", &params.tagger.tags_path)?;
                Some(Box::new(RamTagger::open(
                    &model,
                    &tags,
                    params.tagger.input_size_px,
                    params.tagger.threshold,
                    threads,
                )?))
            }
            None => None,
        };
        let detector: Option<Box<dyn Detector>> = match params.detector {
            DetectorKind::Centernet => {
                let c = &params.centernet;
                Some(Box::new(CenterNet::open(
                    &req("centernet", &c.model_path)?,
                    &req("centernet labels_path", &c.labels_path)?,
                    c.input_size_px,
                    c.score_threshold,
                    threads,
                )?))
            }
            DetectorKind::GroundingDino => {
                let g = &params.grounding_dino;
                let tok = match params.resolve(&g.tokenizer_path) {
                    Some(p) => p,
                    None => default_minilm_dir().join("tokenizer.json"),
                };
                Some(Box::new(GroundingDino::open(
                    &req("grounding_dino", &g.model_path)?,
                    &tok,
                    (g.input_height_px, g.input_width_px),
                    g.max_text_len,
                    params.box_threshold,
                    params.text_threshold,
                    threads,
                )?))
            }
            DetectorKind::GroundTruth => None,
        };
        let sam = match params.resolve(&params.sam.encoder_path) {
            Some(enc) => Some(SamSegmenter::open(
                &enc,
                &req("sam decoder_path", &params.sam.decoder_path)?,
                params.sam.input_size_px,
                threads,
            )?),
            None => None,
        };
        let clip_image: Option<Box<dyn ImageEmbedder>> = match params.resolve(&params.clip_image.model_path) {
            Some(p) => Some(Box::new(ClipImageEmbedder::open(
                &p,
                params.clip_image.resize_px,
                params.clip_image.input_size_px,
                threads,
            )?)),
            None => None,
        };
        let dinov2: Option<Box<dyn ImageEmbedder>> = match params.resolve(&params.dinov2.model_path) {
            Some(p) => {
                Some(Box::new(Dinov2Embedder::open(&p, params.dinov2.resize_px, params.dinov2.input_size_px, threads)?))
            }
            None => None,
        };
        let text: Option<SharedTextEncoder> = match (text, params.resolve(&params.clip_text.model_path)) {
            (Some(shared), _) => Some(shared),
            (None, Some(p)) => {
                let enc: Box<dyn TextEncoder> =
                    Box::new(ClipTextEncoder::open(&p, params.clip_text.context_length, threads)?);
                Some(std::sync::Arc::new(CachedTextEncoder::new(enc)))
            }
            (None, None) if params.minilm.enabled => {
                let dir = params.resolve(&params.minilm.model_dir).unwrap_or_else(default_minilm_dir);
                let enc: Box<dyn TextEncoder> = Box::new(MiniLmEncoder::open(&dir)?);
                Some(std::sync::Arc::new(CachedTextEncoder::new(enc)))
            }
            (None, None) => None,
        };
        if detector.as_ref().is_some_and(|d| d.is_text_prompted())
            && tagger.is_none()
            && params.tagger.add_classes.is_empty()
        {
            tracing::warn!("text-prompted detector without tagger or tagger.add_classes: it will find nothing");
        }
        let depth_segmenter = DepthBoxSegmenter { band_m: params.depth_band_m };
        Ok(Self { params, tagger, detector, sam, depth_segmenter, clip_image, dinov2, text })
    }

    /// The parameters the pipeline was built from.
    pub fn params(&self) -> &PerceptionParams {
        &self.params
    }

    /// The text encoder (CLIP text tower or MiniLM), for embedding queries in the same space.
    pub fn text_encoder(&self) -> Option<&dyn TextEncoder> {
        self.text.as_ref().map(|t| t.as_ref() as &dyn TextEncoder)
    }

    /// The text encoder with its cache, for [`Perceiver::from_params_sharing`].
    pub fn shared_text(&self) -> Option<SharedTextEncoder> {
        self.text.clone()
    }

    /// Detections for one RGB8 frame (`width * height * 3` bytes) with optional depth in
    /// metres (`width * height`, 0 = none).
    pub fn perceive(&self, rgb: &[u8], width: u32, height: u32, depth_m: Option<&[f32]>) -> Result<Vec<Detection>> {
        self.perceive_timed(rgb, width, height, depth_m).map(|(d, _)| d)
    }

    /// [`Perceiver::perceive`] plus the time spent in each role.
    pub fn perceive_timed(
        &self,
        rgb: &[u8],
        width: u32,
        height: u32,
        depth_m: Option<&[f32]>,
    ) -> Result<(Vec<Detection>, RoleTimings)> {
        let start = Instant::now();
        let mut t = RoleTimings::default();
        let image = rgb_image(rgb, width, height)?;
        if let Some(d) = depth_m {
            if d.len() != width as usize * height as usize {
                return Err(PerceptionError::BadInput(format!(
                    "depth of {} values for a {width}x{height} image",
                    d.len()
                )));
            }
        }
        let Some(detector) = self.detector.as_ref() else {
            return Err(PerceptionError::BadInput(
                "no detector configured (detector: ground_truth); call perceive_ground_truth".into(),
            ));
        };

        // Tagger → prompts.
        let mut prompts: Vec<String> = Vec::new();
        if detector.is_text_prompted() {
            let t0 = Instant::now();
            let tags: Vec<String> = match &self.tagger {
                Some(tagger) => tagger.tags(&image)?.into_iter().map(|(t, _)| t).collect(),
                None => Vec::new(),
            };
            prompts = filter_tags(&tags, &self.params.tagger.drop_tags, &self.params.tagger.add_classes);
            t.tagger_ms = ms_since(t0);
        }

        // Detector → boxes.
        let t0 = Instant::now();
        let raw = detector.detect(&image, &prompts)?;
        let raw: Vec<RawBox> = raw
            .into_iter()
            .filter(|b| {
                self.params.keep_labels.is_empty()
                    || self.params.keep_labels.iter().any(|k| k.trim().eq_ignore_ascii_case(&b.label))
            })
            .collect();
        let boxes = nms(raw, self.params.nms_iou_threshold, self.params.nms_class_agnostic, self.params.max_detections);
        t.detector_ms = ms_since(t0);

        // Segmenter → masks.
        let t0 = Instant::now();
        let rects: Vec<[f32; 4]> = boxes.iter().map(|b| b.bbox_px).collect();
        let masks: Vec<Mask> = match &self.sam {
            Some(sam) => sam.segment(&image, &rects)?,
            None => self.depth_segmenter.segment_with_depth(width, height, &rects, depth_m),
        };
        t.segmenter_ms = ms_since(t0);
        let mut dets: Vec<Detection> = boxes
            .into_iter()
            .zip(masks)
            .filter(|(_, m)| m.count() >= self.params.min_mask_px)
            .map(|(b, mask)| Detection {
                label: b.label,
                score: b.score,
                bbox_px: b.bbox_px,
                mask,
                clip: None,
                dino: None,
                text: None,
                gt_instance_id: None,
            })
            .collect();

        // Embeddings of the crops.
        if (self.clip_image.is_some() || self.dinov2.is_some()) && !dets.is_empty() {
            let crops: Vec<RgbImage> = dets.iter().map(|d| self.crop(&image, d)).collect();
            if let Some(clip) = &self.clip_image {
                let t0 = Instant::now();
                for (d, e) in dets.iter_mut().zip(clip.embed_crops(&crops)?) {
                    d.clip = Some(e);
                }
                t.clip_image_ms = ms_since(t0);
            }
            if let Some(dino) = &self.dinov2 {
                let t0 = Instant::now();
                for (d, e) in dets.iter_mut().zip(dino.embed_crops(&crops)?) {
                    d.dino = Some(e);
                }
                t.dinov2_ms = ms_since(t0);
            }
        }

        // Label text embeddings.
        if self.text.is_some() && !dets.is_empty() {
            let t0 = Instant::now();
            let labels: Vec<String> = dets.iter().map(|d| d.label.clone()).collect();
            let table = self.label_embeddings(&labels)?;
            for d in &mut dets {
                d.text = table.get(&d.label).cloned();
            }
            t.text_ms = ms_since(t0);
        }
        t.total_ms = ms_since(start);
        Ok((dets, t))
    }

    /// Ground-truth mode: detections from a simulator's instance-id image, with label text
    /// embeddings from the configured text encoder.
    pub fn perceive_ground_truth(
        &self,
        instance_ids: &[u32],
        width: u32,
        height: u32,
        labels: &HashMap<u32, String>,
    ) -> Result<Vec<Detection>> {
        detections_from_instance_ids(instance_ids, width, height, labels, self.params.min_mask_px, self.text_encoder())
    }

    fn crop(&self, image: &RgbImage, d: &Detection) -> RgbImage {
        let mut crop = crop_box(image, d.bbox_px);
        if self.params.embed_mask_crops && d.mask.width == image.width() {
            let (x0, y0, _, _) = box_rect(d.bbox_px, image.width(), image.height());
            let w = image.width() as usize;
            for (x, y, p) in crop.enumerate_pixels_mut() {
                let i = (y0 + y) as usize * w + (x0 + x) as usize;
                if !d.mask.bits.get(i).copied().unwrap_or(false) {
                    p.0 = [0, 0, 0];
                }
            }
        }
        crop
    }

    fn label_embeddings(&self, labels: &[String]) -> Result<HashMap<String, Vec<f32>>> {
        let Some(enc) = self.text.as_ref() else { return Ok(HashMap::new()) };
        let texts: Vec<&str> = labels.iter().map(String::as_str).collect();
        Ok(labels.iter().cloned().zip(enc.embed(&texts)?).collect())
    }
}
