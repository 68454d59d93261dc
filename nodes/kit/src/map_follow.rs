//! Following the one map owner: map_server publishes every map it serves, whole and versioned,
//! on [`SNAPSHOT_TOPIC`] (latched); clip_query, goal_planner and llm_bridge take the newest
//! version from there between requests, so a reload or a map the robot is building now reaches
//! them without a restart. The online map_builder hands its map to map_server on [`UPDATE_TOPIC`].

use std::path::Path;
use std::sync::Arc;

use o3dsim_msgs::map::Map;
use o3dsim_msgs::snapshot::{map_of, sha256_hex, MapVersion};
use o3dsim_msgs::MapSnapshot;
use tracing::{info, warn};

use crate::node::{NodeCtx, NodeError, Subscription};
use crate::qos;

/// Where map_server publishes the map it serves (`o3dsim_msgs/msg/MapSnapshot`, latched).
pub const SNAPSHOT_TOPIC: &str = "/o3dsim/map_snapshot";
/// Where the online map_builder hands its map to map_server (`o3dsim_msgs/msg/MapSnapshot`).
pub const UPDATE_TOPIC: &str = "/o3dsim/map_update";

/// The served map's newest version, as a query node sees it.
pub struct MapFollower {
    sub: Subscription<MapSnapshot>,
    version: Option<u64>,
}

impl MapFollower {
    /// Subscribes to the served map (transient local: a node started late gets the current one).
    pub fn new(ctx: &mut NodeCtx) -> Result<Self, NodeError> {
        Ok(Self { sub: ctx.subscription::<MapSnapshot>(SNAPSHOT_TOPIC, qos::latched())?, version: None })
    }

    /// The version in use (None before the first one).
    pub fn version(&self) -> Option<u64> {
        self.version
    }

    /// Marks `version` as in use (a map loaded from a file at start is version 0, so any
    /// served map replaces it).
    pub fn set_version(&mut self, version: u64) {
        self.version = Some(version);
    }

    /// The newest snapshot received since the last call that is newer than the one in use,
    /// checked (sha256, full map validation) and decoded. Damaged ones are logged and skipped;
    /// the map in use stays.
    pub fn poll(&mut self) -> Option<MapVersion> {
        let mut newest: Option<MapSnapshot> = None;
        loop {
            match self.sub.take() {
                Ok(Some((s, _))) => {
                    if newest.as_ref().is_none_or(|n| s.version > n.version) {
                        newest = Some(s);
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    warn!("map snapshot unreadable: {e:?}");
                    break;
                }
            }
        }
        let snap = newest?;
        if self.version.is_some_and(|v| snap.version <= v) {
            return None;
        }
        match map_of(&snap) {
            Ok(v) => {
                info!(version = v.version, source = %v.source, instances = v.map.instances.len(), "following the served map");
                self.version = Some(v.version);
                Some(v)
            }
            Err(e) => {
                warn!(version = snap.version, error = %e, "served map refused; keeping the map in use");
                None
            }
        }
    }
}

/// A map read from a file at start (standalone use without map_server), as version 0: the
/// first map map_server serves replaces it.
pub fn version_from_file(path: &Path) -> Result<MapVersion, o3dsim_msgs::map::MapFileError> {
    let bytes = o3dsim_msgs::files::read_regular(path, o3dsim_msgs::map::MAX_MAP_FILE_BYTES)?;
    let map = Map::from_bytes(&bytes, path)?;
    Ok(MapVersion { version: 0, sha256: sha256_hex(&bytes), source: path.display().to_string(), map: Arc::new(map) })
}
