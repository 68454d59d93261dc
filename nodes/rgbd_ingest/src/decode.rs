//! Pixel conversions from ROS images to the layouts of [`o3dsim_msgs::frame::PosedFrame`]:
//! colour to RGB8, depth to metres (f32), instance ids to u32.

use o3dsim_msgs::{CompressedImage, Image};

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

/// Checks `step`/`data` against `width * bytes_per_pixel` and returns the row length in bytes.
fn check_size(img: &Image, bytes_per_pixel: usize) -> Result<usize, DecodeError> {
    let bad = || DecodeError::BadSize {
        width: img.width,
        height: img.height,
        step: img.step,
        len: img.data.len(),
        encoding: img.encoding.clone(),
    };
    let row = (img.width as usize).checked_mul(bytes_per_pixel).ok_or_else(bad)?;
    let step = img.step as usize;
    if img.width == 0 || img.height == 0 || step < row {
        return Err(bad());
    }
    // The last row may omit its padding.
    let need = step.checked_mul(img.height as usize - 1).and_then(|n| n.checked_add(row)).ok_or_else(bad)?;
    if img.data.len() < need {
        return Err(bad());
    }
    Ok(step)
}

/// Converts a raw colour image (`rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8`) to RGB8.
pub fn color_to_rgb8(img: &Image) -> Result<Rgb8, DecodeError> {
    let (bpp, [r, g, b]) = color_layout(&img.encoding).ok_or_else(|| DecodeError::UnknownEncoding(img.encoding.clone()))?;
    let step = check_size(img, bpp)?;
    let (w, h) = (img.width as usize, img.height as usize);
    let data = if bpp == 3 && r == 0 && step == w * 3 {
        img.data[..w * h * 3].to_vec()
    } else {
        let mut data = vec![0u8; w * h * 3];
        for (y, out_row) in data.chunks_exact_mut(w * 3).enumerate() {
            let row = &img.data[y * step..y * step + w * bpp];
            for (o, px) in out_row.chunks_exact_mut(3).zip(row.chunks_exact(bpp)) {
                o[0] = px[r];
                o[1] = px[g];
                o[2] = px[b];
            }
        }
        data
    };
    Ok(Rgb8 { width: img.width, height: img.height, data })
}

/// Decodes a `CompressedImage` (`jpeg` or `png`, also `"bgr8; jpeg compressed bgr8"`) to RGB8.
pub fn compressed_to_rgb8(img: &CompressedImage) -> Result<Rgb8, DecodeError> {
    let f = img.format.to_ascii_lowercase();
    let format = if f.contains("jpeg") || f.contains("jpg") {
        image::ImageFormat::Jpeg
    } else if f.contains("png") {
        image::ImageFormat::Png
    } else {
        return Err(DecodeError::UnknownEncoding(img.format.clone()));
    };
    let decoded = image::load_from_memory_with_format(&img.data, format)
        .map_err(|e| DecodeError::Codec { format: img.format.clone(), message: e.to_string() })?;
    let rgb = decoded.into_rgb8();
    let (width, height) = rgb.dimensions();
    Ok(Rgb8 { width, height, data: rgb.into_raw() })
}

fn read_u16(px: &[u8], big_endian: bool) -> u16 {
    let b = [px[0], px[1]];
    if big_endian { u16::from_be_bytes(b) } else { u16::from_le_bytes(b) }
}

fn read_4(px: &[u8], big_endian: bool) -> [u8; 4] {
    let b = [px[0], px[1], px[2], px[3]];
    if big_endian { [b[3], b[2], b[1], b[0]] } else { b }
}

/// Converts a depth image (`16UC1`/`mono16` in millimetres, `32FC1` in metres) to metres;
/// 0 stays 0 (no measurement), non-finite values become 0.
pub fn depth_to_m(img: &Image) -> Result<Vec<f32>, DecodeError> {
    let (bpp, float) = match img.encoding.as_str() {
        "16UC1" | "mono16" => (2, false),
        "32FC1" => (4, true),
        other => return Err(DecodeError::UnknownEncoding(other.into())),
    };
    let step = check_size(img, bpp)?;
    let (w, h) = (img.width as usize, img.height as usize);
    let be = img.is_bigendian != 0;
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        let row = &img.data[y * step..y * step + w * bpp];
        if float {
            out.extend(row.chunks_exact(4).map(|px| {
                let v = f32::from_le_bytes(read_4(px, be));
                if v.is_finite() && v > 0.0 { v } else { 0.0 }
            }));
        } else {
            out.extend(row.chunks_exact(2).map(|px| f32::from(read_u16(px, be)) * 1e-3));
        }
    }
    Ok(out)
}

/// Converts a ground-truth instance-id image (`16UC1`, `32SC1`, `32UC1`) to u32 (negative → 0).
pub fn instance_ids(img: &Image) -> Result<Vec<u32>, DecodeError> {
    let bpp = match img.encoding.as_str() {
        "16UC1" | "mono16" => 2,
        "32SC1" | "32UC1" => 4,
        other => return Err(DecodeError::UnknownEncoding(other.into())),
    };
    let step = check_size(img, bpp)?;
    let (w, h) = (img.width as usize, img.height as usize);
    let be = img.is_bigendian != 0;
    let signed = img.encoding == "32SC1";
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        let row = &img.data[y * step..y * step + w * bpp];
        if bpp == 2 {
            out.extend(row.chunks_exact(2).map(|px| u32::from(read_u16(px, be))));
        } else {
            out.extend(row.chunks_exact(4).map(|px| {
                let b = read_4(px, be);
                if signed { u32::try_from(i32::from_le_bytes(b)).unwrap_or(0) } else { u32::from_le_bytes(b) }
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

    #[test]
    fn bgra_and_padding() {
        let i = img("bgra8", 2, 2, 12, vec![1, 2, 3, 255, 4, 5, 6, 255, 0, 0, 0, 0, 7, 8, 9, 255, 10, 11, 12, 255]);
        assert_eq!(color_to_rgb8(&i).unwrap().data, vec![3, 2, 1, 6, 5, 4, 9, 8, 7, 12, 11, 10]);
        assert!(matches!(color_to_rgb8(&img("yuv422", 2, 2, 4, vec![0; 8])), Err(DecodeError::UnknownEncoding(_))));
        assert!(matches!(color_to_rgb8(&img("rgb8", 2, 2, 6, vec![0; 5])), Err(DecodeError::BadSize { .. })));
    }

    #[test]
    fn depth_units() {
        let d = depth_to_m(&img("16UC1", 2, 1, 4, vec![0xe8, 0x03, 0, 0])).unwrap();
        assert_eq!(d, vec![1.0, 0.0]);
        let mut f = Vec::new();
        f.extend_from_slice(&1.5f32.to_le_bytes());
        f.extend_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(depth_to_m(&img("32FC1", 2, 1, 8, f)).unwrap(), vec![1.5, 0.0]);
        let ids = instance_ids(&img("32SC1", 2, 1, 8, [7i32.to_le_bytes(), (-1i32).to_le_bytes()].concat())).unwrap();
        assert_eq!(ids, vec![7, 0]);
    }
}
