//! The ROS-free synchroniser: pairs colour and depth by stamp, attaches the latest camera
//! calibration, the ground-truth instance ids (if that stream exists) and the camera pose from
//! TF, and emits [`PosedFrame`]s. Bad input never panics: it is counted and logged at a
//! decreasing rate (see [`WarningKind`]).

use std::collections::{BTreeMap, VecDeque};

use o3dsim_msgs::frame::{Intrinsics, PosedFrame};
use o3dsim_msgs::{CameraInfo, CompressedImage, Image, TFMessage};

use crate::decode::{self, DecodeError};
use crate::tf::{TfBuffer, TfError};

/// Topic names the ingestion reads (Azure Kinect ROS driver names by default).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct IngestTopics {
    /// Raw colour image (`sensor_msgs/Image`).
    pub color: String,
    /// Compressed colour image (`sensor_msgs/CompressedImage`, jpeg/png).
    pub color_compressed: String,
    /// Depth registered to colour (`16UC1` mm or `32FC1` m).
    pub depth: String,
    /// The same depth as image_transport's `compressedDepth` (`sensor_msgs/CompressedImage`,
    /// PNG; see [`crate::compressed_depth`]).
    pub depth_compressed: String,
    /// Colour calibration.
    pub camera_info: String,
    /// Dynamic transforms.
    pub tf: String,
    /// Static transforms.
    pub tf_static: String,
    /// Optional ground-truth instance ids (`16UC1`/`32SC1`) from a simulator.
    pub instance_ids: String,
}

impl Default for IngestTopics {
    fn default() -> Self {
        Self {
            color: "/rgb/image_raw".into(),
            color_compressed: "/rgb/image_raw/compressed".into(),
            depth: "/depth_to_rgb/image_raw".into(),
            depth_compressed: "/depth_to_rgb/image_raw/compressedDepth".into(),
            camera_info: "/rgb/camera_info".into(),
            tf: "/tf".into(),
            tf_static: "/tf_static".into(),
            instance_ids: "/semantic/instance_ids".into(),
        }
    }
}

/// Synchroniser settings (the `rgbd_ingest` node reads them from its parameters).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SyncConfig {
    /// Frame the poses are expressed in.
    pub world_frame: String,
    /// Largest colour/depth (and instance-id) stamp difference that still pairs, ns.
    pub max_stamp_diff_ns: i64,
    /// Dynamic TF history kept, ns.
    pub tf_cache_ns: i64,
    /// A TF lookup may use the nearest sample this far outside the sampled range, ns.
    pub tf_tolerance_ns: i64,
    /// A `/tf` stamp this far behind the newest one clears the dynamic TF buffer, ns (bag loop).
    pub tf_backwards_reset_ns: i64,
    /// Unpaired images and pairs waiting for TF/calibration kept per queue before the oldest is
    /// dropped.
    pub queue_size: usize,
    /// Drop frames whose depth has no valid pixel.
    pub drop_empty_depth: bool,
    /// Frames need a camera pose from TF (fusion: map building, the node). When false
    /// (perception only), a pair TF cannot pose is still emitted, after the same wait, with
    /// `world_frame_id` = its camera frame and `world_from_camera` = identity (the camera's pose
    /// in its own frame) and counted in [`SyncStats::frames_unposed`].
    pub require_pose: bool,
    /// Undistort colour, depth and instance ids to the pinhole model of the camera matrix when
    /// the camera info has `plumb_bob`/`rational_polynomial` coefficients (an unrectified
    /// Azure Kinect colour camera); fusion back-projects with the pinhole model.
    pub undistort: bool,
    /// Topic names.
    pub topics: IngestTopics,
}

impl Default for SyncConfig {
    fn default() -> Self {
        Self {
            world_frame: "map".into(),
            max_stamp_diff_ns: 10_000_000,
            tf_cache_ns: 10_000_000_000,
            tf_tolerance_ns: 50_000_000,
            tf_backwards_reset_ns: 1_000_000_000,
            queue_size: 10,
            drop_empty_depth: true,
            require_pose: true,
            undistort: true,
            topics: IngestTopics::default(),
        }
    }
}

