//! `map_builder` node: O3D-SIM fusion online. Reads posed frames from the ingestion node over
//! iceoryx2 (same machine, zero copy), runs perception and fusion on each, and writes the map
//! atomically on shutdown (SIGINT/SIGTERM), every `save_every_frames` frames, and on request.
//!
//! | kind    | name                  | type                                                     |
//! |---------|-----------------------|----------------------------------------------------------|
//! | in      | iceoryx2 `iceoryx_service` | posed RGB-D frames from `rgbd_ingest`               |
//! | sub     | `/semantic/labels`    | `o3dsim_msgs/msg/LabelTable` (ground-truth mode; latched or volatile publishers) |
//! | sub     | `~/save`              | `std_msgs/msg/String`: a path; empty = `map_path`        |
//! | service | `~/save_map`          | `o3dsim_msgs/srv/SaveMap`: a path; empty = `map_path`    |
//!
//! A save request writes what the final save would write if the run stopped now (the final
//! refinement runs on a copy; building goes on). Parameters: the node's own keys and the fusion
//! thresholds, both in `params/map_builder.yaml`; perception in `perception_params_file`.
//!
//! `map_builder --ros-args --params-file params/map_builder.yaml -p map_path:=map.o3dsim`

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use map_builder::{Fusion, FusionParams};
use o3dsim_kit::frames::FrameSubscriber;
use o3dsim_kit::node::{NodeCtx, Ros};
use o3dsim_kit::qos;
use o3dsim_msgs::files::MapsDir;
use o3dsim_msgs::frame::PosedFrame;
use o3dsim_msgs::map::MapFileError;
use o3dsim_msgs::srv::{SaveMapRequest, SaveMapResponse};
use o3dsim_msgs::{LabelTable, MapSnapshot, StringMsg};
use perception::{DetectorKind, Perceiver, PerceptionParams};
use ros2_client::{Name, ServiceTypeName};

/// The node's own parameters (the fusion's are [`FusionParams`]).
#[derive(Debug, Clone)]
struct NodeParams {
    /// Where the map is written (final save, periodic saves, empty save requests).
    map_path: PathBuf,
    /// The only folder save requests may name files in ("" = the folder of `map_path`).
    maps_dir: String,
    /// Perception parameters (`perception: ros__parameters:`).
    perception_params_file: PathBuf,
    /// A separate fusion parameter file; empty = the node's own parameters.
    fusion_params_file: String,
    /// iceoryx2 service of the frames.
    iceoryx_service: String,
    /// Detections from the frames' instance ids and `/semantic/labels` instead of the networks.
    ground_truth: bool,
    /// Save every this many fused frames (0 = never).
    save_every_frames: u64,
    /// Hand the map to map_server (`/o3dsim/map_update`) every this many fused frames (0 = only
    /// on save requests and at the end).
    publish_every_frames: u64,
    /// Request/reply wire mapping of `~/save_map`.
    service_mapping: ros2_client::ServiceMapping,
    /// Ground-truth mode: frames held (oldest dropped beyond this) until the label table arrives.
    label_wait_frames: usize,
}

impl NodeParams {
    fn from_ctx(ctx: &NodeCtx) -> anyhow::Result<Self> {
        Ok(Self {
            map_path: PathBuf::from(ctx.param::<String>("map_path", "map.o3dsim".into())?),
            maps_dir: ctx.param("maps_dir", String::new())?,
            perception_params_file: PathBuf::from(
                ctx.param::<String>("perception_params_file", "params/perception.yaml".into())?,
            ),
            fusion_params_file: ctx.param("fusion_params_file", String::new())?,
            iceoryx_service: ctx.param("iceoryx_service", o3dsim_kit::frames::DEFAULT_SERVICE.to_string())?,
            ground_truth: ctx.param("ground_truth", false)?,
            save_every_frames: ctx.param("save_every_frames", 100u64)?,
            publish_every_frames: ctx.param("publish_every_frames", 10u64)?,
            service_mapping: ctx.service_mapping()?,
            label_wait_frames: ctx.param("label_wait_frames", 300usize)?,
        })
    }
}

/// Perception + fusion of the frames as they come.
struct Builder {
    perceiver: Perceiver,
    fusion: Fusion,
    ground_truth: bool,
    labels: HashMap<u32, String>,
    /// Ground-truth frames waiting for the label table.
    pending: VecDeque<PosedFrame>,
    label_wait_frames: usize,
    fused: u64,
    /// Frames whose camera barely moved since the last fused one are not perceived or fused.
    keyframes: map_builder::KeyframeSelector,
}

