//! The `.o3dsim` map file: one self-describing, versioned, checksummed binary file holding the
//! 3D semantic instance map (instances with points, boxes, embeddings, labels) and the voxelised
//! scene cloud. Shared by every consumer (map builder, map server, query, goal planner).
//!
//! Layout (all integers little-endian; see `docs/map_format.md`):
//!
//! ```text
//! prelude (32 bytes): magic "\x89O3DSIM\n" | major u16 | minor u16 | flags u32
//!                     | body_len u64 | body_crc32 u32 | reserved u32
//! body (body_len bytes), a sequence of sections: tag [u8;4] | flags u32 | len u64 | payload
//!   "HEAD": JSON [`MapHeader`]          (required)
//!   "INST": postcard `Vec<MapInstance>` (required)
//!   "SCEN": postcard [`SceneCloud`]     (required)
//!   "TRAJ": postcard `Vec<TrajectoryPose>` (1.1+, optional: absent = no trajectory)
//!   "FREE": postcard [`FreeSpaceGrid`]  (1.1+, optional: absent = no ray-carved free space)
//!   unknown tags are skipped (minor versions only add sections or optional JSON fields).
//! ```

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The 8 magic bytes that start every map file (PNG-style: a high byte, the name, a newline).
pub const MAGIC: [u8; 8] = *b"\x89O3DSIM\n";
/// Major format version written by this code; a reader rejects any other major version.
pub const FORMAT_MAJOR: u16 = 1;
/// Minor format version written by this code; newer minors stay readable (additive only).
/// 1.1 added the sensor trajectory (`TRAJ`) and the observed free space (`FREE`); 1.0 files
/// read with neither.
pub const FORMAT_MINOR: u16 = 1;
/// Size of the fixed prelude in bytes.
pub const PRELUDE_LEN: usize = 32;
/// Size of a section header (tag, flags, length) in bytes.
pub const SECTION_HEADER_LEN: usize = 16;
/// Conventional file extension (without the dot).
pub const FILE_EXTENSION: &str = "o3dsim";

const TAG_HEAD: [u8; 4] = *b"HEAD";
const TAG_INST: [u8; 4] = *b"INST";
const TAG_SCEN: [u8; 4] = *b"SCEN";
const TAG_TRAJ: [u8; 4] = *b"TRAJ";
const TAG_FREE: [u8; 4] = *b"FREE";

/// Everything that can go wrong reading or writing a map file; each variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum MapFileError {
    /// The file could not be opened, read, written, synced or renamed.
    #[error("{path}: I/O error: {source}")]
    Io {
        /// The map file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The first 8 bytes are not the o3dsim magic: not a map file.
    #[error("{path}: not an o3dsim map file (bad magic {found:02x?}, expected {expected:02x?})", expected = MAGIC)]
    BadMagic {
        /// The map file.
        path: PathBuf,
        /// The bytes found.
        found: Vec<u8>,
    },
    /// The file's major format version is not the one this reader understands.
    #[error(
        "{path}: map format version {major}.{minor} is not supported (this reader supports {supported}.x); \
         rebuild the map with this o3dsim or upgrade the reader",
        supported = FORMAT_MAJOR
    )]
    UnsupportedVersion {
        /// The map file.
        path: PathBuf,
        /// Major version found.
        major: u16,
        /// Minor version found.
        minor: u16,
    },
    /// The file ends before the prelude or the body announced by it.
    #[error("{path}: truncated map file: expected {expected} bytes, found {actual}")]
    Truncated {
        /// The map file.
        path: PathBuf,
        /// Bytes the prelude announces (or the prelude's size).
        expected: u64,
        /// Bytes present.
        actual: u64,
    },
    /// The body's crc32 does not match the one stored in the prelude: the file is corrupt.
    #[error("{path}: checksum mismatch (stored crc32 {stored:08x}, computed {computed:08x}): the map file is corrupt")]
    ChecksumMismatch {
        /// The map file.
        path: PathBuf,
        /// crc32 stored in the prelude.
        stored: u32,
        /// crc32 computed over the body.
        computed: u32,
    },
    /// A section is missing, malformed or inconsistent.
    #[error("{path}: malformed map file, section {section}: {reason}")]
    Malformed {
        /// The map file.
        path: PathBuf,
        /// The section tag (or `body`).
        section: String,
        /// What is wrong.
        reason: String,
    },
    /// The map could not be encoded (should not happen for valid maps).
    #[error("{path}: cannot encode map section {section}: {reason}")]
    Encode {
        /// The map file.
        path: PathBuf,
        /// The section tag.
        section: String,
        /// Encoder message.
        reason: String,
    },
    /// The target or source was refused by the file rules (not a regular file, an input, too
    /// large, outside the maps folder).
    #[error(transparent)]
    File(crate::files::FileError),
}

impl From<crate::files::FileError> for MapFileError {
    fn from(e: crate::files::FileError) -> Self {
        match e {
            crate::files::FileError::Io { path, source } => MapFileError::Io { path, source },
            other => MapFileError::File(other),
        }
    }
}

/// Largest map file [`MapFile::load`] reads (bytes): far above any room map, small enough that a
/// wrong path cannot exhaust memory.
pub const MAX_MAP_FILE_BYTES: u64 = 1 << 30;

