//! Azure Kinect `.mkv` recordings: MJPG colour, `b16g` depth and the factory calibration
//! attachment. Writes the driver's topics: JPEG colour, raw depth, depth registered to colour,
//! both camera infos (`rational_polynomial`) and the driver's TF tree on `/tf_static`
//! (`camera_base → depth_camera_link → rgb_camera_link`); a pose from [`super::pose`] places
//! camera_base in `map`.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use o3dsim_msgs as m;

use super::pose::{FramePose, Poser};
use super::{
    decode_image, depth_mm_image, frames, topics, ColorPayload, FrameWriter, ImageCodec, ImportError, ImportOptions,
    ImportSummary, Progress, MAX_IMPORT_PIXELS,
};
use crate::bag::RecordedQos;

/// Brown-Conrady (rational, 6 radial + 2 tangential) intrinsics in pixels of one camera mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct K4aIntrinsics {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// fx, fy, cx, cy in pixels (pixel-centre convention, as the Azure Kinect SDK reports them).
    pub fx_fy_cx_cy: [f64; 4],
    /// k1..k6.
    pub k: [f64; 6],
    /// Tangential p1, p2 (OpenCV order).
    pub p: [f64; 2],
    /// Radius in the normalised plane beyond which the model is invalid (0 = unlimited).
    pub metric_radius: f64,
}

impl K4aIntrinsics {
    /// ROS CameraInfo with the `rational_polynomial` model, D = k1 k2 p1 p2 k3 k4 k5 k6.
    pub fn camera_info(&self, frame_id: &str) -> m::CameraInfo {
        let [fx, fy, cx, cy] = self.fx_fy_cx_cy;
        let mut info = m::CameraInfo::pinhole(m::Header::new(0, frame_id), self.width, self.height, fx, fy, cx, cy);
        info.distortion_model = "rational_polynomial".into();
        info.d = vec![self.k[0], self.k[1], self.p[0], self.p[1], self.k[2], self.k[3], self.k[4], self.k[5]];
        info
    }

    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, k3, k4, k5, k6] = self.k;
        let [p1, p2] = self.p;
        let r2 = x * x + y * y;
        let radial = (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Pixel → point on the z = 1 plane, inverting the distortion by fixed-point iteration.
    pub fn unproject(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let [fx, fy, cx, cy] = self.fx_fy_cx_cy;
        let (xd, yd) = ((u - cx) / fx, (v - cy) / fy);
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (dx, dy) = self.distort(x, y);
            x += xd - dx;
            y += yd - dy;
        }
        let (dx, dy) = self.distort(x, y);
        let ok = (dx - xd).abs() < 1e-6
            && (dy - yd).abs() < 1e-6
            && (self.metric_radius <= 0.0 || (x * x + y * y).sqrt() <= self.metric_radius);
        ok.then_some((x, y))
    }

    /// Camera point → pixel.
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        if p.z <= 0.0 {
            return None;
        }
        let (x, y) = (p.x / p.z, p.y / p.z);
        if self.metric_radius > 0.0 && (x * x + y * y).sqrt() > self.metric_radius {
            return None;
        }
        let (xd, yd) = self.distort(x, y);
        let [fx, fy, cx, cy] = self.fx_fy_cx_cy;
        Some((fx * xd + cx, fy * yd + cy))
    }
}

/// The factory calibration of one recording, for the recorded modes.
#[derive(Debug, Clone)]
pub struct K4aCalibration {
    /// Colour camera at the recorded resolution.
    pub color: K4aIntrinsics,
    /// Depth camera at the recorded mode.
    pub depth: K4aIntrinsics,
    /// `color_from_depth`, metres: `p_color = color_from_depth * p_depth` (the SDK's
    /// `extrinsics[DEPTH][COLOR]`).
    pub color_from_depth: Isometry3<f64>,
}

/// tf2's `Quaternion::setEuler(yaw, pitch, roll)`: yaw about y, pitch about x, roll about z,
/// composed `q_y(yaw) * q_x(pitch) * q_z(roll)`.
fn tf2_set_euler(yaw: f64, pitch: f64, roll: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll)
}

/// `camera_base_from_depth_camera` exactly as the Azure Kinect ROS driver publishes it
/// (`publishDepthToBaseTf`, a fixed mount transform): the depth camera 1.8 mm above
/// camera_base, in optical axes (z forward, x right, y down), tilted 6° down (the depth camera's
/// physical tilt; the colour camera looks about level).
pub fn camera_base_from_depth_camera() -> Isometry3<f64> {
    use std::f64::consts::{FRAC_PI_2, PI};
    let ros_camera_rotation = tf2_set_euler(-FRAC_PI_2, PI, FRAC_PI_2);
    let depth_tilt = tf2_set_euler(0.0, (-6.0f64).to_radians(), 0.0);
    Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.8e-3), ros_camera_rotation * depth_tilt)
}

