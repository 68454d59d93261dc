//! Dataset folders: Redwood/Open3D (`image/`, `depth/`, `.log` trajectories, y-up world) and
//! TUM RGB-D (`rgb.txt`, `depth.txt`, `groundtruth.txt`, depth scale 5000).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix4};
use o3dsim_msgs as m;

use super::pose::{camera_base_from_optical, FramePose, Poser};
use super::{
    check_translation, decode_image, depth_mm_image, frames, map_from_y_up_world, rigid_from_matrix, rigid_from_tum,
    ColorPayload, FrameWriter, ImageCodec, ImportError, ImportOptions, ImportSummary, Progress,
};

/// Header stamp of frame 0 for sources without timestamps (Redwood), ns: 2020-09-13T12:26:40Z.
pub const SYNTHETIC_EPOCH_NS: i64 = 1_600_000_000_000_000_000;
/// Frame period for sources without timestamps, ns (30 Hz).
pub const SYNTHETIC_PERIOD_NS: i64 = 33_333_333;
/// Redwood/PrimeSense default intrinsics (fx, fy, cx, cy) when the folder has no camera JSON.
pub const PRIMESENSE_INTRINSICS: [f64; 4] = [525.0, 525.0, 319.5, 239.5];
/// Largest colour/depth stamp difference paired in a TUM folder, s (as TUM's associate.py).
pub const TUM_MAX_DIFFERENCE_S: f64 = 0.02;

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ImportError + '_ {
    move |source| ImportError::Io { path: path.to_owned(), source }
}

/// Imports a Redwood or TUM folder, telling them apart by their files.
pub fn import_folder(
    dir: &Path,
    out: &Path,
    opts: &ImportOptions,
    progress: Progress<'_>,
) -> Result<ImportSummary, ImportError> {
    if dir.join("rgb.txt").is_file() && dir.join("depth.txt").is_file() {
        import_tum(dir, out, opts, progress)
    } else if dir.join("image").is_dir() && dir.join("depth").is_dir() {
        import_redwood(dir, out, opts, progress)
    } else {
        Err(ImportError::invalid(dir, "unknown folder layout: expected Redwood (image/, depth/, *.log) or TUM (rgb.txt, depth.txt, groundtruth.txt)"))
    }
}

/// Parses a Redwood `.log` trajectory: per pose a line `i j n` then four matrix rows. Each pose
/// must be rigid (see [`super::rigid_from_matrix`]); errors name the pose and its line.
pub fn read_redwood_log(path: &Path) -> Result<Vec<Isometry3<f64>>, ImportError> {
    Ok(read_redwood_blocks(path)?.into_iter().map(|(_, _, pose)| pose).collect())
}

/// Like [`read_redwood_log`], with each pose's frame index (the first number of its metadata
/// line `i j n`) and the 1-based line of that metadata line: `(index, line, pose)`.
pub fn read_redwood_log_indexed(path: &Path) -> Result<Vec<(usize, usize, Isometry3<f64>)>, ImportError> {
    read_redwood_blocks(path)?
        .into_iter()
        .map(|(line_no, meta, pose)| {
            let index = meta.split_whitespace().next().and_then(|i| i.parse::<usize>().ok()).ok_or_else(|| {
                let why = format!("line {line_no}: metadata {meta:?} does not start with a frame index");
                ImportError::invalid(path, why)
            })?;
            Ok((index, line_no, pose))
        })
        .collect()
}

/// Each pose block of a `.log`: (1-based line of its metadata line, that line's text, pose).
fn read_redwood_blocks(path: &Path) -> Result<Vec<(usize, String, Isometry3<f64>)>, ImportError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    // (1-based line number, text) of the non-empty lines.
    let lines: Vec<(usize, &str)> =
        text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()).map(|(i, l)| (i + 1, l)).collect();
    if !lines.len().is_multiple_of(5) {
        return Err(ImportError::invalid(
            path,
            format!("{} non-empty lines is not a multiple of 5 (a header line and 4 rows per pose)", lines.len()),
        ));
    }
    let mut poses = Vec::with_capacity(lines.len() / 5);
    for (k, block) in lines.chunks(5).enumerate() {
        let mut mat = Matrix4::<f64>::zeros();
        for (r, (line_no, row)) in block[1..].iter().enumerate() {
            let parsed: Result<Vec<f64>, _> = row.split_whitespace().map(str::parse).collect();
            let vals = parsed.map_err(|e| ImportError::invalid(path, format!("pose {k}, line {line_no}: {e}")))?;
            if vals.len() != 4 || vals.iter().any(|v| !v.is_finite()) {
                let why = format!("pose {k}, line {line_no}: expected 4 finite numbers, got {row:?}");
                return Err(ImportError::invalid(path, why));
            }
            for (c, v) in vals.iter().enumerate() {
                mat[(r, c)] = *v;
            }
        }
        let first_line = block[0].0;
        let pose = rigid_from_matrix(path, &format!("pose {k} (lines {first_line}-{})", first_line + 4), &mat)?;
        poses.push((first_line, block[0].1.trim().to_string(), pose));
    }
    Ok(poses)
}

