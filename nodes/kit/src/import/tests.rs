//! Issue 13 import checks: files are read by their real codec, images are bounded before they
//! are decoded, and non-finite, outlier or non-rigid poses are errors naming the file and line.

use std::io::Cursor;
use std::path::Path;

use nalgebra::{Matrix4, Vector3};

use super::*;
use crate::bag::BagReader;

fn encoded(format: image::ImageFormat, w: u32, h: u32) -> Vec<u8> {
    let rgb = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([x as u8 * 20, y as u8 * 20, 90]));
    let mut out = Cursor::new(Vec::new());
    rgb.write_to(&mut out, format).unwrap();
    out.into_inner()
}

fn depth_png(w: u32, h: u32) -> Vec<u8> {
    let d = image::ImageBuffer::<image::Luma<u16>, _>::from_pixel(w, h, image::Luma([5000u16]));
    let mut out = Cursor::new(Vec::new());
    d.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

#[test]
fn codecs_are_sniffed_from_magic_bytes() {
    assert_eq!(ImageCodec::sniff(&encoded(image::ImageFormat::Jpeg, 4, 4)), Some(ImageCodec::Jpeg));
    assert_eq!(ImageCodec::sniff(&encoded(image::ImageFormat::Png, 4, 4)), Some(ImageCodec::Png));
    assert_eq!(ImageCodec::sniff(b"GIF89a"), None);
    assert_eq!(ImageCodec::sniff(&[0xFF, 0xD8]), None);
    assert_eq!(ImageCodec::from_extension(Path::new("a/B.JPG")), Some(ImageCodec::Jpeg));
    assert_eq!(ImageCodec::from_extension(Path::new("a/b.tiff")), None);
}

#[test]
fn decode_image_uses_the_real_codec_and_bounds_the_size() {
    let jpeg = encoded(image::ImageFormat::Jpeg, 8, 6);
    let (codec, img) = decode_image(Path::new("frame.png"), &jpeg, None).unwrap();
    assert_eq!((codec, img.width(), img.height()), (ImageCodec::Jpeg, 8, 6));
    let e = decode_image(Path::new("frame.png"), &jpeg, Some((640, 480))).unwrap_err().to_string();
    assert!(e.contains("frame.png") && e.contains("image is 8x6, expected 640x480"), "{e}");
    let e = decode_image(Path::new("notes.png"), b"hello world", None).unwrap_err().to_string();
    assert!(e.contains("notes.png") && e.contains("not a JPEG or PNG image (first bytes 68 65 6C 6C)"), "{e}");
    // A PNG whose header claims more than the import limit (a 1x1 PNG with its IHDR patched to
    // 20000x20000 and its CRC fixed): refused from the header, before the pixels.
    let mut png = encoded(image::ImageFormat::Png, 1, 1);
    png[16..20].copy_from_slice(&20_000u32.to_be_bytes());
    png[20..24].copy_from_slice(&20_000u32.to_be_bytes());
    let crc = crc32(&png[12..29]);
    png[29..33].copy_from_slice(&crc.to_be_bytes());
    let e = decode_image(Path::new("huge.png"), &png, None).unwrap_err().to_string();
    assert!(e.contains("huge.png") && e.contains("image 20000x20000 exceeds"), "{e}");
}

/// CRC-32 (IEEE) as PNG chunks use it.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

#[test]
fn rigid_matrices_are_checked() {
    let p = Path::new("traj.log");
    let mut m = Matrix4::<f64>::identity();
    m[(0, 3)] = 2.5;
    let iso = rigid_from_matrix(p, "pose 0", &m).unwrap();
    assert_eq!(iso.translation.vector, Vector3::new(2.5, 0.0, 0.0));

    let mut far = m;
    far[(0, 3)] = 1e30;
    let e = rigid_from_matrix(p, "pose 3 (lines 16-20)", &far).unwrap_err().to_string();
    assert!(e.contains("traj.log") && e.contains("pose 3 (lines 16-20)") && e.contains("beyond"), "{e}");
    let mut nan = m;
    nan[(1, 1)] = f64::NAN;
    assert!(rigid_from_matrix(p, "pose 0", &nan).unwrap_err().to_string().contains("non-finite"));
    let scaled = m * 2.0;
    assert!(rigid_from_matrix(p, "pose 0", &scaled).is_err(), "scaled matrix (and last row 0 0 0 2)");
    let mut scaled_rot = m;
    scaled_rot[(0, 0)] = 1.1;
    let e = rigid_from_matrix(p, "pose 0", &scaled_rot).unwrap_err().to_string();
    assert!(e.contains("not a rotation"), "{e}");
    let mut mirror = m;
    mirror[(2, 2)] = -1.0;
    assert!(rigid_from_matrix(p, "pose 0", &mirror).unwrap_err().to_string().contains("det = -1"));
    let mut projective = m;
    projective[(3, 0)] = 0.5;
    assert!(rigid_from_matrix(p, "pose 0", &projective).unwrap_err().to_string().contains("0 0 0 1"));
}

#[test]
fn tum_poses_are_checked() {
    let p = Path::new("groundtruth.txt");
    let ok = rigid_from_tum(p, "line 3", &[1.0, 2.0, 3.0, 0.0, 0.0, 0.7071, 0.7071]).unwrap();
    assert!((ok.rotation.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-3);
    let e = rigid_from_tum(p, "line 9", &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0]).unwrap_err().to_string();
    assert!(e.contains("groundtruth.txt") && e.contains("line 9") && e.contains("quaternion norm"), "{e}");
    assert!(rigid_from_tum(p, "line 9", &[0.0; 7]).is_err(), "zero quaternion");
    assert!(rigid_from_tum(p, "line 9", &[f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).is_err());
    assert!(rigid_from_tum(p, "line 9", &[0.0, -2e4, 0.0, 0.0, 0.0, 0.0, 1.0]).is_err());
}

/// A TUM folder of `n` frames of 8x6; `color` gives each colour file's (name, bytes).
fn tum_folder(
    dir: &Path,
    n: usize,
    color: impl Fn(usize) -> (String, Vec<u8>),
    gt_line: impl Fn(usize, f64) -> String,
) {
    std::fs::create_dir_all(dir.join("rgb")).unwrap();
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    let (mut rgb, mut depth) = (String::new(), String::new());
    let mut gt = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for i in 0..n {
        let t = 1305031102.0 + i as f64 * 0.1;
        let (name, bytes) = color(i);
        std::fs::write(dir.join("rgb").join(&name), bytes).unwrap();
        std::fs::write(dir.join(format!("depth/{i}.png")), depth_png(8, 6)).unwrap();
        rgb += &format!("{t:.6} rgb/{name}\n");
        depth += &format!("{t:.6} depth/{i}.png\n");
        gt += &gt_line(i, t);
    }
    std::fs::write(dir.join("rgb.txt"), rgb).unwrap();
    std::fs::write(dir.join("depth.txt"), depth).unwrap();
    std::fs::write(dir.join("groundtruth.txt"), gt).unwrap();
}

fn unit_pose(_: usize, t: f64) -> String {
    format!("{t:.4} 0.5 0 1 0 0 0 1\n")
}

#[test]
fn jpeg_named_png_is_imported_as_jpeg() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    let jpeg = encoded(image::ImageFormat::Jpeg, 8, 6);
    let png = encoded(image::ImageFormat::Png, 8, 6);
    // Frame 0 is a JPEG named .png, frame 1 a real PNG.
    tum_folder(&src, 2, |i| (format!("{i}.png"), if i == 0 { jpeg.clone() } else { png.clone() }), unit_pose);
    let out = dir.path().join("out.mcap");
    let summary = import(&src, &out, &ImportOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!(summary.frames, 2);
    let colors = BagReader::open(&out).unwrap().read_topic::<m::CompressedImage>(topics::COLOR_COMPRESSED).unwrap();
    let formats: Vec<&str> = colors.iter().map(|(_, c)| c.format.as_str()).collect();
    assert_eq!(formats, ["jpeg", "png"]);
    assert_eq!(colors[0].1.data, jpeg, "the JPEG passes through unchanged");
}

#[test]
fn non_image_colour_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    tum_folder(&src, 1, |i| (format!("{i}.png"), b"not an image at all".to_vec()), unit_pose);
    let out = dir.path().join("out.mcap");
    let e = import(&src, &out, &ImportOptions::default(), &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("0.png") && e.contains("not a JPEG or PNG"), "{e}");
    assert!(!out.exists());
}

#[test]
fn bad_tum_poses_name_their_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &str); 4] = [
        ("nan", "nan 0 0 0 0 0 1"),
        ("far", "1e30 0 0 0 0 0 1"),
        ("scaled_q", "0 0 0 0 0 0 1.5"),
        ("short", "0 0 0 0 0 1"),
    ];
    for (name, pose) in cases {
        let src = dir.path().join(name);
        // Frame 1's pose (line 3 of groundtruth.txt, after the comment) is the bad one.
        tum_folder(&src, 3, |i| (format!("{i}.png"), encoded(image::ImageFormat::Png, 8, 6)), |i, t| {
            if i == 1 { format!("{t:.4} {pose}\n") } else { unit_pose(i, t) }
        });
        let out = dir.path().join(format!("{name}.mcap"));
        let e = import(&src, &out, &ImportOptions::default(), &mut |_, _| {}).unwrap_err().to_string();
        assert!(e.contains("groundtruth.txt") && e.contains("line 3"), "{name}: {e}");
        assert!(!out.exists(), "{name}: output written");
    }
    // A timestamp that does not fit i64 nanoseconds.
    let src = dir.path().join("late");
    tum_folder(&src, 1, |i| (format!("{i}.png"), encoded(image::ImageFormat::Png, 8, 6)), unit_pose);
    std::fs::write(src.join("rgb.txt"), "1e300 rgb/0.png\n").unwrap();
    let e = import(&src, &dir.path().join("late.mcap"), &ImportOptions::default(), &mut |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("rgb.txt") && e.to_string().contains("line 1: timestamp"), "{e}");
}

