//! Undistortion against the Azure Kinect calibration's own projection (issue 17): for the
//! factory calibration in `../shared/data/azure_kinect/calibration.json`, a point that the
//! calibration projects to distorted pixel (u_d, v_d) is found, after undistortion, at the
//! pinhole pixel of the same camera matrix; and a frame synchronised from a camera info with the
//! `rational_polynomial` model comes out undistorted.

use std::path::PathBuf;

use nalgebra::Vector3;
use o3dsim_kit::import::azure::{parse_calibration, K4aCalibration};
use o3dsim_msgs::{CameraInfo, Header, Image};
use rgbd_ingest::undistort::Undistorter;
use rgbd_ingest::{SyncConfig, SyncInput, Synchronizer};

fn calibration() -> K4aCalibration {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/azure_kinect/calibration.json");
    let json = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e} (the shared data is needed)", path.display()));
    parse_calibration(&path, &json, (1280, 720), (640, 576)).expect("factory calibration parses")
}

fn color_info(cal: &K4aCalibration) -> CameraInfo {
    let mut ci = cal.color.camera_info("rgb_camera_link");
    ci.header = Header::new(0, "rgb_camera_link");
    ci
}

#[test]
fn undistorted_pixels_meet_the_calibrations_projection_of_their_ray() {
    let cal = calibration();
    let ci = color_info(&cal);
    assert_eq!(ci.distortion_model, "rational_polynomial");
    assert!(ci.d.iter().any(|c| *c != 0.0), "the factory calibration has distortion");
    let u = Undistorter::from_camera_info(&ci, 2.0).expect("supported").expect("distortion to undo");
    let [fx, fy, cx, cy] = ci.fx_fy_cx_cy();
    let mut checked = 0;
    let mut largest_shift_px: f64 = 0.0;
    for v in (10..710).step_by(50) {
        for px in (10..1270).step_by(50) {
            // The ray through pinhole pixel (px, v), at 2 m.
            let p = Vector3::new((f64::from(px) - cx) / fx * 2.0, (f64::from(v) - cy) / fy * 2.0, 2.0);
            let (Some((ud, vd)), Some(src)) = (cal.color.project(&p), u.source_of(px, v)) else {
                continue;
            };
            let err = ((f64::from(src[0]) - ud).powi(2) + (f64::from(src[1]) - vd).powi(2)).sqrt();
            assert!(err < 0.01, "pixel ({px}, {v}): remap {src:?} vs calibration ({ud:.3}, {vd:.3})");
            largest_shift_px =
                largest_shift_px.max(((ud - f64::from(px)).powi(2) + (vd - f64::from(v)).powi(2)).sqrt());
            checked += 1;
        }
    }
    assert!(checked > 300, "only {checked} pixels checked");
    assert!(largest_shift_px > 2.0, "the distortion moves edge pixels: {largest_shift_px:.2} px");
}

#[test]
fn a_synchronised_rational_polynomial_frame_is_undistorted_and_a_pinhole_one_untouched() {
    let cal = calibration();
    let ci = color_info(&cal);
    let (w, h) = (ci.width, ci.height);
    // A bright dot where the calibration projects a point near the image corner.
    let [fx, fy, cx, cy] = ci.fx_fy_cx_cy();
    let (pu, pv) = (1180u32, 640u32);
    let p = Vector3::new((f64::from(pu) - cx) / fx, (f64::from(pv) - cy) / fy, 1.0);
    let (ud, vd) = cal.color.project(&p).expect("inside the model");
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    for dv in -2i64..=2 {
        for du in -2i64..=2 {
            let (x, y) = (ud.round() as i64 + du, vd.round() as i64 + dv);
            let i = ((y * i64::from(w) + x) * 3) as usize;
            rgb[i..i + 3].copy_from_slice(&[255, 255, 255]);
        }
    }
    let run = |info: CameraInfo, undistort: bool| {
        let mut s = Synchronizer::new(SyncConfig { require_pose: false, undistort, ..Default::default() });
        let header = Header::new(1_000, "rgb_camera_link");
        let color = Image {
            header: header.clone(),
            width: w,
            height: h,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: w * 3,
            data: rgb.clone(),
        };
        let depth_mm: Vec<u8> = (0..w * h).flat_map(|_| 1500u16.to_le_bytes()).collect();
        let depth = Image {
            header,
            width: w,
            height: h,
            encoding: "16UC1".into(),
            is_bigendian: 0,
            step: w * 2,
            data: depth_mm,
        };
        let mut out = s.push(SyncInput::CameraInfo(info));
        out.extend(s.push(SyncInput::Color(color)));
        out.extend(s.push(SyncInput::Depth(depth)));
        out.extend(s.finish());
        out.pop().expect("one frame")
    };
    let frame = run(ci.clone(), true);
    let at = |f: &o3dsim_msgs::frame::PosedFrame, u: u32, v: u32| f.color_rgb8[((v * w + u) * 3) as usize];
    assert!(at(&frame, pu, pv) > 200, "the dot is at the pinhole pixel after undistortion");
    assert!((ud - f64::from(pu)).abs() > 3.0, "the dot moved: distorted at ({ud:.1}, {vd:.1})");
    let raw = run(ci, false);
    assert_eq!(at(&raw, pu, pv), 0, "without undistortion the pinhole pixel is dark");
    let mut pinhole = color_info(&cal);
    pinhole.d = vec![0.0; 8];
    assert_eq!(run(pinhole, true).color_rgb8, rgb, "pinhole images pass unchanged");
}
