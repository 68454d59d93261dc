//! Offline ingestion: posed frames straight from a rosbag2 MCAP file, no DDS involved.

use o3dsim_kit::bag::{BagReader, RawMessage};
use o3dsim_msgs::frame::PosedFrame;
use o3dsim_msgs::{CameraInfo, CompressedImage, Image, RosMessage, TFMessage};

use crate::sync::{IngestTopics, SyncConfig, SyncInput, SyncStats, Synchronizer, WarningKind};
use crate::IngestError;

/// Decodes one raw bag (or DDS) message into a synchroniser input, by topic and type name.
/// `Ok(None)` for topics ingestion does not use.
pub fn input_from_raw(
    topics: &IngestTopics,
    topic: &str,
    type_name: &str,
    cdr: &[u8],
) -> Result<Option<SyncInput>, o3dsim_msgs::CdrError> {
    let is = |t: &str| !t.is_empty() && t == topic;
    Ok(Some(if is(&topics.color) || is(&topics.color_compressed) {
        if type_name == CompressedImage::TYPE_NAME {
            SyncInput::CompressedColor(o3dsim_msgs::decode(cdr)?)
        } else {
            SyncInput::Color(o3dsim_msgs::decode::<Image>(cdr)?)
        }
    } else if is(&topics.depth) || is(&topics.depth_compressed) {
        if type_name == CompressedImage::TYPE_NAME {
            SyncInput::CompressedDepth(o3dsim_msgs::decode(cdr)?)
        } else {
            SyncInput::Depth(o3dsim_msgs::decode::<Image>(cdr)?)
        }
    } else if is(&topics.camera_info) {
        SyncInput::CameraInfo(o3dsim_msgs::decode::<CameraInfo>(cdr)?)
    } else if is(&topics.tf_static) {
        SyncInput::TfStatic(o3dsim_msgs::decode::<TFMessage>(cdr)?)
    } else if is(&topics.tf) {
        SyncInput::Tf(o3dsim_msgs::decode::<TFMessage>(cdr)?)
    } else if is(&topics.instance_ids) {
        SyncInput::InstanceIds(o3dsim_msgs::decode(cdr)?)
    } else {
        return Ok(None);
    }))
}

/// Streaming iterator of the posed frames of a bag; see [`frames_from_bag`].
pub struct BagFrames<'a> {
    messages: Box<dyn Iterator<Item = Result<RawMessage, o3dsim_kit::bag::BagError>> + 'a>,
    sync: Synchronizer,
    ready: std::collections::VecDeque<PosedFrame>,
    done: bool,
}

impl BagFrames<'_> {
    /// Synchroniser counters so far (complete once the iterator is exhausted).
    pub fn stats(&self) -> &SyncStats {
        self.sync.stats()
    }
}

impl Iterator for BagFrames<'_> {
    type Item = Result<PosedFrame, IngestError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(f) = self.ready.pop_front() {
                return Some(Ok(f));
            }
            if self.done {
                return None;
            }
            match self.messages.next() {
                None => {
                    self.done = true;
                    self.ready.extend(self.sync.finish());
                }
                Some(Err(e)) => {
                    self.done = true;
                    return Some(Err(IngestError::Bag(e)));
                }
                Some(Ok(m)) => match input_from_raw(&self.sync.config().topics, &m.topic, &m.type_name, &m.data) {
                    Ok(Some(input)) => self.ready.extend(self.sync.push(input)),
                    Ok(None) => {}
                    Err(e) => self
                        .sync
                        .count_warning(WarningKind::BadMessage, &format_args!("{} ({}): {e}", m.topic, m.type_name)),
                },
            }
        }
    }
}

/// Posed frames of a bag in stamp order, streamed (one decoded frame in memory at a time plus
/// the synchroniser's queues). Default topics are the Azure Kinect driver's; a broken bag ends
/// the iteration with an [`IngestError::Bag`] item after every frame before the break.
pub fn frames_from_bag<'a>(bag: &'a BagReader, cfg: &SyncConfig) -> BagFrames<'a> {
    BagFrames {
        messages: Box::new(bag.messages()),
        sync: Synchronizer::new(cfg.clone()),
        ready: Default::default(),
        done: false,
    }
}

/// One message of the prefetch worker: a frame (or the error that ended the stream) with the
/// synchroniser's counters after it, or the end with the final counters.
enum Prefetched {
    Frame(Result<PosedFrame, IngestError>, SyncStats),
    Done(SyncStats),
}

/// [`frames_from_bag`] read and decoded ahead on a worker thread: while the caller perceives and
/// fuses frame n, the worker reads, decompresses and decodes frames n+1..n+`depth` into a
/// bounded queue (at most `depth` decoded frames wait, plus the one being decoded). Same items
/// in the same order as [`frames_from_bag`]; dropping the iterator early stops the worker.
pub struct PrefetchedFrames {
    rx: Option<std::sync::mpsc::Receiver<Prefetched>>,
    worker: Option<std::thread::JoinHandle<()>>,
    stats: SyncStats,
}

impl PrefetchedFrames {
    /// Synchroniser counters of the frames handed out so far (complete once exhausted).
    pub fn stats(&self) -> &SyncStats {
        &self.stats
    }

    /// Waits for the worker; re-raises its panic, if it had one, on the caller's thread.
    fn join_worker(&mut self) {
        self.rx = None;
        if let Some(w) = self.worker.take() {
            if let Err(panic) = w.join() {
                std::panic::resume_unwind(panic);
            }
        }
    }
}