#[test]
fn bad_options_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("tum");
    tum_folder(&src, 1, |i| (format!("{i}.png"), encoded(image::ImageFormat::Png, 8, 6)), unit_pose);
    for opts in [
        ImportOptions { depth_scale: Some(0.0), ..Default::default() },
        ImportOptions { depth_scale: Some(f64::NAN), ..Default::default() },
        ImportOptions { intrinsics: Some([f64::NAN, 1.0, 1.0, 1.0]), ..Default::default() },
        ImportOptions { intrinsics: Some([-5.0, 5.0, 1.0, 1.0]), ..Default::default() },
    ] {
        let out = dir.path().join("o.mcap");
        let e = import(&src, &out, &opts, &mut |_, _| {}).unwrap_err().to_string();
        assert!(e.contains("depth scale") || e.contains("intrinsics"), "{opts:?}: {e}");
        assert!(!out.exists());
    }
}

fn log_block(k: usize, m: &Matrix4<f64>) -> String {
    let mut s = format!("{k} {k} {}\n", k + 1);
    for r in 0..4 {
        s += &format!("{} {} {} {}\n", m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)]);
    }
    s
}

#[test]
fn bad_redwood_poses_name_their_lines() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("traj.log");
    let id = Matrix4::<f64>::identity();
    let mut far = id;
    far[(1, 3)] = -1e30;
    // A blank line between the poses: line numbers count it.
    std::fs::write(&path, format!("{}\n{}", log_block(0, &id), log_block(1, &far))).unwrap();
    let e = folder::read_redwood_log(&path).unwrap_err().to_string();
    assert!(e.contains("traj.log") && e.contains("pose 1 (lines 7-11)") && e.contains("translation"), "{e}");
    let mut sheared = id;
    sheared[(0, 1)] = 0.3;
    std::fs::write(&path, log_block(0, &sheared)).unwrap();
    let e = folder::read_redwood_log(&path).unwrap_err().to_string();
    assert!(e.contains("pose 0 (lines 1-5)") && e.contains("not a rotation"), "{e}");
    std::fs::write(&path, log_block(0, &id) + &log_block(1, &id)).unwrap();
    assert_eq!(folder::read_redwood_log(&path).unwrap().len(), 2);
}
