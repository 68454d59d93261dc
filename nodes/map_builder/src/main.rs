//! `map_builder` node: O3D-SIM fusion online. Reads posed frames from the ingestion node over
//! iceoryx2 (same machine, zero copy), runs perception and fusion on each, and writes the map
//! atomically on shutdown (SIGINT/SIGTERM), every `save_every_frames` frames, and on request
//! (`~/save`, std_msgs/String with a path; empty = `map_path`).
//!
//! `map_builder --ros-args --params-file params/map_builder.yaml -p map_path:=map.o3dsim`

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use map_builder::{Fusion, FusionParams};
use o3dsim_kit::frames::FrameSubscriber;
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::qos;
use o3dsim_msgs::{LabelTable, StringMsg};
use perception::{DetectorKind, PerceptionParams, Perceiver};

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, _rest) = NodeCtx::from_env("map_builder")?;
    let map_path = PathBuf::from(ctx.param::<String>("map_path", "map.o3dsim".into())?);
    let params_file: String = ctx.param("fusion_params_file", "params/map_builder.yaml".into())?;
    let perception_file: String = ctx.param("perception_params_file", "params/perception.yaml".into())?;
    let service: String = ctx.param("iceoryx_service", "o3dsim/rgbd_frames".into())?;
    let ground_truth: bool = ctx.param("ground_truth", false)?;
    let save_every: u64 = ctx.param("save_every_frames", 100u64)?;

    let fusion_params = if std::path::Path::new(&params_file).is_file() { FusionParams::load(std::path::Path::new(&params_file))? } else { FusionParams::default() };
    let mut pparams = PerceptionParams::from_yaml_file(std::path::Path::new(&perception_file)).with_context(|| format!("reading {perception_file}"))?;
    if ground_truth {
        pparams.detector = DetectorKind::GroundTruth;
    }
    let perceiver = Perceiver::from_params(pparams).context("loading perception models")?;
    let mut fusion = Fusion::new(fusion_params)?;
    let labels_sub = ctx.subscription::<LabelTable>("/semantic/labels", qos::latched())?;
    let save_sub = ctx.subscription::<StringMsg>("~/save", qos::reliable())?;
    let frames = FrameSubscriber::new(&service)?;
    let shutdown = ctx.shutdown().clone();
    let mut labels: HashMap<u32, String> = HashMap::new();
    let mut fused = 0u64;
    tracing::info!(service = %service, map = %map_path.display(), ground_truth, "map_builder running");

    let save = |fusion: &Fusion, path: &std::path::Path| match fusion.snapshot().save_atomic(path) {
        Ok(()) => tracing::info!(path = %path.display(), instances = fusion.instances().len(), "map saved"),
        Err(e) => tracing::error!("saving the map failed (previous file kept): {e}"),
    };
    while !shutdown.requested() {
        while let Ok(Some((t, _))) = labels_sub.take() {
            labels.extend(t.ids.into_iter().zip(t.labels));
        }
        while let Ok(Some((req, _))) = save_sub.take() {
            let path = if req.data.trim().is_empty() { map_path.clone() } else { PathBuf::from(req.data.trim()) };
            save(&fusion, &path);
        }
        let received = match frames.recv() {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!("bad frame on {service}: {e}");
                continue;
            }
        };
        let Some(rf) = received else {
            shutdown.sleep(Duration::from_millis(5));
            continue;
        };
        let f = rf.frame;
        let (w, h) = (f.intrinsics.width, f.intrinsics.height);
        let dets = match (&f.instance_ids, ground_truth) {
            (Some(ids), true) => perceiver.perceive_ground_truth(ids, w, h, &labels),
            (None, true) => Ok(Vec::new()),
            (_, false) => perceiver.perceive(&f.color_rgb8, w, h, Some(&f.depth_m)),
        };
        let dets = dets.unwrap_or_else(|e| {
            tracing::warn!(stamp_ns = f.stamp_ns, "perception failed: {e}");
            Vec::new()
        });
        match fusion.add_frame(&f, &dets) {
            Ok(r) => tracing::debug!(frame = r.frame_index, detections = r.detections, instances = r.instances, ms = r.fusion_ms, "fused"),
            Err(e) => tracing::warn!("frame not fused: {e}"),
        }
        fused += 1;
        if save_every > 0 && fused % save_every == 0 {
            save(&fusion, &map_path);
        }
    }
    let (map, stats) = fusion.finish();
    map.save_atomic(&map_path).with_context(|| format!("saving {}", map_path.display()))?;
    tracing::info!(path = %map_path.display(), instances = map.instances.len(), frames = stats.frames, "final map saved");
    Ok(())
}