fn sorted_files(dir: &Path, exts: &[&str]) -> Result<Vec<PathBuf>, ImportError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| exts.iter().any(|x| e.eq_ignore_ascii_case(x)))
        })
        .collect();
    files.sort();
    Ok(files)
}

fn read_intrinsics_json(dir: &Path) -> Result<Option<(u32, u32, [f64; 4])>, ImportError> {
    let Some(path) = sorted_files(dir, &["json"])?
        .into_iter()
        .find(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("camera")))
    else {
        return Ok(None);
    };
    let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| ImportError::invalid(&path, e.to_string()))?;
    let k: Vec<f64> =
        v["intrinsic_matrix"].as_array().map(|a| a.iter().filter_map(|x| x.as_f64()).collect()).unwrap_or_default();
    let (w, h) = (v["width"].as_u64(), v["height"].as_u64());
    match (k.len(), w, h) {
        // Open3D's PinholeCameraIntrinsic JSON: column-major 3x3.
        (9, Some(w), Some(h)) => {
            let size = (u32::try_from(w).ok().filter(|w| *w > 0), u32::try_from(h).ok().filter(|h| *h > 0));
            let (Some(w), Some(h)) = size else {
                return Err(ImportError::invalid(&path, format!("image size {w}x{h} is not a positive 32-bit size")));
            };
            let k = [k[0], k[4], k[6], k[7]];
            check_intrinsics(&path, &k)?;
            Ok(Some((w, h, k)))
        }
        _ => Err(ImportError::invalid(&path, "expected width, height and a 9-element column-major intrinsic_matrix")),
    }
}

/// Refuses intrinsics that would give garbage geometry: fx, fy finite and > 0, cx, cy finite.
fn check_intrinsics(path: &Path, k: &[f64; 4]) -> Result<(), ImportError> {
    let [fx, fy, cx, cy] = *k;
    if !(fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0 && cx.is_finite() && cy.is_finite()) {
        let why = format!("intrinsics fx={fx} fy={fy} cx={cx} cy={cy}: need finite values, fx, fy > 0");
        return Err(ImportError::invalid(path, why));
    }
    Ok(())
}

/// A colour frame as it goes into the bag, its size and the format string of its real codec (a
/// JPEG named `.png` is imported as the JPEG it is).
fn color_payload(path: &Path, raw: bool) -> Result<(ColorPayload, u32, u32, &'static str), ImportError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let (codec, decoded) = decode_image(path, &bytes, None)?;
    let (w, h) = (decoded.width(), decoded.height());
    if raw {
        let rgb = decoded.to_rgb8();
        let step = w.checked_mul(3).ok_or_else(|| ImportError::invalid(path, format!("image width {w} too large")))?;
        let data = rgb.into_raw();
        let (header, encoding) = (m::Header::default(), "rgb8".to_string());
        let img = m::Image { header, height: h, width: w, encoding, is_bigendian: 0, step, data };
        return Ok((ColorPayload::Raw(img), w, h, codec.format_name()));
    }
    Ok((ColorPayload::Compressed(bytes), w, h, codec.format_name()))
}

fn depth_payload(path: &Path, units_per_m: f64) -> Result<(m::Image, u32, u32), ImportError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    if ImageCodec::sniff(&bytes) != Some(ImageCodec::Png) {
        return Err(ImportError::invalid(path, "depth must be a 16-bit single-channel PNG; this file is not PNG data"));
    }
    let (_, decoded) = decode_image(path, &bytes, None)?;
    let luma = match decoded {
        image::DynamicImage::ImageLuma16(l) => l,
        other => {
            return Err(ImportError::invalid(
                path,
                format!("depth must be a 16-bit single-channel PNG, found {:?}", other.color()),
            ))
        }
    };
    let (w, h) = luma.dimensions();
    let raw = luma.into_raw();
    let mm: Vec<u16> = if (units_per_m - 1000.0).abs() < 1e-9 {
        raw
    } else {
        let f = 1000.0 / units_per_m;
        raw.iter().map(|&d| (d as f64 * f).round().min(u16::MAX as f64) as u16).collect()
    };
    Ok((depth_mm_image(w, h, &mm), w, h))
}

