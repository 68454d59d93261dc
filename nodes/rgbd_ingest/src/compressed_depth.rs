//! image_transport's `compressedDepth` depth images (`compressed_depth_image_transport`), the
//! driver-side alternative to raw `16UC1`/`32FC1` depth over DDS.
//!
//! A `sensor_msgs/CompressedImage` with `format` like `"16UC1; compressedDepth png"` (ROS 1 also
//! writes plain `"16UC1; compressedDepth"`) and `data` = a 12-byte `ConfigHeader` (little-endian
//! `int32 format`, `float32 depthParam[2]`) followed by a PNG:
//!
//! * `16UC1` (`mono16`): the PNG is 16-bit grey in millimetres; the header's values are unused.
//! * `32FC1`: the PNG holds quantised inverse depth `q = a / depth + b` (`a`, `b` =
//!   `depthParam`), so `depth = a / (q - b)`; `q = 0` is no measurement. The header's `format`
//!   must be `INV_DEPTH` (0).
//!
//! RVL (`"16UC1; compressedDepth rvl"`, newer ROS 2 drivers) is not decoded: refused as an
//! unknown encoding. Decoding is bounded like [`crate::decode::compressed_to_rgb8`]: the PNG
//! header is read first and an image not of the `expected` size (camera_info) or larger than
//! [`crate::decode::MAX_FRAME_PIXELS`] is refused before any pixel is decoded.

use std::io::Cursor;

use o3dsim_msgs::{CompressedImage, Header};

use crate::decode::{check_frame_size, DecodeError, MAX_FRAME_PIXELS};

/// Bytes of the `ConfigHeader` in front of the PNG (int32 + 2 x float32).
pub const CONFIG_HEADER_BYTES: usize = 12;
/// `ConfigHeader.format` of a `32FC1` image: quantised inverse depth (`INV_DEPTH`).
pub const FORMAT_INV_DEPTH: i32 = 0;
/// Default largest depth a `32FC1` image quantises, m (image_transport's `depth_max`).
pub const DEFAULT_DEPTH_MAX_M: f32 = 10.0;
/// Default inverse-depth quantisation (image_transport's `depth_quantization`).
pub const DEFAULT_DEPTH_QUANTIZATION: f32 = 100.0;
/// Decoder working memory allowed on top of the 2-byte-per-pixel image, bytes.
const DECODER_SLACK_BYTES: u64 = 4 << 20;
/// The first bytes of every PNG file.
const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

/// Depth in metres with its size, decoded from a `compressedDepth` image.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthM {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height` depths, m (0 = no measurement).
    pub data: Vec<f32>,
}

/// Why a depth image could not be encoded as `compressedDepth`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// The pixel count is not `width * height`, or the size is zero.
    #[error("{len} depth values for a {width}x{height} image")]
    BadSize {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Values given.
        len: usize,
    },
    /// The quantisation parameters are not finite and positive.
    #[error("depth_max {depth_max_m} m and depth_quantization {depth_quantization} must be finite and > 0")]
    BadQuantization {
        /// Largest depth quantised, m.
        depth_max_m: f32,
        /// Quantisation factor.
        depth_quantization: f32,
    },
    /// The PNG encoder failed.
    #[error("PNG encoding failed: {0}")]
    Png(String),
}

/// Depth encoding of a `compressedDepth` format string.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DepthKind {
    /// `16UC1`/`mono16`, millimetres.
    Mm16,
    /// `32FC1`, metres (quantised inverse depth in the PNG).
    InvDepth32,
}

/// Whether a `CompressedImage.format` is image_transport's `compressedDepth`.
pub fn is_compressed_depth(format: &str) -> bool {
    format.to_ascii_lowercase().contains("compresseddepth")
}

/// Reads `"<encoding>; compressedDepth [png|rvl]"`.
fn parse_format(format: &str) -> Result<DepthKind, DecodeError> {
    let unknown = || DecodeError::UnknownEncoding(format.to_string());
    let (encoding, rest) = format.split_once(';').ok_or_else(unknown)?;
    let rest = rest.trim().to_ascii_lowercase();
    let mut words = rest.split_whitespace();
    if words.next() != Some("compresseddepth") {
        return Err(unknown());
    }
    // ROS 1 writes no codec: png.
    match words.next() {
        None | Some("png") => {}
        Some(_) => return Err(unknown()), // rvl and anything else
    }
    match encoding.trim() {
        "16UC1" | "mono16" => Ok(DepthKind::Mm16),
        "32FC1" => Ok(DepthKind::InvDepth32),
        _ => Err(unknown()),
    }
}

