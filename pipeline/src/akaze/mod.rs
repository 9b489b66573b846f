//! AKAZE features: keypoints and binary descriptors for the online extrinsic calibration
//! (docs/design.md §5.1: CLAHE → AKAZE → matching → 5-point essential matrix → bundle adjustment).
//!
//! Alcantarilla, Nuevo, Bartoli, "Fast Explicit Diffusion for Accelerated Features in
//! Nonlinear Scale Spaces", BMVC 2013, with OpenCV 4's `cv::AKAZE` defaults (descriptor
//! MLDB, 486 bits, 3 channels, pattern size 10, threshold 0.001, 4 octaves, 4 sublevels,
//! Perona–Malik g2 diffusivity):
//! - `scale_space`: nonlinear scale space by FED ([`fed`], eq. 1–6), Hessian response (eq. 8);
//! - `detector`: 3x3 maxima in space and against the neighbouring levels, sub-pixel fit;
//! - `orientation`: dominant orientation over a disc of 6 sigma, 60° sliding window;
//! - `descriptor`: rotation-invariant M-LDB.
//!
//! Hand-written: no Rust crate is usable here — the `akaze` crate (0.7) does not build on
//! stable Rust and computes orientation from atan2(y, y), never resets its window sums and
//! tests extrema against 4 neighbours only. The code follows the paper and the behaviour of
//! OpenCV's implementation (`modules/features2d/src/kaze`); the deliberate differences are
//! named in each submodule. Levels are computed with rayon inside each filter and
//! diffusion step; keypoints are described in parallel. Results do not depend on the
//! number of threads.
//!
//! # Example
//! ```
//! use pipeline::akaze::{AkazeConfig, detect_and_describe, hamming};
//! let mut img = image::GrayImage::new(160, 120);
//! for (x, y, p) in img.enumerate_pixels_mut() {
//!     let (dx, dy) = (x as f32 - 80.0, y as f32 - 60.0);
//!     p.0[0] = (40.0 + 180.0 * (-(dx * dx + dy * dy) / 50.0).exp()) as u8;
//! }
//! let (kps, desc) = detect_and_describe(&img, &AkazeConfig::default())?;
//! assert!(!kps.is_empty() && kps.len() == desc.len());
//! assert!((kps[0].x_px - 80.0).abs() < 0.5 && (kps[0].y_px - 60.0).abs() < 0.5);
//! assert_eq!(hamming(&desc[0], &desc[0]), 0);
//! # Ok::<(), pipeline::akaze::AkazeError>(())
//! ```

mod descriptor;
mod detector;
pub mod fed;
mod orientation;
mod scale_space;

pub use descriptor::DESCRIPTOR_BYTES;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A 486-bit M-LDB descriptor (61 bytes; the last 2 bits are 0).
pub type Descriptor = [u8; DESCRIPTOR_BYTES];

/// Smallest image side (px) accepted: the first level searches keypoints at least 29 px
/// (10 √2 sigma_size + 1, the descriptor's footprint) from the border, so a smaller image
/// could not hold one.
pub const MIN_IMAGE_SIDE_PX: u32 = 64;

/// AKAZE parameters. The defaults are OpenCV's `AKAZE_create()` defaults, and the keypoint
/// budget of thesis §4.1.1 (the 200 strongest features per image).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AkazeConfig {
    /// Detector threshold on the scale-normalised Hessian determinant of the image in
    /// [0, 1] intensity units (OpenCV 0.001). Lower finds weaker, less repeatable features.
    pub threshold: f32,
    /// Octaves of the scale space, each half the resolution of the previous (OpenCV 4);
    /// fewer are built when a level would be narrower than 80 px or lower than 40 px.
    pub octaves: u32,
    /// Sublevels per octave (OpenCV 4): scales sigma_0 2^(o + s / sublevels).
    pub sublevels: u32,
    /// Keep only the keypoints with the highest response (200, the thesis's N); 0 keeps all.
    pub max_keypoints: usize,
}

impl Default for AkazeConfig {
    fn default() -> Self {
        Self { threshold: 0.001, octaves: 4, sublevels: 4, max_keypoints: 200 }
    }
}

/// Largest octave count accepted (a 2^8 reduction leaves nothing of a camera image).
const MAX_OCTAVES: u32 = 8;
/// Largest sublevel count accepted.
const MAX_SUBLEVELS: u32 = 16;

/// An AKAZE keypoint in input-image pixels (origin at the centre of the top-left pixel,
/// x right, y down), OpenCV `KeyPoint` conventions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Keypoint {
    /// Column (px).
    pub x_px: f32,
    /// Row (px).
    pub y_px: f32,
    /// Diameter of the feature (px): 2 · 1.5 · sigma of its level, as OpenCV's `size`.
    pub size_px: f32,
    /// Dominant orientation (rad, [0, 2π)), from +x towards +y (clockwise on screen);
    /// OpenCV's `angle` is the same in degrees.
    pub angle_rad: f32,
    /// Scale-normalised Hessian determinant at the detected pixel.
    pub response: f32,
    /// Octave of the level it was found in (0 = full resolution).
    pub octave: u32,
}

