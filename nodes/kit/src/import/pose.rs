//! Camera poses for recordings that carry none (an Azure Kinect `.mkv`, a dataset folder without
//! a trajectory): a fixed pose, a trajectory file matched to the frame stamps, or the TF of
//! another rosbag2 recording of the same run.
//!
//! Every pose given this way is `map_from_camera_base`: the pose of the camera's body frame
//! `camera_base` (REP 103: x forward, y left, z up) in `map`, not of its optical frame. The
//! importer adds the fixed part of the tree below camera_base (the Azure Kinect driver's
//! `camera_base → depth_camera_link → rgb_camera_link`, or `camera_base → rgb_camera_link` for a
//! dataset folder), so `map → rgb_camera_link` resolves through the chain.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use o3dsim_msgs as m;

use super::{check_translation, folder, frames, topics, transform_msg, FrameWriter, ImportError, ImportOptions};
use crate::bag::{BagReader, RecordedQos};

/// Default largest |frame stamp − pose stamp| that still matches, s (TUM's `associate.py`).
pub const DEFAULT_MAX_TIME_DIFF_S: f64 = 0.02;
/// Largest `max_time_diff_s` accepted, s: beyond, "matched by time" means nothing.
pub const MAX_TIME_DIFF_LIMIT_S: f64 = 10.0;
/// TF of a `tf_from` bag copied this long before the first and after the last frame, ns (on
/// top of the time tolerance), so that interpolation has its neighbouring samples.
pub const TF_COPY_MARGIN_NS: i64 = 1_000_000_000;

/// Where an import takes the camera pose from.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum PoseSource {
    /// The source's own poses: a dataset folder's trajectory (optical camera poses). An `.mkv`
    /// has none: its bag gets the camera's fixed TF tree but no `map` pose.
    #[default]
    Recorded,
    /// A fixed camera: `map_from_camera_base` on `/tf_static`.
    Static(Isometry3<f64>),
    /// A trajectory file of `map_from_camera_base`: TUM (`t tx ty tz qx qy qz qw`, matched to the
    /// frame stamps) or Redwood `.log` (4x4 matrices, pose `i` for frame `i`).
    Trajectory(PathBuf),
    /// `/tf` and `/tf_static` of another rosbag2 recording of the same run (an `.mcap` file or a
    /// rosbag2 folder); its tree must hold `camera_base` below `map`.
    TfFrom(PathBuf),
}

impl PoseSource {
    /// A fixed pose from `x, y, z` (m) and `roll, pitch, yaw` (rad, REP 103 fixed axes X, Y, Z),
    /// refused unless finite and within [`super::MAX_POSE_TRANSLATION_M`].
    pub fn static_from_xyz_rpy(v: [f64; 6]) -> Result<Self, ImportError> {
        let what = Path::new("--static-pose");
        if v.iter().any(|x| !x.is_finite()) {
            return Err(ImportError::invalid(what, format!("{v:?} holds a non-finite number")));
        }
        let [x, y, z, roll, pitch, yaw] = v;
        check_translation(what, "camera_base in map", &Vector3::new(x, y, z))?;
        let rotation = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        Ok(Self::Static(Isometry3::from_parts(Translation3::new(x, y, z), rotation)))
    }
}

/// `camera_base_from_rgb_camera` for a camera without a driver tree (dataset folders): the
/// REP 103 optical frame (z forward, x right, y down) at the body frame's origin.
pub fn camera_base_from_optical() -> Isometry3<f64> {
    // Columns: the optical x, y, z axes in the body frame.
    let r = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    let rot = nalgebra::Rotation3::from_matrix_unchecked(r);
    Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_rotation_matrix(&rot))
}

/// A camera trajectory read from a file.
#[derive(Debug, Clone)]
pub enum Trajectory {
    /// TUM: `(stamp ns, pose)` sorted by stamp.
    Timed(Vec<(i64, Isometry3<f64>)>),
    /// Redwood `.log`: pose by frame index (the first number of each pose's metadata line).
    Indexed(BTreeMap<usize, Isometry3<f64>>),
}