impl MapFileError {
    /// What went wrong in a few words, without paths or file content: for replies to remote
    /// requesters (a DDS `load_map` call must not learn the bytes of a file it named).
    pub fn reply_reason(&self, name: &str) -> String {
        match self {
            MapFileError::Io { source, .. } => {
                crate::files::FileError::Io { path: PathBuf::new(), source: std::io::Error::new(source.kind(), "") }
                    .reply_reason(name)
            }
            MapFileError::BadMagic { .. } => format!("'{name}' is not an o3dsim map file"),
            MapFileError::UnsupportedVersion { major, minor, .. } => {
                format!("'{name}' has map format {major}.{minor}, this reader supports {FORMAT_MAJOR}.x")
            }
            MapFileError::Truncated { .. } => format!("'{name}' is a truncated map file"),
            MapFileError::ChecksumMismatch { .. } => format!("'{name}' is corrupt (checksum mismatch)"),
            MapFileError::Malformed { section, .. } => format!("'{name}' is corrupt (section {section})"),
            MapFileError::Encode { section, .. } => format!("map section {section} could not be encoded"),
            MapFileError::File(e) => e.reply_reason(name),
        }
    }
}

/// A model whose outputs went into the map (detector, embedders), so consumers can check that
/// their query embeddings live in the same space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// What the model does here: `detector`, or the embedding space it fills (`dino`, `clip`, `text`).
    pub role: String,
    /// Model name, e.g. `ViT-B-32` or `centernet_resnet50`.
    pub name: String,
    /// Lower-case hex sha256 of the weights file, when known.
    #[serde(default)]
    pub sha256: Option<String>,
}

/// When, how and from what the map was built.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CreationInfo {
    /// Creation time, seconds since the Unix epoch.
    pub created_unix_s: i64,
    /// Program and version that wrote the map, e.g. `o3dsim 0.1.0`.
    pub tool: String,
    /// Where the frames came from (bag path, `synthetic`, ...).
    pub source: String,
    /// Frames fused.
    pub frames: u64,
    /// Detections seen (before filtering).
    #[serde(default)]
    pub detections: u64,
}

/// The self-describing header (stored as JSON in the `HEAD` section).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapHeader {
    /// Format version major of the file this header was read from (set from the prelude).
    #[serde(skip, default = "default_major")]
    pub format_major: u16,
    /// Format version minor of the file this header was read from (set from the prelude).
    #[serde(skip, default = "default_minor")]
    pub format_minor: u16,
    /// Frame every coordinate is expressed in (`map`).
    pub frame_id: String,
    /// World up axis (`z`, REP 103).
    pub up_axis: String,
    /// Voxel size of the instance clouds, m.
    pub voxel_size_m: f32,
    /// Models used to build the map.
    pub models: Vec<ModelInfo>,
    /// Creation info.
    pub created: CreationInfo,
    /// Fusion parameters used (free-form JSON, for provenance).
    #[serde(default)]
    pub params: serde_json::Value,
}

fn default_major() -> u16 {
    FORMAT_MAJOR
}
fn default_minor() -> u16 {
    FORMAT_MINOR
}

impl Default for MapHeader {
    fn default() -> Self {
        Self {
            format_major: FORMAT_MAJOR,
            format_minor: FORMAT_MINOR,
            frame_id: "map".into(),
            up_axis: "z".into(),
            voxel_size_m: 0.025,
            models: Vec::new(),
            created: CreationInfo::default(),
            params: serde_json::Value::Null,
        }
    }
}

/// An axis-aligned box in the map frame, m.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Aabb3 {
    /// Minimum corner, m.
    pub min_m: [f32; 3],
    /// Maximum corner, m.
    pub max_m: [f32; 3],
}

impl Aabb3 {
    /// Centre of the box, m.
    pub fn center_m(&self) -> [f32; 3] {
        std::array::from_fn(|k| 0.5 * (self.min_m[k] + self.max_m[k]))
    }
    /// Full side lengths, m.
    pub fn size_m(&self) -> [f32; 3] {
        std::array::from_fn(|k| self.max_m[k] - self.min_m[k])
    }
}

/// A gravity-aligned oriented box: rotated about the world up axis (z) only.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Obb3 {
    /// Box centre, m.
    pub center_m: [f32; 3],
    /// Half side lengths along the box's own x, y (after yaw) and world z, m.
    pub half_extents_m: [f32; 3],
    /// Rotation of the box's x axis about world +z, radians.
    pub yaw_rad: f32,
}

impl Obb3 {
    /// The four footprint corners (x, y) in counter-clockwise order, m.
    pub fn footprint_m(&self) -> [[f32; 2]; 4] {
        let (s, c) = self.yaw_rad.sin_cos();
        let [hx, hy, _] = self.half_extents_m;
        let [cx, cy, _] = self.center_m;
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(u, v): (f32, f32)| {
            let (lx, ly) = (u * hx, v * hy);
            [cx + c * lx - s * ly, cy + s * lx + c * ly]
        })
    }
    /// Full side lengths, m.
    pub fn size_m(&self) -> [f32; 3] {
        self.half_extents_m.map(|h| 2.0 * h)
    }
}

/// An embedding vector of one instance in one space, with the model that made it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Embedding {
    /// Model name (matches a [`ModelInfo::name`]).
    pub model: String,
    /// L2-normalised vector.
    pub vector: Vec<f32>,
}

/// One detection fused into an instance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DetectionSource {
    /// Index of the frame in the input sequence.
    pub frame_index: u32,
    /// Stamp of the frame, ns.
    pub stamp_ns: i64,
    /// Index of the detection within its frame.
    pub detection_index: u32,
    /// Detector score.
    pub score: f32,
}

