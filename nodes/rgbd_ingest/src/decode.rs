//! Pixel conversions from ROS images to the layouts of [`o3dsim_msgs::frame::PosedFrame`]:
//! colour to RGB8, depth to metres (f32), instance ids to u32.
//!
//! Every conversion is bounded before it allocates: the size is checked against the expected
//! frame size (`expected`, from camera_info) and [`MAX_FRAME_SIDE_PX`]/[`MAX_FRAME_PIXELS`]; raw
//! images must have `step`/`data` consistent with it (checked arithmetic); compressed images are
//! measured from their header and refused before any pixel is decoded.

use std::io::Cursor;

use o3dsim_msgs::{CompressedImage, Image};

/// Largest width or height of any image converted here, px (4x an Azure Kinect 4096-px side).
pub const MAX_FRAME_SIDE_PX: u32 = 16_384;
/// Largest image converted here, pixels (2^25 = 33.5 Mpx; a 4096x3072 Azure Kinect colour frame
/// is 12.6 Mpx), so that no frame needs more than ~100 MiB as RGB8.
pub const MAX_FRAME_PIXELS: u64 = 1 << 25;
/// Largest decoder working memory per output pixel, bytes (RGBA with 16 bits per channel).
const MAX_DECODER_BYTES_PER_PIXEL: u64 = 8;
/// Decoder working memory allowed on top of the output image (PNG metadata, JPEG tables), bytes.
const DECODER_SLACK_BYTES: u64 = 4 << 20;

/// Why an image could not be converted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The encoding (or compressed format) is not one this node reads.
    #[error("unsupported encoding {0:?}")]
    UnknownEncoding(String),
    /// `data`, `step`, `width` and `height` do not agree.
    #[error("image {width}x{height} step {step} with {len} bytes does not fit encoding {encoding}")]
    BadSize {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Row length, bytes.
        step: u32,
        /// Bytes present.
        len: usize,
        /// Encoding.
        encoding: String,
    },
    /// The image is not the size of the frames (camera_info): refused before decoding.
    #[error("image is {width}x{height} but frames are {expected_width}x{expected_height} (camera_info)")]
    UnexpectedSize {
        /// Columns the image (or its compressed header) has.
        width: u32,
        /// Rows the image (or its compressed header) has.
        height: u32,
        /// Columns expected.
        expected_width: u32,
        /// Rows expected.
        expected_height: u32,
    },
    /// Larger than any frame this node converts: refused before decoding.
    #[error("image {width}x{height} exceeds {MAX_FRAME_SIDE_PX} px per side or {MAX_FRAME_PIXELS} pixels")]
    TooLarge {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// A compressed image that does not decode.
    #[error("compressed image ({format}) does not decode: {message}")]
    Codec {
        /// Declared format.
        format: String,
        /// Codec error.
        message: String,
    },
}

/// RGB8 pixels with their size.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgb8 {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub data: Vec<u8>,
}

/// Checks a size against the expected frame size (`(width, height)`) and the global limits.
pub fn check_frame_size(width: u32, height: u32, expected: Option<(u32, u32)>) -> Result<(), DecodeError> {
    if let Some((expected_width, expected_height)) = expected {
        if (width, height) != (expected_width, expected_height) {
            return Err(DecodeError::UnexpectedSize { width, height, expected_width, expected_height });
        }
    }
    let pixels = u64::from(width) * u64::from(height);
    if width > MAX_FRAME_SIDE_PX || height > MAX_FRAME_SIDE_PX || pixels > MAX_FRAME_PIXELS {
        return Err(DecodeError::TooLarge { width, height });
    }
    Ok(())
}

/// Bytes per pixel and channel order of a colour encoding: (bytes, index of R, G, B).
fn color_layout(encoding: &str) -> Option<(usize, [usize; 3])> {
    Some(match encoding {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        "mono8" | "8UC1" => (1, [0, 0, 0]),
        _ => return None,
    })
}

/// A checked raw image: its size and row layout in bytes.
#[derive(Debug, Clone, Copy)]
struct Layout {
    /// Columns.
    width: usize,
    /// Rows.
    height: usize,
    /// Bytes from one row to the next.
    step: usize,
    /// Bytes of pixels in a row (`width * bytes_per_pixel`).
    row: usize,
}

impl Layout {
    /// The pixel bytes of row `y` (`None` outside the image, which `check_size` rules out).
    fn row<'a>(&self, data: &'a [u8], y: usize) -> Option<&'a [u8]> {
        let start = y.checked_mul(self.step)?;
        data.get(start..start.checked_add(self.row)?)
    }
}

