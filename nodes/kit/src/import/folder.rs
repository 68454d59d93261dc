//! Dataset folders: Redwood/Open3D (`image/`, `depth/`, `.log` trajectories, y-up world) and
//! TUM RGB-D (`rgb.txt`, `depth.txt`, `groundtruth.txt`, depth scale 5000).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix4, Quaternion, Translation3, UnitQuaternion};
use o3dsim_msgs as m;

use super::{depth_mm_image, map_from_y_up_world, ColorPayload, FrameWriter, ImportError, ImportOptions, ImportSummary, Progress};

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
pub fn import_folder(dir: &Path, out: &Path, opts: &ImportOptions, progress: Progress<'_>) -> Result<ImportSummary, ImportError> {
    if dir.join("rgb.txt").is_file() && dir.join("depth.txt").is_file() {
        import_tum(dir, out, opts, progress)
    } else if dir.join("image").is_dir() && dir.join("depth").is_dir() {
        import_redwood(dir, out, opts, progress)
    } else {
        Err(ImportError::invalid(dir, "unknown folder layout: expected Redwood (image/, depth/, *.log) or TUM (rgb.txt, depth.txt, groundtruth.txt)"))
    }
}

/// Parses a Redwood `.log` trajectory: per pose a line `i j n` then four matrix rows.
pub fn read_redwood_log(path: &Path) -> Result<Vec<Isometry3<f64>>, ImportError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    if lines.len() % 5 != 0 {
        return Err(ImportError::invalid(path, format!("{} non-empty lines is not a multiple of 5 (a header line and 4 rows per pose)", lines.len())));
    }
    let mut poses = Vec::with_capacity(lines.len() / 5);
    for (k, block) in lines.chunks(5).enumerate() {
        let mut mat = Matrix4::<f64>::zeros();
        for (r, row) in block[1..].iter().enumerate() {
            let vals: Vec<f64> = row.split_whitespace().map(str::parse).collect::<Result<_, _>>().map_err(|e| ImportError::invalid(path, format!("pose {k}, row {r}: {e}")))?;
            if vals.len() != 4 || vals.iter().any(|v| !v.is_finite()) {
                return Err(ImportError::invalid(path, format!("pose {k}, row {r}: expected 4 finite numbers, got {row:?}")));
            }
            for (c, v) in vals.iter().enumerate() {
                mat[(r, c)] = *v;
            }
        }
        poses.push(super::isometry_from_matrix(&mat));
    }
    Ok(poses)
}

fn sorted_files(dir: &Path, exts: &[&str]) -> Result<Vec<PathBuf>, ImportError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|e| e.to_str()).is_some_and(|e| exts.iter().any(|x| e.eq_ignore_ascii_case(x))))
        .collect();
    files.sort();
    Ok(files)
}

fn read_intrinsics_json(dir: &Path) -> Result<Option<(u32, u32, [f64; 4])>, ImportError> {
    let Some(path) = sorted_files(dir, &["json"])?.into_iter().find(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("camera"))) else {
        return Ok(None);
    };
    let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| ImportError::invalid(&path, e.to_string()))?;
    let k: Vec<f64> = v["intrinsic_matrix"].as_array().map(|a| a.iter().filter_map(|x| x.as_f64()).collect()).unwrap_or_default();
    let (w, h) = (v["width"].as_u64(), v["height"].as_u64());
    match (k.len(), w, h) {
        // Open3D's PinholeCameraIntrinsic JSON: column-major 3x3.
        (9, Some(w), Some(h)) => Ok(Some((w as u32, h as u32, [k[0], k[4], k[6], k[7]]))),
        _ => Err(ImportError::invalid(&path, "expected width, height and a 9-element column-major intrinsic_matrix")),
    }
}

fn color_payload(path: &Path, raw: bool) -> Result<(ColorPayload, u32, u32), ImportError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let decoded = image::load_from_memory(&bytes).map_err(|source| ImportError::Image { path: path.to_owned(), source })?;
    let (w, h) = (decoded.width(), decoded.height());
    if raw {
        let rgb = decoded.to_rgb8();
        let img = m::Image { header: m::Header::default(), height: h, width: w, encoding: "rgb8".into(), is_bigendian: 0, step: w * 3, data: rgb.into_raw() };
        return Ok((ColorPayload::Raw(img), w, h));
    }
    Ok((ColorPayload::Compressed(bytes), w, h))
}