#[derive(serde::Deserialize)]
#[serde(rename_all = "PascalCase")]
struct RawCalibration {
    calibration_information: RawInfo,
}
#[derive(serde::Deserialize)]
#[serde(rename_all = "PascalCase")]
struct RawInfo {
    cameras: Vec<RawCamera>,
}
#[derive(serde::Deserialize)]
#[serde(rename_all = "PascalCase")]
struct RawCamera {
    location: String,
    intrinsics: RawIntrinsics,
    rt: RawRt,
    sensor_width: u32,
    sensor_height: u32,
    #[serde(default)]
    metric_radius: f64,
}
#[derive(serde::Deserialize)]
#[serde(rename_all = "PascalCase")]
struct RawIntrinsics {
    model_parameters: Vec<f64>,
}
#[derive(serde::Deserialize)]
#[serde(rename_all = "PascalCase")]
struct RawRt {
    rotation: Vec<f64>,
    translation: Vec<f64>,
}

fn mode_intrinsics(
    path: &Path,
    cam: &RawCamera,
    width: u32,
    height: u32,
    is_depth: bool,
) -> Result<K4aIntrinsics, ImportError> {
    let p = &cam.intrinsics.model_parameters;
    if p.len() < 14 {
        return Err(ImportError::invalid(
            path,
            format!("camera {} has {} model parameters, expected 14", cam.location, p.len()),
        ));
    }
    let (sw, sh) = (cam.sensor_width as f64, cam.sensor_height as f64);
    // The SDK's modes: colour scales the full sensor width and crops rows (16:9); depth crops
    // the 1024x1024 sensor (NFOV) and bins 2x2 in the binned modes.
    let scale = if is_depth {
        if width <= 512 && height <= 512 {
            0.5
        } else {
            1.0
        }
    } else {
        width as f64 / sw
    };
    let (ox, oy) = ((sw * scale - width as f64) / 2.0, (sh * scale - height as f64) / 2.0);
    let fx = p[2] * sw * scale;
    let fy = p[3] * sh * scale;
    let cx = p[0] * sw * scale - 0.5 - ox;
    let cy = p[1] * sh * scale - 0.5 - oy;
    Ok(K4aIntrinsics {
        width,
        height,
        fx_fy_cx_cy: [fx, fy, cx, cy],
        k: [p[4], p[5], p[6], p[7], p[8], p[9]],
        p: [p[13], p[12]],
        metric_radius: cam.metric_radius,
    })
}

/// Parses the recorder's `calibration.json` for the recorded colour and depth sizes.
pub fn parse_calibration(
    path: &Path,
    json: &[u8],
    color_size: (u32, u32),
    depth_size: (u32, u32),
) -> Result<K4aCalibration, ImportError> {
    let raw: RawCalibration =
        serde_json::from_slice(json).map_err(|e| ImportError::invalid(path, format!("calibration.json: {e}")))?;
    let find = |loc: &str| raw.calibration_information.cameras.iter().find(|c| c.location.ends_with(loc));
    let (Some(d), Some(c)) = (find("D0"), find("PV0")) else {
        return Err(ImportError::invalid(path, "calibration.json lacks the depth (D0) or colour (PV0) camera"));
    };
    let color = mode_intrinsics(path, c, color_size.0, color_size.1, false)?;
    let depth = mode_intrinsics(path, d, depth_size.0, depth_size.1, true)?;
    // Each camera's Rt maps the calibration's reference frame into the camera (the SDK's
    // `world_to_camera`; the depth camera is the reference, identity): colour from depth is
    // Rt(colour) * Rt(depth)⁻¹, as the SDK's `transformation_get_extrinsic_transformation`.
    let color_from_depth = camera_from_reference(path, c)? * camera_from_reference(path, d)?.inverse();
    Ok(K4aCalibration { color, depth, color_from_depth })
}

/// A camera's `Rt` (metres): `camera_from_reference`, refused unless a finite rigid transform.
fn camera_from_reference(path: &Path, cam: &RawCamera) -> Result<Isometry3<f64>, ImportError> {
    let (r, t) = (&cam.rt.rotation, &cam.rt.translation);
    if r.len() != 9 || t.len() != 3 {
        let why = format!("camera {} Rt must have 9 rotation and 3 translation values", cam.location);
        return Err(ImportError::invalid(path, why));
    }
    let mut mat = nalgebra::Matrix4::identity();
    mat.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::from_row_slice(r));
    mat.fixed_view_mut::<3, 1>(0, 3).copy_from(&Vector3::new(t[0], t[1], t[2]));
    super::rigid_from_matrix(path, &format!("calibration.json: camera {} Rt", cam.location), &mat)
}

