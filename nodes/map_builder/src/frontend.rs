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
        params: PerceptionParams,
        choice: PerceptionChoice,
        label_text: LabelText,
    ) -> perception::Result<Self> {
        Self::from_params_sharing(params, choice, label_text, None)
    }

    /// Like [`FramePerception::from_params`], with another perceive step's text encoder (one
    /// model and one label cache for all the workers of a build).
    fn from_params_sharing(
        mut params: PerceptionParams,
        choice: PerceptionChoice,
        label_text: LabelText,
        text: Option<perception::SharedTextEncoder>,
    ) -> perception::Result<Self> {
        if choice.needs_labels() {
            params.detector = DetectorKind::GroundTruth;
        }
        let text = match label_text {
            LabelText::OneHot => {
                params.minilm.enabled = false;
                params.clip_text.model_path.clear();
                None
            }
            LabelText::Encoder => text,
        };
        Ok(Self::new(Perceiver::from_params_sharing(params, text)?, choice, label_text))
    }

    /// `n` perceive steps of one parameter set (at least one), for a [`PerceptionPool`]: ground
    /// truth and boxes get one (they perceive in a fraction of fusion's time); the networks get
    /// `n`, which share the first one's text encoder and load their networks at once on `n - 1`
    /// threads.
    pub fn workers(
        params: &PerceptionParams,
        choice: PerceptionChoice,
        label_text: LabelText,
        n: usize,
    ) -> perception::Result<Vec<Self>> {
        let n = if choice.needs_labels() { 1 } else { n.max(1) };
        let first = Self::from_params(params.clone(), choice, label_text)?;
        let text = first.perceiver.shared_text();
        let rest: perception::Result<Vec<Self>> = std::thread::scope(|scope| {
            let loads: Vec<_> = (1..n)
                .map(|_| {
                    let text = text.clone();
                    scope.spawn(move || Self::from_params_sharing(params.clone(), choice, label_text, text))
                })
                .collect();
            loads
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Err(perception::PerceptionError::BadInput("loading a perception worker panicked".into()))
                    })
                })
                .collect()
        });
        Ok(std::iter::once(first).chain(rest?).collect())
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

/// A frame and its detections, or why the frame source or a perception worker stopped.
pub type PerceivedFrame = Result<(PosedFrame, Vec<Detection>), Box<dyn std::error::Error + Send + Sync>>;

/// What a perception worker is asked to do.
enum Job {
    Frame(PosedFrame),
    Labels(Vec<u32>, Vec<String>),
}

/// A perceived frame with its worker's totals so far.
struct Done {
    frame: PosedFrame,
    detections: Vec<Detection>,
    timings: RoleTimings,
    failures: usize,
}

/// One perception thread: its job queue, its results, its totals so far.
struct Worker {
    jobs: Option<std::sync::mpsc::SyncSender<Job>>,
    done: std::sync::mpsc::Receiver<Done>,
    handle: Option<std::thread::JoinHandle<()>>,
    timings: RoleTimings,
    failures: usize,
}

/// Perception on worker threads, one [`FramePerception`] (its own models) each, beside the
/// thread that fuses: frame `k` goes to worker `k % n` and results come back in frame order.
/// Each worker holds one queued frame beside the one it perceives, so at most two frames per
/// worker are in flight and memory stays bounded; decoding, the detector and fusion of
/// different frames overlap and every core is used. One worker still overlaps perception with
/// fusion. The offline map build ([`PerceptionPool::perceive_in_order`]) and the online node
/// ([`crate::OnlineBuilder`]) both perceive through it.
pub struct PerceptionPool {
    workers: Vec<Worker>,
    choice: PerceptionChoice,
    has_labels: bool,
    submitted: usize,
    collected: usize,
}

/// Why the pool could not take or give a frame.
#[derive(Debug, thiserror::Error)]
pub enum PoolError {
    /// No perception was given, or no worker thread could be started.
    #[error("no perception worker: {0}")]
    NoWorker(String),
    /// A worker thread ended (it panicked); its frames are lost.
    #[error("a perception worker stopped")]
    WorkerStopped,
}

