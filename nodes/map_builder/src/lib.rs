//! map_builder: the 3D instance fusion of O3D-SIM (Open-Set 3D Semantic Instance Maps).
//!
//! Posed RGB-D frames plus per-frame 2D detections (label, mask, embeddings) become a map of
//! 3D object instances, written as an `.o3dsim` file ([`o3dsim_msgs::map::Map`]):
//!
//! 1. each detection's mask is back-projected with depth, voxel-downsampled and cleaned with
//!    DBSCAN ([`geometry`]);
//! 2. it joins the instance with the best semantic + volumetric similarity, or starts a new one
//!    ([`fusion::Fusion::add_frame`]);
//! 3. every few frames and at the end, overlapping instances are merged and weak ones dropped
//!    ([`fusion::Fusion::refine`]).
//!
//! [`build_map`] runs the whole thing over any frame source and any perception front end.

pub mod frontend;
pub mod fusion;
pub mod geometry;
pub mod keyframe;
pub mod online;
pub mod params;

pub use frontend::{FramePerception, LabelText, PerceivedFrame, PerceptionChoice, PerceptionPool, PoolError};
pub use fusion::{
    build_map, try_build_map, try_build_map_perceived, FrameReport, Fusion, FusionError, FusionStats, Progress,
};
pub use keyframe::KeyframeSelector;
pub use online::{OnlineBuilder, OnlineError, OnlineParams};
pub use params::{FusionParams, NnBackend, ParamsError};
/// The perception types the fusion consumes, re-exported so callers need no extra dependency.
pub use perception::types::{Detection, Mask};

use std::io::Read;
use std::path::Path;

/// The `ModelInfo` of a model file for the map header: `role` (`detector`, `dino`, `clip`,
/// `text`), `name`, and the sha256 of the file at `path` (read in 1 MiB chunks).
pub fn model_info_from_file(role: &str, name: &str, path: &Path) -> std::io::Result<o3dsim_msgs::map::ModelInfo> {
    use sha2::Digest;
    let mut file = std::fs::File::open(path)?;
    let mut hasher = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    let sha256 = hasher.finalize().iter().map(|b| format!("{b:02x}")).collect();
    Ok(o3dsim_msgs::map::ModelInfo { role: role.into(), name: name.into(), sha256: Some(sha256) })
}

/// Sets the embedding model name of every instance embedding from the header's models (by role
/// = space name), so each vector says which model produced it.
pub fn stamp_embedding_models(map: &mut o3dsim_msgs::map::Map) {
    let models: Vec<(String, String)> = map.header.models.iter().map(|m| (m.role.clone(), m.name.clone())).collect();
    for inst in &mut map.instances {
        for (space, emb) in inst.embeddings.iter_mut() {
            if let Some((_, name)) = models.iter().find(|(role, _)| role == space) {
                emb.model = name.clone();
            }
        }
    }
}