/// Raw depth units per metre: finite and > 0 (1000 = mm, TUM 5000).
fn check_depth_scale(path: &Path, units_per_m: f64) -> Result<f64, ImportError> {
    if !(units_per_m.is_finite() && units_per_m > 0.0) {
        let why = format!("depth scale {units_per_m} units per metre: need a finite value > 0");
        return Err(ImportError::invalid(path, why));
    }
    Ok(units_per_m)
}

fn check_sizes(path: &Path, color: (u32, u32), depth: (u32, u32)) -> Result<(), ImportError> {
    if color != depth {
        return Err(ImportError::invalid(
            path,
            format!(
                "depth is {}x{} but colour is {}x{}; registered depth must match the colour image",
                depth.0, depth.1, color.0, color.1
            ),
        ));
    }
    Ok(())
}

/// What a folder names when it has no poses and no pose option was given.
const NO_POSES_HINT: &str =
    "give the camera pose with --trajectory FILE, --static-pose x,y,z,roll,pitch,yaw or --tf-from BAG";

/// Writes a folder's fixed tree for a given pose (`camera_base → rgb_camera_link`, optical).
fn write_folder_statics(writer: &mut FrameWriter, poser: &Poser) -> Result<(), ImportError> {
    writer.write_static(&[(frames::CAMERA_BASE, frames::RGB_CAMERA, camera_base_from_optical())])?;
    poser.write_statics(writer)
}

/// Redwood/Open3D folder (e.g. augmented ICL-NUIM `livingroom1`).
///
/// The trajectory is the `.log` with the most poses; when a `*gt*.log` is present too, the
/// trajectory is anchored on its frame-0 pose (estimated poses relative to frame 0 become world
/// poses). The y-up world becomes the z-up `map` frame. With a pose option
/// ([`ImportOptions::pose`]) the folder's own `.log` files are not used.
pub fn import_redwood(
    dir: &Path,
    out: &Path,
    opts: &ImportOptions,
    progress: Progress<'_>,
) -> Result<ImportSummary, ImportError> {
    let mut poser = Poser::new(opts)?;
    let colors = sorted_files(&dir.join("image"), &["jpg", "jpeg", "png"])?;
    let depths = sorted_files(&dir.join("depth"), &["png"])?;
    if colors.is_empty() {
        return Err(ImportError::invalid(&dir.join("image"), "no colour images"));
    }
    let stem = |p: &Path| p.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_owned();
    for (i, c) in colors.iter().enumerate() {
        let want = stem(c);
        if depths.get(i).map(|d| stem(d)) != Some(want.clone()) {
            let missing = dir.join("depth").join(format!("{want}.png"));
            return Err(ImportError::invalid(
                &missing,
                format!("missing depth frame for colour frame {i} ({})", c.display()),
            ));
        }
    }
    if depths.len() > colors.len() {
        return Err(ImportError::invalid(&depths[colors.len()], "depth frame without a colour frame"));
    }
    let n = opts.max_frames.map_or(colors.len(), |m| m.min(colors.len()));
    // The folder's own trajectory, `map_from_camera` per frame, unless a pose option is given.
    let mut recorded: Option<(PathBuf, Vec<Isometry3<f64>>)> = None;
    if poser.is_recorded() {
        let logs = sorted_files(dir, &["log"])?;
        let mut parsed = Vec::new();
        for l in &logs {
            parsed.push((l.clone(), read_redwood_log(l)?));
        }
        let Some((traj_path, traj)) = parsed.iter().max_by_key(|(_, p)| p.len()).cloned() else {
            return Err(ImportError::invalid(dir, format!("no .log trajectory: {NO_POSES_HINT}")));
        };
        if traj.len() < n {
            let why = format!("fewer poses than frames: {} poses for {} frames", traj.len(), n);
            return Err(ImportError::invalid(&traj_path, why));
        }
        let is_gt = |p: &Path| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.contains("gt"));
        let anchor = parsed.iter().find(|(p, poses)| *p != traj_path && !poses.is_empty() && is_gt(p));
        // world_from_camera_i = world_from_camera0 (truth) * camera0_from_camera_i (estimate).
        let world_from_traj = match anchor {
            Some((_, gt)) => gt[0] * traj[0].inverse(),
            None => Isometry3::identity(),
        };
        let poses = traj.iter().take(n).map(|p| map_from_y_up_world() * world_from_traj * p).collect();
        recorded = Some((traj_path, poses));
    }

    let (w0, h0, from_json) = match read_intrinsics_json(dir)? {
        Some((w, h, k)) => (w, h, Some(k)),
        None => (0, 0, None),
    };
    let k = opts.intrinsics.or(from_json).unwrap_or(PRIMESENSE_INTRINSICS);
    check_intrinsics(dir, &k)?;
    let [fx, fy, cx, cy] = k;
    let units_per_m = check_depth_scale(dir, opts.depth_scale.unwrap_or(1000.0))?;
    let mut writer = FrameWriter::new(out)?;
    if recorded.is_none() {
        write_folder_statics(&mut writer, &poser)?;
    }
    for i in 0..n {
        let stamp = (SYNTHETIC_EPOCH_NS + i as i64 * SYNTHETIC_PERIOD_NS).saturating_add(opts.time_offset_ns);
        let own_pose = match &recorded {
            Some((traj_path, poses)) => {
                let pose = poses[i];
                check_translation(traj_path, &format!("map pose of frame {i}"), &pose.translation.vector)?;
                Some(pose)
            }
            None => None,
        };
        let FramePose::Write(frame_pose) = poser.frame(&mut writer, i, stamp)? else {
            continue;
        };
        let (color, cw, ch, format) = color_payload(&colors[i], opts.raw_color)?;
        let (depth, dw, dh) = depth_payload(&depths[i], units_per_m)?;
        check_sizes(&depths[i], (cw, ch), (dw, dh))?;
        if w0 != 0 && (w0, h0) != (cw, ch) && opts.intrinsics.is_none() {
            return Err(ImportError::invalid(
                &colors[i],
                format!("image is {cw}x{ch} but the camera JSON says {w0}x{h0}"),
            ));
        }
        let info = m::CameraInfo::pinhole(m::Header::default(), cw, ch, fx, fy, cx, cy);
        writer.write_frame_with_format(stamp, color, format, depth, &info, own_pose.as_ref())?;
        poser.write_frame_tf(&mut writer, stamp, frame_pose)?;
        progress(i + 1, n);
    }
    finish_folder(writer, poser, out, dir, "redwood")
}

