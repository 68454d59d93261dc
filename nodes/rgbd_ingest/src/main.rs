//! `rgbd_ingest` node: Azure Kinect driver topics in, posed frames out (iceoryx2 service
//! `o3dsim/rgbd_frames`, and `o3dsim_msgs/RgbdFrame` on `~/frames` when `publish_rgbd_frame`).
//!
//! `rgbd_ingest --ros-args --params-file params/rgbd_ingest.yaml -r /rgb/image_raw:=/cam/rgb`

use rgbd_ingest::node::{run, IngestParams};
use rgbd_ingest::IngestTopics;

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, _rest) = o3dsim_kit::node::NodeCtx::from_env("rgbd_ingest")?;
    let params = IngestParams::from_ctx(&ctx)?;
    let topics = IngestTopics {
        color: "/rgb/image_raw".into(),
        color_compressed: "/rgb/image_raw/compressed".into(),
        depth: "/depth_to_rgb/image_raw".into(),
        depth_compressed: "/depth_to_rgb/image_raw/compressedDepth".into(),
        camera_info: "/rgb/camera_info".into(),
        tf: "/tf".into(),
        tf_static: "/tf_static".into(),
        instance_ids: "/semantic/instance_ids".into(),
    };
    run(&mut ctx, &topics, "~/frames", &params)?;
    Ok(())
}
