//! Maps on the wire: a [`MapSnapshot`] carries one version of the whole `.o3dsim` file with its
//! sha256, so the map owner (map_server) can serve it and every query node can follow it.

use std::path::Path;
use std::sync::Arc;

use sha2::Digest;

use crate::map::{Map, MapFileError};
use crate::ros::{Header, MapSnapshot};

/// Why a snapshot could not be turned back into a map.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The bytes do not hash to the announced sha256 (a damaged or forged message).
    #[error(
        "map snapshot {version} from '{source_name}': sha256 mismatch (announced {announced}, computed {computed})"
    )]
    HashMismatch {
        /// The snapshot's version.
        version: u64,
        /// Its source.
        source_name: String,
        /// The sha256 it announced.
        announced: String,
        /// The sha256 of its data.
        computed: String,
    },
    /// The bytes are not a valid map file.
    #[error(transparent)]
    Map(#[from] MapFileError),
}

/// Lower-case hex sha256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// One served version of the map, decoded: what query nodes swap in between commands.
#[derive(Debug, Clone)]
pub struct MapVersion {
    /// The owner's version counter.
    pub version: u64,
    /// sha256 of the map file bytes.
    pub sha256: String,
    /// Where it came from.
    pub source: String,
    /// The map.
    pub map: Arc<Map>,
}

/// Encodes `map` as a snapshot message with `version` and `source` at `stamp_ns`.
pub fn snapshot_of(map: &Map, version: u64, source: &str, stamp_ns: i64) -> Result<MapSnapshot, MapFileError> {
    let data = map.to_bytes(Path::new(source))?;
    Ok(snapshot_of_bytes(data, map.instances.len(), &map.header.frame_id, version, source, stamp_ns))
}

/// A snapshot message of already encoded map bytes.
pub fn snapshot_of_bytes(
    data: Vec<u8>,
    num_instances: usize,
    frame_id: &str,
    version: u64,
    source: &str,
    stamp_ns: i64,
) -> MapSnapshot {
    MapSnapshot {
        header: Header::new(stamp_ns, frame_id.to_string()),
        version,
        sha256: sha256_hex(&data),
        source: source.to_string(),
        num_instances: u32::try_from(num_instances).unwrap_or(u32::MAX),
        data,
    }
}

/// Checks a snapshot's hash and decodes its map (fully validated, as a map file is).
pub fn map_of(snapshot: &MapSnapshot) -> Result<MapVersion, SnapshotError> {
    let computed = sha256_hex(&snapshot.data);
    if !computed.eq_ignore_ascii_case(&snapshot.sha256) {
        return Err(SnapshotError::HashMismatch {
            version: snapshot.version,
            source_name: snapshot.source.clone(),
            announced: snapshot.sha256.clone(),
            computed,
        });
    }
    let map = Map::from_bytes(&snapshot.data, Path::new(&snapshot.source))?;
    Ok(MapVersion { version: snapshot.version, sha256: computed, source: snapshot.source.clone(), map: Arc::new(map) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshots_round_trip_through_cdr_and_refuse_damage() {
        let map = Map::default();
        let snap = snapshot_of(&map, 7, "room.o3dsim", 5).unwrap();
        let wire = crate::encode(&snap).unwrap();
        let back: MapSnapshot = crate::decode(&wire).unwrap();
        let v = map_of(&back).unwrap();
        assert_eq!((v.version, v.source.as_str(), v.map.instances.len()), (7, "room.o3dsim", 0));
        assert_eq!(v.sha256, sha256_hex(&snap.data));
        let mut bad = back.clone();
        let n = bad.data.len();
        bad.data[n - 1] ^= 1;
        assert!(matches!(map_of(&bad), Err(SnapshotError::HashMismatch { .. })));
        bad.sha256 = sha256_hex(&bad.data);
        assert!(
            matches!(map_of(&bad), Err(SnapshotError::Map(_))),
            "a consistent hash of a corrupt map is still refused"
        );
    }
}