impl Builder {
    /// Fuses one frame (perception failures fuse it without detections, as the offline build).
    fn fuse(&mut self, f: &PosedFrame) {
        if !self.keyframes.keep(&f.world_from_camera) {
            tracing::debug!(stamp_ns = f.stamp_ns, skipped = self.keyframes.skipped(), "not a keyframe");
            return;
        }
        let (w, h) = (f.intrinsics.width, f.intrinsics.height);
        let dets = match (&f.instance_ids, self.ground_truth) {
            (Some(ids), true) => self.perceiver.perceive_ground_truth(ids, w, h, &self.labels),
            (None, true) => Ok(Vec::new()),
            (_, false) => self.perceiver.perceive(&f.color_rgb8, w, h, Some(&f.depth_m)),
        };
        let dets = dets.unwrap_or_else(|e| {
            tracing::warn!(stamp_ns = f.stamp_ns, "perception failed: {e}");
            Vec::new()
        });
        match self.fusion.add_frame(f, &dets) {
            Ok(r) => tracing::debug!(
                frame = r.frame_index,
                detections = r.detections,
                instances = r.instances,
                ms = r.fusion_ms,
                "fused"
            ),
            Err(e) => tracing::warn!("frame not fused: {e}"),
        }
        self.fused += 1;
    }

    /// Takes a received frame: fused now, or held while ground truth waits for its labels.
    fn take(&mut self, f: PosedFrame) {
        if self.ground_truth && self.labels.is_empty() {
            if self.pending.len() >= self.label_wait_frames.max(1) {
                tracing::warn!(
                    stamp_ns = self.pending.front().map(|p| p.stamp_ns),
                    "no /semantic/labels yet: oldest held frame dropped"
                );
                self.pending.pop_front();
            }
            self.pending.push_back(f);
            return;
        }
        self.flush_pending();
        self.fuse(&f);
    }

    /// Fuses the held frames (once labels are known, or at shutdown).
    fn flush_pending(&mut self) {
        if self.pending.is_empty() {
            return;
        }
        if self.labels.is_empty() {
            tracing::warn!(frames = self.pending.len(), "fusing frames without a ground-truth label table");
        }
        while let Some(f) = self.pending.pop_front() {
            self.fuse(&f);
        }
    }

