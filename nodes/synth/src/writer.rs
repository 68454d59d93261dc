//! Renders a scene along its trajectory into `scene.mcap` (Azure Kinect topics + ground-truth
//! channels), `scene.json` and `queries.json`.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use o3dsim_kit::bag::BagWriter;
use o3dsim_msgs::{
    CameraInfo, Header, Image, LabelTable, Quaternion, TFMessage, Transform, TransformStamped, Vector3 as RosVector3,
};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

use crate::config::SynthConfig;
use crate::queries::{generate_queries, QuerySet};
use crate::render::{RenderedFrame, Renderer};
use crate::trajectory::{base_poses, world_from_base, world_from_camera};
use crate::truth::SceneTruth;
use crate::SynthError;

/// Topic of the colour image (rgb8).
pub const TOPIC_COLOR: &str = "/rgb/image_raw";
/// Topic of the colour calibration.
pub const TOPIC_CAMERA_INFO: &str = "/rgb/camera_info";
/// Topic of the depth registered to colour (16UC1, mm).
pub const TOPIC_DEPTH: &str = "/depth_to_rgb/image_raw";
/// Topic of the ground-truth instance ids (16UC1, 0 = structure).
pub const TOPIC_INSTANCE_IDS: &str = "/semantic/instance_ids";
/// Topic of the label table (once, at the start).
pub const TOPIC_LABELS: &str = "/semantic/labels";
/// Dynamic transforms: map → rgb_camera_link and map → base_link, per frame.
pub const TOPIC_TF: &str = "/tf";
/// Static transforms of the Kinect body frames (once).
pub const TOPIC_TF_STATIC: &str = "/tf_static";
/// World frame.
pub const WORLD_FRAME: &str = "map";
/// Colour optical frame (z forward, x right, y down), as the Azure Kinect ROS driver names it.
pub const CAMERA_FRAME: &str = "rgb_camera_link";

/// What [`generate_scene`] produced.
#[derive(Debug, Clone)]
pub struct SceneOutput {
    /// The folder.
    pub dir: PathBuf,
    /// `scene.mcap`.
    pub bag_path: PathBuf,
    /// `scene.json`.
    pub scene_path: PathBuf,
    /// `queries.json`.
    pub queries_path: PathBuf,
    /// The truth as written.
    pub truth: SceneTruth,
    /// The queries as written.
    pub queries: QuerySet,
    /// Frames rendered.
    pub num_frames: u32,
    /// Size of the bag, bytes.
    pub bag_bytes: u64,
    /// SHA-256 over every frame's colour, depth and id bytes, hex (a determinism fingerprint).
    pub frames_sha256: String,
}

/// A nalgebra pose as a ROS transform.
pub fn to_ros_transform(t: &Isometry3<f64>) -> Transform {
    let v = t.translation.vector;
    let q = t.rotation;
    Transform {
        translation: RosVector3 { x: v.x, y: v.y, z: v.z },
        rotation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
    }
}

fn image(stamp_ns: i64, w: u32, h: u32, encoding: &str, bytes_per_px: u32, data: Vec<u8>) -> Image {
    Image {
        header: Header::new(stamp_ns, CAMERA_FRAME),
        height: h,
        width: w,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: w * bytes_per_px,
        data,
    }
}

fn u16_le(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Approximate Azure Kinect body frames below the colour optical frame, so that tools expecting
/// the driver's tree find `camera_base` and `depth_camera_link`.
fn static_transforms(stamp_ns: i64) -> TFMessage {
    // camera_base: x forward, y left, z up; in optical axes that is (z, -x, -y).
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(-1.0, 0.0, 0.0),
        Vector3::new(0.0, -1.0, 0.0),
    ]));
    let optical_from_base =
        Isometry3::from_parts(Translation3::new(0.032, 0.0, -0.004), UnitQuaternion::from_rotation_matrix(&r));
    let base_from_depth = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.0018),
        UnitQuaternion::from_rotation_matrix(&r)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -6f64.to_radians()),
    );
    TFMessage {
        transforms: vec![
            TransformStamped {
                header: Header::new(stamp_ns, CAMERA_FRAME),
                child_frame_id: "camera_base".into(),
                transform: to_ros_transform(&optical_from_base),
            },
            TransformStamped {
                header: Header::new(stamp_ns, "camera_base"),
                child_frame_id: "depth_camera_link".into(),
                transform: to_ros_transform(&base_from_depth),
            },
        ],
    }
}