/// Reads a trajectory: Redwood when the name ends in `.log`, else TUM. Every pose must be rigid
/// and within bounds (see [`super::rigid_from_tum`], [`super::rigid_from_matrix`]).
pub fn read_trajectory(path: &Path) -> Result<Trajectory, ImportError> {
    if !path.is_file() {
        return Err(ImportError::invalid(path, "no such trajectory file"));
    }
    let is_log = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("log"));
    if is_log {
        let mut poses = BTreeMap::new();
        for (index, line, pose) in folder::read_redwood_log_indexed(path)? {
            if poses.insert(index, pose).is_some() {
                return Err(ImportError::invalid(path, format!("line {line}: a second pose for frame {index}")));
            }
        }
        if poses.is_empty() {
            return Err(ImportError::invalid(path, "no poses"));
        }
        return Ok(Trajectory::Indexed(poses));
    }
    let rows = folder::read_tum_list(path)?;
    let poses = folder::tum_poses(path, &rows)?;
    let mut timed: Vec<(i64, Isometry3<f64>)> =
        rows.iter().zip(poses).map(|(r, p)| ((r.t * 1e9).round() as i64, p)).collect();
    timed.sort_by_key(|(t, _)| *t);
    if timed.is_empty() {
        return Err(ImportError::invalid(path, "no poses (TUM lines `t tx ty tz qx qy qz qw`)"));
    }
    if let Some(w) = timed.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(ImportError::invalid(path, format!("two poses at {:.9} s", w[0].0 as f64 * 1e-9)));
    }
    Ok(Trajectory::Timed(timed))
}

/// The sample of sorted `stamps` nearest to `t_ns` and its distance, ns.
fn nearest(stamps: &[i64], t_ns: i64) -> Option<(i64, i64)> {
    let i = stamps.partition_point(|s| *s < t_ns);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter_map(|j| stamps.get(j))
        .map(|s| (*s, (s - t_ns).abs()))
        .min_by_key(|(_, d)| *d)
}

impl Trajectory {
    /// `map_from_camera_base` of frame `index` at `t_ns`: a TUM pose interpolated between the
    /// samples on either side when both lie within `tol_ns`, else the nearest within `tol_ns`;
    /// a Redwood pose by index. `Err` says why there is none.
    fn pose_at(&self, index: usize, t_ns: i64, tol_ns: i64) -> Result<Isometry3<f64>, String> {
        match self {
            Trajectory::Indexed(poses) => poses.get(&index).copied().ok_or_else(|| {
                let (lo, hi) = (poses.keys().next().copied().unwrap_or(0), poses.keys().last().copied().unwrap_or(0));
                format!("no pose for frame {index} (the trajectory has {} poses, frames {lo}..={hi})", poses.len())
            }),
            Trajectory::Timed(samples) => {
                let i = samples.partition_point(|(s, _)| *s < t_ns);
                let before = i.checked_sub(1).map(|j| samples[j]);
                let after = samples.get(i).copied();
                if let (Some((s0, a)), Some((s1, b))) = (before, after) {
                    if t_ns - s0 <= tol_ns && s1 - t_ns <= tol_ns && s1 > s0 {
                        let f = (t_ns - s0) as f64 / (s1 - s0) as f64;
                        // Antipodal rotations (a broken trajectory) fall back to the nearer pose.
                        return Ok(a.try_lerp_slerp(&b, f, 1e-9).unwrap_or(if f < 0.5 { a } else { b }));
                    }
                }
                let near = [before, after].into_iter().flatten().min_by_key(|(s, _)| (s - t_ns).abs());
                match near {
                    Some((s, p)) if (s - t_ns).abs() <= tol_ns => Ok(p),
                    Some((s, _)) => Err(format!(
                        "nearest pose at {:.6} s is {:.3} s away{}",
                        s as f64 * 1e-9,
                        (s - t_ns).abs() as f64 * 1e-9,
                        span_hint(samples.first().map_or(0, |f| f.0), samples.last().map_or(0, |l| l.0), t_ns, tol_ns)
                    )),
                    None => Err("the trajectory is empty".into()),
                }
            }
        }
    }
}

/// A hint when `t_ns` lies outside the whole span of the poses: another clock.
fn span_hint(first_ns: i64, last_ns: i64, t_ns: i64, tol_ns: i64) -> String {
    if t_ns < first_ns - tol_ns || t_ns > last_ns + tol_ns {
        let (a, b) = (first_ns as f64 * 1e-9, last_ns as f64 * 1e-9);
        format!(" (poses span {a:.3}..{b:.3} s: another clock? --time-offset-s shifts the frame stamps)")
    } else {
        String::new()
    }
}