fn format_of(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("png") => "png",
        _ => "jpeg",
    }
}

fn depth_payload(path: &Path, units_per_m: f64) -> Result<(m::Image, u32, u32), ImportError> {
    let decoded = image::open(path).map_err(|source| ImportError::Image { path: path.to_owned(), source })?;
    let luma = match decoded {
        image::DynamicImage::ImageLuma16(l) => l,
        other => return Err(ImportError::invalid(path, format!("depth must be a 16-bit single-channel PNG, found {:?}", other.color()))),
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

fn check_sizes(path: &Path, color: (u32, u32), depth: (u32, u32)) -> Result<(), ImportError> {
    if color != depth {
        return Err(ImportError::invalid(path, format!("depth is {}x{} but colour is {}x{}; registered depth must match the colour image", depth.0, depth.1, color.0, color.1)));
    }
    Ok(())
}

/// Redwood/Open3D folder (e.g. augmented ICL-NUIM `livingroom1`).
///
/// The trajectory is the `.log` with the most poses; when a `*gt*.log` is present too, the
/// trajectory is anchored on its frame-0 pose (estimated poses relative to frame 0 become world
/// poses). The y-up world becomes the z-up `map` frame.
pub fn import_redwood(dir: &Path, out: &Path, opts: &ImportOptions, progress: Progress<'_>) -> Result<ImportSummary, ImportError> {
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
            return Err(ImportError::invalid(&missing, format!("missing depth frame for colour frame {i} ({})", c.display())));
        }
    }
    if depths.len() > colors.len() {
        return Err(ImportError::invalid(&depths[colors.len()], "depth frame without a colour frame"));
    }
    let logs = sorted_files(dir, &["log"])?;
    let mut parsed = Vec::new();
    for l in &logs {
        parsed.push((l.clone(), read_redwood_log(l)?));
    }
    let Some((traj_path, traj)) = parsed.iter().max_by_key(|(_, p)| p.len()).cloned() else {
        return Err(ImportError::invalid(dir, "no .log trajectory"));
    };
    let n = opts.max_frames.map_or(colors.len(), |m| m.min(colors.len()));
    if traj.len() < n {
        return Err(ImportError::invalid(&traj_path, format!("fewer poses than frames: {} poses for {} frames", traj.len(), n)));
    }
    let anchor = parsed.iter().find(|(p, poses)| *p != traj_path && !poses.is_empty() && p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.contains("gt")));
    // world_from_camera_i = world_from_camera0 (truth) * camera0_from_camera_i (estimate).
    let world_from_traj = match anchor {
        Some((_, gt)) => gt[0] * traj[0].inverse(),
        None => Isometry3::identity(),
    };
    let map_from_camera = |i: usize| map_from_y_up_world() * world_from_traj * traj[i];

    let (w0, h0, from_json) = match read_intrinsics_json(dir)? {
        Some((w, h, k)) => (w, h, Some(k)),
        None => (0, 0, None),
    };
    let [fx, fy, cx, cy] = opts.intrinsics.or(from_json).unwrap_or(PRIMESENSE_INTRINSICS);
    let units_per_m = opts.depth_scale.unwrap_or(1000.0);
    let mut writer = FrameWriter::new(out)?;
    for i in 0..n {
        let (color, cw, ch) = color_payload(&colors[i], opts.raw_color)?;
        let (depth, dw, dh) = depth_payload(&depths[i], units_per_m)?;
        check_sizes(&depths[i], (cw, ch), (dw, dh))?;
        if w0 != 0 && (w0, h0) != (cw, ch) && opts.intrinsics.is_none() {
            return Err(ImportError::invalid(&colors[i], format!("image is {cw}x{ch} but the camera JSON says {w0}x{h0}")));
        }
        let info = m::CameraInfo::pinhole(m::Header::default(), cw, ch, fx, fy, cx, cy);
        let stamp = SYNTHETIC_EPOCH_NS + i as i64 * SYNTHETIC_PERIOD_NS;
        writer.write_frame_with_format(stamp, color, format_of(&colors[i]), depth, &info, Some(&map_from_camera(i)))?;
        progress(i + 1, n);
    }
    writer.finish(out, "redwood")
}

