//! `map_builder` node: O3D-SIM fusion online. Reads posed frames from the ingestion node over
//! iceoryx2 (same machine, zero copy), runs perception (on `workers` threads of
//! perception.yaml, beside the fusion thread) and fusion on each, and writes the map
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

use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use map_builder::{FramePerception, FusionParams, LabelText, OnlineBuilder, OnlineParams, PerceptionChoice};
use o3dsim_kit::frames::FrameSubscriber;
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::qos;
use o3dsim_kit::serve::Service;
use o3dsim_msgs::files::MapsDir;
use o3dsim_msgs::srv::{SaveMapRequest, SaveMapResponse};
use o3dsim_msgs::{LabelTable, MapSnapshot, StringMsg};
use perception::PerceptionParams;

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, _rest) = NodeCtx::from_env("map_builder")?;
    let np: OnlineParams = ctx.typed_params().context("params/map_builder.yaml")?;
    let iceoryx_service: String = ctx.param("iceoryx_service", o3dsim_kit::frames::DEFAULT_SERVICE.to_string())?;
    let maps =
        MapsDir::for_node(&np.maps_dir, &np.map_path).context("maps_dir (the folder save requests may write in)")?;
    let fusion_params = if np.fusion_params_file.is_empty() {
        FusionParams::from_block(ctx.params().nested(), "map_builder parameters")?
    } else {
        FusionParams::load(Path::new(&np.fusion_params_file))?
    };
    let pparams = PerceptionParams::from_yaml_file(&np.perception_params_file)
        .with_context(|| format!("reading {}", np.perception_params_file.display()))?;
    let choice = if np.ground_truth { PerceptionChoice::GroundTruth } else { PerceptionChoice::Networks };
    let perceptions = FramePerception::workers(&pparams, choice, LabelText::Encoder, pparams.workers)
        .context("loading perception models")?;
    let mut builder = OnlineBuilder::new(perceptions, fusion_params, np.label_wait_frames)?;

    // Latched publishers (a simulator) need a transient-local reader for the history; volatile
    // ones (a bag's recorded QoS) only match a volatile reader: take both.
    let labels_latched = ctx.subscription::<LabelTable>("/semantic/labels", qos::latched())?;
    let labels_volatile = ctx.subscription::<LabelTable>("/semantic/labels", qos::reliable())?;
    let save_sub = ctx.subscription::<StringMsg>("~/save", qos::reliable())?;
    let update_pub = ctx.publisher::<MapSnapshot>(o3dsim_kit::map_follow::UPDATE_TOPIC, qos::latched())?;
    let clock = ctx.clock();
    let publish_update = |builder: &OnlineBuilder| {
        let map = builder.snapshot();
        match o3dsim_msgs::snapshot::snapshot_of(&map, 0, "map_builder", clock.now_ns()) {
            Ok(snap) => {
                if let Err(e) = update_pub.publish(snap) {
                    tracing::warn!("map update not published: {e:?}");
                }
            }
            Err(e) => tracing::warn!("map update not encoded: {e}"),
        }
    };
    // The periodic save and map update, when the frames just fused reached their counts.
    let saves_and_updates = |builder: &OnlineBuilder| {
        if builder.due(np.save_every_frames) {
            builder.save(&maps, "", &np.map_path);
        }
        if builder.due(np.publish_every_frames) {
            publish_update(builder);
        }
    };
    let server = Service::<SaveMapRequest, SaveMapResponse>::create(
        &mut ctx,
        "~/save_map",
        o3dsim_msgs::srv::PACKAGE,
        "SaveMap",
    )?;
    let frames = FrameSubscriber::new(&iceoryx_service)?;
    let shutdown = ctx.shutdown().clone();
    let mut last_sequence: Option<u64> = None;
    tracing::info!(
        service = %iceoryx_service,
        map = %np.map_path.display(),
        ground_truth = np.ground_truth,
        save_service = %server.name(),
        "map_builder running"
    );

    while !shutdown.requested() {
        for sub in [&labels_latched, &labels_volatile] {
            while let Ok(Some((t, _))) = sub.take() {
                builder.add_labels(t.ids, t.labels);
            }
        }
        while let Ok(Some((req, _))) = save_sub.take() {
            builder.save(&maps, &req.data, &np.map_path);
            publish_update(&builder);
        }
        if server.serve(|req| builder.save(&maps, &req.path, &np.map_path)) > 0 {
            publish_update(&builder);
        }
        let received = match frames.recv() {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!("bad frame on {}: {e}", iceoryx_service);
                continue;
            }
        };
        let Some(rf) = received else {
            // Nothing new: fuse what the perception workers finished meanwhile.
            if builder.poll() {
                saves_and_updates(&builder);
            }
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
        if builder.take(rf.frame) {
            saves_and_updates(&builder);
        }
    }
    builder.flush_pending();
    builder.drain();
    let fused = builder.fused();
    let (map, stats) = builder.finish();
    map.save_atomic(&np.map_path).with_context(|| format!("saving {}", np.map_path.display()))?;
    tracing::info!(path = %np.map_path.display(), instances = map.instances.len(), frames = stats.frames, received = fused, "final map saved");
    Ok(())
}