/// One object instance of the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapInstance {
    /// Instance id, unique and stable within the file.
    pub id: u32,
    /// Most voted label.
    pub label: String,
    /// Votes per label over the fused detections.
    pub label_histogram: BTreeMap<String, u32>,
    /// Detections fused into this instance.
    pub num_detections: u32,
    /// Voxel-downsampled points in the map frame, m.
    pub points_m: Vec<[f32; 3]>,
    /// Colour per point, RGB8.
    pub colors_rgb8: Vec<[u8; 3]>,
    /// Mean of the points, m.
    pub centroid_m: [f32; 3],
    /// Axis-aligned box.
    pub aabb: Aabb3,
    /// Gravity-aligned oriented box.
    pub obb: Obb3,
    /// Embeddings by space name (`dino`, `clip`, `text`).
    pub embeddings: BTreeMap<String, Embedding>,
    /// The detections fused, in fusion order.
    pub sources: Vec<DetectionSource>,
}

impl MapInstance {
    /// The embedding vector of `space`, if this instance has one.
    pub fn embedding(&self, space: &str) -> Option<&[f32]> {
        self.embeddings.get(space).map(|e| e.vector.as_slice())
    }
    /// Share of detections that voted for [`Self::label`], 0..1.
    pub fn label_confidence(&self) -> f32 {
        // u64: a file's counts may sum past u32::MAX (the fuzzer found that overflow).
        let total: u64 = self.label_histogram.values().map(|n| u64::from(*n)).sum();
        if total == 0 {
            return 0.0;
        }
        (f64::from(self.label_histogram.get(&self.label).copied().unwrap_or(0)) / total as f64) as f32
    }
    /// The ROS `o3dsim_msgs/Instance` summary of this instance.
    pub fn to_ros(&self) -> crate::ros::Instance {
        let p = |v: [f32; 3]| crate::ros::Point { x: v[0] as f64, y: v[1] as f64, z: v[2] as f64 };
        let size = self.obb.size_m();
        crate::ros::Instance {
            id: self.id,
            label: self.label.clone(),
            label_confidence: self.label_confidence(),
            centroid: p(self.centroid_m),
            aabb_min: p(self.aabb.min_m),
            aabb_max: p(self.aabb.max_m),
            obb_pose: crate::ros::Pose {
                position: p(self.obb.center_m),
                orientation: crate::ros::Quaternion::from_yaw(self.obb.yaw_rad as f64),
            },
            obb_size: crate::ros::Vector3 { x: size[0] as f64, y: size[1] as f64, z: size[2] as f64 },
            num_points: self.points_m.len() as u32,
            num_detections: self.num_detections,
        }
    }
}

/// The voxelised cloud of every valid depth point of every frame (for occupancy grids).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneCloud {
    /// Voxel size, m.
    pub voxel_size_m: f32,
    /// Voxel centroids in the map frame, m.
    pub points_m: Vec<[f32; 3]>,
    /// Mean colour per voxel, RGB8.
    pub colors_rgb8: Vec<[u8; 3]>,
}

/// The camera pose of one fused frame (the sensor trajectory, for navigation: where the sensor
/// travelled is free space, and the last pose is where the robot stands).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPose {
    /// Index of the frame in the input sequence.
    pub frame_index: u32,
    /// Stamp of the frame, ns.
    pub stamp_ns: i64,
    /// Camera (optical frame: x right, y down, z forward) position in the map frame, m.
    pub map_from_camera_translation_m: [f32; 3],
    /// Camera orientation in the map frame, unit quaternion `[x, y, z, w]`.
    pub map_from_camera_rotation_xyzw: [f32; 4],
}

impl TrajectoryPose {
    /// The map-frame (x, y) of the camera, m.
    pub fn xy_m(&self) -> [f64; 2] {
        [f64::from(self.map_from_camera_translation_m[0]), f64::from(self.map_from_camera_translation_m[1])]
    }

    /// Heading about +z (REP 103, counter-clockwise from +x) of the camera's viewing direction
    /// (optical +z) projected onto the floor; when the camera looks straight up or down, of its
    /// image-up direction (optical -y) instead, rad.
    pub fn heading_yaw_rad(&self) -> f64 {
        let [x, y, z, w] = self.map_from_camera_rotation_xyzw.map(f64::from);
        // Columns of the rotation matrix: optical z (forward) and optical y (image down).
        let forward = [2.0 * (x * z + w * y), 2.0 * (y * z - w * x)];
        let down = [2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z)];
        let d = if forward[0].hypot(forward[1]) > 1e-3 { forward } else { [-down[0], -down[1]] };
        if d[0].is_finite() && d[1].is_finite() {
            d[1].atan2(d[0])
        } else {
            0.0
        }
    }
}

