//! Importers that turn recorded RGB-D data into rosbag2 MCAP bags with the Azure Kinect ROS
//! driver's topic names, so every later stage sees a recording exactly as it sees a live camera.
//!
//! Sources: Redwood/Open3D folders (`image/`, `depth/`, `.log` trajectories), TUM RGB-D folders
//! (`rgb.txt`, `depth.txt`, `groundtruth.txt`) and Azure Kinect `.mkv` recordings.

pub mod azure;
pub mod folder;
pub mod pose;
#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Matrix4, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use o3dsim_msgs as m;

use crate::bag::{BagError, BagWriter, RecordedQos};

/// Topic names of the Azure Kinect ROS driver, used for everything we write.
pub mod topics {
    /// Raw colour (rgb8 / bgra8).
    pub const COLOR: &str = "/rgb/image_raw";
    /// JPEG colour.
    pub const COLOR_COMPRESSED: &str = "/rgb/image_raw/compressed";
    /// Colour calibration.
    pub const COLOR_INFO: &str = "/rgb/camera_info";
    /// Depth registered to colour, 16UC1 mm.
    pub const DEPTH_TO_RGB: &str = "/depth_to_rgb/image_raw";
    /// Calibration of the registered depth (the colour camera's).
    pub const DEPTH_TO_RGB_INFO: &str = "/depth_to_rgb/camera_info";
    /// Raw depth in the depth camera, 16UC1 mm.
    pub const DEPTH: &str = "/depth/image_raw";
    /// Depth camera calibration.
    pub const DEPTH_INFO: &str = "/depth/camera_info";
    /// Dynamic transforms.
    pub const TF: &str = "/tf";
    /// Static transforms.
    pub const TF_STATIC: &str = "/tf_static";
    /// Ground-truth instance ids (simulators).
    pub const INSTANCE_IDS: &str = "/semantic/instance_ids";
    /// Ground-truth label table (simulators).
    pub const LABELS: &str = "/semantic/labels";
}

/// Frame ids as the Azure Kinect driver names them.
pub mod frames {
    /// World frame (REP 105).
    pub const MAP: &str = "map";
    /// Colour camera optical frame.
    pub const RGB_CAMERA: &str = "rgb_camera_link";
    /// Depth camera optical frame.
    pub const DEPTH_CAMERA: &str = "depth_camera_link";
    /// The camera's body frame (REP 103: x forward, y left, z up), root of the driver's tree:
    /// `camera_base → depth_camera_link → rgb_camera_link`. Imported poses place it in `map`.
    pub const CAMERA_BASE: &str = "camera_base";
}

/// Why an import failed. Every variant names the file and the fault.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The source has the wrong shape (missing frames, bad lines, unknown layout...).
    #[error("{path}: {message}")]
    Invalid {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An image could not be decoded.
    #[error("{path}: cannot decode image: {source}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// Codec error.
        source: image::ImageError,
    },
    /// Writing the bag failed.
    #[error(transparent)]
    Bag(#[from] BagError),
}

impl ImportError {
    /// An [`ImportError::Invalid`] for `path`.
    pub fn invalid(path: &Path, message: impl Into<String>) -> Self {
        Self::Invalid { path: path.to_owned(), message: message.into() }
    }
}

/// Largest image an import decodes, pixels (2^26 = 67 Mpx, far above any RGB-D camera): a
/// larger header is refused before its pixels are decoded.
pub const MAX_IMPORT_PIXELS: u64 = 1 << 26;
/// Largest |x|, |y| or |z| of an imported camera pose, m: farther is a corrupt trajectory.
pub const MAX_POSE_TRANSLATION_M: f64 = 1e4;
/// Largest deviation of an imported rotation from a rotation: max |RᵀR − I| entry for matrices,
/// | |q| − 1 | for quaternions (logs print 4 to 8 decimals: errors of 1e-4 at most).
pub const MAX_ROTATION_ERROR: f64 = 1e-3;

/// The codec an image file's first bytes say it is in, whatever its name says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageCodec {
    /// Starts with FF D8 FF.
    Jpeg,
    /// Starts with 89 50 4E 47 0D 0A 1A 0A.
    Png,
}

impl ImageCodec {
    /// Sniffs the magic bytes; `None` for anything but JPEG and PNG.
    pub fn sniff(bytes: &[u8]) -> Option<Self> {
        if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
            Some(Self::Jpeg)
        } else if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
            Some(Self::Png)
        } else {
            None
        }
    }

    /// The `sensor_msgs/CompressedImage` format string (`jpeg`, `png`).
    pub fn format_name(self) -> &'static str {
        match self {
            Self::Jpeg => "jpeg",
            Self::Png => "png",
        }
    }

    /// The codec a file name's extension claims, if it names one.
    pub fn from_extension(path: &Path) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "jpg" | "jpeg" => Some(Self::Jpeg),
            "png" => Some(Self::Png),
            _ => None,
        }
    }

    fn image_format(self) -> image::ImageFormat {
        match self {
            Self::Jpeg => image::ImageFormat::Jpeg,
            Self::Png => image::ImageFormat::Png,
        }
    }
}

