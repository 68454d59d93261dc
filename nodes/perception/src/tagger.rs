//! Tagger role: a RAM-style multi-label image classifier (image → tag logits) whose kept tags
//! become the text prompt of the open-set detector.

use std::path::Path;

use image::{imageops, imageops::FilterType, RgbImage};

use crate::error::{PerceptionError, Result};
use crate::preprocess::{to_nchw_normalised, IMAGENET_MEAN, IMAGENET_STD};
use crate::runtime::{take, InputArray, OrtModel, PortSpec, SessionOptions};

/// Tags that never make useful object prompts (the paper's filter), always dropped.
pub const BUILTIN_DROP_TAGS: [&str; 4] = ["wall", "floor", "ceiling", "office"];

/// Finds the tags present in an image.
pub trait Tagger: Send + Sync {
    /// Tags with their probabilities, highest first.
    fn tags(&self, image: &RgbImage) -> Result<Vec<(String, f32)>>;
}

/// RAM / RAM++ exported to ONNX: input `image` `[1, 3, S, S]` (ImageNet-normalised RGB),
/// output `tag_logits` `[1, num_tags]`; a tag is present when sigmoid(logit) > threshold.
#[derive(Debug)]
pub struct RamTagger {
    model: OrtModel,
    tags: Vec<String>,
    input_size_px: u32,
    threshold: f32,
}

impl RamTagger {
    /// Opens the model and its tag list (one tag per line, index = logit index).
    pub fn open(
        model_path: &Path,
        tags_path: &Path,
        input_size_px: u32,
        threshold: f32,
        session: impl Into<SessionOptions> + Copy,
    ) -> Result<Self> {
        let model = OrtModel::open(
            "tagger",
            model_path,
            &[PortSpec::new("image", 4)],
            &[PortSpec::new("tag_logits", 2)],
            session,
        )?;
        if !tags_path.is_file() {
            return Err(PerceptionError::ModelMissing { role: "tagger", path: tags_path.to_path_buf() });
        }
        let text = std::fs::read_to_string(tags_path)
            .map_err(|source| PerceptionError::Io { path: tags_path.to_path_buf(), source })?;
        let tags: Vec<String> = text.lines().map(|l| l.trim().to_lowercase()).filter(|l| !l.is_empty()).collect();
        let side = model.input_shape("image").and_then(|s| s.get(3).copied()).unwrap_or(-1);
        let input_size_px = if side > 0 { side as u32 } else { input_size_px.max(1) };
        Ok(Self { model, tags, input_size_px, threshold })
    }

    /// Raw tag logits for an already prepared `[1, 3, S, S]` tensor.
    pub fn logits(&self, input: ndarray::Array4<f32>) -> Result<Vec<f32>> {
        let mut out = self.model.run(vec![("image", InputArray::F32(input.into_dyn()))], &["tag_logits"])?;
        let logits = take(&mut out, &self.model, "tag_logits")?;
        let v: Vec<f32> = logits.iter().copied().collect();
        if v.len() != self.tags.len() {
            return Err(self.model.mismatch(format!(
                "{} tag logits but {} tags in the tag list",
                v.len(),
                self.tags.len()
            )));
        }
        Ok(v)
    }

    /// Turns logits into `(tag, probability)` above the threshold, highest first.
    pub fn tags_from_logits(&self, logits: &[f32]) -> Vec<(String, f32)> {
        let mut found: Vec<(String, f32)> = logits
            .iter()
            .zip(&self.tags)
            .map(|(l, t)| (t.clone(), 1.0 / (1.0 + (-l).exp())))
            .filter(|(_, p)| *p > self.threshold)
            .collect();
        found.sort_by(|a, b| b.1.total_cmp(&a.1));
        found
    }
}

impl Tagger for RamTagger {
    fn tags(&self, image: &RgbImage) -> Result<Vec<(String, f32)>> {
        let s = self.input_size_px;
        let resized = imageops::resize(image, s, s, FilterType::Triangle);
        let input = to_nchw_normalised(&[resized], IMAGENET_MEAN, IMAGENET_STD);
        let logits = self.logits(input)?;
        Ok(self.tags_from_logits(&logits))
    }
}

/// The detector prompt classes: tags lower-cased and de-duplicated, minus the built-in and
/// configured drop lists, plus the configured extra classes (in that order).
pub fn filter_tags(tags: &[String], drop: &[String], add: &[String]) -> Vec<String> {
    let dropped = |t: &str| BUILTIN_DROP_TAGS.contains(&t) || drop.iter().any(|d| d.trim().eq_ignore_ascii_case(t));
    let mut out: Vec<String> = Vec::new();
    for t in tags.iter().chain(add) {
        let t = t.trim().to_lowercase();
        if t.is_empty() || out.contains(&t) {
            continue;
        }
        if dropped(&t) && !add.iter().any(|a| a.trim().eq_ignore_ascii_case(&t)) {
            continue;
        }
        out.push(t);
    }
    out
}