/// The `ConfigHeader` fields: (format, a, b).
fn read_header(data: &[u8]) -> Option<(i32, f32, f32)> {
    let word = |i: usize| -> Option<[u8; 4]> { data.get(i..i + 4)?.try_into().ok() };
    Some((i32::from_le_bytes(word(0)?), f32::from_le_bytes(word(4)?), f32::from_le_bytes(word(8)?)))
}

/// Decodes a `compressedDepth` image (PNG; see the module docs) to metres: 0 stays 0 (no
/// measurement). `expected` is the frame size (camera_info), checked before any pixel is decoded.
pub fn compressed_depth_to_m(img: &CompressedImage, expected: Option<(u32, u32)>) -> Result<DepthM, DecodeError> {
    let kind = parse_format(&img.format)?;
    let codec = |message: String| DecodeError::Codec { format: img.format.clone(), message };
    let (header_format, a, b) = read_header(&img.data).ok_or_else(|| {
        codec(format!("{} bytes: shorter than the {CONFIG_HEADER_BYTES}-byte compressedDepth header", img.data.len()))
    })?;
    let png = &img.data[CONFIG_HEADER_BYTES..];
    if !png.starts_with(&PNG_SIGNATURE) {
        return Err(codec("no PNG after the compressedDepth header".into()));
    }
    if kind == DepthKind::InvDepth32 {
        if header_format != FORMAT_INV_DEPTH {
            return Err(codec(format!("header format {header_format} is not INV_DEPTH ({FORMAT_INV_DEPTH})")));
        }
        if !(a.is_finite() && b.is_finite() && a > 0.0) {
            return Err(codec(format!("header quantisation a = {a}, b = {b} is not usable")));
        }
    }
    let png_error = |e: image::ImageError| codec(e.to_string());
    let max_pixels = expected.map_or(MAX_FRAME_PIXELS, |(w, h)| (u64::from(w) * u64::from(h)).min(MAX_FRAME_PIXELS));
    let budget = max_pixels * 2 + DECODER_SLACK_BYTES;
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(budget);
    let mut reader = image::ImageReader::with_format(Cursor::new(png), image::ImageFormat::Png);
    reader.limits(limits);
    // Parses the header only.
    let decoder = reader.into_decoder().map_err(png_error)?;
    let (width, height) = image::ImageDecoder::dimensions(&decoder);
    check_frame_size(width, height, expected)?;
    let color = image::ImageDecoder::color_type(&decoder);
    if color != image::ColorType::L16 {
        return Err(codec(format!("PNG is {color:?}, compressedDepth needs 16-bit grey")));
    }
    if image::ImageDecoder::total_bytes(&decoder) > budget {
        return Err(DecodeError::TooLarge { width, height });
    }
    let q = match image::DynamicImage::from_decoder(decoder).map_err(png_error)? {
        image::DynamicImage::ImageLuma16(buf) => buf.into_raw(),
        other => return Err(codec(format!("PNG decoded as {:?}, not 16-bit grey", other.color()))),
    };
    let data = match kind {
        DepthKind::Mm16 => q.iter().map(|&mm| f32::from(mm) * 1e-3).collect(),
        DepthKind::InvDepth32 => q
            .iter()
            .map(|&q| {
                if q == 0 {
                    return 0.0;
                }
                let d = a / (f32::from(q) - b);
                if d.is_finite() && d > 0.0 {
                    d
                } else {
                    0.0
                }
            })
            .collect(),
    };
    Ok(DepthM { width, height, data })
}

/// PNG-encodes 16-bit grey and prepends `header_bytes`.
fn png_with_header(
    header_bytes: [u8; CONFIG_HEADER_BYTES],
    width: u32,
    height: u32,
    q: Vec<u16>,
) -> Result<Vec<u8>, EncodeError> {
    let len = q.len();
    let buf = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(width, height, q)
        .ok_or(EncodeError::BadSize { width, height, len })?;
    let mut out = Cursor::new(header_bytes.to_vec());
    out.set_position(CONFIG_HEADER_BYTES as u64);
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    );
    buf.write_with_encoder(enc).map_err(|e| EncodeError::Png(e.to_string()))?;
    Ok(out.into_inner())
}