/// Decodes the bytes of image file `path` by their real codec (sniffed, see [`ImageCodec`]).
/// The header is read first: an image larger than [`MAX_IMPORT_PIXELS`], or not `expected`
/// (width, height) when given, is refused before its pixels are decoded.
pub fn decode_image(
    path: &Path,
    bytes: &[u8],
    expected: Option<(u32, u32)>,
) -> Result<(ImageCodec, image::DynamicImage), ImportError> {
    let codec = ImageCodec::sniff(bytes).ok_or_else(|| {
        let head: Vec<String> = bytes.iter().take(4).map(|b| format!("{b:02X}")).collect();
        ImportError::invalid(path, format!("not a JPEG or PNG image (first bytes {})", head.join(" ")))
    })?;
    if let Some(named) = ImageCodec::from_extension(path).filter(|n| *n != codec) {
        let (named, real) = (named.format_name(), codec.format_name());
        tracing::warn!(file = %path.display(), "named {named} but holds {real}: imported as {real}");
    }
    let image_err = |source| ImportError::Image { path: path.to_owned(), source };
    let mut limits = image::Limits::default();
    // Output image (at most 8 bytes per pixel: 16-bit RGBA) and decoder tables.
    limits.max_alloc = Some(MAX_IMPORT_PIXELS * 8 + (4 << 20));
    let mut reader = image::ImageReader::with_format(std::io::Cursor::new(bytes), codec.image_format());
    reader.limits(limits);
    let decoder = reader.into_decoder().map_err(image_err)?;
    let (w, h) = image::ImageDecoder::dimensions(&decoder);
    if let Some((ew, eh)) = expected.filter(|e| *e != (w, h)) {
        return Err(ImportError::invalid(path, format!("image is {w}x{h}, expected {ew}x{eh}")));
    }
    if u64::from(w) * u64::from(h) > MAX_IMPORT_PIXELS {
        let why = format!("image {w}x{h} exceeds the {MAX_IMPORT_PIXELS}-pixel import limit");
        return Err(ImportError::invalid(path, why));
    }
    let decoded = image::DynamicImage::from_decoder(decoder).map_err(image_err)?;
    Ok((codec, decoded))
}

/// Checks the translation of a pose (`what` names the frame or line in `path`): finite and within
/// [`MAX_POSE_TRANSLATION_M`].
pub fn check_translation(path: &Path, what: &str, t: &Vector3<f64>) -> Result<(), ImportError> {
    if t.iter().any(|v| !v.is_finite() || v.abs() > MAX_POSE_TRANSLATION_M) {
        let (x, y, z) = (t.x, t.y, t.z);
        let why = format!("{what}: translation ({x}, {y}, {z}) m is not finite or beyond ±{MAX_POSE_TRANSLATION_M} m");
        return Err(ImportError::invalid(path, why));
    }
    Ok(())
}

/// A rigid 4x4 camera pose read from `path` (`what` names the pose and line), as an isometry:
/// refused unless finite, with last row 0 0 0 1, a rotation block that is a rotation (within
/// [`MAX_ROTATION_ERROR`], determinant > 0) and a translation within [`MAX_POSE_TRANSLATION_M`].
pub fn rigid_from_matrix(path: &Path, what: &str, mat: &Matrix4<f64>) -> Result<Isometry3<f64>, ImportError> {
    if mat.iter().any(|v| !v.is_finite()) {
        return Err(ImportError::invalid(path, format!("{what}: matrix holds a non-finite number")));
    }
    let last = mat.row(3);
    if (0..3).any(|c| last[c].abs() > 1e-6) || (last[3] - 1.0).abs() > 1e-6 {
        let why = format!("{what}: last row is {last:?}, not 0 0 0 1 (not a rigid transform)");
        return Err(ImportError::invalid(path, why));
    }
    let r: Matrix3<f64> = mat.fixed_view::<3, 3>(0, 0).into_owned();
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > MAX_ROTATION_ERROR || r.determinant() <= 0.0 {
        let det = r.determinant();
        let why = format!("{what}: rotation block is not a rotation (|RᵀR − I| = {err:.2e}, det = {det:.3})");
        return Err(ImportError::invalid(path, why));
    }
    check_translation(path, what, &Vector3::new(mat[(0, 3)], mat[(1, 3)], mat[(2, 3)]))?;
    Ok(isometry_from_matrix(mat))
}