/// Ends a folder import: the rest of a `tf_from` bag's TF, and an error when every frame lacked
/// a pose.
fn finish_folder(
    mut writer: FrameWriter,
    mut poser: Poser,
    out: &Path,
    dir: &Path,
    source: &str,
) -> Result<ImportSummary, ImportError> {
    if writer.frames == 0 {
        let why = format!("none of the {} frames has a pose within the time tolerance", poser.skipped);
        return Err(ImportError::invalid(dir, why));
    }
    poser.finish(&mut writer)?;
    let skipped = poser.skipped;
    writer.finish(out, source, skipped)
}

/// Latest TUM timestamp accepted, s: later ones do not fit i64 nanoseconds (year 2262).
const MAX_TUM_STAMP_S: f64 = 9.2e9;

/// One line of a TUM list file.
#[derive(Debug, Clone)]
pub(crate) struct TumRow {
    /// Timestamp, s.
    pub t: f64,
    /// The values after it.
    pub cols: Vec<String>,
    /// 1-based line number, for errors.
    pub line: usize,
}

/// Reads a TUM list file: `timestamp value...` per line, `#` comments.
pub(crate) fn read_tum_list(path: &Path) -> Result<Vec<TumRow>, ImportError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split_whitespace();
        let t: f64 = parts
            .next()
            .and_then(|s| s.parse().ok())
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| ImportError::invalid(path, format!("line {}: no timestamp", i + 1)))?;
        if !(0.0..MAX_TUM_STAMP_S).contains(&t) {
            return Err(ImportError::invalid(path, format!("line {}: timestamp {t} s is out of range", i + 1)));
        }
        out.push(TumRow { t, cols: parts.map(str::to_owned).collect(), line: i + 1 });
    }
    Ok(out)
}

fn nearest(list: &[TumRow], t: f64, max_dt: f64) -> Option<usize> {
    let i = list.partition_point(|r| r.t < t);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter(|&j| j < list.len())
        .min_by(|&a, &b| (list[a].t - t).abs().total_cmp(&(list[b].t - t).abs()))
        .filter(|&j| (list[j].t - t).abs() <= max_dt)
}

/// Parses and checks every pose of a TUM trajectory (see [`super::rigid_from_tum`]).
pub(crate) fn tum_poses(path: &Path, gt: &[TumRow]) -> Result<Vec<Isometry3<f64>>, ImportError> {
    gt.iter()
        .map(|row| {
            let what = format!("line {}", row.line);
            let parsed: Result<Vec<f64>, _> = row.cols.iter().map(|s| s.parse::<f64>()).collect();
            let v = parsed.map_err(|e| ImportError::invalid(path, format!("{what}: {e}")))?;
            let v: [f64; 7] = v.try_into().map_err(|_| {
                ImportError::invalid(path, format!("{what}: expected `timestamp tx ty tz qx qy qz qw`"))
            })?;
            rigid_from_tum(path, &what, &v)
        })
        .collect()
}

