//! The one perceive step of every map build: a posed frame in, its detections out. The CLI's
//! `map build`, `o3dsim eval` and the online `map_builder` node all call
//! [`FramePerception::perceive`]; what differs between them is only the [`PerceptionChoice`]
//! and the [`LabelText`] rule, both parameters.

use std::collections::{BTreeSet, HashMap};
use std::time::Instant;

use o3dsim_msgs::frame::PosedFrame;
use perception::{BoxModeParams, Detection, DetectorKind, Perceiver, PerceptionParams, RoleTimings};

/// Where a frame's detections come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PerceptionChoice {
    /// The perception networks of the [`Perceiver`] (detector, masks, image embeddings).
    Networks,
    /// Exact masks from a simulator's instance-id image and the label table (ids under the
    /// perceiver's `min_mask_px` are skipped).
    GroundTruth,
    /// The true 2D boxes and labels of the visible objects with masks from depth, as a
    /// closed-set detector without SAM would give ([`perception::detections_from_instance_boxes`]).
    Boxes(BoxModeParams),
}

impl PerceptionChoice {
    /// Whether detections need the instance-id image and the label table.
    pub fn needs_labels(&self) -> bool {
        !matches!(self, Self::Networks)
    }
}

/// The text embedding each detection's label gets (the map's text space).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LabelText {
    /// The perceiver's text encoder (CLIP text tower or MiniLM; none when it has none), cached
    /// per distinct label: what a deployed map holds and what text queries are compared with.
    #[default]
    Encoder,
    /// A one-hot vector over the label table: same label = similarity 1, other = 0.5. Scores
    /// fusion under exact closed-set labels, independent of any text model (the evaluation).
    OneHot,
}

/// Perception of posed frames for fusion: the choice, the ground-truth label table (labels
/// trimmed and lower-cased, once, here), and where the time went.
pub struct FramePerception {
    perceiver: Perceiver,
    choice: PerceptionChoice,
    label_text: LabelText,
    labels: HashMap<u32, String>,
    vocabulary: Vec<String>,
    timings: RoleTimings,
    failures: usize,
}

impl FramePerception {
    /// A perceive step with `perceiver` (in the ground-truth and box choices only its text
    /// encoder is used).
    pub fn new(perceiver: Perceiver, choice: PerceptionChoice, label_text: LabelText) -> Self {
        Self {
            perceiver,
            choice,
            label_text,
            labels: HashMap::new(),
            vocabulary: Vec::new(),
            timings: RoleTimings::default(),
            failures: 0,
        }
    }

    /// The perceive step of a perception parameter set: the networks it names, or (when `choice`
    /// needs labels) only its text encoder, which is all ground truth and boxes use.
    pub fn from_params(
        mut params: PerceptionParams,
        choice: PerceptionChoice,
        label_text: LabelText,
    ) -> perception::Result<Self> {
        if choice.needs_labels() {
            params.detector = DetectorKind::GroundTruth;
        }
        if label_text == LabelText::OneHot {
            params.minilm.enabled = false;
            params.clip_text.model_path.clear();
        }
        Ok(Self::new(Perceiver::from_params(params)?, choice, label_text))
    }

    /// Ground truth with exact closed-set labels and no model at all: masks from the id image
    /// (ids under `min_mask_px` pixels skipped), one-hot label text over `labels` (id → label).
    /// What the fusion tests, the fusion bench and `o3dsim map synth` perceive a rendered room with.
    pub fn exact_labels(labels: HashMap<u32, String>, min_mask_px: usize) -> perception::Result<Self> {
        let params = PerceptionParams { min_mask_px, ..PerceptionParams::default() };
        let mut p = Self::from_params(params, PerceptionChoice::GroundTruth, LabelText::OneHot)?;
        let (ids, names): (Vec<u32>, Vec<String>) = labels.into_iter().unzip();
        p.add_labels(ids, names);
        Ok(p)
    }

    /// The choice of detections.
    pub fn choice(&self) -> PerceptionChoice {
        self.choice
    }