/// A pose `tx ty tz qx qy qz qw` read from `path` (`what` names the line), as an isometry:
/// refused unless finite, with a unit quaternion (within [`MAX_ROTATION_ERROR`]) and a
/// translation within [`MAX_POSE_TRANSLATION_M`].
pub fn rigid_from_tum(path: &Path, what: &str, v: &[f64; 7]) -> Result<Isometry3<f64>, ImportError> {
    if v.iter().any(|x| !x.is_finite()) {
        return Err(ImportError::invalid(path, format!("{what}: pose holds a non-finite number")));
    }
    let t = Vector3::new(v[0], v[1], v[2]);
    check_translation(path, what, &t)?;
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    if (q.norm() - 1.0).abs() > MAX_ROTATION_ERROR {
        return Err(ImportError::invalid(path, format!("{what}: quaternion norm {:.6} is not 1", q.norm())));
    }
    Ok(Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_quaternion(q)))
}

/// What an import wrote.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ImportSummary {
    /// Colour/depth pairs written.
    pub frames: usize,
    /// Messages in the bag.
    pub messages: u64,
    /// Size of the bag, bytes.
    pub size_bytes: u64,
    /// First and last header stamps, ns.
    pub stamp_range_ns: (i64, i64),
    /// Source kind (`redwood`, `tum`, `azure_kinect_mkv`).
    pub source: String,
    /// Frames left out because they had no pose ([`ImportOptions::skip_unposed`]).
    pub skipped_unposed: usize,
}

/// Options shared by the importers.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// Overrides fx, fy, cx, cy.
    pub intrinsics: Option<[f64; 4]>,
    /// Overrides raw depth units per metre (1000 = mm, TUM 5000).
    pub depth_scale: Option<f64>,
    /// Decode colour and store raw rgb8 on `/rgb/image_raw` instead of passing JPEG through.
    pub raw_color: bool,
    /// Import at most this many frames.
    pub max_frames: Option<usize>,
    /// Where the camera pose comes from (`map_from_camera_base` unless the source's own).
    pub pose: pose::PoseSource,
    /// Largest |frame stamp − pose stamp| matched, s ([`pose::DEFAULT_MAX_TIME_DIFF_S`]).
    pub max_time_diff_s: f64,
    /// Leave out frames without a pose within the tolerance instead of failing.
    pub skip_unposed: bool,
    /// Added to every frame stamp, ns (puts a recording on the clock of its trajectory or TF).
    pub time_offset_ns: i64,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self {
            intrinsics: None,
            depth_scale: None,
            raw_color: false,
            max_frames: None,
            pose: pose::PoseSource::Recorded,
            max_time_diff_s: pose::DEFAULT_MAX_TIME_DIFF_S,
            skip_unposed: false,
            time_offset_ns: 0,
        }
    }
}

/// Progress callback: (frames done, frames in all).
pub type Progress<'a> = &'a mut dyn FnMut(usize, usize);

/// Imports `source` (a folder or an `.mkv`) into the bag at `out`; the bag appears only on success.
pub fn import(
    source: &Path,
    out: &Path,
    opts: &ImportOptions,
    progress: Progress<'_>,
) -> Result<ImportSummary, ImportError> {
    if source.is_dir() {
        folder::import_folder(source, out, opts, progress)
    } else if source.extension().is_some_and(|e| e.eq_ignore_ascii_case("mkv")) {
        azure::import_mkv(source, out, opts, progress)
    } else if !source.exists() {
        Err(ImportError::invalid(source, "no such file or folder"))
    } else {
        Err(ImportError::invalid(source, "not a dataset folder or an Azure Kinect .mkv recording"))
    }
}

/// `parent_from_child` as a geometry_msgs Transform.
pub fn transform_msg(parent_from_child: &Isometry3<f64>) -> m::Transform {
    crate::tf::msg_from_isometry(parent_from_child)
}

/// A geometry_msgs Transform as an isometry (`parent_from_child`).
pub fn isometry_from_msg(t: &m::Transform) -> Isometry3<f64> {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z));
    Isometry3::from_parts(Translation3::new(t.translation.x, t.translation.y, t.translation.z), q)
}

/// A geometry_msgs Transform as an isometry when it is one: finite, non-zero quaternion.
pub(crate) fn isometry_checked(t: &m::Transform) -> Option<Isometry3<f64>> {
    let (v, r) = (t.translation, t.rotation);
    let q = Quaternion::new(r.w, r.x, r.y, r.z);
    let finite = [v.x, v.y, v.z, r.x, r.y, r.z, r.w].iter().all(|x| x.is_finite());
    (finite && q.norm() > 1e-9).then(|| isometry_from_msg(t))
}

