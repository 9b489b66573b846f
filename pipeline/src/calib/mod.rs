//! The calibration file and its values: [`Calibration`] is the rig's cameras
//! ([`Camera`], validated) and its `[rig]` table ([`Rig`]); [`file`] reads and writes it.
//!
//! File layout: an optional `[rig]` table (`bar_height_m`, `baseline_m`, metres; other
//! keys in it are ignored) and one `[[camera]]` table per camera with `name`, `width`,
//! `height`, `k` (3x3 rows), `distortion` (Brown–Conrady k1, k2, p1, p2, k3) and
//! `rig_from_camera` (4x4 rows, metres). Other top-level tables are ignored; unknown keys
//! inside a camera table are errors naming the key.

mod camera;
pub mod file;

pub use camera::{Camera, Distortion, look_at};
pub use file::FloatStyle;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Calibration errors.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// An error in a calibration file ([`Calibration::load`]): the file and the error.
    // The cause is part of the message, not a `source()`: an error chain printed whole
    // (anyhow's `{:#}`) would say it twice.
    #[error("calibration file {path}: {cause}")]
    File {
        /// The file.
        path: String,
        /// What is wrong in it (names the camera or key).
        cause: Box<CalibError>,
    },
    /// The file could not be read.
    #[error("cannot read calibration file {path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        cause: std::io::Error,
    },
    /// The file is not valid TOML, or a camera table or the `[rig]` table is malformed.
    #[error("calibration {what}: {message}")]
    Parse {
        /// Which part (file, camera index or rig).
        what: String,
        /// The parser's message (names the offending key).
        message: String,
    },
    /// No `[[camera]]` table, or not the expected count.
    #[error("calibration has {found} cameras, expected {expected}")]
    CameraCount {
        /// Cameras found.
        found: usize,
        /// Cameras expected.
        expected: usize,
    },
    /// K is not an invertible upper-triangular intrinsic matrix.
    #[error("camera {camera}: intrinsic matrix K is not invertible or not of the form [fx s cx; 0 fy cy; 0 0 1]")]
    BadIntrinsics {
        /// Camera name.
        camera: String,
    },
    /// The rotation part of rig_from_camera is not a rotation.
    #[error("camera {camera}: rig_from_camera is not a rigid transform (rotation error {error:.2e})")]
    NotRigid {
        /// Camera name.
        camera: String,
        /// Largest deviation of R^T R from I, or of det R from 1.
        error: f64,
    },
    /// The camera centre is at or below the ground plane.
    #[error("camera {camera}: centre at z = {z_m:.4} m is at or below the ground plane")]
    BelowGround {
        /// Camera name.
        camera: String,
        /// Height of the camera centre.
        z_m: f64,
    },
    /// The optical axis does not hit the ground in front of the camera, or the ground
    /// point on it falls outside the image.
    #[error("camera {camera}: the ground plane is not in view")]
    GroundNotInView {
        /// Camera name.
        camera: String,
    },
    /// Width, height or distortion length is out of range.
    #[error("camera {camera}: {message}")]
    BadValue {
        /// Camera name.
        camera: String,
        /// What is wrong.
        message: String,
    },
}

/// The `[rig]` table: what the file says of the camera bar. Both keys are optional; a
/// file without the table has neither.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Rig {
    /// Height of the camera bar above the nominal ground (m).
    #[serde(default)]
    pub bar_height_m: Option<f64>,
    /// Distance between the outer cameras' centres, cam0 to cam2 (m): the scale of the
    /// online calibration ([`crate::online_calib::OnlineCalibConfig::baseline_m`]).
    #[serde(default)]
    pub baseline_m: Option<f64>,
}

impl Rig {
    /// A rig table from single-precision values (the twin's scene), each converted to the
    /// `f64` nearest to the `f32`'s shortest decimal: the file then spells it as the `f32`
    /// (`0.8`, not `0.800000011920929`), and the value is the one reading that file gives.
    #[must_use]
    pub fn from_f32(bar_height_m: f32, baseline_m: f32) -> Self {
        let decimal = |v: f32| v.to_string().parse::<f64>().unwrap_or(f64::from(v));
        Self { bar_height_m: Some(decimal(bar_height_m)), baseline_m: Some(decimal(baseline_m)) }
    }
}

/// A calibrated rig: the cameras in file order and the `[rig]` table.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Calibration {
    /// The cameras, in the order of the `[[camera]]` tables (cam0, cam1, cam2).
    pub cameras: Vec<Camera>,
    /// The `[rig]` table.
    pub rig: Rig,
}

impl Calibration {
    /// A calibration from its values (each camera validated by [`Camera::new`]).
    #[must_use]
    pub fn new(cameras: Vec<Camera>, rig: Rig) -> Self {
        Self { cameras, rig }
    }

    /// The nominal rig of docs/design.md §1: bar 0.8 m high at x = 0, cameras at
    /// y = -0.45, 0, +0.45 m looking at (0.55, 0, 0), fx = fy = 1014 px at 2048x1536,
    /// K scaled for other resolutions. Camera order: cam0 at y = -0.45 (right), cam1
    /// centre, cam2 at +0.45 (left). Useful for tests and benchmarks. Its [`Rig`] is
    /// empty (as the file it writes with [`Calibration::to_toml_string`]).
    ///
    /// # Errors
    /// Only if the resolution is zero.
    pub fn nominal(width: u32, height: u32) -> Result<Self, CalibError> {
        let scale = f64::from(width) / 2048.0;
        let f = 1014.0 * scale;
        let k = Matrix3::new(f, 0.0, f64::from(width) / 2.0, 0.0, f, f64::from(height) / 2.0, 0.0, 0.0, 1.0);
        let target = Vector3::new(0.55, 0.0, 0.0);
        let cameras = [-0.45, 0.0, 0.45]
            .iter()
            .enumerate()
            .map(|(i, &y)| {
                let c = Vector3::new(0.0, y, 0.8);
                Camera::new(format!("cam{i}"), width, height, k, Distortion::default(), look_at(&c, &target))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { cameras, rig: Rig::default() })
    }
}