/// Free space observed by the depth rays at map build, as a 2D grid in the map frame: per cell,
/// in how many frames a ray passed through it within the robot's height band above the floor
/// (`free_frames`) and in how many a ray ended there inside the band (`hit_frames`).
/// Cell `[col, row]` covers `origin_xy_m + [col, row] * resolution_m` .. `+ resolution_m`;
/// row-major from the origin (row along +y), as `nav_msgs/OccupancyGrid`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FreeSpaceGrid {
    /// Cell size, m.
    pub resolution_m: f32,
    /// Map-frame corner of cell `[0, 0]`, m.
    pub origin_xy_m: [f32; 2],
    /// Cells along x.
    pub width_cells: u32,
    /// Cells along y.
    pub height_cells: u32,
    /// Floor height the band was measured from (the fusion's estimate at the last frame), m.
    pub floor_z_m: f32,
    /// Lower edge of the height band above the floor, m.
    pub band_min_height_m: f32,
    /// Upper edge of the height band above the floor, m.
    pub band_max_height_m: f32,
    /// Frames whose rays passed through the cell inside the band (saturating), row-major.
    pub free_frames: Vec<u16>,
    /// Frames with a ray ending in the cell inside the band (saturating), row-major.
    pub hit_frames: Vec<u16>,
}

impl FreeSpaceGrid {
    /// Number of cells (`width_cells * height_cells`).
    pub fn len(&self) -> usize {
        self.width_cells as usize * self.height_cells as usize
    }

    /// True when the grid has no cell.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The `[col, row]` cell containing a map-frame point, if inside.
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<[u32; 2]> {
        let res = f64::from(self.resolution_m);
        let c = ((x_m - f64::from(self.origin_xy_m[0])) / res).floor();
        let r = ((y_m - f64::from(self.origin_xy_m[1])) / res).floor();
        let inside = c >= 0.0 && r >= 0.0 && c < f64::from(self.width_cells) && r < f64::from(self.height_cells);
        inside.then_some([c as u32, r as u32])
    }

    /// Map-frame centre of a cell, m.
    pub fn cell_center_m(&self, cell: [u32; 2]) -> [f64; 2] {
        let res = f64::from(self.resolution_m);
        [
            f64::from(self.origin_xy_m[0]) + (f64::from(cell[0]) + 0.5) * res,
            f64::from(self.origin_xy_m[1]) + (f64::from(cell[1]) + 0.5) * res,
        ]
    }

    /// Checks the sizes (a decoded grid must be consistent before anyone indexes it).
    fn check(&self) -> Result<(), String> {
        let n = self.width_cells as u64 * self.height_cells as u64;
        if self.free_frames.len() as u64 != n || self.hit_frames.len() as u64 != n {
            return Err(format!(
                "{}x{} cells but {} free and {} hit counts",
                self.width_cells,
                self.height_cells,
                self.free_frames.len(),
                self.hit_frames.len()
            ));
        }
        let usable_origin = self.origin_xy_m.iter().all(|v| v.is_finite());
        if !(self.resolution_m.is_finite() && self.resolution_m > 0.0) || !usable_origin {
            return Err(format!("resolution {} m / origin {:?} not usable", self.resolution_m, self.origin_xy_m));
        }
        Ok(())
    }
}

/// A whole map: header, instances, scene cloud and what navigation needs (trajectory, observed
/// free space; empty for maps of format 1.0).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Map {
    /// Self-describing header.
    pub header: MapHeader,
    /// Object instances, by ascending id.
    pub instances: Vec<MapInstance>,
    /// Voxelised scene cloud.
    pub scene: SceneCloud,
    /// Camera pose of every fused frame, in fusion order (empty: not recorded, format 1.0).
    pub trajectory: Vec<TrajectoryPose>,
    /// Free space carved by the depth rays (`None`: not recorded, format 1.0).
    pub free_space: Option<FreeSpaceGrid>,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> MapFileError + '_ {
    move |source| MapFileError::Io { path: path.to_path_buf(), source }
}

fn push_section(body: &mut Vec<u8>, tag: [u8; 4], payload: &[u8]) {
    body.extend_from_slice(&tag);
    body.extend_from_slice(&0u32.to_le_bytes());
    body.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    body.extend_from_slice(payload);
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
fn le_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// Checks the prelude and returns (major, minor, body slice); no checksum check.
fn split_prelude<'a>(bytes: &'a [u8], path: &Path) -> Result<(u16, u16, u32, &'a [u8]), MapFileError> {
    let path_buf = || path.to_path_buf();
    if bytes.len() < MAGIC.len() {
        if !MAGIC.starts_with(bytes) {
            return Err(MapFileError::BadMagic { path: path_buf(), found: bytes.to_vec() });
        }
        return Err(MapFileError::Truncated {
            path: path_buf(),
            expected: PRELUDE_LEN as u64,
            actual: bytes.len() as u64,
        });
    }
    if bytes[..MAGIC.len()] != MAGIC {
        return Err(MapFileError::BadMagic { path: path_buf(), found: bytes[..MAGIC.len()].to_vec() });
    }
    if bytes.len() < PRELUDE_LEN {
        return Err(MapFileError::Truncated {
            path: path_buf(),
            expected: PRELUDE_LEN as u64,
            actual: bytes.len() as u64,
        });
    }
    let (major, minor) = (le_u16(bytes, 8), le_u16(bytes, 10));
    if major != FORMAT_MAJOR {
        return Err(MapFileError::UnsupportedVersion { path: path_buf(), major, minor });
    }
    let body_len = le_u64(bytes, 16);
    let crc = le_u32(bytes, 24);
    let expected = (PRELUDE_LEN as u64).saturating_add(body_len);
    let actual = bytes.len() as u64;
    if actual < expected {
        return Err(MapFileError::Truncated { path: path_buf(), expected, actual });
    }
    if actual > expected {
        return Err(MapFileError::Malformed {
            path: path_buf(),
            section: "body".into(),
            reason: format!("{} trailing bytes after the announced body", actual - expected),
        });
    }
    Ok((major, minor, crc, &bytes[PRELUDE_LEN..]))
}