/// A rigid 4x4 matrix as an isometry; the rotation part is re-orthonormalised.
pub fn isometry_from_matrix(mat: &Matrix4<f64>) -> Isometry3<f64> {
    let r: Matrix3<f64> = mat.fixed_view::<3, 3>(0, 0).into_owned();
    let rot = Rotation3::from_matrix_eps(&r, 1e-9, 100, Rotation3::identity());
    Isometry3::from_parts(
        Translation3::from(Vector3::new(mat[(0, 3)], mat[(1, 3)], mat[(2, 3)])),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// `map_from_world` for a y-up world: +90° about x, so world +y becomes map +z (REP 103).
pub fn map_from_y_up_world() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    )
}

/// Writes one posed frame's messages with the driver's topics and frame ids.
pub(crate) struct FrameWriter {
    pub bag: BagWriter,
    pub frames: usize,
    pub first_ns: Option<i64>,
    pub last_ns: i64,
}

impl FrameWriter {
    pub fn new(out: &Path) -> Result<Self, ImportError> {
        Ok(Self { bag: BagWriter::create(out)?, frames: 0, first_ns: None, last_ns: 0 })
    }

    /// Writes colour (`format` names a compressed payload's codec), depth, camera infos and the `map`→camera transform of one frame.
    pub fn write_frame_with_format(
        &mut self,
        stamp_ns: i64,
        color: ColorPayload,
        format: &str,
        depth: m::Image,
        info: &m::CameraInfo,
        map_from_camera: Option<&Isometry3<f64>>,
    ) -> Result<(), ImportError> {
        let log = stamp_ns.max(0) as u64;
        let header = m::Header::new(stamp_ns, frames::RGB_CAMERA);
        match color {
            ColorPayload::Compressed(data) => {
                let msg = m::CompressedImage { header: header.clone(), format: format.into(), data };
                self.bag.write_with_qos(topics::COLOR_COMPRESSED, log, &msg, RecordedQos::SensorData)?;
            }
            ColorPayload::Raw(mut img) => {
                img.header = header.clone();
                self.bag.write_with_qos(topics::COLOR, log, &img, RecordedQos::SensorData)?;
            }
        }
        let mut info = info.clone();
        info.header = header.clone();
        self.bag.write_with_qos(topics::COLOR_INFO, log, &info, RecordedQos::SensorData)?;
        let mut depth = depth;
        depth.header = header.clone();
        self.bag.write_with_qos(topics::DEPTH_TO_RGB, log, &depth, RecordedQos::SensorData)?;
        self.bag.write_with_qos(topics::DEPTH_TO_RGB_INFO, log, &info, RecordedQos::SensorData)?;
        if let Some(pose) = map_from_camera {
            let tf = m::TFMessage {
                transforms: vec![m::TransformStamped {
                    header: m::Header::new(stamp_ns, frames::MAP),
                    child_frame_id: frames::RGB_CAMERA.into(),
                    transform: transform_msg(pose),
                }],
            };
            self.bag.write(topics::TF, log, &tf)?;
        }
        self.frames += 1;
        self.first_ns.get_or_insert(stamp_ns);
        self.last_ns = stamp_ns;
        Ok(())
    }

    /// Writes one `/tf_static` message of `parent_from_child` edges.
    pub fn write_static(&mut self, edges: &[(&str, &str, Isometry3<f64>)]) -> Result<(), ImportError> {
        let transforms = edges
            .iter()
            .map(|(parent, child, iso)| m::TransformStamped {
                header: m::Header::new(0, *parent),
                child_frame_id: (*child).into(),
                transform: transform_msg(iso),
            })
            .collect();
        self.bag.write_with_qos(topics::TF_STATIC, 0, &m::TFMessage { transforms }, RecordedQos::Latched)?;
        Ok(())
    }

    pub fn finish(self, out: &Path, source: &str, skipped_unposed: usize) -> Result<ImportSummary, ImportError> {
        let messages = u64::from(self.bag.message_count());
        self.bag.finish()?;
        let size_bytes = std::fs::metadata(out).map(|md| md.len()).unwrap_or(0);
        Ok(ImportSummary {
            frames: self.frames,
            messages,
            size_bytes,
            stamp_range_ns: (self.first_ns.unwrap_or(0), self.last_ns),
            source: source.into(),
            skipped_unposed,
        })
    }
}

/// Colour as it goes into the bag.
pub(crate) enum ColorPayload {
    /// JPEG or PNG bytes for `/rgb/image_raw/compressed`.
    Compressed(Vec<u8>),
    /// Raw image for `/rgb/image_raw`.
    Raw(m::Image),
}

/// A 16UC1 little-endian depth image in millimetres.
pub fn depth_mm_image(width: u32, height: u32, depth_mm: &[u16]) -> m::Image {
    let mut data = Vec::with_capacity(depth_mm.len() * 2);
    for d in depth_mm {
        data.extend_from_slice(&d.to_le_bytes());
    }
    m::Image {
        header: m::Header::default(),
        height,
        width,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: width * 2,
        data,
    }
}
