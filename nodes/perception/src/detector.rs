//! Detector role: boxes with labels and scores, either closed-set (CenterNet, COCO-80) or
//! text-prompted (Grounding DINO, prompted with the tagger's classes); plus NMS.

use std::path::{Path, PathBuf};

use image::{imageops, imageops::FilterType, RgbImage};
use ndarray::{Array2, Array3, Array4};

use crate::error::{PerceptionError, Result};
use crate::preprocess::{resize_rgb8_to_hwc_f32, to_nchw_normalised, IMAGENET_MEAN, IMAGENET_STD};
use crate::runtime::{take, InputArray, OrtModel, PortSpec, SessionOptions};

/// One detector output before segmentation and embedding.
#[derive(Debug, Clone, PartialEq)]
pub struct RawBox {
    /// Box in image pixels `[x_min, y_min, x_max, y_max]`.
    pub bbox_px: [f32; 4],
    /// Confidence in 0..1.
    pub score: f32,
    /// Lower-case class or phrase.
    pub label: String,
}

/// Finds boxes in an image.
pub trait Detector: Send + Sync {
    /// Boxes above the detector's score threshold; `prompts` are the classes to look for
    /// (ignored by closed-set detectors).
    fn detect(&self, image: &RgbImage, prompts: &[String]) -> Result<Vec<RawBox>>;
    /// Whether the detector needs text prompts (and hence a tagger or configured classes).
    fn is_text_prompted(&self) -> bool;
}

