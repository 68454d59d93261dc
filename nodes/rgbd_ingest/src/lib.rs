//! rgbd_ingest: turns Azure-Kinect-style ROS 2 RGB-D streams (colour, registered depth,
//! camera_info, TF, optional ground-truth instance ids) into posed frames for the map builder.
//!
//! * [`sync::Synchronizer`]: ROS-free pairing, calibration and TF posing (unit-tested).
//! * [`bag::frames_from_bag`]: the same from a rosbag2 MCAP file, offline.
//! * [`compressed_depth`]: image_transport `compressedDepth` depth (PNG) decode and encode.
//! * [`node`]: the DDS node (`rgbd_ingest` binary) that publishes frames over iceoryx2
//!   ([`o3dsim_kit::frames`]) and optionally as `o3dsim_msgs/RgbdFrame` on DDS.

pub mod bag;
pub mod compressed_depth;
pub mod decode;
pub mod node;
pub mod sync;
pub mod undistort;
/// The TF buffer and robot pose (they live in the kit, shared with the goal-sending nodes).
pub use o3dsim_kit::tf;

pub use bag::{collect_frames, frames_from_bag, frames_from_bag_prefetched, BagFrames, PrefetchedFrames};
pub use sync::{IngestTopics, SyncConfig, SyncInput, SyncStats, Synchronizer, WarningKind};

/// Why ingestion stopped.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// The bag could not be read (truncated, corrupt, I/O).
    #[error(transparent)]
    Bag(#[from] o3dsim_kit::bag::BagError),
    /// The prefetch worker thread could not be started.
    #[error("bag prefetch thread did not start: {0}")]
    Prefetch(std::io::Error),
}