    /// Writes what the final map would be now to the file a save request names (empty = the
    /// node's `map_path`; anything else must lie inside the maps folder); the reply names the
    /// file as requested and never the folder layout or temporary names.
    fn save(&self, maps: &MapsDir, requested: &str, default: &Path) -> SaveMapResponse {
        let requested = requested.trim();
        let shown = if requested.is_empty() { maps.display_name(default) } else { requested.to_string() };
        let path = if requested.is_empty() { Ok(default.to_path_buf()) } else { maps.resolve(requested) };
        let map = self.fusion.finished_snapshot();
        match path.map_err(MapFileError::from).and_then(|p| map.save_atomic(&p)) {
            Ok(()) => {
                tracing::info!(path = %shown, instances = map.instances.len(), frames = self.fused, "map saved");
                SaveMapResponse {
                    success: true,
                    message: format!("saved '{shown}' ({} instances, {} frames)", map.instances.len(), self.fused),
                }
            }
            Err(e) => {
                tracing::error!("saving the map refused or failed (previous file kept): {e}");
                SaveMapResponse { success: false, message: e.reply_reason(&shown) }
            }
        }
    }
}

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, _rest) = NodeCtx::from_env("map_builder")?;
    let np = NodeParams::from_ctx(&ctx)?;
    let maps =
        MapsDir::for_node(&np.maps_dir, &np.map_path).context("maps_dir (the folder save requests may write in)")?;
    let fusion_params = if np.fusion_params_file.is_empty() {
        FusionParams::from_block(ctx.params().nested(), "map_builder parameters")?
    } else {
        FusionParams::load(Path::new(&np.fusion_params_file))?
    };
    let mut pparams = PerceptionParams::from_yaml_file(&np.perception_params_file)
        .with_context(|| format!("reading {}", np.perception_params_file.display()))?;
    if np.ground_truth {
        pparams.detector = DetectorKind::GroundTruth;
    }
    let perceiver = Perceiver::from_params(pparams).context("loading perception models")?;
    let keyframes = map_builder::KeyframeSelector::from_params(&fusion_params);
    let mut builder = Builder {
        perceiver,
        keyframes,
        fusion: Fusion::new(fusion_params)?,
        ground_truth: np.ground_truth,
        labels: HashMap::new(),
        pending: VecDeque::new(),
        label_wait_frames: np.label_wait_frames,
        fused: 0,
    };

    // Latched publishers (a simulator) need a transient-local reader for the history; volatile
    // ones (a bag's recorded QoS) only match a volatile reader: take both.
    let labels_latched = ctx.subscription::<LabelTable>("/semantic/labels", qos::latched())?;
    let labels_volatile = ctx.subscription::<LabelTable>("/semantic/labels", qos::reliable())?;
    let save_sub = ctx.subscription::<StringMsg>("~/save", qos::reliable())?;
    let update_pub = ctx.publisher::<MapSnapshot>(o3dsim_kit::map_follow::UPDATE_TOPIC, qos::latched())?;
    let publish_update = |builder: &Builder| {
        let map = builder.fusion.finished_snapshot();
        match o3dsim_msgs::snapshot::snapshot_of(&map, 0, "map_builder", o3dsim_kit::frames::wall_ns()) {
            Ok(snap) => {
                if let Err(e) = update_pub.publish(snap) {
                    tracing::warn!("map update not published: {e:?}");
                }
            }
            Err(e) => tracing::warn!("map update not encoded: {e}"),
        }
    };
    let mapping = np.service_mapping;
    let service_name = ctx.resolve_topic("~/save_map");
    let name = Name::parse(&service_name).map_err(|e| anyhow::anyhow!("service name {service_name}: {e:?}"))?;
    let server = ctx
        .ros_node()
        .create_server::<Ros<SaveMapRequest>, Ros<SaveMapResponse>>(
            mapping,
            &name,
            &ServiceTypeName::new(o3dsim_msgs::srv::PACKAGE, "SaveMap"),
            qos::reliable(),
            qos::reliable(),
        )
        .map_err(|e| anyhow::anyhow!("creating service {service_name}: {e:?}"))?;
    let frames = FrameSubscriber::new(&np.iceoryx_service)?;
    let shutdown = ctx.shutdown().clone();
    let mut last_sequence: Option<u64> = None;
    tracing::info!(
        service = %np.iceoryx_service,
        map = %np.map_path.display(),
        ground_truth = np.ground_truth,
        save_service = %service_name,
        "map_builder running"
    );

    while !shutdown.requested() {
        for sub in [&labels_latched, &labels_volatile] {
            while let Ok(Some((t, _))) = sub.take() {
                tracing::info!(labels = t.ids.len(), "label table received");
                builder.labels.extend(t.ids.into_iter().zip(t.labels));
            }
        }
        if !builder.labels.is_empty() {
            builder.flush_pending();
        }
        while let Ok(Some((req, _))) = save_sub.take() {
            builder.save(&maps, &req.data, &np.map_path);
            publish_update(&builder);
        }
        loop {
            match server.receive_request() {
                Ok(Some((id, Ros(req)))) => {
                    let resp = builder.save(&maps, &req.path, &np.map_path);
                    publish_update(&builder);
                    if let Err(e) = server.send_response(id, Ros(resp)) {
                        tracing::warn!("save_map response not sent: {e:?}");
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("save_map request unreadable: {e:?}");
                    break;
                }
            }
        }
        let received = match frames.recv() {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!("bad frame on {}: {e}", np.iceoryx_service);
                continue;
            }
        };
        let Some(rf) = received else {
            shutdown.sleep(Duration::from_millis(5));
            continue;
        };
        if let Some(prev) = last_sequence {
            if rf.sequence > prev + 1 {
                tracing::warn!(
                    lost = rf.sequence - prev - 1,
                    "frames lost on the iceoryx2 channel (the map builder fell behind)"
                );
            }
        }
        last_sequence = Some(rf.sequence);
        let before = builder.fused;
        builder.take(rf.frame);
        if np.save_every_frames > 0 && builder.fused > before && builder.fused.is_multiple_of(np.save_every_frames) {
            builder.save(&maps, "", &np.map_path);
        }
        if np.publish_every_frames > 0
            && builder.fused > before
            && builder.fused.is_multiple_of(np.publish_every_frames)
        {
            publish_update(&builder);
        }
    }
    builder.flush_pending();
    let fused = builder.fused;
    let (map, stats) = builder.fusion.finish();
    map.save_atomic(&np.map_path).with_context(|| format!("saving {}", np.map_path.display()))?;
    tracing::info!(path = %np.map_path.display(), instances = map.instances.len(), frames = stats.frames, received = fused, "final map saved");
    Ok(())
}