/// Intersection over union of two `[x0, y0, x1, y1]` boxes.
pub fn iou(a: [f32; 4], b: [f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let area = |r: [f32; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// Greedy non-maximum suppression: highest score first, dropping boxes (of the same label,
/// unless `class_agnostic`) that overlap a kept one by more than `iou_threshold`; keeps at
/// most `max_keep`.
pub fn nms(mut boxes: Vec<RawBox>, iou_threshold: f32, class_agnostic: bool, max_keep: usize) -> Vec<RawBox> {
    boxes.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<RawBox> = Vec::new();
    for b in boxes {
        if kept.len() >= max_keep {
            break;
        }
        let suppressed =
            kept.iter().any(|k| (class_agnostic || k.label == b.label) && iou(k.bbox_px, b.bbox_px) > iou_threshold);
        if !suppressed {
            kept.push(b);
        }
    }
    kept
}

fn read_lines(role: &'static str, path: &Path) -> Result<Vec<String>> {
    if !path.is_file() {
        return Err(PerceptionError::ModelMissing { role, path: path.to_path_buf() });
    }
    let text =
        std::fs::read_to_string(path).map_err(|source| PerceptionError::Io { path: path.to_path_buf(), source })?;
    Ok(text.lines().map(|l| l.trim().to_lowercase()).filter(|l| !l.is_empty()).collect())
}

/// Input name of the CenterNet export.
pub const CENTERNET_INPUT: &str = "tower_0/images:0";
/// Detections output of the CenterNet export: `[1, 100, 6]` = (x1, y1, x2, y2, score, class).
pub const CENTERNET_DETECTIONS: &str = "tower_0/detections";

/// CenterNet MobileNetV3 (COCO-80) from `../shared/models/centernet`: input
/// `[1, S, S, 3]` float32 RGB 0..255 NHWC; boxes in input pixels, scaled back here.
#[derive(Debug)]
pub struct CenterNet {
    model: OrtModel,
    labels: Vec<String>,
    input_size_px: u32,
    score_threshold: f32,
}

impl CenterNet {
    /// Opens the model and its label list (one class per line, index = class id).
    pub fn open(
        model_path: &Path,
        labels_path: &Path,
        input_size_px: u32,
        score_threshold: f32,
        session: impl Into<SessionOptions> + Copy,
    ) -> Result<Self> {
        let model = OrtModel::open(
            "detector",
            model_path,
            &[PortSpec::new(CENTERNET_INPUT, 4)],
            &[PortSpec::new(CENTERNET_DETECTIONS, 3)],
            session,
        )?;
        let labels = read_lines("detector", labels_path)?;
        let side = model.input_shape(CENTERNET_INPUT).and_then(|s| s.get(1).copied()).unwrap_or(-1);
        let input_size_px = if side > 0 { side as u32 } else { input_size_px.max(1) };
        Ok(Self { model, labels, input_size_px, score_threshold })
    }

    /// The class names.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// The execution provider the session runs on (the CPU after a fallback).
    pub fn provider(&self) -> crate::runtime::ExecutionProviderKind {
        self.model.provider()
    }
}

impl Detector for CenterNet {
    fn detect(&self, image: &RgbImage, _prompts: &[String]) -> Result<Vec<RawBox>> {
        let s = self.input_size_px;
        let side = s as usize;
        let mut input = Array4::<f32>::zeros((1, side, side, 3));
        let slice = input.as_slice_mut().ok_or_else(|| PerceptionError::BadInput("tensor not contiguous".into()))?;
        resize_rgb8_to_hwc_f32(image.as_raw(), image.width() as usize, image.height() as usize, side, side, slice)?;
        let mut out =
            self.model.run(vec![(CENTERNET_INPUT, InputArray::F32(input.into_dyn()))], &[CENTERNET_DETECTIONS])?;
        let det = take(&mut out, &self.model, CENTERNET_DETECTIONS)?;
        let shape = det.shape().to_vec();
        if shape.len() != 3 || shape[2] < 6 {
            return Err(self.model.mismatch(format!("detections shape {shape:?}, expected [1, N, 6]")));
        }
        let sx = image.width() as f32 / s as f32;
        let sy = image.height() as f32 / s as f32;
        let (w, h) = (image.width() as f32, image.height() as f32);
        let mut boxes = Vec::new();
        for i in 0..shape[1] {
            let score = det[[0, i, 4]];
            if score.is_nan() || score < self.score_threshold {
                continue;
            }
            let class = det[[0, i, 5]];
            let label = if class.is_finite() && class >= 0.0 { self.labels.get(class as usize).cloned() } else { None };
            let Some(label) = label else { continue };
            let bbox_px = [
                (det[[0, i, 0]] * sx).clamp(0.0, w),
                (det[[0, i, 1]] * sy).clamp(0.0, h),
                (det[[0, i, 2]] * sx).clamp(0.0, w),
                (det[[0, i, 3]] * sy).clamp(0.0, h),
            ];
            if bbox_px[2] - bbox_px[0] < 1.0 || bbox_px[3] - bbox_px[1] < 1.0 {
                continue;
            }
            boxes.push(RawBox { bbox_px, score, label });
        }
        Ok(boxes)
    }

    fn is_text_prompted(&self) -> bool {
        false
    }
}

/// BERT ids of the phrase delimiters Grounding DINO splits prompts on: `[CLS]`, `[SEP]`,
/// `.`, `?`.
pub const GDINO_SPECIAL_TOKENS: [i64; 4] = [101, 102, 1012, 1029];

/// Grounding DINO's text self-attention mask (`[L, L]`, tokens attend within their phrase)
/// and position ids (restarting at 0 in each phrase), computed outside the graph exactly as
/// GroundingDINO's `generate_masks_with_special_tokens_and_transfer_map` does.
pub fn gdino_text_masks(input_ids: &[i64]) -> (Array2<bool>, Vec<i64>) {
    let n = input_ids.len();
    let mut mask = Array2::<bool>::from_elem((n, n), false);
    let mut pos = vec![0i64; n];
    for i in 0..n {
        mask[[i, i]] = true;
    }
    let mut prev: i64 = -1;
    for (col, id) in input_ids.iter().enumerate() {
        if !GDINO_SPECIAL_TOKENS.contains(id) {
            continue;
        }
        if col == 0 || col + 1 == n {
            pos[col] = 0;
        } else {
            let start = (prev + 1) as usize;
            for r in start..=col {
                for c in start..=col {
                    mask[[r, c]] = true;
                }
                pos[r] = (r - start) as i64;
            }
        }
        prev = col as i64;
    }
    (mask, pos)
}

/// A tokenised Grounding DINO prompt ("chair . tv ."), with each phrase's token span.
#[derive(Debug, Clone)]
pub struct GdinoPrompt {
    /// Token ids including `[CLS]` and `[SEP]`.
    pub input_ids: Vec<i64>,
    /// Per phrase: (phrase, first token index, one past the last token index).
    pub spans: Vec<(String, usize, usize)>,
}

/// Grounding DINO in its original ONNX export: inputs `img` `[1,3,H,W]`, `input_ids`,
/// `attention_mask`, `position_ids`, `token_type_ids` `[1,L]`, `text_token_mask` `[1,L,L]`;
/// outputs `logits` `[1,Q,T]` (pre-sigmoid, per text token) and `boxes` `[1,Q,4]`
/// (cx, cy, w, h normalised).
pub struct GroundingDino {
    model: OrtModel,
    tokenizer: tokenizers::Tokenizer,
    tokenizer_path: PathBuf,
    input_hw_px: (u32, u32),
    max_text_len: usize,
    box_threshold: f32,
    text_threshold: f32,
}

impl std::fmt::Debug for GroundingDino {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GroundingDino").field("model", &self.model).field("input_hw_px", &self.input_hw_px).finish()
    }
}

impl GroundingDino {
    /// Opens the model and its BERT tokenizer (`tokenizer.json` of bert-base-uncased; the
    /// MiniLM folder's one has the same vocabulary).
    #[allow(clippy::too_many_arguments)]
    pub fn open(
        model_path: &Path,
        tokenizer_path: &Path,
        input_hw_px: (u32, u32),
        max_text_len: usize,
        box_threshold: f32,
        text_threshold: f32,
        session: impl Into<SessionOptions> + Copy,
    ) -> Result<Self> {
        let model = OrtModel::open(
            "detector",
            model_path,
            &[
                PortSpec::new("img", 4),
                PortSpec::new("input_ids", 2),
                PortSpec::new("attention_mask", 2),
                PortSpec::new("position_ids", 2),
                PortSpec::new("token_type_ids", 2),
                PortSpec::new("text_token_mask", 3),
            ],
            &[PortSpec::new("logits", 3), PortSpec::new("boxes", 3)],
            session,
        )?;
        if !tokenizer_path.is_file() {
            return Err(PerceptionError::ModelMissing { role: "detector", path: tokenizer_path.to_path_buf() });
        }
        let mut tokenizer = tokenizers::Tokenizer::from_file(tokenizer_path)
            .map_err(|e| PerceptionError::Tokenizer { path: tokenizer_path.to_path_buf(), message: e.to_string() })?;
        tokenizer.with_padding(None);
        let _ = tokenizer.with_truncation(None);
        let shape = model.input_shape("img").map(<[i64]>::to_vec).unwrap_or_default();
        let input_hw_px = match shape.as_slice() {
            [_, _, h, w] if *h > 0 && *w > 0 => (*h as u32, *w as u32),
            _ => input_hw_px,
        };
        Ok(Self {
            model,
            tokenizer,
            tokenizer_path: tokenizer_path.to_path_buf(),
            input_hw_px,
            max_text_len,
            box_threshold,
            text_threshold,
        })
    }

    /// Tokenises classes into Grounding DINO's prompt form `"a . b . c ."`.
    pub fn tokenize_prompt(&self, classes: &[String]) -> Result<GdinoPrompt> {
        let tok_err = |e: String| PerceptionError::Tokenizer { path: self.tokenizer_path.clone(), message: e };
        let mut input_ids: Vec<i64> = vec![101];
        let mut spans = Vec::new();
        for class in classes {
            let phrase = class.trim().to_lowercase();
            if phrase.is_empty() {
                continue;
            }
            let enc = self.tokenizer.encode(phrase.as_str(), false).map_err(|e| tok_err(e.to_string()))?;
            let ids = enc.get_ids();
            // Keep room for the phrase, its " ." and the final [SEP].
            if input_ids.len() + ids.len() + 2 > self.max_text_len.max(3) {
                tracing::warn!(phrase, "Grounding DINO prompt full; dropping the remaining classes");
                break;
            }
            let start = input_ids.len();
            input_ids.extend(ids.iter().map(|&i| i64::from(i)));
            spans.push((phrase, start, input_ids.len()));
            input_ids.push(1012);
        }
        input_ids.push(102);
        Ok(GdinoPrompt { input_ids, spans })
    }

    /// Runs the graph on a prepared image tensor and prompt; returns (token logits `[Q, L]`
    /// restricted to the prompt's tokens, boxes `[Q, 4]` cxcywh normalised).
    pub fn run_raw(&self, img: Array4<f32>, prompt: &GdinoPrompt) -> Result<(Array2<f32>, Array2<f32>)> {
        let l = prompt.input_ids.len();
        let (mask, pos) = gdino_text_masks(&prompt.input_ids);
        let ids = Array2::from_shape_vec((1, l), prompt.input_ids.clone())
            .map_err(|e| PerceptionError::BadInput(e.to_string()))?;
        let pos = Array2::from_shape_vec((1, l), pos).map_err(|e| PerceptionError::BadInput(e.to_string()))?;
        let mask3: Array3<bool> = mask.insert_axis(ndarray::Axis(0));
        let ones = Array2::<i64>::ones((1, l));
        let zeros = Array2::<i64>::zeros((1, l));
        let mut out = self.model.run(
            vec![
                ("img", InputArray::F32(img.into_dyn())),
                ("input_ids", InputArray::I64(ids.into_dyn())),
                ("attention_mask", InputArray::I64(ones.into_dyn())),
                ("position_ids", InputArray::I64(pos.into_dyn())),
                ("token_type_ids", InputArray::I64(zeros.into_dyn())),
                ("text_token_mask", InputArray::Bool(mask3.into_dyn())),
            ],
            &["logits", "boxes"],
        )?;
        let logits = take(&mut out, &self.model, "logits")?;
        let boxes = take(&mut out, &self.model, "boxes")?;
        let (ls, bs) = (logits.shape().to_vec(), boxes.shape().to_vec());
        if ls.len() != 3 || bs.len() != 3 || bs[2] != 4 || ls[1] != bs[1] || ls[2] < l {
            return Err(self.model.mismatch(format!("logits {ls:?} / boxes {bs:?} do not fit {l} prompt tokens")));
        }
        let q = ls[1];
        let scores = Array2::from_shape_fn((q, l), |(i, j)| logits[[0, i, j]]);
        let boxes = Array2::from_shape_fn((q, 4), |(i, j)| boxes[[0, i, j]]);
        Ok((scores, boxes))
    }

    /// Phrase of one query: the prompt tokens scoring above the text threshold, decoded
    /// (GroundingDINO's `get_phrases_from_posmap`); when none does, the phrase holding the
    /// best token.
    pub fn phrase_for(&self, prompt: &GdinoPrompt, token_scores: &[f32]) -> String {
        let l = prompt.input_ids.len();
        let picked: Vec<u32> = (1..l.saturating_sub(1))
            .filter(|&j| token_scores.get(j).is_some_and(|s| *s > self.text_threshold))
            .filter(|&j| !GDINO_SPECIAL_TOKENS.contains(&prompt.input_ids[j]))
            .map(|j| prompt.input_ids[j] as u32)
            .collect();
        if !picked.is_empty() {
            if let Ok(text) = self.tokenizer.decode(&picked, true) {
                let text = text.trim().to_string();
                if !text.is_empty() {
                    return text;
                }
            }
        }
        let best = (0..l.min(token_scores.len()))
            .filter(|&j| !GDINO_SPECIAL_TOKENS.contains(&prompt.input_ids[j]))
            .max_by(|&a, &b| token_scores[a].total_cmp(&token_scores[b]));
        best.and_then(|j| prompt.spans.iter().find(|(_, s, e)| (*s..*e).contains(&j)).map(|(p, _, _)| p.clone()))
            .unwrap_or_default()
    }
}

impl Detector for GroundingDino {
    fn detect(&self, image: &RgbImage, prompts: &[String]) -> Result<Vec<RawBox>> {
        if prompts.is_empty() {
            return Ok(Vec::new());
        }
        let prompt = self.tokenize_prompt(prompts)?;
        let (h, w) = self.input_hw_px;
        let resized = imageops::resize(image, w, h, FilterType::Triangle);
        let img = to_nchw_normalised(&[resized], IMAGENET_MEAN, IMAGENET_STD);
        let (logits, boxes) = self.run_raw(img, &prompt)?;
        let scores = logits.mapv(|v| 1.0 / (1.0 + (-v).exp()));
        let (iw, ih) = (image.width() as f32, image.height() as f32);
        let mut out = Vec::new();
        for (q, row) in scores.outer_iter().enumerate() {
            let row = row.to_vec();
            let best = row.iter().copied().fold(0.0f32, f32::max);
            if best <= self.box_threshold {
                continue;
            }
            let label = self.phrase_for(&prompt, &row);
            if label.is_empty() {
                continue;
            }
            let (cx, cy, bw, bh) = (boxes[[q, 0]], boxes[[q, 1]], boxes[[q, 2]], boxes[[q, 3]]);
            let bbox_px = [
                ((cx - bw / 2.0) * iw).clamp(0.0, iw),
                ((cy - bh / 2.0) * ih).clamp(0.0, ih),
                ((cx + bw / 2.0) * iw).clamp(0.0, iw),
                ((cy + bh / 2.0) * ih).clamp(0.0, ih),
            ];
            out.push(RawBox { bbox_px, score: best, label });
        }
        Ok(out)
    }

    fn is_text_prompted(&self) -> bool {
        true
    }
}