/// Reprojects raw depth (mm) into the colour camera, as the driver's `depth_to_rgb` does:
/// each depth pixel is unprojected, moved to the colour frame and splatted (nearest wins).
pub fn depth_to_color(cal: &K4aCalibration, depth_mm: &[u16]) -> Vec<u16> {
    let (cw, ch) = (cal.color.width as usize, cal.color.height as usize);
    let mut out = vec![0u16; cw * ch];
    let dw = cal.depth.width as usize;
    for (i, &d) in depth_mm.iter().enumerate() {
        if d == 0 {
            continue;
        }
        let (u, v) = ((i % dw) as f64, (i / dw) as f64);
        let Some((x, y)) = cal.depth.unproject(u, v) else { continue };
        let z_m = d as f64 * 1e-3;
        let p_c = cal.color_from_depth * nalgebra::Point3::new(x * z_m, y * z_m, z_m);
        let Some((uc, vc)) = cal.color.project(&p_c.coords) else { continue };
        let mm = (p_c.z * 1e3).round().clamp(1.0, u16::MAX as f64) as u16;
        // A depth pixel covers about 2x2 colour pixels at 1280x720 / NFOV: splat a 2x2 block.
        for (du, dv) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            let (px, py) = ((uc - 0.5 + du).round(), (vc - 0.5 + dv).round());
            if px < 0.0 || py < 0.0 || px >= cw as f64 || py >= ch as f64 {
                continue;
            }
            let j = py as usize * cw + px as usize;
            if out[j] == 0 || mm < out[j] {
                out[j] = mm;
            }
        }
    }
    out
}

