//! Errors of grid building and goal planning.

use thiserror::Error;

/// Why a grid could not be built or a goal could not be planned. The caller publishes no goal
/// on any of these.
#[derive(Debug, Error)]
pub enum PlanError {
    /// The map has no points (or no instances where one was needed).
    #[error("empty map: {0}")]
    EmptyMap(String),
    /// Every point of the scene cloud had a NaN or infinite coordinate.
    #[error("all {count} map points are NaN/infinite")]
    AllPointsNonFinite {
        /// Points in the cloud.
        count: usize,
    },
    /// The grid would be larger than `max_cells` (usually outlier points far away).
    #[error("grid of {width_cells}x{height_cells} cells exceeds the limit of {max_cells} cells")]
    GridTooLarge {
        /// Cells along x.
        width_cells: u64,
        /// Cells along y.
        height_cells: u64,
        /// The configured limit.
        max_cells: u64,
    },
    /// A parameter is out of range.
    #[error("invalid parameter: {0}")]
    InvalidParam(String),
    /// No robot pose (no TF map→base_link and no start-pose parameter).
    #[error("robot pose unknown (no TF map->base_link and no start pose given)")]
    RobotPoseUnknown,
    /// The robot pose lies outside the grid.
    #[error("robot pose ({x_m:.2}, {y_m:.2}) lies outside the map grid")]
    StartOutsideMap {
        /// x, m.
        x_m: f64,
        /// y, m.
        y_m: f64,
    },
    /// The robot is in an obstacle/unknown area and no free cell is within the search radius.
    #[error("robot pose ({x_m:.2}, {y_m:.2}) is blocked and no free cell lies within {radius_m:.2} m")]
    StartBlocked {
        /// x, m.
        x_m: f64,
        /// y, m.
        y_m: f64,
        /// Search radius, m.
        radius_m: f64,
    },
    /// A target had a NaN centroid or a degenerate definition.
    #[error("invalid target: {0}")]
    InvalidTarget(String),
    /// No reachable free cell lies close enough to the target.
    #[error("target unreachable: {0}")]
    Unreachable(String),
}

/// Why a map_server YAML/PGM pair could not be written or read.
#[derive(Debug, Error)]
pub enum ExportError {
    /// File system error on `path`.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A PGM or YAML file did not have the expected format.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: std::path::PathBuf,
        /// What was wrong.
        message: String,
    },
}