fn check_len(width: u32, height: u32, len: usize) -> Result<(), EncodeError> {
    let n = u64::from(width) * u64::from(height);
    if n == 0 || n != len as u64 {
        return Err(EncodeError::BadSize { width, height, len });
    }
    Ok(())
}

/// Encodes `16UC1` depth in millimetres (row-major, `width * height`) as image_transport does:
/// format `"16UC1; compressedDepth png"`, a zero `ConfigHeader`, a 16-bit grey PNG.
pub fn encode_16uc1_mm(header: Header, width: u32, height: u32, mm: &[u16]) -> Result<CompressedImage, EncodeError> {
    check_len(width, height, mm.len())?;
    let data = png_with_header([0; CONFIG_HEADER_BYTES], width, height, mm.to_vec())?;
    Ok(CompressedImage { header, format: "16UC1; compressedDepth png".into(), data })
}

/// Encodes `32FC1` depth in metres as image_transport does: inverse depth quantised with
/// `a = depth_quantization * (depth_max + 1)`, `b = 1 - a / depth_max`; depths outside
/// `(0, depth_max_m]`, too close to quantise in 16 bits, or not finite become 0 (no measurement).
pub fn encode_32fc1_m(
    header: Header,
    width: u32,
    height: u32,
    depth_m: &[f32],
    depth_max_m: f32,
    depth_quantization: f32,
) -> Result<CompressedImage, EncodeError> {
    check_len(width, height, depth_m.len())?;
    let usable = |v: f32| v.is_finite() && v > 0.0;
    if !(usable(depth_max_m) && usable(depth_quantization)) {
        return Err(EncodeError::BadQuantization { depth_max_m, depth_quantization });
    }
    let a = depth_quantization * (depth_max_m + 1.0);
    let b = 1.0 - a / depth_max_m;
    let q: Vec<u16> = depth_m
        .iter()
        .map(|&d| {
            if !(d.is_finite() && d > 0.0 && d <= depth_max_m) {
                return 0;
            }
            let q = (a / d + b).round();
            if (1.0..=f32::from(u16::MAX)).contains(&q) {
                q as u16
            } else {
                0
            }
        })
        .collect();
    let mut h = [0u8; CONFIG_HEADER_BYTES];
    h[0..4].copy_from_slice(&FORMAT_INV_DEPTH.to_le_bytes());
    h[4..8].copy_from_slice(&a.to_le_bytes());
    h[8..12].copy_from_slice(&b.to_le_bytes());
    let data = png_with_header(h, width, height, q)?;
    Ok(CompressedImage { header, format: "32FC1; compressedDepth png".into(), data })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mm_image(w: u32, h: u32) -> Vec<u16> {
        (0..w * h).map(|i| if i % 7 == 0 { 0 } else { 300 + (i * 37 % 9000) as u16 }).collect()
    }

    #[test]
    fn round_trip_16uc1_is_exact() {
        let mm = mm_image(16, 9);
        let c = encode_16uc1_mm(Header::default(), 16, 9, &mm).unwrap();
        assert_eq!(c.format, "16UC1; compressedDepth png");
        assert!(is_compressed_depth(&c.format));
        let d = compressed_depth_to_m(&c, Some((16, 9))).unwrap();
        assert_eq!((d.width, d.height), (16, 9));
        let want: Vec<f32> = mm.iter().map(|&v| f32::from(v) * 1e-3).collect();
        assert_eq!(d.data, want);
        // ROS 1's format string without a codec, and mono16.
        for format in ["16UC1; compressedDepth", "mono16; compressedDepth png"] {
            let c2 = CompressedImage { format: format.into(), ..c.clone() };
            assert_eq!(compressed_depth_to_m(&c2, None).unwrap(), d);
        }
    }

    #[test]
    fn round_trip_32fc1_within_quantisation() {
        let depth: Vec<f32> = vec![0.0, 0.5, 1.0, 2.345, 4.0, 9.99, f32::NAN, 12.0, 0.001, -1.0, 3.0, 7.5];
        let c =
            encode_32fc1_m(Header::default(), 4, 3, &depth, DEFAULT_DEPTH_MAX_M, DEFAULT_DEPTH_QUANTIZATION).unwrap();
        assert_eq!(c.format, "32FC1; compressedDepth png");
        let d = compressed_depth_to_m(&c, Some((4, 3))).unwrap();
        for (i, (&want, &got)) in depth.iter().zip(&d.data).enumerate() {
            if want.is_finite() && want > 0.01 && want <= DEFAULT_DEPTH_MAX_M {
                // Step of the inverse-depth quantisation at `want`: d^2 / a, a = 1100.
                let step = want * want / 1100.0;
                assert!((got - want).abs() <= step, "pixel {i}: {got} vs {want}");
            } else {
                assert_eq!(got, 0.0, "pixel {i} ({want}) has no measurement");
            }
        }
    }

    #[test]
    fn size_is_checked_before_decoding() {
        let c = encode_16uc1_mm(Header::default(), 8, 6, &mm_image(8, 6)).unwrap();
        let e = compressed_depth_to_m(&c, Some((4, 3))).unwrap_err();
        assert_eq!(e, DecodeError::UnexpectedSize { width: 8, height: 6, expected_width: 4, expected_height: 3 });
        assert_eq!(
            encode_16uc1_mm(Header::default(), 8, 6, &[0; 5]),
            Err(EncodeError::BadSize { width: 8, height: 6, len: 5 })
        );
        assert!(matches!(
            encode_32fc1_m(Header::default(), 1, 1, &[1.0], 0.0, 100.0),
            Err(EncodeError::BadQuantization { .. })
        ));
    }

    #[test]
    fn corrupt_and_unsupported_input_is_an_error() {
        let good = encode_16uc1_mm(Header::default(), 8, 6, &mm_image(8, 6)).unwrap();
        let with =
            |format: &str, data: Vec<u8>| CompressedImage { header: Header::default(), format: format.into(), data };
        let codec = |r: Result<DepthM, DecodeError>| matches!(r, Err(DecodeError::Codec { .. }));
        // Shorter than the header, no PNG after it, a cut PNG, garbage.
        assert!(codec(compressed_depth_to_m(&with(&good.format, vec![0; 5]), None)));
        assert!(codec(compressed_depth_to_m(&with(&good.format, vec![0; 40]), None)));
        assert!(codec(compressed_depth_to_m(&with(&good.format, good.data[..60].to_vec()), Some((8, 6)))));
        let mut flipped = good.data.clone();
        for b in flipped.iter_mut().skip(CONFIG_HEADER_BYTES + 40) {
            *b ^= 0x5a;
        }
        assert!(codec(compressed_depth_to_m(&with(&good.format, flipped), Some((8, 6)))));
        // An 8-bit PNG is not depth.
        let mut g = vec![0u8; CONFIG_HEADER_BYTES];
        let mut png8 = Vec::new();
        image::GrayImage::new(8, 6).write_to(&mut Cursor::new(&mut png8), image::ImageFormat::Png).unwrap();
        g.extend_from_slice(&png8);
        assert!(codec(compressed_depth_to_m(&with(&good.format, g), None)));
        // 32FC1 with a header that is not INV_DEPTH or has unusable quantisation.
        let f32c = encode_32fc1_m(Header::default(), 8, 6, &[1.0; 48], 10.0, 100.0).unwrap();
        let mut bad_format = f32c.data.clone();
        bad_format[0..4].copy_from_slice(&(-1i32).to_le_bytes());
        assert!(codec(compressed_depth_to_m(&with(&f32c.format, bad_format), None)));
        let mut nan_a = f32c.data.clone();
        nan_a[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(codec(compressed_depth_to_m(&with(&f32c.format, nan_a), None)));
        // RVL, unknown encodings and formats that are not compressedDepth.
        for format in ["16UC1; compressedDepth rvl", "8UC1; compressedDepth png", "png", "16UC1; jpeg"] {
            let r = compressed_depth_to_m(&with(format, good.data.clone()), None);
            assert!(matches!(r, Err(DecodeError::UnknownEncoding(_))), "{format}: {r:?}");
        }
    }
}
