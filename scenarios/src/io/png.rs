//! Fast PNG encoding of the rendered images: RGB, 16-bit depth in millimetres and
//! 16-bit instance ids.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use image::ImageEncoder;
use render::CameraImage;

/// Writes a PNG fast (the default zlib level is 5-10x slower and the files are only
/// ~15 % smaller).
///
/// # Errors
/// The file cannot be created or written; the error names it.
pub fn write_png(path: &Path, w: u32, h: u32, data: &[u8], colour: image::ExtendedColorType) -> Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut buf = std::io::BufWriter::new(f);
    image::codecs::png::PngEncoder::new_with_quality(
        &mut buf,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(data, w, h, colour)
    .with_context(|| format!("cannot encode {}", path.display()))?;
    buf.flush().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Depth (metres) as 16-bit millimetres, 0 = no hit, in the native-endian byte
/// layout the PNG encoder takes for 16-bit samples (it writes them big-endian).
#[must_use]
pub fn depth_mm_png(depth_m: &[f32]) -> Vec<u8> {
    depth_m.iter().flat_map(|&d| ((d * 1000.0).round().clamp(0.0, 65535.0) as u16).to_ne_bytes()).collect()
}

/// Ids as 16-bit samples for the PNG encoder (native-endian bytes; ids are below
/// 65536 by construction).
#[must_use]
pub fn id16_png(ids: &[u32]) -> Vec<u8> {
    ids.iter().flat_map(|&i| (i.min(65535) as u16).to_ne_bytes()).collect()
}

/// Writes one camera's images into `dir` (cam0.png, cam0_depth.png, cam0_id.png).
///
/// # Errors
/// A file that cannot be written.
pub fn write_camera_images(dir: &Path, img: &CameraImage) -> Result<()> {
    use rayon::prelude::*;
    let jobs: Vec<(PathBuf, Vec<u8>, image::ExtendedColorType)> = [
        Some((dir.join(format!("{}.png", img.name)), img.rgb.clone(), image::ExtendedColorType::Rgb8)),
        img.depth_m.as_ref().map(|d| (dir.join(format!("{}_depth.png", img.name)), depth_mm_png(d), image::ExtendedColorType::L16)),
        img.id.as_ref().map(|d| (dir.join(format!("{}_id.png", img.name)), id16_png(d), image::ExtendedColorType::L16)),
    ]
    .into_iter()
    .flatten()
    .collect();
    jobs.par_iter().try_for_each(|(p, data, c)| write_png(p, img.width, img.height, data, *c))
}