impl Iterator for PrefetchedFrames {
    type Item = Result<PosedFrame, IngestError>;

    fn next(&mut self) -> Option<Self::Item> {
        match self.rx.as_ref()?.recv() {
            Ok(Prefetched::Frame(item, stats)) => {
                self.stats = stats;
                Some(item)
            }
            Ok(Prefetched::Done(stats)) => {
                self.stats = stats;
                self.join_worker();
                None
            }
            // The worker ended without `Done`: it panicked (re-raised here).
            Err(_) => {
                self.join_worker();
                None
            }
        }
    }
}

impl Drop for PrefetchedFrames {
    fn drop(&mut self) {
        // Closing the queue first makes a worker blocked on a full queue return.
        self.rx = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

/// [`frames_from_bag`] with the reading and decoding on a worker thread, `depth` frames ahead
/// (bounded memory: `depth` + 1 decoded frames at most; 0 is taken as 1). See [`PrefetchedFrames`].
pub fn frames_from_bag_prefetched(bag: &BagReader, cfg: &SyncConfig, depth: usize) -> PrefetchedFrames {
    let (tx, rx) = std::sync::mpsc::sync_channel(depth.max(1));
    let bag = bag.clone();
    let cfg = cfg.clone();
    let spawned = std::thread::Builder::new().name("bag-prefetch".into()).spawn(move || {
        let mut frames = frames_from_bag(&bag, &cfg);
        while let Some(item) = frames.next() {
            let failed = item.is_err();
            if tx.send(Prefetched::Frame(item, frames.stats().clone())).is_err() || failed {
                break;
            }
        }
        let _ = tx.send(Prefetched::Done(frames.stats().clone()));
    });
    match spawned {
        Ok(worker) => PrefetchedFrames { rx: Some(rx), worker: Some(worker), stats: SyncStats::default() },
        Err(e) => {
            // No thread to be had: the stream is that one error.
            let (tx, rx) = std::sync::mpsc::sync_channel(2);
            let _ = tx.send(Prefetched::Frame(Err(IngestError::Prefetch(e)), SyncStats::default()));
            let _ = tx.send(Prefetched::Done(SyncStats::default()));
            PrefetchedFrames { rx: Some(rx), worker: None, stats: SyncStats::default() }
        }
    }
}

/// Every posed frame of a bag, collected, with the synchroniser's counters.
pub fn collect_frames(bag: &BagReader, cfg: &SyncConfig) -> Result<(Vec<PosedFrame>, SyncStats), IngestError> {
    let mut it = frames_from_bag(bag, cfg);
    let mut out = Vec::new();
    for f in it.by_ref() {
        out.push(f?);
    }
    Ok((out, it.stats().clone()))
}

/// How a recording without poses (an Azure Kinect `.mkv`, a folder without a trajectory) gets
/// one: the `o3dsim bag import` options, named where map building finds no pose.
pub const POSE_HINT: &str = "a recording without poses gets them at import: `o3dsim bag import SOURCE -o BAG` with \
     `--static-pose x,y,z,roll,pitch,yaw` (a fixed camera: camera_base in map), `--trajectory FILE` (TUM or Redwood \
     .log) or `--tf-from BAG` (/tf and /tf_static of another recording of the run)";

/// Why a bag gave no posed frame, in words a user can act on: the RGB-D topics looked for and
/// the topics the bag has when images are missing, else each reason frames were dropped (no
/// pose from TF, no calibration, empty depth, sizes) with its count; no pose names the import
/// options that give one ([`POSE_HINT`]).
pub fn no_frames_reason(stats: &SyncStats, cfg: &SyncConfig, bag_topics: &[String]) -> String {
    let t = &cfg.topics;
    if stats.color_in == 0 || stats.depth_in == 0 {
        let missing = match (stats.color_in, stats.depth_in) {
            (0, 0) => "no colour and no depth images",
            (0, _) => "no colour images",
            _ => "no depth images",
        };
        let found = if bag_topics.is_empty() { "none".to_string() } else { bag_topics.join(", ") };
        return format!(
            "{missing}: looked for colour on {} or {}, depth on {} or {}; the bag has: {found}",
            t.color, t.color_compressed, t.depth, t.depth_compressed
        );
    }
    let mut reasons: Vec<String> = stats
        .warnings
        .iter()
        .map(|(kind, n)| {
            let why = match kind {
                WarningKind::TfMissing => {
                    let (world, tf, tf_static) = (&cfg.world_frame, &t.tf, &t.tf_static);
                    let why = format!("no camera pose from TF ({world} → camera frame on {tf} / {tf_static})");
                    if cfg.require_pose {
                        format!("{why}; {POSE_HINT}")
                    } else {
                        why
                    }
                }
                WarningKind::InvalidTransform => "TF transforms with NaN or a zero quaternion".into(),
                WarningKind::MissingCameraInfo => format!("no calibration on {}", t.camera_info),
                WarningKind::BadCameraInfo => "calibration with zero or non-finite focal length".into(),
                WarningKind::EmptyDepth => "depth with no valid pixel (all zero or NaN)".into(),
                WarningKind::SizeMismatch => "image, depth and calibration sizes disagree".into(),
                WarningKind::Unpaired => "colour without depth within the stamp tolerance (or the converse)".into(),
                other => format!("{other:?}"),
            };
            format!("{n} x {why}")
        })
        .collect();
    if reasons.is_empty() {
        reasons.push("no colour/depth pair completed".into());
    }
    format!("{} colour and {} depth images but no usable frame: {}", stats.color_in, stats.depth_in, reasons.join("; "))
}