/// Checks the size (see [`check_frame_size`]) and `step`/`data` against `width * bytes_per_pixel`:
/// `data` holds `height` rows of `step` bytes, the last row's padding may be left out.
fn check_size(img: &Image, bytes_per_pixel: usize, expected: Option<(u32, u32)>) -> Result<Layout, DecodeError> {
    check_frame_size(img.width, img.height, expected)?;
    let bad = || DecodeError::BadSize {
        width: img.width,
        height: img.height,
        step: img.step,
        len: img.data.len(),
        encoding: img.encoding.clone(),
    };
    let width = usize::try_from(img.width).map_err(|_| bad())?;
    let height = usize::try_from(img.height).map_err(|_| bad())?;
    let step = usize::try_from(img.step).map_err(|_| bad())?;
    let row = width.checked_mul(bytes_per_pixel).ok_or_else(bad)?;
    if width == 0 || height == 0 || step < row {
        return Err(bad());
    }
    let min_len = step.checked_mul(height - 1).and_then(|n| n.checked_add(row)).ok_or_else(bad)?;
    let max_len = step.checked_mul(height).ok_or_else(bad)?;
    if !(min_len..=max_len).contains(&img.data.len()) {
        return Err(bad());
    }
    Ok(Layout { width, height, step, row })
}

/// Converts a raw colour image (`rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8`) to RGB8; `expected` is
/// the frame size (camera_info), checked before anything is allocated.
pub fn color_to_rgb8(img: &Image, expected: Option<(u32, u32)>) -> Result<Rgb8, DecodeError> {
    let unknown = || DecodeError::UnknownEncoding(img.encoding.clone());
    let (bpp, [r, g, b]) = color_layout(&img.encoding).ok_or_else(unknown)?;
    let l = check_size(img, bpp, expected)?;
    let out_row = l.width * 3; // at most MAX_FRAME_SIDE_PX * 3: no overflow
    let mut data = Vec::with_capacity(out_row * l.height);
    for y in 0..l.height {
        let row = row_of(img, &l, y)?;
        if bpp == 3 && r == 0 {
            data.extend_from_slice(row);
        } else {
            data.extend(row.chunks_exact(bpp).flat_map(|px| [px[r], px[g], px[b]]));
        }
    }
    Ok(Rgb8 { width: img.width, height: img.height, data })
}

/// Decodes a `CompressedImage` (`jpeg` or `png`, also `"bgr8; jpeg compressed bgr8"`) to RGB8.
///
/// The header is read first: an image that is not `expected` (the frame size from camera_info)
/// or exceeds [`MAX_FRAME_PIXELS`] is refused before its pixels are decoded, and the decoder's
/// memory is capped to what an image of that size needs.
pub fn compressed_to_rgb8(img: &CompressedImage, expected: Option<(u32, u32)>) -> Result<Rgb8, DecodeError> {
    let f = img.format.to_ascii_lowercase();
    let format = if f.contains("jpeg") || f.contains("jpg") {
        image::ImageFormat::Jpeg
    } else if f.contains("png") {
        image::ImageFormat::Png
    } else {
        return Err(DecodeError::UnknownEncoding(img.format.clone()));
    };
    let codec = |e: image::ImageError| DecodeError::Codec { format: img.format.clone(), message: e.to_string() };
    let max_pixels = expected.map_or(MAX_FRAME_PIXELS, |(w, h)| (u64::from(w) * u64::from(h)).min(MAX_FRAME_PIXELS));
    let budget = max_pixels * MAX_DECODER_BYTES_PER_PIXEL + DECODER_SLACK_BYTES;
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(budget);
    let mut reader = image::ImageReader::with_format(Cursor::new(img.data.as_slice()), format);
    reader.limits(limits);
    // Parses the header only.
    let decoder = reader.into_decoder().map_err(codec)?;
    let (width, height) = image::ImageDecoder::dimensions(&decoder);
    check_frame_size(width, height, expected)?;
    if image::ImageDecoder::total_bytes(&decoder) > budget {
        return Err(DecodeError::TooLarge { width, height });
    }
    let decoded = image::DynamicImage::from_decoder(decoder).map_err(codec)?;
    let rgb = decoded.into_rgb8();
    let (width, height) = rgb.dimensions();
    Ok(Rgb8 { width, height, data: rgb.into_raw() })
}

fn read_u16(px: &[u8], big_endian: bool) -> u16 {
    let b = [px[0], px[1]];
    if big_endian {
        u16::from_be_bytes(b)
    } else {
        u16::from_le_bytes(b)
    }
}

fn read_4(px: &[u8], big_endian: bool) -> [u8; 4] {
    let b = [px[0], px[1], px[2], px[3]];
    if big_endian {
        [b[3], b[2], b[1], b[0]]
    } else {
        b
    }
}