/// One edge of a `tf_from` bag's tree: its parent and, for `/tf`, the sample stamps.
#[derive(Debug, Clone)]
struct TfEdge {
    parent: String,
    /// `None` for `/tf_static`.
    stamps_ns: Option<Vec<i64>>,
}

/// The TF of another recording: copied into the import (within the frames' time span) and
/// checked at every frame stamp.
#[derive(Debug)]
struct ExternalTf {
    path: PathBuf,
    statics: Vec<m::TransformStamped>,
    /// Sorted by stamp.
    dynamic: Vec<m::TransformStamped>,
    edges: HashMap<String, TfEdge>,
    /// Next `dynamic` transform to copy.
    cursor: usize,
}

/// The `.mcap` files of a rosbag2 folder (sorted), or the file itself.
fn bag_files(path: &Path) -> Result<Vec<PathBuf>, ImportError> {
    if path.is_file() {
        return Ok(vec![path.to_owned()]);
    }
    if !path.is_dir() {
        return Err(ImportError::invalid(path, "no such bag"));
    }
    let dir = std::fs::read_dir(path).map_err(|source| ImportError::Io { path: path.to_owned(), source })?;
    let mut files: Vec<PathBuf> = dir
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap")))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(ImportError::invalid(path, "rosbag2 folder without an .mcap file (only MCAP storage is read)"));
    }
    Ok(files)
}

/// Transforms whose child the import writes itself (from the recording's calibration).
fn written_by_import(child: &str) -> bool {
    child == frames::DEPTH_CAMERA || child == frames::RGB_CAMERA
}

impl ExternalTf {
    fn read(path: &Path) -> Result<Self, ImportError> {
        let (mut statics, mut dynamic) = (Vec::new(), Vec::new());
        for file in bag_files(path)? {
            let bag = BagReader::open(&file)?;
            for (_, msg) in bag.read_topic::<m::TFMessage>(topics::TF_STATIC)? {
                statics.extend(msg.transforms);
            }
            for (_, msg) in bag.read_topic::<m::TFMessage>(topics::TF)? {
                dynamic.extend(msg.transforms);
            }
        }
        let clean = |v: &mut Vec<m::TransformStamped>| {
            for t in v.iter_mut() {
                t.header.frame_id = t.header.frame_id.trim_start_matches('/').to_string();
                t.child_frame_id = t.child_frame_id.trim_start_matches('/').to_string();
            }
            v.retain(|t| !written_by_import(&t.child_frame_id) && super::isometry_checked(&t.transform).is_some());
        };
        clean(&mut statics);
        clean(&mut dynamic);
        dynamic.sort_by_key(|t| t.header.stamp.as_nanos());
        let mut edges: HashMap<String, TfEdge> = HashMap::new();
        for t in &statics {
            edges.insert(t.child_frame_id.clone(), TfEdge { parent: t.header.frame_id.clone(), stamps_ns: None });
        }
        for t in &dynamic {
            let e = edges
                .entry(t.child_frame_id.clone())
                .or_insert_with(|| TfEdge { parent: t.header.frame_id.clone(), stamps_ns: Some(Vec::new()) });
            // As in a TF buffer, a frame on /tf overrides a static one; the latest parent wins.
            e.parent.clone_from(&t.header.frame_id);
            e.stamps_ns.get_or_insert_with(Vec::new).push(t.header.stamp.as_nanos());
        }
        if !edges.contains_key(frames::CAMERA_BASE) {
            let mut children: Vec<&str> = edges.keys().map(String::as_str).collect();
            children.sort_unstable();
            let have = if children.is_empty() { "none".to_string() } else { children.join(", ") };
            let why = format!(
                "no transform to {} on {} or {} (child frames it has: {have})",
                frames::CAMERA_BASE,
                topics::TF,
                topics::TF_STATIC
            );
            return Err(ImportError::invalid(path, why));
        }
        Ok(Self { path: path.to_owned(), statics, dynamic, edges, cursor: 0 })
    }