/// One decoded input message.
#[derive(Debug, Clone)]
pub enum SyncInput {
    /// Raw colour image.
    Color(Image),
    /// Compressed colour image.
    CompressedColor(CompressedImage),
    /// Registered depth image.
    Depth(Image),
    /// Registered depth image, image_transport `compressedDepth`.
    CompressedDepth(CompressedImage),
    /// Colour calibration.
    CameraInfo(CameraInfo),
    /// `/tf`.
    Tf(TFMessage),
    /// `/tf_static`.
    TfStatic(TFMessage),
    /// Ground-truth instance ids.
    InstanceIds(Image),
}

/// Kinds of bad input the synchroniser counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum WarningKind {
    /// Colour, depth or instance-id encoding not supported.
    UnknownEncoding,
    /// Image data/step/size inconsistent, or colour, depth, calibration sizes disagree.
    SizeMismatch,
    /// A compressed colour or `compressedDepth` image failed to decode.
    CodecError,
    /// A pair was dropped because no calibration had arrived.
    MissingCameraInfo,
    /// Calibration with zero or non-finite focal length.
    BadCameraInfo,
    /// A pair was dropped because TF could not give the camera pose.
    TfMissing,
    /// A TF transform with NaN or a zero quaternion.
    InvalidTransform,
    /// An image stamp went backwards: queues were reset (bag loop).
    StampBackwards,
    /// A second image with the same stamp on one stream.
    DuplicateStamp,
    /// A colour image with no depth within the tolerance (or the converse), dropped.
    Unpaired,
    /// Depth with no valid pixel, dropped.
    EmptyDepth,
    /// A dynamic TF stamp went back: the dynamic TF buffer was cleared.
    TfReset,
    /// Instance ids stream present but no id image matched a frame.
    InstanceIdsMissing,
    /// A message that did not decode as its type.
    BadMessage,
}

impl WarningKind {
    /// Stable snake_case name for logs and stats.
    pub fn as_str(self) -> &'static str {
        match self {
            WarningKind::UnknownEncoding => "unknown_encoding",
            WarningKind::SizeMismatch => "size_mismatch",
            WarningKind::CodecError => "codec_error",
            WarningKind::MissingCameraInfo => "missing_camera_info",
            WarningKind::BadCameraInfo => "bad_camera_info",
            WarningKind::TfMissing => "tf_missing",
            WarningKind::InvalidTransform => "invalid_transform",
            WarningKind::StampBackwards => "stamp_backwards",
            WarningKind::DuplicateStamp => "duplicate_stamp",
            WarningKind::Unpaired => "unpaired",
            WarningKind::EmptyDepth => "empty_depth",
            WarningKind::TfReset => "tf_reset",
            WarningKind::InstanceIdsMissing => "instance_ids_missing",
            WarningKind::BadMessage => "bad_message",
        }
    }
}

/// Counters of what the synchroniser did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SyncStats {
    /// Colour images received.
    pub color_in: u64,
    /// Depth images received.
    pub depth_in: u64,
    /// Frames emitted.
    pub frames_out: u64,
    /// Frames emitted without a pose (only with [`SyncConfig::require_pose`] off).
    pub frames_unposed: u64,
    /// Warnings by kind.
    pub warnings: BTreeMap<WarningKind, u64>,
}

impl SyncStats {
    /// Count of one warning kind.
    pub fn warning(&self, kind: WarningKind) -> u64 {
        self.warnings.get(&kind).copied().unwrap_or(0)
    }
    /// Sum of all warnings.
    pub fn total_warnings(&self) -> u64 {
        self.warnings.values().sum()
    }
}

#[derive(Debug, Clone)]
enum Color {
    Raw(Image),
    Compressed(CompressedImage),
}