/// Splits the body into (tag, payload) sections.
fn sections<'a>(body: &'a [u8], path: &Path) -> Result<Vec<([u8; 4], &'a [u8])>, MapFileError> {
    let mut out = Vec::new();
    let mut at = 0usize;
    while at < body.len() {
        let malformed =
            |reason: String| MapFileError::Malformed { path: path.to_path_buf(), section: "body".into(), reason };
        if body.len() - at < SECTION_HEADER_LEN {
            return Err(malformed(format!("section header at byte {at} cut short")));
        }
        let mut tag = [0u8; 4];
        tag.copy_from_slice(&body[at..at + 4]);
        let len = le_u64(body, at + 8);
        let start = at + SECTION_HEADER_LEN;
        let remaining = (body.len() - start) as u64;
        if len > remaining {
            return Err(malformed(format!(
                "section {} announces {len} bytes, only {remaining} left",
                String::from_utf8_lossy(&tag)
            )));
        }
        let end = start + len as usize;
        out.push((tag, &body[start..end]));
        at = end;
    }
    Ok(out)
}

fn find<'a>(secs: &[([u8; 4], &'a [u8])], tag: [u8; 4], path: &Path) -> Result<&'a [u8], MapFileError> {
    secs.iter().find(|(t, _)| *t == tag).map(|(_, p)| *p).ok_or_else(|| MapFileError::Malformed {
        path: path.to_path_buf(),
        section: String::from_utf8_lossy(&tag).into_owned(),
        reason: "required section missing".into(),
    })
}

impl Map {
    /// Encodes the map into the file format (prelude + sections); `path` only names errors.
    pub fn to_bytes(&self, path: &Path) -> Result<Vec<u8>, MapFileError> {
        let enc = |section: &str, reason: String| MapFileError::Encode {
            path: path.to_path_buf(),
            section: section.into(),
            reason,
        };
        let head = serde_json::to_vec_pretty(&self.header).map_err(|e| enc("HEAD", e.to_string()))?;
        let inst = postcard::to_stdvec(&self.instances).map_err(|e| enc("INST", e.to_string()))?;
        let scen = postcard::to_stdvec(&self.scene).map_err(|e| enc("SCEN", e.to_string()))?;
        let traj = postcard::to_stdvec(&self.trajectory).map_err(|e| enc("TRAJ", e.to_string()))?;
        let free = match &self.free_space {
            Some(f) => Some(postcard::to_stdvec(f).map_err(|e| enc("FREE", e.to_string()))?),
            None => None,
        };
        let free_len = free.as_ref().map_or(0, Vec::len);
        let mut body =
            Vec::with_capacity(head.len() + inst.len() + scen.len() + traj.len() + free_len + 5 * SECTION_HEADER_LEN);
        push_section(&mut body, TAG_HEAD, &head);
        push_section(&mut body, TAG_INST, &inst);
        push_section(&mut body, TAG_SCEN, &scen);
        push_section(&mut body, TAG_TRAJ, &traj);
        if let Some(free) = &free {
            push_section(&mut body, TAG_FREE, free);
        }
        let mut out = Vec::with_capacity(PRELUDE_LEN + body.len());
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_MAJOR.to_le_bytes());
        out.extend_from_slice(&FORMAT_MINOR.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(&(body.len() as u64).to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(&body);
        Ok(out)
    }

    /// Decodes a map from file bytes, checking magic, version, length and checksum;
    /// `path` only names errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, MapFileError> {
        let (major, minor, stored, body) = split_prelude(bytes, path)?;
        let computed = crc32fast::hash(body);
        if computed != stored {
            return Err(MapFileError::ChecksumMismatch { path: path.to_path_buf(), stored, computed });
        }
        let secs = sections(body, path)?;
        let bad = |section: &str, reason: String| MapFileError::Malformed {
            path: path.to_path_buf(),
            section: section.into(),
            reason,
        };
        let mut header: MapHeader =
            serde_json::from_slice(find(&secs, TAG_HEAD, path)?).map_err(|e| bad("HEAD", e.to_string()))?;
        header.format_major = major;
        header.format_minor = minor;
        // JSON numbers beyond f32 decode to an infinity, which would re-encode as `null`.
        if !(header.voxel_size_m.is_finite() && header.voxel_size_m >= 0.0) {
            return Err(bad("HEAD", format!("voxel_size_m {} is not a finite size", header.voxel_size_m)));
        }
        let instances: Vec<MapInstance> =
            postcard::from_bytes(find(&secs, TAG_INST, path)?).map_err(|e| bad("INST", e.to_string()))?;
        let scene: SceneCloud =
            postcard::from_bytes(find(&secs, TAG_SCEN, path)?).map_err(|e| bad("SCEN", e.to_string()))?;
        for inst in &instances {
            if inst.colors_rgb8.len() != inst.points_m.len() {
                return Err(bad(
                    "INST",
                    format!(
                        "instance {} has {} points but {} colours",
                        inst.id,
                        inst.points_m.len(),
                        inst.colors_rgb8.len()
                    ),
                ));
            }
        }
        if scene.colors_rgb8.len() != scene.points_m.len() {
            return Err(bad(
                "SCEN",
                format!("{} points but {} colours", scene.points_m.len(), scene.colors_rgb8.len()),
            ));
        }
        // Optional since 1.1: a 1.0 file has neither section.
        let optional = |tag: [u8; 4]| secs.iter().find(|(t, _)| *t == tag).map(|(_, p)| *p);
        let trajectory: Vec<TrajectoryPose> = match optional(TAG_TRAJ) {
            Some(p) => postcard::from_bytes(p).map_err(|e| bad("TRAJ", e.to_string()))?,
            None => Vec::new(),
        };
        let free_space: Option<FreeSpaceGrid> = match optional(TAG_FREE) {
            Some(p) => {
                let grid: FreeSpaceGrid = postcard::from_bytes(p).map_err(|e| bad("FREE", e.to_string()))?;
                grid.check().map_err(|reason| bad("FREE", reason))?;
                Some(grid)
            }
            None => None,
        };
        Ok(Self { header, instances, scene, trajectory, free_space })
    }