    /// Checks that `map → camera_base` resolves at `t_ns`: the chain up from camera_base ends
    /// at `map`, and every `/tf` edge on it has a sample within `tol_ns`.
    fn check(&self, t_ns: i64, tol_ns: i64) -> Result<(), String> {
        let mut cur = frames::CAMERA_BASE.to_string();
        let mut seen = vec![cur.clone()];
        while let Some(edge) = self.edges.get(&cur) {
            if let Some(stamps) = &edge.stamps_ns {
                match nearest(stamps, t_ns) {
                    Some((_, d)) if d <= tol_ns => {}
                    Some((s, d)) => {
                        let (first, last) = (stamps.first().copied().unwrap_or(s), stamps.last().copied().unwrap_or(s));
                        return Err(format!(
                            "TF {} → {cur}: nearest sample at {:.6} s is {:.3} s away{}",
                            edge.parent,
                            s as f64 * 1e-9,
                            d as f64 * 1e-9,
                            span_hint(first, last, t_ns, tol_ns)
                        ));
                    }
                    None => return Err(format!("TF {} → {cur} has no sample", edge.parent)),
                }
            }
            if seen.contains(&edge.parent) {
                return Err(format!("the TF tree has a cycle through {}", edge.parent));
            }
            cur.clone_from(&edge.parent);
            seen.push(cur.clone());
        }
        if cur != frames::MAP {
            return Err(format!("the TF tree above {} ends at {cur}, not {}", frames::CAMERA_BASE, frames::MAP));
        }
        Ok(())
    }

    /// Writes the `/tf` transforms stamped up to `until_ns` not written yet, skipping those
    /// before `from_ns`; transforms of one stamp go into one message.
    fn write_until(&mut self, w: &mut FrameWriter, from_ns: i64, until_ns: i64) -> Result<(), ImportError> {
        while let Some(t) = self.dynamic.get(self.cursor) {
            let stamp = t.header.stamp.as_nanos();
            if stamp > until_ns {
                break;
            }
            let same = self.dynamic[self.cursor..].iter().take_while(|u| u.header.stamp.as_nanos() == stamp).count();
            let end = self.cursor + same;
            if stamp >= from_ns {
                let msg = m::TFMessage { transforms: self.dynamic[self.cursor..end].to_vec() };
                w.bag.write(topics::TF, stamp.max(0) as u64, &msg)?;
            }
            self.cursor = end;
        }
        Ok(())
    }
}

/// The pose source of one import, resolved (files read) and checked.
#[derive(Debug)]
enum Resolved {
    Recorded,
    Static(Isometry3<f64>),
    Trajectory(PathBuf, Trajectory),
    Tf(ExternalTf),
}

/// What the importer does with one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum FramePose {
    /// Write it; with `Some`, also `/tf` `map → camera_base` at its stamp (after its images).
    Write(Option<Isometry3<f64>>),
    /// Leave it out: no pose (counted).
    Skip,
}

/// Gives each frame of an import its pose from [`ImportOptions::pose`].
#[derive(Debug)]
pub(crate) struct Poser {
    source: Resolved,
    tol_ns: i64,
    skip_unposed: bool,
    /// Frames left out for want of a pose.
    pub skipped: usize,
    first_ns: Option<i64>,
    last_ns: Option<i64>,
}

impl Poser {
    /// Reads the trajectory or TF bag the options name and checks the tolerance.
    pub fn new(opts: &ImportOptions) -> Result<Self, ImportError> {
        let tol = opts.max_time_diff_s;
        if !(tol.is_finite() && (0.0..=MAX_TIME_DIFF_LIMIT_S).contains(&tol)) {
            let why = format!("{tol} s: need a finite value in 0..={MAX_TIME_DIFF_LIMIT_S} s");
            return Err(ImportError::invalid(Path::new("--max-time-diff-s"), why));
        }
        let source = match &opts.pose {
            PoseSource::Recorded => Resolved::Recorded,
            PoseSource::Static(p) => {
                check_translation(Path::new("--static-pose"), "camera_base in map", &p.translation.vector)?;
                Resolved::Static(*p)
            }
            PoseSource::Trajectory(path) => Resolved::Trajectory(path.clone(), read_trajectory(path)?),
            PoseSource::TfFrom(path) => Resolved::Tf(ExternalTf::read(path)?),
        };
        let tol_ns = (tol * 1e9).round() as i64;
        Ok(Self { source, tol_ns, skip_unposed: opts.skip_unposed, skipped: 0, first_ns: None, last_ns: None })
    }