impl Color {
    fn stamp_ns(&self) -> i64 {
        match self {
            Color::Raw(i) => i.header.stamp.as_nanos(),
            Color::Compressed(i) => i.header.stamp.as_nanos(),
        }
    }
    fn frame_id(&self) -> &str {
        match self {
            Color::Raw(i) => &i.header.frame_id,
            Color::Compressed(i) => &i.header.frame_id,
        }
    }
}

#[derive(Debug, Clone)]
enum Depth {
    Raw(Image),
    Compressed(CompressedImage),
}

impl Depth {
    fn stamp_ns(&self) -> i64 {
        match self {
            Depth::Raw(i) => i.header.stamp.as_nanos(),
            Depth::Compressed(i) => i.header.stamp.as_nanos(),
        }
    }
}

/// A colour/depth pair waiting for its pose, calibration or instance ids.
#[derive(Debug, Clone)]
struct Pair {
    color: Color,
    depth: Depth,
}

/// Pairs colour and depth by stamp and poses them from TF; see the module docs.
#[derive(Debug)]
pub struct Synchronizer {
    cfg: SyncConfig,
    tf: TfBuffer,
    colors: VecDeque<Color>,
    depths: VecDeque<Depth>,
    ids: VecDeque<Image>,
    ids_seen: bool,
    pairs: VecDeque<Pair>,
    camera_info: Option<CameraInfo>,
    /// The remap of the current camera info, when it has distortion to undo.
    undistorter: Option<crate::undistort::Undistorter>,
    last_color_ns: Option<i64>,
    last_depth_ns: Option<i64>,
    last_ids_ns: Option<i64>,
    stats: SyncStats,
}

/// Logs a warning on its 1st, 2nd, 4th, 8th... occurrence so that a stream of bad input does
/// not flood the log, and counts every one.
fn warn(stats: &mut SyncStats, kind: WarningKind, detail: &dyn std::fmt::Display) {
    let n = stats.warnings.entry(kind).or_insert(0);
    *n += 1;
    if n.is_power_of_two() {
        tracing::warn!(kind = kind.as_str(), count = *n, "{detail}");
    }
}

fn decode_warning(e: &DecodeError) -> WarningKind {
    match e {
        DecodeError::UnknownEncoding(_) => WarningKind::UnknownEncoding,
        DecodeError::BadSize { .. } | DecodeError::UnexpectedSize { .. } | DecodeError::TooLarge { .. } => {
            WarningKind::SizeMismatch
        }
        DecodeError::Codec { .. } => WarningKind::CodecError,
    }
}