    /// The perceiver (its parameters and text encoder name the map's models).
    pub fn perceiver(&self) -> &Perceiver {
        &self.perceiver
    }

    /// Adds ground-truth labels (a `/semantic/labels` table).
    pub fn add_labels(&mut self, ids: impl IntoIterator<Item = u32>, labels: impl IntoIterator<Item = String>) {
        self.labels.extend(ids.into_iter().zip(labels.into_iter().map(|l| l.trim().to_lowercase())));
        let set: BTreeSet<&String> = self.labels.values().collect();
        self.vocabulary = set.into_iter().cloned().collect();
    }

    /// Whether a label table is known.
    pub fn has_labels(&self) -> bool {
        !self.labels.is_empty()
    }

    /// Whether frames must wait for a label table before they can be perceived.
    pub fn waits_for_labels(&self) -> bool {
        self.choice.needs_labels() && self.labels.is_empty()
    }

    /// Time spent per role so far (ground truth and boxes: all of it under `text_ms`).
    pub fn timings(&self) -> RoleTimings {
        self.timings
    }

    /// Frames whose perception failed (each fused without detections).
    pub fn failures(&self) -> usize {
        self.failures
    }

    /// The detections of `f`. A failure is logged, counted and gives no detections, so the frame
    /// still adds its free space and trajectory to the map.
    pub fn perceive(&mut self, f: &PosedFrame) -> Vec<Detection> {
        let t0 = Instant::now();
        let result = self.detections(f);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        self.timings.total_ms += ms;
        if self.choice.needs_labels() {
            // Masks from the id image and the (cached) label embeddings.
            self.timings.text_ms += ms;
        }
        result.unwrap_or_else(|e| {
            self.failures += 1;
            tracing::warn!(stamp_ns = f.stamp_ns, "perception failed on a frame: {e}");
            Vec::new()
        })
    }

    fn detections(&mut self, f: &PosedFrame) -> perception::Result<Vec<Detection>> {
        let (w, h) = (f.intrinsics.width, f.intrinsics.height);
        let ids = match (&f.instance_ids, self.choice) {
            (_, PerceptionChoice::Networks) => {
                let (dets, t) = self.perceiver.perceive_timed(&f.color_rgb8, w, h, Some(&f.depth_m))?;
                // The frame's total is measured around the call, as for ground truth.
                self.timings += RoleTimings { total_ms: 0.0, ..t };
                return Ok(dets);
            }
            (None, _) => {
                tracing::debug!(stamp_ns = f.stamp_ns, "frame without instance ids: no ground-truth detections");
                return Ok(Vec::new());
            }
            (Some(ids), _) => ids,
        };
        let mut dets = match self.choice {
            PerceptionChoice::Boxes(p) => {
                perception::detections_from_instance_boxes(ids, w, h, &self.labels, &f.depth_m, f.stamp_ns as u64, &p)?
            }
            _ => perception::detections_from_instance_ids(
                ids,
                w,
                h,
                &self.labels,
                self.perceiver.params().min_mask_px,
                None,
            )?,
        };
        self.embed_labels(&mut dets)?;
        Ok(dets)
    }

    /// Gives every detection the text embedding of its label under the [`LabelText`] rule.
    fn embed_labels(&self, dets: &mut [Detection]) -> perception::Result<()> {
        match self.label_text {
            LabelText::OneHot => {
                for d in dets.iter_mut() {
                    d.text = self.vocabulary.iter().position(|l| *l == d.label).map(|k| {
                        let mut v = vec![0f32; self.vocabulary.len()];
                        v[k] = 1.0;
                        v
                    });
                }
            }
            LabelText::Encoder => {
                let Some(enc) = self.perceiver.text_encoder() else { return Ok(()) };
                let texts: Vec<&str> = dets.iter().map(|d| d.label.as_str()).collect();
                if texts.is_empty() {
                    return Ok(());
                }
                let embeddings = enc.embed(&texts)?;
                for (d, e) in dets.iter_mut().zip(embeddings) {
                    d.text = Some(e);
                }
            }
        }
        Ok(())
    }
}