/// Reads a TUM list file: `timestamp value...` per line, `#` comments.
fn read_tum_list(path: &Path) -> Result<Vec<(f64, Vec<String>)>, ImportError> {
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
        out.push((t, parts.map(str::to_owned).collect()));
    }
    Ok(out)
}

fn nearest(list: &[(f64, Vec<String>)], t: f64, max_dt: f64) -> Option<usize> {
    let i = list.partition_point(|(s, _)| *s < t);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter(|&j| j < list.len())
        .min_by(|&a, &b| (list[a].0 - t).abs().total_cmp(&(list[b].0 - t).abs()))
        .filter(|&j| (list[j].0 - t).abs() <= max_dt)
}

/// TUM RGB-D folder. Colour frames are paired with the nearest depth and pose within
/// [`TUM_MAX_DIFFERENCE_S`]; colour frames with no partner are skipped. The mocap world is
/// taken as the `map` frame.
pub fn import_tum(dir: &Path, out: &Path, opts: &ImportOptions, progress: Progress<'_>) -> Result<ImportSummary, ImportError> {
    let mut rgb = read_tum_list(&dir.join("rgb.txt"))?;
    let mut depth = read_tum_list(&dir.join("depth.txt"))?;
    let gt_path = dir.join("groundtruth.txt");
    let mut gt = read_tum_list(&gt_path)?;
    for l in [&mut rgb, &mut depth, &mut gt] {
        l.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    if gt.is_empty() {
        return Err(ImportError::invalid(&gt_path, "no poses"));
    }
    let [fx, fy, cx, cy] = opts.intrinsics.unwrap_or(PRIMESENSE_INTRINSICS);
    let units_per_m = opts.depth_scale.unwrap_or(5000.0);
    let mut pairs = Vec::new();
    for (t, cols) in &rgb {
        let (Some(d), Some(p)) = (nearest(&depth, *t, TUM_MAX_DIFFERENCE_S), nearest(&gt, *t, TUM_MAX_DIFFERENCE_S)) else {
            continue;
        };
        let file = cols.first().ok_or_else(|| ImportError::invalid(&dir.join("rgb.txt"), format!("stamp {t}: no file name")))?;
        let dfile = depth[d].1.first().ok_or_else(|| ImportError::invalid(&dir.join("depth.txt"), "no file name"))?;
        let v: Vec<f64> = gt[p].1.iter().map(|s| s.parse::<f64>()).collect::<Result<_, _>>().map_err(|e| ImportError::invalid(&gt_path, format!("stamp {}: {e}", gt[p].0)))?;
        if v.len() != 7 || v.iter().any(|x| !x.is_finite()) {
            return Err(ImportError::invalid(&gt_path, format!("stamp {}: expected tx ty tz qx qy qz qw", gt[p].0)));
        }
        let pose = Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5])));
        pairs.push((*t, dir.join(file), dir.join(dfile), pose));
    }
    if pairs.is_empty() {
        return Err(ImportError::invalid(dir, "no colour frame has a depth frame and a pose within 0.02 s"));
    }
    let n = opts.max_frames.map_or(pairs.len(), |m| m.min(pairs.len()));
    let mut writer = FrameWriter::new(out)?;
    for (i, (t, cpath, dpath, pose)) in pairs.iter().take(n).enumerate() {
        for p in [cpath, dpath] {
            if !p.is_file() {
                return Err(ImportError::invalid(p, "listed frame is missing"));
            }
        }
        let (color, cw, ch) = color_payload(cpath, opts.raw_color)?;
        let (depth_img, dw, dh) = depth_payload(dpath, units_per_m)?;
        check_sizes(dpath, (cw, ch), (dw, dh))?;
        let info = m::CameraInfo::pinhole(m::Header::default(), cw, ch, fx, fy, cx, cy);
        writer.write_frame_with_format((t * 1e9).round() as i64, color, format_of(cpath), depth_img, &info, Some(pose))?;
        progress(i + 1, n);
    }
    writer.finish(out, "tum")
}