impl Synchronizer {
    /// A synchroniser with empty queues and TF buffer.
    pub fn new(cfg: SyncConfig) -> Self {
        let tf = TfBuffer::new(cfg.tf_cache_ns, cfg.tf_tolerance_ns, cfg.tf_backwards_reset_ns);
        Self {
            cfg,
            tf,
            colors: VecDeque::new(),
            depths: VecDeque::new(),
            ids: VecDeque::new(),
            ids_seen: false,
            pairs: VecDeque::new(),
            camera_info: None,
            undistorter: None,
            last_color_ns: None,
            last_depth_ns: None,
            last_ids_ns: None,
            stats: SyncStats::default(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &SyncConfig {
        &self.cfg
    }

    /// Counters so far.
    pub fn stats(&self) -> &SyncStats {
        &self.stats
    }

    /// The TF buffer (for nodes that also need other transforms).
    pub fn tf(&self) -> &TfBuffer {
        &self.tf
    }

    /// Counts a warning raised by the caller (e.g. a message that did not decode).
    pub fn count_warning(&mut self, kind: WarningKind, detail: &dyn std::fmt::Display) {
        warn(&mut self.stats, kind, detail);
    }

    /// Clears image queues and pending pairs (keeps TF and calibration).
    pub fn reset_images(&mut self) {
        self.colors.clear();
        self.depths.clear();
        self.ids.clear();
        self.pairs.clear();
        self.last_color_ns = None;
        self.last_depth_ns = None;
        self.last_ids_ns = None;
    }

    /// Clears everything but static transforms and counters (a restart of the input).
    pub fn reset(&mut self) {
        self.reset_images();
        self.tf.clear_dynamic();
    }

    /// Feeds one message; returns the frames that became complete.
    pub fn push(&mut self, input: SyncInput) -> Vec<PosedFrame> {
        match input {
            SyncInput::Color(i) => self.push_color(Color::Raw(i)),
            SyncInput::CompressedColor(i) => self.push_color(Color::Compressed(i)),
            SyncInput::Depth(d) => self.push_depth(Depth::Raw(d)),
            SyncInput::CompressedDepth(d) => self.push_depth(Depth::Compressed(d)),
            SyncInput::InstanceIds(i) => {
                self.ids_seen = true;
                let s = i.header.stamp.as_nanos();
                if self.check_order(s, Stream::Ids) {
                    self.ids.push_back(i);
                    while self.ids.len() > self.cfg.queue_size * 2 {
                        self.ids.pop_front();
                    }
                }
            }
            SyncInput::CameraInfo(ci) => {
                let [fx, fy, cx, cy] = ci.fx_fy_cx_cy();
                if [fx, fy, cx, cy].iter().all(|v| v.is_finite())
                    && fx > 0.0
                    && fy > 0.0
                    && ci.width > 0
                    && ci.height > 0
                {
                    self.camera_info = Some(ci);
                } else {
                    warn(
                        &mut self.stats,
                        WarningKind::BadCameraInfo,
                        &format_args!("camera_info with fx={fx} fy={fy} {}x{}", ci.width, ci.height),
                    );
                }
            }
            SyncInput::Tf(m) => self.push_tf(&m, false),
            SyncInput::TfStatic(m) => self.push_tf(&m, true),
        }
        self.pair_up(false);
        self.emit_ready(false)
    }

    /// End of input (end of a bag): pairs what can be paired, emits what TF allows within the
    /// tolerance, and drops the rest with counted warnings.
    pub fn finish(&mut self) -> Vec<PosedFrame> {
        self.pair_up(true);
        let out = self.emit_ready(true);
        let unpaired = self.colors.len() + self.depths.len();
        for _ in 0..unpaired {
            warn(&mut self.stats, WarningKind::Unpaired, &"image without a partner at end of input");
        }
        self.colors.clear();
        self.depths.clear();
        out
    }

    fn push_tf(&mut self, m: &TFMessage, is_static: bool) {
        let r = self.tf.insert(m, is_static);
        for _ in 0..r.invalid {
            warn(&mut self.stats, WarningKind::InvalidTransform, &"transform with NaN or zero quaternion skipped");
        }
        if r.reset {
            warn(&mut self.stats, WarningKind::TfReset, &"/tf stamp went back: dynamic TF buffer cleared (bag loop?)");
        }
    }

    fn push_depth(&mut self, d: Depth) {
        self.stats.depth_in += 1;
        if self.check_order(d.stamp_ns(), Stream::Depth) {
            self.depths.push_back(d);
            self.trim();
        }
    }

    fn push_color(&mut self, c: Color) {
        self.stats.color_in += 1;
        if self.check_order(c.stamp_ns(), Stream::Color) {
            self.colors.push_back(c);
            self.trim();
        }
    }

    /// Returns false for a duplicate; resets the image queues when a stamp goes backwards.
    fn check_order(&mut self, stamp_ns: i64, stream: Stream) -> bool {
        let last = match stream {
            Stream::Color => &mut self.last_color_ns,
            Stream::Depth => &mut self.last_depth_ns,
            Stream::Ids => &mut self.last_ids_ns,
        };
        match *last {
            Some(l) if stamp_ns == l => {
                warn(
                    &mut self.stats,
                    WarningKind::DuplicateStamp,
                    &format_args!("{stream:?} image with a repeated stamp {stamp_ns} ns dropped"),
                );
                false
            }
            Some(l) if stamp_ns < l => {
                warn(
                    &mut self.stats,
                    WarningKind::StampBackwards,
                    &format_args!("{stream:?} stamp went back from {l} to {stamp_ns} ns: synchroniser reset"),
                );
                self.reset_images();
                // TF of the previous pass lies in the future of the new stamps: drop it (TF that
                // already arrived for the new pass is kept).
                self.tf.drop_dynamic_after(stamp_ns + self.cfg.tf_backwards_reset_ns);
                match stream {
                    Stream::Color => self.last_color_ns = Some(stamp_ns),
                    Stream::Depth => self.last_depth_ns = Some(stamp_ns),
                    Stream::Ids => self.last_ids_ns = Some(stamp_ns),
                }
                true
            }
            _ => {
                *last = Some(stamp_ns);
                true
            }
        }
    }

    fn trim(&mut self) {
        let cap = self.cfg.queue_size.max(1);
        while self.colors.len() > cap {
            self.colors.pop_front();
            warn(&mut self.stats, WarningKind::Unpaired, &"colour image without depth dropped (queue full)");
        }
        while self.depths.len() > cap {
            self.depths.pop_front();
            warn(&mut self.stats, WarningKind::Unpaired, &"depth image without colour dropped (queue full)");
        }
    }

    /// Matches queued colour and depth images, oldest first.
    fn pair_up(&mut self, force: bool) {
        let tol = self.cfg.max_stamp_diff_ns;
        while let Some(c) = self.colors.front() {
            let cs = c.stamp_ns();
            // Depth images too old for this colour (and so for every later one) are dropped.
            while self.depths.front().is_some_and(|d| d.stamp_ns() < cs - tol) {
                self.depths.pop_front();
                warn(&mut self.stats, WarningKind::Unpaired, &"depth image without colour dropped");
            }
            let best = self
                .depths
                .iter()
                .enumerate()
                .filter(|(_, d)| (d.stamp_ns() - cs).abs() <= tol)
                .min_by_key(|(_, d)| (d.stamp_ns() - cs).abs())
                .map(|(i, _)| i);
            match best {
                Some(i) => {
                    // A closer depth may still come only if the chosen one is older than cs.
                    let ds = self.depths[i].stamp_ns();
                    let later_exists = self.depths.iter().any(|d| d.stamp_ns() > cs);
                    if ds < cs && !later_exists && self.colors.len() == 1 && !force {
                        break; // wait for a possibly better match
                    }
                    let Some(depth) = self.depths.remove(i) else { break };
                    let Some(color) = self.colors.pop_front() else { break };
                    self.pairs.push_back(Pair { color, depth });
                }
                None => {
                    if force || self.depths.iter().any(|d| d.stamp_ns() > cs + tol) {
                        self.colors.pop_front();
                        warn(
                            &mut self.stats,
                            WarningKind::Unpaired,
                            &format_args!("colour image at {cs} ns has no depth within {tol} ns, dropped"),
                        );
                    } else {
                        break;
                    }
                }
            }
        }
    }

    /// Counts why a pending pair could not be completed.
    fn drop_pair_reason(&mut self, p: &Pair) {
        if self.camera_info.is_none() {
            warn(&mut self.stats, WarningKind::MissingCameraInfo, &"frame dropped: no camera_info received");
            return;
        }
        let s = p.color.stamp_ns();
        match self.tf.lookup(&self.cfg.world_frame, p.color.frame_id(), s) {
            Err(e) => warn(&mut self.stats, WarningKind::TfMissing, &format_args!("frame at {s} ns dropped: {e}")),
            Ok(_) => warn(
                &mut self.stats,
                WarningKind::InstanceIdsMissing,
                &format_args!("frame at {s} ns dropped: no instance ids"),
            ),
        }
    }

    /// Emits pairs whose pose, calibration and instance ids are available, in order. With
    /// `flush`, pairs that cannot complete are dropped instead of kept waiting.
    fn emit_ready(&mut self, flush: bool) -> Vec<PosedFrame> {
        let mut out = Vec::new();
        let cap = self.cfg.queue_size.max(1);
        while let Some(p) = self.pairs.front() {
            let s = p.color.stamp_ns();
            // Waiting is over at the end of input or when too many pairs wait.
            let force = flush || self.pairs.len() > cap;
            if self.camera_info.is_none() {
                if force {
                    if let Some(p) = self.pairs.pop_front() {
                        self.drop_pair_reason(&p);
                    }
                    continue;
                }
                break;
            }
            // Normally wait for TF at or after the stamp; when forced, accept the nearest sample
            // within the tolerance.
            let future_tol = if force { self.cfg.tf_tolerance_ns } else { 0 };
            // `None`: no pose, and none will come (emitted unposed when poses are optional).
            let pose = match self.tf.lookup_with(&self.cfg.world_frame, p.color.frame_id(), s, future_tol) {
                Ok(pose) => Some(pose),
                Err(TfError::TooOld { .. }) if !self.cfg.require_pose => None,
                Err(TfError::TooOld { .. }) => {
                    if let Some(p) = self.pairs.pop_front() {
                        self.drop_pair_reason(&p);
                    }
                    continue;
                }
                Err(_) if !force => break,
                Err(_) if !self.cfg.require_pose => None,
                Err(_) => {
                    if let Some(p) = self.pairs.pop_front() {
                        self.drop_pair_reason(&p);
                    }
                    continue;
                }
            };
            // Instance ids: wait while the stream exists and may still deliver this stamp.
            let tol = self.cfg.max_stamp_diff_ns;
            while self.ids.front().is_some_and(|i| i.header.stamp.as_nanos() < s - tol) {
                self.ids.pop_front();
            }
            let ids_img = self.ids.iter().position(|i| (i.header.stamp.as_nanos() - s).abs() <= tol);
            if ids_img.is_none() && self.ids_seen && !force && self.ids.is_empty() {
                break;
            }
            let Some(p) = self.pairs.pop_front() else { break };
            let ids = ids_img.and_then(|i| self.ids.remove(i));
            if ids_img.is_none() && self.ids_seen {
                warn(
                    &mut self.stats,
                    WarningKind::InstanceIdsMissing,
                    &format_args!("no instance ids for frame at {s} ns"),
                );
            }
            if let Some(frame) = self.build(p, pose, ids) {
                self.stats.frames_out += 1;
                if pose.is_none() {
                    self.stats.frames_unposed += 1;
                }
                out.push(frame);
            }
        }
        out
    }

    /// Converts a complete pair; `None` (counted) when its pixels are unusable. Without a pose
    /// the frame is expressed in its own camera frame (identity).
    fn build(&mut self, p: Pair, pose: Option<nalgebra::Isometry3<f64>>, ids: Option<Image>) -> Option<PosedFrame> {
        let stamp_ns = p.color.stamp_ns();
        let camera_frame_id = p.color.frame_id().trim_start_matches('/').to_string();
        // Every image must have the calibration's size: checked before anything is decoded.
        let expected = self.camera_info.as_ref().map(|ci| (ci.width, ci.height));
        let rgb = match &p.color {
            Color::Raw(i) => decode::color_to_rgb8(i, expected),
            Color::Compressed(i) => decode::compressed_to_rgb8(i, expected),
        };
        let rgb = match rgb {
            Ok(r) => r,
            Err(e) => {
                warn(&mut self.stats, decode_warning(&e), &format_args!("colour at {stamp_ns} ns: {e}"));
                return None;
            }
        };
        let depth = match &p.depth {
            Depth::Raw(d) => decode::depth_to_m(d, expected).map(|m| (d.width, d.height, m)),
            Depth::Compressed(d) => {
                crate::compressed_depth::compressed_depth_to_m(d, expected).map(|m| (m.width, m.height, m.data))
            }
        };
        let (depth_width, depth_height, depth_m) = match depth {
            Ok(d) => d,
            Err(e) => {
                let hint = if matches!(e, DecodeError::UnexpectedSize { .. }) { " (use depth_to_rgb)" } else { "" };
                warn(&mut self.stats, decode_warning(&e), &format_args!("depth at {stamp_ns} ns: {e}{hint}"));
                return None;
            }
        };
        if (depth_width, depth_height) != (rgb.width, rgb.height) {
            warn(
                &mut self.stats,
                WarningKind::SizeMismatch,
                &format_args!(
                    "depth {}x{} is not registered to colour {}x{} (use depth_to_rgb)",
                    depth_width, depth_height, rgb.width, rgb.height
                ),
            );
            return None;
        }
        let ci = self.camera_info.as_ref()?;
        if (ci.width, ci.height) != (rgb.width, rgb.height) {
            let msg =
                format!("camera_info {}x{} does not match colour {}x{}", ci.width, ci.height, rgb.width, rgb.height);
            warn(&mut self.stats, WarningKind::SizeMismatch, &msg);
            return None;
        }
        let [fx, fy, cx, cy] = ci.fx_fy_cx_cy();
        if self.cfg.drop_empty_depth && !depth_m.iter().any(|d| *d > 0.0) {
            warn(
                &mut self.stats,
                WarningKind::EmptyDepth,
                &format_args!("depth at {stamp_ns} ns has no valid pixel, dropped"),
            );
            return None;
        }
        let instance_ids = match ids {
            None => None,
            Some(img) => match decode::instance_ids(&img, expected) {
                Ok(v) if (img.width, img.height) == (rgb.width, rgb.height) => Some(v),
                Ok(_) => {
                    warn(
                        &mut self.stats,
                        WarningKind::SizeMismatch,
                        &format_args!("instance ids {}x{} do not match colour", img.width, img.height),
                    );
                    None
                }
                Err(e) => {
                    warn(&mut self.stats, decode_warning(&e), &format_args!("instance ids at {stamp_ns} ns: {e}"));
                    None
                }
            },
        };
        let (world_frame_id, world_from_camera) = match pose {
            Some(pose) => (self.cfg.world_frame.clone(), pose),
            None => (camera_frame_id.clone(), nalgebra::Isometry3::identity()),
        };
        let (mut color_rgb8, mut depth_m, mut instance_ids) = (rgb.data, depth_m, instance_ids);
        if self.cfg.undistort {
            let ci = ci.clone();
            if let Some(u) = self.undistorter_for(&ci) {
                color_rgb8 = u.color_rgb8(&color_rgb8);
                depth_m = u.depth_m(&depth_m);
                instance_ids = instance_ids.map(|ids| u.instance_ids(&ids));
            }
        }
        Some(PosedFrame {
            stamp_ns,
            camera_frame_id,
            world_frame_id,
            intrinsics: Intrinsics { width: rgb.width, height: rgb.height, fx, fy, cx, cy },
            color_rgb8,
            depth_m,
            world_from_camera,
            instance_ids,
        })
    }

    /// The remap for `ci` (built once per calibration); `None` for pinhole images, and for a
    /// model it cannot undo (warned, images used as they are).
    fn undistorter_for(&mut self, ci: &CameraInfo) -> Option<&crate::undistort::Undistorter> {
        /// Rays farther than this from the axis on the z = 1 plane (~63 degrees) are left out:
        /// fitted models fold back beyond the field of view.
        const MAX_RADIUS: f64 = 2.0;
        if !self.undistorter.as_ref().is_some_and(|u| u.fits(ci)) {
            self.undistorter = match crate::undistort::Undistorter::from_camera_info(ci, MAX_RADIUS) {
                Ok(u) => {
                    if u.is_some() {
                        tracing::info!(model = %ci.distortion_model, "undistorting images to the pinhole model");
                    }
                    u
                }
                Err(e) => {
                    warn(&mut self.stats, WarningKind::BadCameraInfo, &format_args!("{e}: images used as pinhole"));
                    None
                }
            };
        }
        self.undistorter.as_ref()
    }
}

#[derive(Debug, Clone, Copy)]
enum Stream {
    Color,
    Depth,
    Ids,
}

#[cfg(test)]
mod tests {
    use super::*;
    use o3dsim_msgs::Header;

    const W: u32 = 4;
    const H: u32 = 3;

    fn image(stamp_ns: i64, encoding: &str, bytes_per_px: u32) -> Image {
        let data = vec![7u8; (W * H * bytes_per_px) as usize];
        let header = Header::new(stamp_ns, "rgb_camera_link");
        Image { header, width: W, height: H, encoding: encoding.into(), is_bigendian: 0, step: W * bytes_per_px, data }
    }

    /// Feeds `n` colour/depth pairs with a calibration but no TF; returns the frames emitted.
    fn run_unposed(cfg: SyncConfig, n: i64) -> (Vec<PosedFrame>, SyncStats) {
        let mut s = Synchronizer::new(cfg);
        s.push(SyncInput::CameraInfo(CameraInfo::pinhole(Header::new(0, "rgb_camera_link"), W, H, 5.0, 5.0, 2.0, 1.5)));
        let mut out = Vec::new();
        for i in 0..n {
            let stamp = 1_000_000_000 + i * 33_000_000;
            out.extend(s.push(SyncInput::Color(image(stamp, "rgb8", 3))));
            out.extend(s.push(SyncInput::Depth(image(stamp, "16UC1", 2))));
        }
        out.extend(s.finish());
        (out, s.stats().clone())
    }

    #[test]
    fn unposed_frames_are_emitted_only_when_poses_are_optional() {
        // More pairs than the queue holds: the overflow releases them as well as the end of input.
        let optional = SyncConfig { require_pose: false, ..SyncConfig::default() };
        let (frames, stats) = run_unposed(optional.clone(), 15);
        assert_eq!(frames.len(), 15, "{stats:?}");
        assert_eq!((stats.frames_unposed, stats.warning(WarningKind::TfMissing)), (15, 0));
        let stamps: Vec<i64> = frames.iter().map(|f| f.stamp_ns).collect();
        assert!(stamps.windows(2).all(|w| w[0] < w[1]), "in order: {stamps:?}");
        for f in &frames {
            assert_eq!(f.world_frame_id, f.camera_frame_id, "expressed in its own camera frame");
            assert_eq!(f.world_from_camera, nalgebra::Isometry3::identity());
        }
        // With a pose, the same frame is posed in `map`.
        let mut s = Synchronizer::new(optional);
        s.push(SyncInput::CameraInfo(CameraInfo::pinhole(Header::new(0, "rgb_camera_link"), W, H, 5.0, 5.0, 2.0, 1.5)));
        let tf = o3dsim_msgs::TransformStamped {
            header: Header::new(0, "map"),
            child_frame_id: "rgb_camera_link".into(),
            transform: crate::tf::msg_from_isometry(&nalgebra::Isometry3::translation(1.0, 0.0, 0.0)),
        };
        s.push(SyncInput::TfStatic(TFMessage { transforms: vec![tf] }));
        s.push(SyncInput::Color(image(5, "rgb8", 3)));
        let mut posed = s.push(SyncInput::Depth(image(5, "16UC1", 2)));
        posed.extend(s.finish());
        assert_eq!(posed.len(), 1);
        assert_eq!((posed[0].world_frame_id.as_str(), posed[0].world_from_camera.translation.x), ("map", 1.0));
        assert_eq!(s.stats().frames_unposed, 0);

        // Poses required (map building): every frame dropped, and the reason names the options.
        let required = SyncConfig::default();
        let (frames, stats) = run_unposed(required.clone(), 3);
        assert!(frames.is_empty());
        assert_eq!((stats.frames_unposed, stats.warning(WarningKind::TfMissing)), (0, 3));
        let why = crate::bag::no_frames_reason(&stats, &required, &[]);
        assert!(why.contains("3 x no camera pose from TF"), "{why}");
        for option in ["--static-pose", "--trajectory", "--tf-from"] {
            assert!(why.contains(option), "{why}");
        }
    }
}