/// AKAZE errors.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AkazeError {
    /// An image side is below [`MIN_IMAGE_SIDE_PX`].
    #[error("image of {width_px}x{height_px} px is too small for AKAZE: both sides need at least {min_px} px")]
    ImageTooSmall {
        /// Width of the image (px).
        width_px: u32,
        /// Height of the image (px).
        height_px: u32,
        /// The minimum side (px).
        min_px: u32,
    },
    /// A configuration value is out of range.
    #[error("AKAZE config: {0}")]
    InvalidConfig(String),
}

impl AkazeConfig {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`AkazeError::InvalidConfig`] naming the field and value.
    pub fn validate(&self) -> Result<(), AkazeError> {
        if !(self.threshold.is_finite() && self.threshold >= 0.0) {
            return Err(AkazeError::InvalidConfig(format!("threshold = {} must be finite and >= 0", self.threshold)));
        }
        if !(1..=MAX_OCTAVES).contains(&self.octaves) {
            return Err(AkazeError::InvalidConfig(format!("octaves = {} must be in 1..={MAX_OCTAVES}", self.octaves)));
        }
        if !(1..=MAX_SUBLEVELS).contains(&self.sublevels) {
            return Err(AkazeError::InvalidConfig(format!("sublevels = {} must be in 1..={MAX_SUBLEVELS}", self.sublevels)));
        }
        Ok(())
    }
}

/// Detects AKAZE keypoints in `img` and computes their M-LDB descriptors.
///
/// Keypoints come sorted by decreasing response (ties by position), at most
/// `cfg.max_keypoints` of them; `descriptors[i]` belongs to `keypoints[i]`. An image without
/// structure (e.g. uniform) gives no keypoints.
///
/// # Errors
/// [`AkazeError::ImageTooSmall`] when a side is below [`MIN_IMAGE_SIDE_PX`];
/// [`AkazeError::InvalidConfig`] for an out-of-range configuration.
pub fn detect_and_describe(img: &image::GrayImage, cfg: &AkazeConfig) -> Result<(Vec<Keypoint>, Vec<Descriptor>), AkazeError> {
    cfg.validate()?;
    let (width_px, height_px) = img.dimensions();
    if width_px < MIN_IMAGE_SIDE_PX || height_px < MIN_IMAGE_SIDE_PX {
        return Err(AkazeError::ImageTooSmall { width_px, height_px, min_px: MIN_IMAGE_SIDE_PX });
    }
    let plane = scale_space::Plane {
        w: width_px as usize,
        h: height_px as usize,
        data: img.as_raw().iter().map(|&v| f32::from(v) / 255.0).collect(),
    };
    let levels = scale_space::build(&plane, cfg.octaves, cfg.sublevels, cfg.threshold);
    let mut raw = detector::detect(&levels);
    raw.sort_by(|a, b| {
        b.response.total_cmp(&a.response).then(a.level.cmp(&b.level)).then(a.y_px.total_cmp(&b.y_px)).then(a.x_px.total_cmp(&b.x_px))
    });
    if cfg.max_keypoints > 0 {
        raw.truncate(cfg.max_keypoints);
    }
    // Described in the order of their level and row, so that consecutive keypoints read
    // the same cache lines of the level's planes (in response order each one's samples
    // are misses to L3), then put back in response order.
    let mut order: Vec<usize> = (0..raw.len()).collect();
    order.sort_by_key(|&i| (raw[i].level, raw[i].y_px as u32, raw[i].x_px as u32));
    let mut described: Vec<(usize, Keypoint, Descriptor)> = order
        .par_iter()
        .map(|&i| {
            let r = &raw[i];
            let level = &levels[r.level];
            let angle_rad = orientation::main_orientation(level, r.x_px, r.y_px);
            let kp = Keypoint { x_px: r.x_px, y_px: r.y_px, size_px: r.size_px, angle_rad, response: r.response, octave: r.octave };
            (i, kp, descriptor::mldb(level, r.x_px, r.y_px, angle_rad))
        })
        .collect();
    described.sort_unstable_by_key(|d| d.0);
    let described: Vec<(Keypoint, Descriptor)> = described.into_iter().map(|(_, k, d)| (k, d)).collect();
    Ok(described.into_iter().unzip())
}

/// Hamming distance between two descriptors (number of differing bits, 0–486).
#[must_use]
pub fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn hamming_counts_differing_bits() {
        let a = [0u8; DESCRIPTOR_BYTES];
        let mut b = a;
        b[0] = 0b1011;
        b[60] = 0xff;
        assert_eq!(hamming(&a, &b), 11);
        assert_eq!(hamming(&b, &a), 11);
        assert_eq!(hamming(&b, &b), 0);
    }

    #[test]
    fn config_rejects_out_of_range_values() {
        for bad in [
            AkazeConfig { threshold: f32::NAN, ..AkazeConfig::default() },
            AkazeConfig { threshold: -1.0, ..AkazeConfig::default() },
            AkazeConfig { octaves: 0, ..AkazeConfig::default() },
            AkazeConfig { sublevels: 0, ..AkazeConfig::default() },
        ] {
            assert!(matches!(bad.validate(), Err(AkazeError::InvalidConfig(_))), "{bad:?}");
        }
        let parsed: AkazeConfig = toml::from_str("threshold = 0.002\nmax_keypoints = 50").unwrap();
        assert_eq!(parsed, AkazeConfig { threshold: 0.002, max_keypoints: 50, ..AkazeConfig::default() });
        assert!(toml::from_str::<AkazeConfig>("treshold = 0.002").is_err());
    }
}