/// Renders every frame of scene `seed` (in order) and hands each to `sink`.
pub fn render_frames(
    seed: u64,
    cfg: &SynthConfig,
    mut sink: impl FnMut(u32, &Isometry3<f64>, &RenderedFrame) -> Result<(), SynthError>,
) -> Result<(), SynthError> {
    cfg.validate()?;
    let layout = cfg.layout.generate(seed);
    let renderer = Renderer::new(&layout);
    let intr = cfg.intrinsics();
    for (i, base) in base_poses(&layout, cfg.num_frames).iter().enumerate() {
        let pose = world_from_camera(base, cfg.camera_height_m, cfg.camera_pitch_down_rad);
        let frame = renderer.render(&pose, &intr, cfg, seed, i as u32);
        sink(i as u32, &pose, &frame)?;
    }
    Ok(())
}

/// Generates scene `seed` into `dir` (created if missing): `scene.mcap`, `scene.json`,
/// `queries.json`. `progress(done, total)` is called after each frame.
pub fn generate_scene(
    seed: u64,
    cfg: &SynthConfig,
    dir: &Path,
    mut progress: impl FnMut(u32, u32),
) -> Result<SceneOutput, SynthError> {
    cfg.validate()?;
    std::fs::create_dir_all(dir).map_err(SynthError::io(dir))?;
    let layout = cfg.layout.generate(seed);
    let truth = SceneTruth::from_layout(&layout, cfg.camera_height_m, cfg.num_frames, [cfg.width, cfg.height]);
    let queries = generate_queries(&truth);
    let intr = cfg.intrinsics();
    let bases = base_poses(&layout, cfg.num_frames);

    let bag_path = dir.join("scene.mcap");
    let mut bag = BagWriter::create(&bag_path)?;
    let t0 = cfg.start_stamp_ns;
    bag.write(TOPIC_TF_STATIC, t0, &static_transforms(t0 as i64))?;
    let mut labels = LabelTable { header: Header::new(t0 as i64, WORLD_FRAME), ids: Vec::new(), labels: Vec::new() };
    for o in &truth.objects {
        labels.ids.push(o.id);
        labels.labels.push(o.label.clone());
    }
    bag.write(TOPIC_LABELS, t0, &labels)?;

    let mut hasher = Sha256::new();
    let (w, h) = (cfg.width, cfg.height);
    let total = cfg.num_frames;
    render_frames(seed, cfg, |i, pose, frame| {
        let stamp = t0 + i as u64 * cfg.frame_period_ns;
        let ns = stamp as i64;
        let base = bases.get(i as usize).copied().unwrap_or(bases[0]);
        let tf = TFMessage {
            transforms: vec![
                TransformStamped {
                    header: Header::new(ns, WORLD_FRAME),
                    child_frame_id: CAMERA_FRAME.into(),
                    transform: to_ros_transform(pose),
                },
                TransformStamped {
                    header: Header::new(ns, WORLD_FRAME),
                    child_frame_id: "base_link".into(),
                    transform: to_ros_transform(&world_from_base(&base)),
                },
            ],
        };
        bag.write(TOPIC_TF, stamp, &tf)?;
        let info = CameraInfo::pinhole(Header::new(ns, CAMERA_FRAME), w, h, intr.fx, intr.fy, intr.cx, intr.cy);
        bag.write(TOPIC_CAMERA_INFO, stamp, &info)?;
        hasher.update(&frame.color_rgb8);
        let depth = u16_le(&frame.depth_mm);
        let ids = u16_le(&frame.instance_ids);
        hasher.update(&depth);
        hasher.update(&ids);
        bag.write(TOPIC_COLOR, stamp, &image(ns, w, h, "rgb8", 3, frame.color_rgb8.clone()))?;
        bag.write(TOPIC_DEPTH, stamp, &image(ns, w, h, "16UC1", 2, depth))?;
        bag.write(TOPIC_INSTANCE_IDS, stamp, &image(ns, w, h, "16UC1", 2, ids))?;
        progress(i + 1, total);
        Ok(())
    })?;
    let bag_path = bag.finish()?;
    let scene_path = dir.join("scene.json");
    truth.save(&scene_path)?;
    let queries_path = dir.join("queries.json");
    queries.save(&queries_path)?;
    let bag_bytes = std::fs::metadata(&bag_path).map_err(SynthError::io(&bag_path))?.len();
    let digest = hasher.finalize();
    let frames_sha256 = digest.iter().map(|b| format!("{b:02x}")).collect();
    tracing::info!(seed, frames = total, bag_bytes, path = %bag_path.display(), "synthetic scene written");
    Ok(SceneOutput {
        dir: dir.to_owned(),
        bag_path,
        scene_path,
        queries_path,
        truth,
        queries,
        num_frames: total,
        bag_bytes,
        frames_sha256,
    })
}