    /// True when the source's own poses are used (no pose option given).
    pub fn is_recorded(&self) -> bool {
        matches!(self.source, Resolved::Recorded)
    }

    /// Writes the fixed part: `/tf_static` `map → camera_base` for a fixed camera, the other
    /// bag's `/tf_static` for `tf_from`.
    pub fn write_statics(&self, w: &mut FrameWriter) -> Result<(), ImportError> {
        let transforms = match &self.source {
            Resolved::Static(p) => vec![m::TransformStamped {
                header: m::Header::new(0, frames::MAP),
                child_frame_id: frames::CAMERA_BASE.into(),
                transform: transform_msg(p),
            }],
            Resolved::Tf(tf) if !tf.statics.is_empty() => tf.statics.clone(),
            _ => return Ok(()),
        };
        w.bag.write_with_qos(topics::TF_STATIC, 0, &m::TFMessage { transforms }, RecordedQos::Latched)?;
        Ok(())
    }

    /// The pose of frame `index` (0-based, in import order) stamped `t_ns`; call before writing
    /// its images (a `tf_from` import writes the other bag's TF up to `t_ns` here). A frame
    /// without a pose is an error naming it, or [`FramePose::Skip`] with `skip_unposed`.
    pub fn frame(&mut self, w: &mut FrameWriter, index: usize, t_ns: i64) -> Result<FramePose, ImportError> {
        let tol = self.tol_ns;
        let (path, found) = match &mut self.source {
            Resolved::Recorded | Resolved::Static(_) => return Ok(FramePose::Write(None)),
            Resolved::Trajectory(path, traj) => (path.clone(), traj.pose_at(index, t_ns, tol).map(Some)),
            Resolved::Tf(tf) => {
                let from = self.first_ns.unwrap_or(t_ns) - tol - TF_COPY_MARGIN_NS;
                tf.write_until(w, from, t_ns)?;
                (tf.path.clone(), tf.check(t_ns, tol).map(|()| None))
            }
        };
        match found {
            Ok(pose) => {
                if let Some(p) = &pose {
                    check_translation(&path, &format!("pose of frame {index}"), &p.translation.vector)?;
                }
                self.first_ns.get_or_insert(t_ns);
                self.last_ns = Some(t_ns);
                Ok(FramePose::Write(pose))
            }
            Err(_) if self.skip_unposed => {
                self.skipped += 1;
                Ok(FramePose::Skip)
            }
            Err(why) => {
                let tol_s = tol as f64 * 1e-9;
                let msg = format!(
                    "frame {index} at {:.6} s has no pose within {tol_s} s: {why}; raise --max-time-diff-s, \
                     or --skip-unposed leaves such frames out",
                    t_ns as f64 * 1e-9
                );
                Err(ImportError::invalid(&path, msg))
            }
        }
    }

    /// Writes `/tf` `map → camera_base` at `t_ns` when [`Poser::frame`] gave a pose.
    pub fn write_frame_tf(
        &self,
        w: &mut FrameWriter,
        t_ns: i64,
        pose: Option<Isometry3<f64>>,
    ) -> Result<(), ImportError> {
        if let Some(p) = pose {
            let tf = m::TFMessage {
                transforms: vec![m::TransformStamped {
                    header: m::Header::new(t_ns, frames::MAP),
                    child_frame_id: frames::CAMERA_BASE.into(),
                    transform: transform_msg(&p),
                }],
            };
            w.bag.write(topics::TF, t_ns.max(0) as u64, &tf)?;
        }
        Ok(())
    }

    /// After the last frame: the rest of a `tf_from` bag's TF within the margin.
    pub fn finish(&mut self, w: &mut FrameWriter) -> Result<(), ImportError> {
        if let (Resolved::Tf(tf), Some(first), Some(last)) = (&mut self.source, self.first_ns, self.last_ns) {
            let margin = self.tol_ns + TF_COPY_MARGIN_NS;
            tf.write_until(w, first - margin, last + margin)?;
        }
        Ok(())
    }
}