impl PerceptionPool {
    /// A pool of one worker thread per element of `perceptions` (all of one choice).
    pub fn new(perceptions: Vec<FramePerception>) -> Result<Self, PoolError> {
        let Some(first) = perceptions.first() else { return Err(PoolError::NoWorker("none given".into())) };
        let (choice, has_labels) = (first.choice(), first.has_labels());
        let mut workers = Vec::with_capacity(perceptions.len());
        for (k, mut perception) in perceptions.into_iter().enumerate() {
            let (job_tx, job_rx) = std::sync::mpsc::sync_channel::<Job>(1);
            let (done_tx, done_rx) = std::sync::mpsc::sync_channel::<Done>(2);
            let handle = std::thread::Builder::new()
                .name(format!("perceive-{k}"))
                .spawn(move || {
                    for job in job_rx {
                        match job {
                            Job::Labels(ids, labels) => perception.add_labels(ids, labels),
                            Job::Frame(frame) => {
                                let detections = perception.perceive(&frame);
                                let (timings, failures) = (perception.timings(), perception.failures());
                                if done_tx.send(Done { frame, detections, timings, failures }).is_err() {
                                    break; // nobody collects any more
                                }
                            }
                        }
                    }
                })
                .map_err(|e| PoolError::NoWorker(e.to_string()))?;
            workers.push(Worker {
                jobs: Some(job_tx),
                done: done_rx,
                handle: Some(handle),
                timings: RoleTimings::default(),
                failures: 0,
            });
        }
        Ok(Self { workers, choice, has_labels, submitted: 0, collected: 0 })
    }

    /// Worker threads.
    pub fn workers(&self) -> usize {
        self.workers.len()
    }

    /// Frames submitted and not yet collected.
    pub fn in_flight(&self) -> usize {
        self.submitted - self.collected
    }

    /// Whether [`PerceptionPool::submit`] would only queue, not wait (two frames per worker).
    pub fn has_room(&self) -> bool {
        self.in_flight() < 2 * self.workers.len()
    }

    /// Gives every worker a ground-truth label table (`/semantic/labels`).
    pub fn add_labels(&mut self, ids: Vec<u32>, labels: Vec<String>) {
        self.has_labels |= !ids.is_empty();
        for w in &self.workers {
            if let Some(jobs) = &w.jobs {
                // A stopped worker is reported by the next submit or collect.
                let _ = jobs.send(Job::Labels(ids.clone(), labels.clone()));
            }
        }
    }

    /// Whether frames must wait for a label table before they can be perceived.
    pub fn waits_for_labels(&self) -> bool {
        self.choice.needs_labels() && !self.has_labels
    }

    /// Whether a label table is known.
    pub fn has_labels(&self) -> bool {
        self.has_labels
    }

    /// Queues `frame` on the next worker; waits while that worker already holds two frames.
    pub fn submit(&mut self, frame: PosedFrame) -> Result<(), PoolError> {
        let k = self.submitted % self.workers.len();
        let jobs = self.workers[k].jobs.as_ref().ok_or(PoolError::WorkerStopped)?;
        jobs.send(Job::Frame(frame)).map_err(|_| PoolError::WorkerStopped)?;
        self.submitted += 1;
        Ok(())
    }

    /// The oldest submitted frame with its detections: waits for it when `wait`, else `None`
    /// while it is still being perceived. `None` too when nothing is in flight.
    pub fn collect(&mut self, wait: bool) -> Result<Option<(PosedFrame, Vec<Detection>)>, PoolError> {
        if self.in_flight() == 0 {
            return Ok(None);
        }
        let n = self.workers.len();
        let w = &mut self.workers[self.collected % n];
        let done = if wait {
            w.done.recv().map_err(|_| PoolError::WorkerStopped)?
        } else {
            match w.done.try_recv() {
                Ok(d) => d,
                Err(std::sync::mpsc::TryRecvError::Empty) => return Ok(None),
                Err(std::sync::mpsc::TryRecvError::Disconnected) => return Err(PoolError::WorkerStopped),
            }
        };
        (w.timings, w.failures) = (done.timings, done.failures);
        self.collected += 1;
        Ok(Some((done.frame, done.detections)))
    }

    /// The workers' time per role so far (thread time: it overlaps fusion and the other workers).
    pub fn timings(&self) -> RoleTimings {
        let mut t = RoleTimings::default();
        for w in &self.workers {
            t += w.timings;
        }
        t
    }

    /// Frames whose perception failed so far (each fused without detections).
    pub fn failures(&self) -> usize {
        self.workers.iter().map(|w| w.failures).sum()
    }

    /// `frames` perceived on the workers, in order, two frames per worker ahead of the caller.
    /// A source error ends the stream after the frames before it.
    pub fn perceive_in_order<'a, E>(
        &'a mut self,
        frames: impl Iterator<Item = Result<PosedFrame, E>> + 'a,
    ) -> impl Iterator<Item = PerceivedFrame> + 'a
    where
        E: Into<Box<dyn std::error::Error + Send + Sync>>,
    {
        let mut frames = frames.fuse();
        let mut source_error: Option<Box<dyn std::error::Error + Send + Sync>> = None;
        let mut stopped = false;
        std::iter::from_fn(move || {
            while !stopped && self.has_room() {
                match frames.next() {
                    Some(Ok(frame)) => {
                        if let Err(e) = self.submit(frame) {
                            stopped = true;
                            return Some(Err(e.into()));
                        }
                    }
                    Some(Err(e)) => {
                        source_error = Some(e.into());
                        stopped = true;
                    }
                    None => stopped = true,
                }
            }
            match self.collect(true) {
                Ok(Some(perceived)) => Some(Ok(perceived)),
                Ok(None) => source_error.take().map(Err),
                Err(e) => Some(Err(e.into())),
            }
        })
    }
}