/// The pixel bytes of row `y` of a checked image, or the size error (never expected).
fn row_of<'a>(img: &'a Image, l: &Layout, y: usize) -> Result<&'a [u8], DecodeError> {
    l.row(&img.data, y).ok_or_else(|| DecodeError::BadSize {
        width: img.width,
        height: img.height,
        step: img.step,
        len: img.data.len(),
        encoding: img.encoding.clone(),
    })
}

/// Converts a depth image (`16UC1`/`mono16` in millimetres, `32FC1` in metres) to metres;
/// 0 stays 0 (no measurement), non-finite values become 0. `expected` is the frame size
/// (camera_info), checked before anything is allocated.
pub fn depth_to_m(img: &Image, expected: Option<(u32, u32)>) -> Result<Vec<f32>, DecodeError> {
    let (bpp, float) = match img.encoding.as_str() {
        "16UC1" | "mono16" => (2, false),
        "32FC1" => (4, true),
        other => return Err(DecodeError::UnknownEncoding(other.into())),
    };
    let l = check_size(img, bpp, expected)?;
    let be = img.is_bigendian != 0;
    let mut out = Vec::with_capacity(l.width * l.height);
    for y in 0..l.height {
        let row = row_of(img, &l, y)?;
        if float {
            out.extend(row.chunks_exact(4).map(|px| {
                let v = f32::from_le_bytes(read_4(px, be));
                if v.is_finite() && v > 0.0 {
                    v
                } else {
                    0.0
                }
            }));
        } else {
            out.extend(row.chunks_exact(2).map(|px| f32::from(read_u16(px, be)) * 1e-3));
        }
    }
    Ok(out)
}

