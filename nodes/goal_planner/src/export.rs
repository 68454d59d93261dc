//! Nav2 map_server map files: a YAML description plus a binary PGM (P5) image, `mode: trinary`.
//!
//! Pixel values follow `nav2_map_server`'s map_saver: free 254, occupied 0, unknown 205. The
//! loader computes occupancy = 1 − p/255 (negate 0): 254 → 0.004, 0 → 1.0, 205 → 0.19608. We
//! write `free_thresh: 0.196` (ROS 1 map_saver's value) rather than Nav2's default 0.25, because
//! with 0.25 the loader's `occ < free_thresh` test would read the unknown value 205 as free.
//! The image's top row is the grid's highest-y row (images grow downwards, the map's y grows upwards).

use std::fs;
use std::path::{Path, PathBuf};

use crate::{ExportError, Grid, OccupancyLayer};

/// PGM value of a free cell.
pub const PGM_FREE: u8 = 254;
/// PGM value of an occupied cell.
pub const PGM_OCCUPIED: u8 = 0;
/// PGM value of an unknown cell.
pub const PGM_UNKNOWN: u8 = 205;
/// `occupied_thresh` written to the YAML.
pub const OCCUPIED_THRESH: f64 = 0.65;
/// `free_thresh` written to the YAML (below 1 − 205/255 so unknown stays unknown).
pub const FREE_THRESH: f64 = 0.196;

/// Paths of a written map_server pair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MapServerFiles {
    /// The YAML file.
    pub yaml_path: PathBuf,
    /// The PGM image, next to the YAML.
    pub pgm_path: PathBuf,
}

/// A decoded binary PGM: size, maximum value and pixels (top row first).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PgmImage {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Maximum grey value from the header.
    pub max_value: u32,
    /// `width * height` pixels, row-major, top row first.
    pub pixels: Vec<u8>,
}

/// The grid as map_server PGM pixels (top row = highest y).
pub fn to_pgm_pixels(grid: &Grid, layer: OccupancyLayer) -> Vec<u8> {
    let (w, h) = (grid.width_cells() as usize, grid.height_cells() as usize);
    let mut px = Vec::with_capacity(w * h);
    for img_row in 0..h {
        let row = h - 1 - img_row;
        for col in 0..w {
            px.push(match grid.ros_value(row * w + col, layer) {
                0 => PGM_FREE,
                100 => PGM_OCCUPIED,
                _ => PGM_UNKNOWN,
            });
        }
    }
    px
}

/// The map_server YAML text for an image file name and a grid.
pub fn map_server_yaml(grid: &Grid, image_file_name: &str) -> String {
    let o = grid.origin_xy_m();
    format!(
        "image: {image_file_name}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {OCCUPIED_THRESH}\nfree_thresh: {FREE_THRESH}\n",
        grid.resolution_m(),
        o[0],
        o[1]
    )
}

/// Writes `<yaml_path>` and a PGM with the same stem next to it (Nav2 `map_server` format).
pub fn write_map_server_files(
    grid: &Grid,
    yaml_path: &Path,
    layer: OccupancyLayer,
) -> Result<MapServerFiles, ExportError> {
    let pgm_path = yaml_path.with_extension("pgm");
    let image_name = pgm_path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| ExportError::Format { path: pgm_path.clone(), message: "not a UTF-8 file name".into() })?
        .to_string();
    let mut bytes = format!(
        "P5\n# CREATOR: o3dsim goal_planner {:.3} m/pix\n{} {}\n255\n",
        grid.resolution_m(),
        grid.width_cells(),
        grid.height_cells()
    )
    .into_bytes();
    bytes.extend_from_slice(&to_pgm_pixels(grid, layer));
    fs::write(&pgm_path, bytes).map_err(|source| ExportError::Io { path: pgm_path.clone(), source })?;
    fs::write(yaml_path, map_server_yaml(grid, &image_name))
        .map_err(|source| ExportError::Io { path: yaml_path.to_path_buf(), source })?;
    Ok(MapServerFiles { yaml_path: yaml_path.to_path_buf(), pgm_path })
}

/// Reads a binary (P5, 8-bit) PGM, skipping `#` comments in the header.
pub fn read_pgm(path: &Path) -> Result<PgmImage, ExportError> {
    let bytes = fs::read(path).map_err(|source| ExportError::Io { path: path.to_path_buf(), source })?;
    let bad = |m: &str| ExportError::Format { path: path.to_path_buf(), message: m.to_string() };
    let mut pos = 0usize;
    let mut tokens: Vec<String> = Vec::new();
    while tokens.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if pos < bytes.len() && bytes[pos] == b'#' {
            while pos < bytes.len() && bytes[pos] != b'\n' {
                pos += 1;
            }
            continue;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(bad("truncated PGM header"));
        }
        tokens.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    pos += 1; // the single whitespace after maxval
    if tokens[0] != "P5" {
        return Err(bad("not a binary PGM (P5)"));
    }
    let num = |s: &str| s.parse::<u32>().map_err(|_| bad("bad number in PGM header"));
    let (width, height, max_value) = (num(&tokens[1])?, num(&tokens[2])?, num(&tokens[3])?);
    if max_value == 0 || max_value > 255 {
        return Err(bad("only 8-bit PGMs are supported"));
    }
    let n = width as usize * height as usize;
    let pixels = bytes.get(pos..pos + n).ok_or_else(|| bad("PGM pixel data shorter than width*height"))?.to_vec();
    Ok(PgmImage { width, height, max_value, pixels })
}