impl Drop for PerceptionPool {
    /// Closes the job queues and waits for the workers to finish the frame in hand.
    fn drop(&mut self) {
        for w in &mut self.workers {
            w.jobs = None;
        }
        for w in &mut self.workers {
            // Unblock a worker waiting to hand over a result.
            while w.done.try_recv().is_ok() {}
            if let Some(h) = w.handle.take() {
                let _ = h.join();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use o3dsim_msgs::frame::Intrinsics;
    use synth::fixture::BoxRoom;

    fn intr() -> Intrinsics {
        Intrinsics { width: 160, height: 120, fx: 130.0, fy: 130.0, cx: 80.0, cy: 60.0 }
    }

    fn summary(dets: &[Detection]) -> Vec<(String, Option<u32>, usize)> {
        dets.iter().map(|d| (d.label.clone(), d.gt_instance_id, d.mask.bits.iter().filter(|b| **b).count())).collect()
    }

    #[test]
    fn a_pool_of_three_gives_every_frame_its_own_detections_in_frame_order() {
        let scene = BoxRoom::living_room(4);
        let frames: Vec<PosedFrame> = scene.frames(10, intr(), 0.0).collect();
        let mut one = FramePerception::exact_labels(scene.labels(), 50).expect("no model");
        let expected: Vec<_> = frames.iter().map(|f| (f.stamp_ns, summary(&one.perceive(f)))).collect();
        let workers = (0..3).map(|_| FramePerception::exact_labels(scene.labels(), 50).expect("no model")).collect();
        let mut pool = PerceptionPool::new(workers).expect("pool");
        assert_eq!(pool.workers(), 3);
        let got: Vec<_> = pool
            .perceive_in_order(frames.into_iter().map(Ok::<_, std::convert::Infallible>))
            .map(|r| r.map(|(f, d)| (f.stamp_ns, summary(&d))).expect("perceived"))
            .collect();
        assert_eq!(got, expected);
        assert!(got.iter().any(|(_, d)| !d.is_empty()), "the frames see objects");
        assert_eq!(pool.in_flight(), 0);
        assert!(pool.timings().total_ms > 0.0, "the workers' time is summed");
    }

    #[test]
    fn a_source_error_ends_the_stream_after_the_frames_before_it() {
        let scene = BoxRoom::living_room(2);
        let mut frames: Vec<Result<PosedFrame, String>> = scene.frames(4, intr(), 0.0).map(Ok).collect();
        frames.insert(2, Err("truncated bag".to_string()));
        let workers = (0..2).map(|_| FramePerception::exact_labels(scene.labels(), 50).expect("no model")).collect();
        let mut pool = PerceptionPool::new(workers).expect("pool");
        let out: Vec<Result<i64, String>> = pool
            .perceive_in_order(frames.into_iter())
            .map(|r| r.map(|(f, _)| f.stamp_ns).map_err(|e| e.to_string()))
            .collect();
        assert_eq!(out.len(), 3, "{out:?}");
        assert!(out[0].is_ok() && out[1].is_ok(), "{out:?}");
        assert_eq!(out[2], Err("truncated bag".to_string()));
    }

    #[test]
    fn labels_given_to_the_pool_reach_every_worker() {
        let scene = BoxRoom::living_room(3);
        let params = PerceptionParams { min_mask_px: 50, ..PerceptionParams::default() };
        let workers = (0..2)
            .map(|_| {
                FramePerception::from_params(params.clone(), PerceptionChoice::GroundTruth, LabelText::OneHot)
                    .expect("no model")
            })
            .collect();
        let mut pool = PerceptionPool::new(workers).expect("pool");
        assert!(pool.waits_for_labels());
        let (ids, labels): (Vec<u32>, Vec<String>) = scene.labels().into_iter().unzip();
        pool.add_labels(ids, labels);
        assert!(!pool.waits_for_labels() && pool.has_labels());
        for f in scene.frames(4, intr(), 0.0) {
            pool.submit(f).expect("submit");
        }
        let mut seen = 0;
        while let Some((_, dets)) = pool.collect(true).expect("collect") {
            assert!(dets.iter().all(|d| d.text.is_some()), "every worker knows the label table");
            seen += usize::from(!dets.is_empty());
        }
        assert_eq!(seen, 4, "both workers perceived with labels");
    }

    #[test]
    fn a_pool_needs_a_perception() {
        assert!(matches!(PerceptionPool::new(Vec::new()), Err(PoolError::NoWorker(_))));
    }
}