/// Converts a ground-truth instance-id image (`16UC1`, `32SC1`, `32UC1`) to u32 (negative → 0);
/// `expected` is the frame size (camera_info), checked before anything is allocated.
pub fn instance_ids(img: &Image, expected: Option<(u32, u32)>) -> Result<Vec<u32>, DecodeError> {
    let bpp = match img.encoding.as_str() {
        "16UC1" | "mono16" => 2,
        "32SC1" | "32UC1" => 4,
        other => return Err(DecodeError::UnknownEncoding(other.into())),
    };
    let l = check_size(img, bpp, expected)?;
    let be = img.is_bigendian != 0;
    let signed = img.encoding == "32SC1";
    let mut out = Vec::with_capacity(l.width * l.height);
    for y in 0..l.height {
        let row = row_of(img, &l, y)?;
        if bpp == 2 {
            out.extend(row.chunks_exact(2).map(|px| u32::from(read_u16(px, be))));
        } else {
            out.extend(row.chunks_exact(4).map(|px| {
                let b = read_4(px, be);
                if signed {
                    u32::try_from(i32::from_le_bytes(b)).unwrap_or(0)
                } else {
                    u32::from_le_bytes(b)
                }
            }));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use o3dsim_msgs::Header;

    fn img(enc: &str, w: u32, h: u32, step: u32, data: Vec<u8>) -> Image {
        Image { header: Header::default(), width: w, height: h, encoding: enc.into(), is_bigendian: 0, step, data }
    }

    fn encoded(format: image::ImageFormat, w: u32, h: u32) -> Vec<u8> {
        let rgb = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([x as u8, y as u8, 7]));
        let mut out = Cursor::new(Vec::new());
        rgb.write_to(&mut out, format).unwrap();
        out.into_inner()
    }

    fn compressed(format: &str, data: Vec<u8>) -> CompressedImage {
        CompressedImage { header: Header::default(), format: format.into(), data }
    }

    #[test]
    fn bgra_and_padding() {
        let i = img("bgra8", 2, 2, 12, vec![1, 2, 3, 255, 4, 5, 6, 255, 0, 0, 0, 0, 7, 8, 9, 255, 10, 11, 12, 255]);
        assert_eq!(color_to_rgb8(&i, None).unwrap().data, vec![3, 2, 1, 6, 5, 4, 9, 8, 7, 12, 11, 10]);
        let yuv = img("yuv422", 2, 2, 4, vec![0; 8]);
        assert!(matches!(color_to_rgb8(&yuv, None), Err(DecodeError::UnknownEncoding(_))));
        assert!(matches!(color_to_rgb8(&img("rgb8", 2, 2, 6, vec![0; 5]), None), Err(DecodeError::BadSize { .. })));
        // Padded rows copied without their padding.
        let padded = img("rgb8", 1, 2, 4, vec![1, 2, 3, 0, 4, 5, 6, 0]);
        assert_eq!(color_to_rgb8(&padded, None).unwrap().data, vec![1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn depth_units() {
        let d = depth_to_m(&img("16UC1", 2, 1, 4, vec![0xe8, 0x03, 0, 0]), None).unwrap();
        assert_eq!(d, vec![1.0, 0.0]);
        let mut f = Vec::new();
        f.extend_from_slice(&1.5f32.to_le_bytes());
        f.extend_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(depth_to_m(&img("32FC1", 2, 1, 8, f), None).unwrap(), vec![1.5, 0.0]);
        let data = [7i32.to_le_bytes(), (-1i32).to_le_bytes()].concat();
        let ids = instance_ids(&img("32SC1", 2, 1, 8, data), None).unwrap();
        assert_eq!(ids, vec![7, 0]);
    }

    #[test]
    fn raw_sizes_are_checked_without_overflow() {
        // step * height overflows 32 bits; width * 4 overflows 32 bits.
        let huge = img("32FC1", u32::MAX, u32::MAX, u32::MAX, vec![0; 64]);
        assert!(matches!(depth_to_m(&huge, None), Err(DecodeError::TooLarge { .. })));
        let wide = img("rgba8", MAX_FRAME_SIDE_PX, 2, u32::MAX, vec![0; 64]);
        assert!(matches!(color_to_rgb8(&wide, None), Err(DecodeError::BadSize { .. })));
        // More bytes than height rows of step bytes: the size fields are wrong, refuse.
        let long = img("16UC1", 2, 1, 4, vec![0; 6]);
        assert!(matches!(depth_to_m(&long, None), Err(DecodeError::BadSize { .. })));
        // Zero-sized images and a step shorter than a row.
        assert!(matches!(depth_to_m(&img("16UC1", 0, 1, 0, vec![]), None), Err(DecodeError::BadSize { .. })));
        assert!(matches!(instance_ids(&img("32UC1", 2, 1, 7, vec![0; 8]), None), Err(DecodeError::BadSize { .. })));
    }

    #[test]
    fn raw_images_must_have_the_expected_size() {
        let d = img("16UC1", 2, 1, 4, vec![0xe8, 0x03, 0, 0]);
        assert_eq!(depth_to_m(&d, Some((2, 1))).unwrap(), vec![1.0, 0.0]);
        let e = depth_to_m(&d, Some((4, 3))).unwrap_err();
        assert_eq!(e, DecodeError::UnexpectedSize { width: 2, height: 1, expected_width: 4, expected_height: 3 });
        assert!(e.to_string().contains("camera_info"), "{e}");
        let c = img("mono8", 2, 1, 2, vec![9, 8]);
        assert!(matches!(color_to_rgb8(&c, Some((1, 2))), Err(DecodeError::UnexpectedSize { .. })));
        let ids = img("16UC1", 2, 1, 4, vec![1, 0, 2, 0]);
        assert!(matches!(instance_ids(&ids, Some((2, 2))), Err(DecodeError::UnexpectedSize { .. })));
    }

    #[test]
    fn compressed_images_decode_at_the_expected_size() {
        for (name, format) in [("png", image::ImageFormat::Png), ("jpeg", image::ImageFormat::Jpeg)] {
            let c = compressed(name, encoded(format, 8, 6));
            let rgb = compressed_to_rgb8(&c, Some((8, 6))).unwrap();
            assert_eq!((rgb.width, rgb.height, rgb.data.len()), (8, 6, 8 * 6 * 3));
            assert_eq!(compressed_to_rgb8(&c, None).unwrap(), rgb);
            let e = compressed_to_rgb8(&c, Some((4, 3))).unwrap_err();
            assert_eq!(e, DecodeError::UnexpectedSize { width: 8, height: 6, expected_width: 4, expected_height: 3 });
        }
        let png = encoded(image::ImageFormat::Png, 8, 6);
        assert!(matches!(compressed_to_rgb8(&compressed("jpeg", png), None), Err(DecodeError::Codec { .. })));
        let cut = encoded(image::ImageFormat::Png, 8, 6)[..40].to_vec();
        assert!(matches!(compressed_to_rgb8(&compressed("png", cut), Some((8, 6))), Err(DecodeError::Codec { .. })));
        assert!(matches!(compressed_to_rgb8(&compressed("webp", vec![]), None), Err(DecodeError::UnknownEncoding(_))));
    }

    #[test]
    fn frame_size_limits() {
        assert!(check_frame_size(4096, 3072, None).is_ok());
        let too_wide = DecodeError::TooLarge { width: MAX_FRAME_SIDE_PX + 1, height: 1 };
        assert_eq!(check_frame_size(MAX_FRAME_SIDE_PX + 1, 1, None), Err(too_wide));
        assert!(matches!(check_frame_size(8192, 8192, None), Err(DecodeError::TooLarge { .. })));
        assert!(check_frame_size(640, 480, Some((640, 480))).is_ok());
        assert!(matches!(check_frame_size(640, 480, Some((480, 640))), Err(DecodeError::UnexpectedSize { .. })));
    }
}
