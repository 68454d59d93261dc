//! Writing the CLI's outputs under the same rules as maps and bags: atomically, never through a
//! symlink or over a device, FIFO or folder (`o3dsim_msgs::files`).

use std::path::Path;

use anyhow::Context as _;

/// Encodes `img` in the format its extension names (PNG when unknown) and writes it atomically.
pub fn save_image<P>(img: &image::ImageBuffer<P, Vec<u8>>, path: &Path) -> anyhow::Result<()>
where
    P: image::PixelWithColorType<Subpixel = u8>,
{
    let format = image::ImageFormat::from_path(path).unwrap_or(image::ImageFormat::Png);
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), format)
        .with_context(|| format!("encoding {}", path.display()))?;
    o3dsim_msgs::files::write_atomic(path, &[], &bytes).with_context(|| format!("writing {}", path.display()))
}

/// Writes a text file atomically.
pub fn save_text(path: &Path, text: &str) -> anyhow::Result<()> {
    o3dsim_msgs::files::write_atomic(path, &[], text.as_bytes()).with_context(|| format!("writing {}", path.display()))
}
