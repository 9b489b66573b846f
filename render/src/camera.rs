//! The camera model: Point Grey Chameleon3 CM3-U3-31S4C with a 3.5 mm lens by default
//! (2048x1536, 3.45 um pixels, global shutter: fx = fy = 3.5 mm / 3.45 um = 1014.5 px).
//!
//! Intrinsics follow OpenCV: pixel (i, j)'s centre is at (u, v) = (i, j), so the
//! principal point of an ideal sensor is ((width-1)/2, (height-1)/2); a camera-frame
//! point p (x right, y down, z along the optical axis) lands at K · p / p.z before
//! distortion. Lower resolutions bin the sensor and scale K accordingly.

use serde::{Deserialize, Serialize};

use crate::error::RenderError;

/// Full-resolution sensor width of the Chameleon3 CM3-U3-31S4C, pixels.
pub const SENSOR_WIDTH_PX: u32 = 2048;
/// Full-resolution sensor height, pixels.
pub const SENSOR_HEIGHT_PX: u32 = 1536;

/// Camera settings. Scenario files hold them under `[cameras]`; all three cameras
/// share them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraParams {
    /// Image width, pixels (the sensor is binned/scaled from 2048).
    pub width: u32,
    /// Image height, pixels (from 1536).
    pub height: u32,
    /// Lens focal length, metres (3.5 mm Point Grey lens).
    pub focal_length_m: f64,
    /// Pixel pitch at full resolution, metres (3.45 um).
    pub pixel_pitch_m: f64,
    /// Brown-Conrady distortion (k1, k2, p1, p2, k3), OpenCV order; zero = ideal pinhole.
    pub distortion: [f64; 5],
    /// Relative exposure (1 = nominal: soil renders at about a quarter of full scale).
    pub exposure: f32,
    /// Sensor gain, decibels.
    pub gain_db: f32,
    /// Strength of cos^4 vignetting in [0, 1].
    pub vignetting: f32,
    /// Shot-noise variance per unit of (linear, full-scale) signal.
    pub shot_noise: f32,
    /// Read-noise standard deviation, fraction of full scale.
    pub read_noise: f32,
}

impl Default for CameraParams {
    fn default() -> Self {
        Self {
            width: SENSOR_WIDTH_PX,
            height: SENSOR_HEIGHT_PX,
            focal_length_m: 0.0035,
            pixel_pitch_m: 3.45e-6,
            distortion: [0.0; 5],
            exposure: 1.0,
            gain_db: 0.0,
            vignetting: 0.3,
            shot_noise: 0.0005,
            read_noise: 0.003,
        }
    }
}

/// Pinhole intrinsics K (OpenCV convention), pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// K as a row-major 3x3 matrix.
    #[must_use]
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]]
    }

    /// Projects a camera-frame point (metres) to pixel coordinates, or `None` behind
    /// the camera.
    #[must_use]
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        (p[2] > 1e-9).then(|| [self.fx * p[0] / p[2] + self.cx, self.fy * p[1] / p[2] + self.cy])
    }
}

impl CameraParams {
    /// Checks every value; errors name the key (`cameras.…`).
    ///
    /// # Errors
    /// [`RenderError::InvalidParameter`] for the first invalid value.
    pub fn validate(&self) -> Result<(), RenderError> {
        let bad = |key: &str, value: String, reason: &str| {
            Err(RenderError::InvalidParameter { key: format!("cameras.{key}"), value, reason: reason.into() })
        };
        if !(16..=8192).contains(&self.width) {
            return bad("width", self.width.to_string(), "must be in [16, 8192] pixels");
        }
        if !(16..=8192).contains(&self.height) {
            return bad("height", self.height.to_string(), "must be in [16, 8192] pixels");
        }
        if !(self.focal_length_m > 0.0 && self.focal_length_m < 1.0) {
            return bad("focal_length_m", self.focal_length_m.to_string(), "must be in (0, 1) m");
        }
        if !(self.pixel_pitch_m > 0.0 && self.pixel_pitch_m < 1e-3) {
            return bad("pixel_pitch_m", self.pixel_pitch_m.to_string(), "must be in (0, 1e-3) m");
        }
        if let Some((i, d)) = self.distortion.iter().enumerate().find(|(_, d)| !d.is_finite() || d.abs() > 10.0) {
            return bad(&format!("distortion[{i}]"), d.to_string(), "must be finite and |value| <= 10");
        }
        if !(self.exposure > 0.0 && self.exposure < 1000.0) {
            return bad("exposure", self.exposure.to_string(), "must be in (0, 1000)");
        }
        if !(self.gain_db >= 0.0 && self.gain_db <= 48.0) {
            return bad("gain_db", self.gain_db.to_string(), "must be in [0, 48] dB");
        }
        if !(0.0..=1.0).contains(&self.vignetting) {
            return bad("vignetting", self.vignetting.to_string(), "must be in [0, 1]");
        }
        if !(self.shot_noise >= 0.0 && self.shot_noise <= 1.0) {
            return bad("shot_noise", self.shot_noise.to_string(), "must be in [0, 1]");
        }
        if !(self.read_noise >= 0.0 && self.read_noise <= 1.0) {
            return bad("read_noise", self.read_noise.to_string(), "must be in [0, 1]");
        }
        Ok(())
    }

    /// Intrinsics at this resolution: the full-resolution focal length in pixels,
    /// scaled by the binning factor, and the image centre as principal point.
    #[must_use]
    pub fn intrinsics(&self) -> Intrinsics {
        let f_full = self.focal_length_m / self.pixel_pitch_m;
        Intrinsics {
            fx: f_full * f64::from(self.width) / f64::from(SENSOR_WIDTH_PX),
            fy: f_full * f64::from(self.height) / f64::from(SENSOR_HEIGHT_PX),
            cx: 0.5 * f64::from(self.width - 1),
            cy: 0.5 * f64::from(self.height - 1),
        }
    }

    /// True when any distortion coefficient is non-zero.
    #[must_use]
    pub fn has_distortion(&self) -> bool {
        self.distortion.iter().any(|d| *d != 0.0)
    }

    /// Linear gain factor from `gain_db` (20 log10 convention for amplitude).
    #[must_use]
    pub fn gain(&self) -> f32 {
        10f32.powf(self.gain_db / 20.0)
    }
}

/// Applies Brown-Conrady distortion (OpenCV model) to normalised coordinates.
#[must_use]
pub fn distort(d: &[f64; 5], x: f64, y: f64) -> (f64, f64) {
    let [k1, k2, p1, p2, k3] = *d;
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x), y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)
}

/// Inverts [`distort`] by fixed-point iteration (converges for the moderate
/// distortion of machine-vision lenses).
#[must_use]
pub fn undistort(d: &[f64; 5], xd: f64, yd: f64) -> (f64, f64) {
    let (mut x, mut y) = (xd, yd);
    for _ in 0..20 {
        let (dx, dy) = distort(d, x, y);
        x += xd - dx;
        y += yd - dy;
    }
    (x, y)
}