    /// Reads and fully validates a map file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, MapFileError> {
        let path = path.as_ref();
        let bytes = crate::files::read_regular(path, MAX_MAP_FILE_BYTES)?;
        Self::from_bytes(&bytes, path)
    }

    /// Writes the map atomically: a temporary file in the same directory, fsync, rename over
    /// `path`, then fsync of the directory, so readers never see a half-written map. The target
    /// must be absent or a regular file (a symlink, device or FIFO is refused, not replaced).
    pub fn save_atomic(&self, path: impl AsRef<Path>) -> Result<(), MapFileError> {
        self.save_atomic_checked(path, &[])
    }

    /// [`save_atomic`](Self::save_atomic), also refusing a target that is one of `inputs`
    /// (`map build X -o X` must not replace the bag it reads).
    pub fn save_atomic_checked(&self, path: impl AsRef<Path>, inputs: &[&Path]) -> Result<(), MapFileError> {
        let path = path.as_ref();
        let bytes = self.to_bytes(path)?;
        let tmp = crate::files::AtomicFile::create(path, inputs, ".o3dsim-", ".tmp")?;
        let mut file = tmp.reopen()?;
        file.write_all(&bytes).map_err(io_err(path))?;
        // A map is shared data: 0644.
        tmp.commit(0o644)?;
        Ok(())
    }

    /// The instance with `id`, if any.
    pub fn instance(&self, id: u32) -> Option<&MapInstance> {
        self.instances.iter().find(|i| i.id == id)
    }

    /// Instances whose most voted label is `label` (case-insensitive).
    pub fn instances_with_label<'a>(&'a self, label: &'a str) -> impl Iterator<Item = &'a MapInstance> + 'a {
        self.instances.iter().filter(move |i| i.label.eq_ignore_ascii_case(label))
    }

    /// Names of the embedding spaces present on at least one instance.
    pub fn embedding_spaces(&self) -> BTreeSet<&str> {
        self.instances.iter().flat_map(|i| i.embeddings.keys().map(String::as_str)).collect()
    }

    /// `(instance id, vector)` for every instance that has an embedding in `space`.
    pub fn embeddings(&self, space: &str) -> Vec<(u32, &[f32])> {
        self.instances.iter().filter_map(|i| i.embedding(space).map(|v| (i.id, v))).collect()
    }

    /// Instances ranked by cosine similarity of their `space` embedding to `query` (best first).
    /// Vectors are assumed L2-normalised; instances without that space are left out.
    pub fn rank_by_embedding(&self, space: &str, query: &[f32]) -> Vec<(u32, f32)> {
        let mut out: Vec<(u32, f32)> = self
            .embeddings(space)
            .into_iter()
            .filter(|(_, v)| v.len() == query.len())
            .map(|(id, v)| (id, v.iter().zip(query).map(|(a, b)| a * b).sum()))
            .collect();
        out.sort_by(|a, b| b.1.total_cmp(&a.1));
        out
    }

    /// The ROS `o3dsim_msgs/InstanceArray` of this map at `stamp_ns`.
    pub fn to_ros_instances(&self, stamp_ns: i64) -> crate::ros::InstanceArray {
        crate::ros::InstanceArray {
            header: crate::ros::Header::new(stamp_ns, self.header.frame_id.clone()),
            instances: self.instances.iter().map(MapInstance::to_ros).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Map {
        let mut hist = BTreeMap::new();
        hist.insert("chair".to_string(), 3);
        hist.insert("sofa".to_string(), 1);
        let mut emb = BTreeMap::new();
        emb.insert("text".to_string(), Embedding { model: "onehot".into(), vector: vec![0.0, 1.0, 0.0] });
        let inst = MapInstance {
            id: 7,
            label: "chair".into(),
            label_histogram: hist,
            num_detections: 4,
            points_m: vec![[0.0, 1.0, 2.0], [0.5, 1.5, 2.5]],
            colors_rgb8: vec![[1, 2, 3], [4, 5, 6]],
            centroid_m: [0.25, 1.25, 2.25],
            aabb: Aabb3 { min_m: [0.0, 1.0, 2.0], max_m: [0.5, 1.5, 2.5] },
            obb: Obb3 { center_m: [0.25, 1.25, 2.25], half_extents_m: [0.3, 0.2, 0.25], yaw_rad: 0.3 },
            embeddings: emb,
            sources: vec![DetectionSource { frame_index: 3, stamp_ns: 42, detection_index: 1, score: 0.9 }],
        };
        Map {
            header: MapHeader {
                models: vec![ModelInfo { role: "text".into(), name: "onehot".into(), sha256: None }],
                ..Default::default()
            },
            instances: vec![inst],
            scene: SceneCloud { voxel_size_m: 0.05, points_m: vec![[1.0, 2.0, 3.0]], colors_rgb8: vec![[9, 9, 9]] },
            trajectory: vec![TrajectoryPose {
                frame_index: 0,
                stamp_ns: 5,
                map_from_camera_translation_m: [0.5, -1.0, 1.2],
                map_from_camera_rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            }],
            free_space: Some(FreeSpaceGrid {
                resolution_m: 0.05,
                origin_xy_m: [-1.0, -2.0],
                width_cells: 3,
                height_cells: 2,
                floor_z_m: 0.1,
                band_min_height_m: 0.05,
                band_max_height_m: 1.8,
                free_frames: vec![0, 1, 2, 3, 4, u16::MAX],
                hit_frames: vec![1, 0, 0, 0, 0, 7],
            }),
        }
    }

    /// A file of format 1.0 (HEAD, INST, SCEN only), as written before the trajectory and the
    /// free space were added.
    fn bytes_v1_0(map: &Map) -> Vec<u8> {
        let mut body = Vec::new();
        push_section(&mut body, TAG_HEAD, &serde_json::to_vec(&map.header).unwrap());
        push_section(&mut body, TAG_INST, &postcard::to_stdvec(&map.instances).unwrap());
        push_section(&mut body, TAG_SCEN, &postcard::to_stdvec(&map.scene).unwrap());
        with_prelude(1, 0, &body)
    }

    fn with_prelude(major: u16, minor: u16, body: &[u8]) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend_from_slice(&major.to_le_bytes());
        out.extend_from_slice(&minor.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(&(body.len() as u64).to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(body).to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(body);
        out
    }

    #[test]
    fn format_1_0_files_read_without_trajectory_or_free_space() {
        let map = sample();
        let old = Map::from_bytes(&bytes_v1_0(&map), Path::new("old.o3dsim")).unwrap();
        assert_eq!((old.header.format_major, old.header.format_minor), (1, 0));
        assert!(old.trajectory.is_empty());
        assert_eq!(old.free_space, None);
        assert_eq!((old.instances, old.scene), (map.instances, map.scene));
        // This writer's files say 1.1 and keep both.
        let back = Map::from_bytes(&sample().to_bytes(Path::new("x")).unwrap(), Path::new("x")).unwrap();
        assert_eq!((back.header.format_major, back.header.format_minor), (1, 1));
        assert_eq!(back.trajectory.len(), 1);
        assert_eq!(back.free_space.as_ref().map(|f| f.free_frames[5]), Some(u16::MAX));
    }

    #[test]
    fn free_space_grid_of_the_wrong_size_is_refused() {
        let mut map = sample();
        if let Some(f) = map.free_space.as_mut() {
            f.hit_frames.pop();
        }
        let bytes = map.to_bytes(Path::new("x")).unwrap();
        let err = Map::from_bytes(&bytes, Path::new("f.o3dsim")).unwrap_err();
        assert!(matches!(&err, MapFileError::Malformed { section, .. } if section == "FREE"), "{err}");
        assert!(err.to_string().contains("3x2 cells but 6 free and 5 hit counts"), "{err}");
    }

    #[test]
    fn free_space_cells_and_heading() {
        let f = sample().free_space.unwrap();
        assert_eq!(f.cell_of(-0.999, -1.999), Some([0, 0]));
        assert_eq!(f.cell_of(-0.86, -1.91), Some([2, 1]));
        assert_eq!(f.cell_of(-0.84, -1.99), None, "x beyond the third column");
        let c = f.cell_center_m([2, 1]);
        assert!((c[0] + 0.875).abs() < 1e-6 && (c[1] + 1.925).abs() < 1e-6, "{c:?}");
        // An optical frame looking along map +y (camera x = map -x, y = map -z, z = map +y):
        // the rotation is R = [[-1,0,0],[0,0,1],[0,1,0]], quaternion (0, 1/√2, 1/√2, 0).
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let pose = TrajectoryPose { map_from_camera_rotation_xyzw: [0.0, h, h, 0.0], ..Default::default() };
        assert!((pose.heading_yaw_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-6, "{}", pose.heading_yaw_rad());
        // Looking straight down (optical z = map -z) with image-up along map +x: heading +x.
        // R columns: x_c = map -y, y_c = map -x, z_c = map -z.
        let down = quat_of_columns([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]);
        let pose = TrajectoryPose { map_from_camera_rotation_xyzw: down, ..Default::default() };
        assert!(pose.heading_yaw_rad().abs() < 1e-6, "{}", pose.heading_yaw_rad());
    }

    /// Quaternion `[x, y, z, w]` of a rotation given by its columns (Shepperd's method, the
    /// branch for traces near -1 used here).
    fn quat_of_columns(cols: [[f32; 3]; 3]) -> [f32; 4] {
        let m = |r: usize, c: usize| cols[c][r];
        let t = m(0, 0) + m(1, 1) + m(2, 2);
        if t > 0.0 {
            let s = (t + 1.0).sqrt() * 2.0;
            [(m(2, 1) - m(1, 2)) / s, (m(0, 2) - m(2, 0)) / s, (m(1, 0) - m(0, 1)) / s, 0.25 * s]
        } else if m(0, 0) > m(1, 1) && m(0, 0) > m(2, 2) {
            let s = (1.0 + m(0, 0) - m(1, 1) - m(2, 2)).sqrt() * 2.0;
            [0.25 * s, (m(0, 1) + m(1, 0)) / s, (m(0, 2) + m(2, 0)) / s, (m(2, 1) - m(1, 2)) / s]
        } else if m(1, 1) > m(2, 2) {
            let s = (1.0 + m(1, 1) - m(0, 0) - m(2, 2)).sqrt() * 2.0;
            [(m(0, 1) + m(1, 0)) / s, 0.25 * s, (m(1, 2) + m(2, 1)) / s, (m(0, 2) - m(2, 0)) / s]
        } else {
            let s = (1.0 + m(2, 2) - m(0, 0) - m(1, 1)).sqrt() * 2.0;
            [(m(0, 2) + m(2, 0)) / s, (m(1, 2) + m(2, 1)) / s, 0.25 * s, (m(1, 0) - m(0, 1)) / s]
        }
    }

    #[test]
    fn round_trip_through_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.o3dsim");
        let map = sample();
        map.save_atomic(&path).unwrap();
        let back = Map::load(&path).unwrap();
        assert_eq!(back, map);
        assert_eq!(back.instance(7).unwrap().label_confidence(), 0.75);
        assert_eq!(back.embeddings("text").len(), 1);
        assert!(back.embeddings("dino").is_empty());
        assert_eq!(back.rank_by_embedding("text", &[0.0, 1.0, 0.0]), vec![(7, 1.0)]);
        // No temporary files left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn rejects_bad_magic() {
        let mut bytes = sample().to_bytes(Path::new("x")).unwrap();
        bytes[1] = b'X';
        let err = Map::from_bytes(&bytes, Path::new("bad.o3dsim")).unwrap_err();
        assert!(matches!(err, MapFileError::BadMagic { .. }), "{err}");
        assert!(err.to_string().contains("bad.o3dsim"));
    }

    #[test]
    fn rejects_unknown_major_and_accepts_newer_minor() {
        let mut bytes = sample().to_bytes(Path::new("x")).unwrap();
        bytes[8..10].copy_from_slice(&2u16.to_le_bytes());
        let err = Map::from_bytes(&bytes, Path::new("v2.o3dsim")).unwrap_err();
        assert!(matches!(err, MapFileError::UnsupportedVersion { major: 2, .. }), "{err}");
        assert!(err.to_string().contains(&format!("2.{FORMAT_MINOR} is not supported")), "{err}");
        bytes[8..10].copy_from_slice(&FORMAT_MAJOR.to_le_bytes());
        bytes[10..12].copy_from_slice(&7u16.to_le_bytes());
        let map = Map::from_bytes(&bytes, Path::new("v1.7.o3dsim")).unwrap();
        assert_eq!(map.header.format_minor, 7);
    }

    #[test]
    fn rejects_truncation_everywhere() {
        let bytes = sample().to_bytes(Path::new("x")).unwrap();
        for cut in [0usize, 5, 20, PRELUDE_LEN, bytes.len() / 2, bytes.len() - 1] {
            let err = Map::from_bytes(&bytes[..cut], Path::new("t.o3dsim")).unwrap_err();
            assert!(matches!(err, MapFileError::Truncated { .. }), "cut {cut}: {err}");
        }
    }

    #[test]
    fn rejects_corruption() {
        let bytes = sample().to_bytes(Path::new("x")).unwrap();
        for at in [PRELUDE_LEN + 3, PRELUDE_LEN + 40, bytes.len() - 5] {
            let mut b = bytes.clone();
            b[at] ^= 0x10;
            let err = Map::from_bytes(&b, Path::new("c.o3dsim")).unwrap_err();
            assert!(matches!(err, MapFileError::ChecksumMismatch { .. }), "at {at}: {err}");
        }
    }

    #[test]
    fn skips_unknown_sections() {
        let map = sample();
        let bytes = map.to_bytes(Path::new("x")).unwrap();
        let mut body = bytes[PRELUDE_LEN..].to_vec();
        push_section(&mut body, *b"XTRA", b"future data");
        let mut out = bytes[..PRELUDE_LEN].to_vec();
        out[16..24].copy_from_slice(&(body.len() as u64).to_le_bytes());
        out[24..28].copy_from_slice(&crc32fast::hash(&body).to_le_bytes());
        out.extend_from_slice(&body);
        assert_eq!(Map::from_bytes(&out, Path::new("x")).unwrap(), map);
    }

    #[test]
    fn load_missing_file_names_it() {
        let err = Map::load("/nonexistent/dir/m.o3dsim").unwrap_err();
        assert!(matches!(err, MapFileError::Io { .. }));
        assert!(err.to_string().contains("/nonexistent/dir/m.o3dsim"));
    }

    #[test]
    fn obb_footprint_rotates() {
        let obb =
            Obb3 { center_m: [1.0, 1.0, 0.0], half_extents_m: [1.0, 0.5, 0.5], yaw_rad: std::f32::consts::FRAC_PI_2 };
        let fp = obb.footprint_m();
        // x axis of the box points along world +y after a quarter turn.
        assert!((fp[1][0] - 1.5).abs() < 1e-5 && (fp[1][1] - 2.0).abs() < 1e-5, "{fp:?}");
    }
}