/// TUM RGB-D folder. Colour frames are paired with the nearest depth and pose within
/// [`TUM_MAX_DIFFERENCE_S`]; colour frames with no partner are skipped. The mocap world is
/// taken as the `map` frame. Every pose must be finite, rigid and within bounds, even unused.
/// With a pose option ([`ImportOptions::pose`]) `groundtruth.txt` is not needed nor read.
pub fn import_tum(
    dir: &Path,
    out: &Path,
    opts: &ImportOptions,
    progress: Progress<'_>,
) -> Result<ImportSummary, ImportError> {
    let mut poser = Poser::new(opts)?;
    let mut rgb = read_tum_list(&dir.join("rgb.txt"))?;
    let mut depth = read_tum_list(&dir.join("depth.txt"))?;
    let gt_path = dir.join("groundtruth.txt");
    let mut gt = Vec::new();
    if poser.is_recorded() {
        if !gt_path.is_file() {
            return Err(ImportError::invalid(&gt_path, format!("no such file: {NO_POSES_HINT}")));
        }
        gt = read_tum_list(&gt_path)?;
    }
    for l in [&mut rgb, &mut depth, &mut gt] {
        l.sort_by(|a, b| a.t.total_cmp(&b.t));
    }
    if gt.is_empty() && poser.is_recorded() {
        return Err(ImportError::invalid(&gt_path, "no poses"));
    }
    let poses = tum_poses(&gt_path, &gt)?;
    let k = opts.intrinsics.unwrap_or(PRIMESENSE_INTRINSICS);
    check_intrinsics(dir, &k)?;
    let [fx, fy, cx, cy] = k;
    let units_per_m = check_depth_scale(dir, opts.depth_scale.unwrap_or(5000.0))?;
    let mut pairs = Vec::new();
    for row in &rgb {
        let t = row.t;
        let Some(d) = nearest(&depth, t, TUM_MAX_DIFFERENCE_S) else {
            continue;
        };
        // The folder's own pose; with a pose option the poser gives it later.
        let own = if poser.is_recorded() {
            match nearest(&gt, t, TUM_MAX_DIFFERENCE_S) {
                Some(p) => Some(poses[p]),
                None => continue,
            }
        } else {
            None
        };
        let no_name = |path: &Path, line: usize| ImportError::invalid(path, format!("line {line}: no file name"));
        let file = row.cols.first().ok_or_else(|| no_name(&dir.join("rgb.txt"), row.line))?;
        let dfile = depth[d].cols.first().ok_or_else(|| no_name(&dir.join("depth.txt"), depth[d].line))?;
        pairs.push((t, dir.join(file), dir.join(dfile), own));
    }
    if pairs.is_empty() {
        let what = if poser.is_recorded() { "a depth frame and a pose" } else { "a depth frame" };
        return Err(ImportError::invalid(dir, format!("no colour frame has {what} within {TUM_MAX_DIFFERENCE_S} s")));
    }
    let n = opts.max_frames.map_or(pairs.len(), |m| m.min(pairs.len()));
    let mut writer = FrameWriter::new(out)?;
    if !poser.is_recorded() {
        write_folder_statics(&mut writer, &poser)?;
    }
    for (i, (t, cpath, dpath, own_pose)) in pairs.iter().take(n).enumerate() {
        let stamp = ((t * 1e9).round() as i64).saturating_add(opts.time_offset_ns);
        let FramePose::Write(frame_pose) = poser.frame(&mut writer, i, stamp)? else {
            continue;
        };
        for p in [cpath, dpath] {
            if !p.is_file() {
                return Err(ImportError::invalid(p, "listed frame is missing"));
            }
        }
        let (color, cw, ch, format) = color_payload(cpath, opts.raw_color)?;
        let (depth_img, dw, dh) = depth_payload(dpath, units_per_m)?;
        check_sizes(dpath, (cw, ch), (dw, dh))?;
        let info = m::CameraInfo::pinhole(m::Header::default(), cw, ch, fx, fy, cx, cy);
        writer.write_frame_with_format(stamp, color, format, depth_img, &info, own_pose.as_ref())?;
        poser.write_frame_tf(&mut writer, stamp, frame_pose)?;
        progress(i + 1, n);
    }
    finish_folder(writer, poser, out, dir, "tum")
}