/// Imports an Azure Kinect recording with the driver's fixed TF tree. A recording has no poses:
/// `opts.pose` places camera_base in `map` (without one, the bag serves perception but not
/// map building). Frame stamps are the recording's (0 = its start) plus `opts.time_offset_ns`.
pub fn import_mkv(
    path: &Path,
    out: &Path,
    opts: &ImportOptions,
    progress: Progress<'_>,
) -> Result<ImportSummary, ImportError> {
    let mut poser = Poser::new(opts)?;
    let meta =
        matroska::open(path).map_err(|e| ImportError::invalid(path, format!("not a readable Matroska file: {e}")))?;
    let Some(cal_json) = meta.attachments.iter().find(|a| a.name == "calibration.json") else {
        return Err(ImportError::invalid(
            path,
            "recording has no calibration.json attachment (not recorded by the Azure Kinect recorder?)",
        ));
    };
    let file = std::fs::File::open(path).map_err(|source| ImportError::Io { path: path.to_owned(), source })?;
    let mut mkv = matroska_demuxer::MatroskaFile::open(std::io::BufReader::new(file))
        .map_err(|e| ImportError::invalid(path, format!("{e}")))?;
    // Track sizes that do not fit u32 become 0 and are refused below with the others.
    let px = |v: u64| u32::try_from(v).unwrap_or(0);
    let track = |name: &str| {
        mkv.tracks().iter().find(|t| t.name() == Some(name)).map(|t| {
            let size = t.video().map(|v| (px(v.pixel_width().get()), px(v.pixel_height().get())));
            (t.track_number().get(), size, t.codec_private().map(<[u8]>::to_vec))
        })
    };
    let (Some((color_track, Some(color_size), color_private)), Some((depth_track, Some(depth_size), depth_private))) =
        (track("COLOR"), track("DEPTH"))
    else {
        return Err(ImportError::invalid(path, "recording needs a COLOR and a DEPTH video track"));
    };
    // Registration allocates a colour-sized depth image per frame: bound the sizes first.
    for (name, (w, h)) in [("COLOR", color_size), ("DEPTH", depth_size)] {
        if w == 0 || h == 0 || u64::from(w) * u64::from(h) > MAX_IMPORT_PIXELS {
            let why = format!("{name} track size {w}x{h} is empty or exceeds {MAX_IMPORT_PIXELS} pixels");
            return Err(ImportError::invalid(path, why));
        }
    }
    // Check the codecs from the BITMAPINFOHEADER fourcc (bytes 16..20).
    let fourcc = |p: &Option<Vec<u8>>| {
        p.as_ref().and_then(|b| b.get(16..20)).map(|f| String::from_utf8_lossy(f).into_owned()).unwrap_or_default()
    };
    if fourcc(&color_private) != "MJPG" {
        return Err(ImportError::invalid(
            path,
            format!("unknown colour encoding {:?}: only MJPG recordings are supported", fourcc(&color_private)),
        ));
    }
    if fourcc(&depth_private) != "b16g" {
        return Err(ImportError::invalid(
            path,
            format!("unknown depth encoding {:?}: expected b16g", fourcc(&depth_private)),
        ));
    }
    let cal = parse_calibration(path, &cal_json.data, color_size, depth_size)?;
    let ts_scale = mkv.info().timestamp_scale().get();
    let color_info = cal.color.camera_info(frames::RGB_CAMERA);
    let depth_info = cal.depth.camera_info(frames::DEPTH_CAMERA);

    let mut writer = FrameWriter::new(out)?;
    // The driver's tree: parent_from_child of each edge (depth_from_color = color_from_depth⁻¹).
    writer.write_static(&[
        (frames::CAMERA_BASE, frames::DEPTH_CAMERA, camera_base_from_depth_camera()),
        (frames::DEPTH_CAMERA, frames::RGB_CAMERA, cal.color_from_depth.inverse()),
    ])?;
    poser.write_statics(&mut writer)?;
    let mut captures = 0usize;

    let mut pending_color: Option<(u64, Vec<u8>)> = None;
    let mut pending_depth: Option<(u64, Vec<u8>)> = None;
    let mut frame = matroska_demuxer::Frame::default();
    let limit = opts.max_frames.unwrap_or(usize::MAX);
    loop {
        let more =
            mkv.next_frame(&mut frame).map_err(|e| ImportError::invalid(path, format!("damaged cluster: {e}")))?;
        if !more {
            break;
        }
        let t_ns = frame.timestamp.saturating_mul(ts_scale);
        if frame.track == color_track {
            pending_color = Some((t_ns, std::mem::take(&mut frame.data)));
        } else if frame.track == depth_track {
            pending_depth = Some((t_ns, std::mem::take(&mut frame.data)));
        }
        // One capture = a colour and a depth block with the same timestamp (within 1 ms).
        if let (Some((tc, _)), Some((td, _))) = (&pending_color, &pending_depth) {
            if tc.abs_diff(*td) <= 1_000_000 {
                let (tc, jpeg) = pending_color.take().unwrap_or_default();
                let (_, raw) = pending_depth.take().unwrap_or_default();
                let expected = depth_size.0 as usize * depth_size.1 as usize * 2;
                if raw.len() != expected {
                    return Err(ImportError::invalid(
                        path,
                        format!("depth block at {tc} ns has {} bytes, expected {expected}", raw.len()),
                    ));
                }
                let index = captures;
                captures += 1;
                let stamp = i64::try_from(tc).unwrap_or(i64::MAX).saturating_add(opts.time_offset_ns);
                let FramePose::Write(frame_pose) = poser.frame(&mut writer, index, stamp)? else {
                    continue;
                };
                let depth_mm: Vec<u16> = raw.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect();
                let mut raw_depth = depth_mm_image(depth_size.0, depth_size.1, &depth_mm);
                raw_depth.header = m::Header::new(stamp, frames::DEPTH_CAMERA);
                let log_ns = stamp.max(0) as u64;
                writer.bag.write_with_qos(topics::DEPTH, log_ns, &raw_depth, RecordedQos::SensorData)?;
                let mut di = depth_info.clone();
                di.header = raw_depth.header.clone();
                writer.bag.write_with_qos(topics::DEPTH_INFO, log_ns, &di, RecordedQos::SensorData)?;
                let registered = depth_mm_image(color_size.0, color_size.1, &depth_to_color(&cal, &depth_mm));
                if ImageCodec::sniff(&jpeg) != Some(ImageCodec::Jpeg) {
                    let why = format!("colour block at {tc} ns is not JPEG data (MJPG track)");
                    return Err(ImportError::invalid(path, why));
                }
                let color = if opts.raw_color {
                    // Bounded: a block whose JPEG header is not the track's size is refused undecoded.
                    let (_, decoded) = decode_image(path, &jpeg, Some(color_size))?;
                    let img = decoded.to_rgb8();
                    let (w, h) = img.dimensions();
                    let step = w.saturating_mul(3);
                    let data = img.into_raw();
                    let (header, encoding) = (m::Header::default(), "rgb8".to_string());
                    ColorPayload::Raw(m::Image { header, height: h, width: w, encoding, is_bigendian: 0, step, data })
                } else {
                    ColorPayload::Compressed(jpeg)
                };
                writer.write_frame_with_format(stamp, color, "jpeg", registered, &color_info, None)?;
                poser.write_frame_tf(&mut writer, stamp, frame_pose)?;
                progress(writer.frames, writer.frames);
                if writer.frames >= limit {
                    break;
                }
            }
        }
    }
    if writer.frames == 0 {
        let why = if poser.skipped > 0 {
            format!("none of the {} captures has a pose within the time tolerance", poser.skipped)
        } else {
            "no capture with both colour and depth".to_string()
        };
        return Err(ImportError::invalid(path, why));
    }
    poser.finish(&mut writer)?;
    let skipped = poser.skipped;
    writer.finish(out, "azure_kinect_mkv", skipped)
}
