//! Camera calibration: the TOML file the renderer (or a real rig's calibration) writes,
//! validated into [`Camera`]s with the ground homography of thesis §4.1.2.2.
//!
//! The rig frame is the ground frame (z = 0 on the nominal ground plane, x along travel,
//! y left, z up), so the thesis's T_G is the identity and
//! P_i = K_i [I|0] camera_from_rig; H_i = [p1 p2 p4] maps ground (x, y, 1) to pixels.
//! Camera frames follow OpenCV (x right, y down, z forward).
//!
//! File layout: one `[[camera]]` table per camera with `name`, `width`, `height`, `k`
//! (3x3 rows), `distortion` (Brown–Conrady k1, k2, p1, p2, k3) and `rig_from_camera`
//! (4x4 rows, metres). Other top-level tables (e.g. `[rig]`) are ignored; unknown keys
//! inside a camera table are errors naming the key.

use nalgebra::{Matrix3, Matrix4, Point2, Vector2, Vector3};
use serde::Deserialize;
use std::path::Path;

/// Calibration errors.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// The file could not be read.
    #[error("cannot read calibration file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not valid TOML or a camera table is malformed.
    #[error("calibration {what}: {message}")]
    Parse {
        /// Which part (file or camera index).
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

/// A value that parses from TOML but whose fields are checked afterwards.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraToml {
    name: String,
    width: u32,
    height: u32,
    k: [[f64; 3]; 3],
    distortion: Vec<f64>,
    rig_from_camera: [[f64; 4]; 4],
}

#[derive(Debug, Deserialize)]
struct CalibToml {
    #[serde(default)]
    camera: Vec<toml::Value>,
}

/// Brown–Conrady distortion coefficients (k1, k2, p1, p2, k3) on normalised coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial r^2.
    pub k1: f64,
    /// Radial r^4.
    pub k2: f64,
    /// Tangential.
    pub p1: f64,
    /// Tangential.
    pub p2: f64,
    /// Radial r^6.
    pub k3: f64,
}

impl Distortion {
    /// True when all coefficients are zero (pure pinhole).
    #[must_use]
    pub fn is_zero(&self) -> bool {
        [self.k1, self.k2, self.p1, self.p2, self.k3].iter().all(|c| *c == 0.0)
    }

    /// Distorts normalised image coordinates (OpenCV model).
    #[must_use]
    pub fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }
}

/// One calibrated camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Name from the file (e.g. `cam0`).
    pub name: String,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Intrinsic matrix K (px).
    pub k: Matrix3<f64>,
    /// Lens distortion.
    pub distortion: Distortion,
    /// Pose of the camera in the rig (= ground) frame, metres.
    pub rig_from_camera: Matrix4<f64>,
}

impl Camera {
    /// Builds and validates a camera.
    ///
    /// # Errors
    /// [`CalibError::BadIntrinsics`], [`CalibError::NotRigid`], [`CalibError::BelowGround`],
    /// [`CalibError::GroundNotInView`], [`CalibError::BadValue`].
    pub fn new(
        name: impl Into<String>,
        width: u32,
        height: u32,
        k: Matrix3<f64>,
        distortion: Distortion,
        rig_from_camera: Matrix4<f64>,
    ) -> Result<Self, CalibError> {
        let cam = Self { name: name.into(), width, height, k, distortion, rig_from_camera };
        cam.validate()?;
        Ok(cam)
    }

    fn validate(&self) -> Result<(), CalibError> {
        let camera = self.name.clone();
        if self.width == 0 || self.height == 0 {
            return Err(CalibError::BadValue { camera, message: "width and height must be > 0".into() });
        }
        let all_finite = self.k.iter().chain(self.rig_from_camera.iter()).all(|v| v.is_finite())
            && [self.distortion.k1, self.distortion.k2, self.distortion.p1, self.distortion.p2, self.distortion.k3]
                .iter()
                .all(|v| v.is_finite());
        if !all_finite {
            return Err(CalibError::BadValue { camera, message: "non-finite value".into() });
        }
        let k = &self.k;
        let is_intrinsic = k[(1, 0)] == 0.0 && k[(2, 0)] == 0.0 && k[(2, 1)] == 0.0 && (k[(2, 2)] - 1.0).abs() < 1e-12;
        if !is_intrinsic || k[(0, 0)] <= 0.0 || k[(1, 1)] <= 0.0 || k.try_inverse().is_none() {
            return Err(CalibError::BadIntrinsics { camera });
        }
        let r = self.rig_from_camera.fixed_view::<3, 3>(0, 0).into_owned();
        let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
        let det = (r.determinant() - 1.0).abs();
        let bottom = self.rig_from_camera.fixed_view::<1, 4>(3, 0);
        let bottom_err = (bottom[0].abs() + bottom[1].abs() + bottom[2].abs() + (bottom[3] - 1.0).abs()).max(0.0);
        let error = ortho.max(det).max(bottom_err);
        if error > 1e-6 {
            return Err(CalibError::NotRigid { camera, error });
        }
        let c = self.centre_m();
        if c.z <= 0.0 {
            return Err(CalibError::BelowGround { camera, z_m: c.z });
        }
        // The optical axis (camera +z) must point down and hit the ground inside the image.
        let axis = r.column(2).into_owned();
        if axis.z >= -1e-9 {
            return Err(CalibError::GroundNotInView { camera });
        }
        let s = -c.z / axis.z;
        let hit = c + axis * s;
        match self.project_ground(hit.x, hit.y) {
            Some(px) if px.x >= 0.0 && px.y >= 0.0 && px.x < f64::from(self.width) && px.y < f64::from(self.height) => Ok(()),
            _ => Err(CalibError::GroundNotInView { camera }),
        }
    }

    /// Camera centre in the rig frame (m).
    #[must_use]
    pub fn centre_m(&self) -> Vector3<f64> {
        self.rig_from_camera.fixed_view::<3, 1>(0, 3).into_owned()
    }

    /// Ground foot point (x_i, y_i) of the camera: the ground point under its centre.
    #[must_use]
    pub fn foot_m(&self) -> Vector2<f64> {
        let c = self.centre_m();
        Vector2::new(c.x, c.y)
    }

    /// camera_from_rig = rig_from_camera^-1 (rigid inverse).
    #[must_use]
    pub fn camera_from_rig(&self) -> Matrix4<f64> {
        let r = self.rig_from_camera.fixed_view::<3, 3>(0, 0).into_owned();
        let t = self.centre_m();
        let rt = r.transpose();
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rt);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&(-(rt * t)));
        m
    }

    /// The ground homography H = [p1 p2 p4] of P = K [I|0] camera_from_rig (thesis
    /// §4.1.2.2): pixel ≅ H (x, y, 1) for a ground point (x, y, 0) — without distortion.
    #[must_use]
    pub fn ground_homography(&self) -> Matrix3<f64> {
        let cfr = self.camera_from_rig();
        let mut rt = Matrix3::zeros();
        rt.set_column(0, &cfr.fixed_view::<3, 1>(0, 0));
        rt.set_column(1, &cfr.fixed_view::<3, 1>(0, 1));
        rt.set_column(2, &cfr.fixed_view::<3, 1>(0, 3));
        self.k * rt
    }

    /// Projects a rig-frame point to pixel coordinates (with distortion); `None` when it
    /// is not in front of the camera.
    #[must_use]
    pub fn project(&self, p_rig: &Vector3<f64>) -> Option<Point2<f64>> {
        let pc = self.camera_from_rig() * p_rig.push(1.0);
        if pc.z <= 1e-9 {
            return None;
        }
        let (xd, yd) = self.distortion.apply(pc.x / pc.z, pc.y / pc.z);
        let k = &self.k;
        Some(Point2::new(k[(0, 0)] * xd + k[(0, 1)] * yd + k[(0, 2)], k[(1, 1)] * yd + k[(1, 2)]))
    }

    /// Projects a ground point (x, y, 0).
    #[must_use]
    pub fn project_ground(&self, x_m: f64, y_m: f64) -> Option<Point2<f64>> {
        self.project(&Vector3::new(x_m, y_m, 0.0))
    }
}

/// A calibrated rig: the cameras in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The cameras, in the order of the `[[camera]]` tables (cam0, cam1, cam2).
    pub cameras: Vec<Camera>,
}

impl Calibration {
    /// Reads and validates a calibration file.
    ///
    /// # Errors
    /// [`CalibError::Io`] when the file cannot be read, otherwise as [`Calibration::from_toml_str`].
    pub fn from_file(path: &Path) -> Result<Self, CalibError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibError::Io { path: path.display().to_string(), source })?;
        Self::from_toml_str(&text)
    }

    /// Parses and validates calibration TOML.
    ///
    /// # Errors
    /// [`CalibError::Parse`] naming the camera and key, [`CalibError::CameraCount`] when
    /// there is no camera, and the validation errors of [`Camera::new`].
    pub fn from_toml_str(text: &str) -> Result<Self, CalibError> {
        let file: CalibToml = toml::from_str(text).map_err(|e| CalibError::Parse { what: "file".into(), message: e.to_string() })?;
        if file.camera.is_empty() {
            return Err(CalibError::CameraCount { found: 0, expected: 3 });
        }
        let mut cameras = Vec::with_capacity(file.camera.len());
        for (i, value) in file.camera.into_iter().enumerate() {
            let raw: CameraToml = value
                .try_into()
                .map_err(|e: toml::de::Error| CalibError::Parse { what: format!("camera[{i}]"), message: e.to_string() })?;
            if raw.distortion.len() > 5 {
                return Err(CalibError::BadValue {
                    camera: raw.name,
                    message: format!("distortion has {} coefficients, at most 5 (k1 k2 p1 p2 k3)", raw.distortion.len()),
                });
            }
            let d = |j: usize| raw.distortion.get(j).copied().unwrap_or(0.0);
            let distortion = Distortion { k1: d(0), k2: d(1), p1: d(2), p2: d(3), k3: d(4) };
            let k = Matrix3::from_fn(|r, c| raw.k[r][c]);
            let m = Matrix4::from_fn(|r, c| raw.rig_from_camera[r][c]);
            cameras.push(Camera::new(raw.name, raw.width, raw.height, k, distortion, m)?);
        }
        Ok(Self { cameras })
    }

    /// Writes the calibration in the file format (used by tests and tools).
    #[must_use]
    pub fn to_toml_string(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        for c in &self.cameras {
            let _ = writeln!(s, "[[camera]]\nname = \"{}\"\nwidth = {}\nheight = {}", c.name, c.width, c.height);
            let rows3: Vec<String> = (0..3).map(|r| format!("[{:?}, {:?}, {:?}]", c.k[(r, 0)], c.k[(r, 1)], c.k[(r, 2)])).collect();
            let _ = writeln!(s, "k = [{}]", rows3.join(", "));
            let d = c.distortion;
            let _ = writeln!(s, "distortion = [{:?}, {:?}, {:?}, {:?}, {:?}]", d.k1, d.k2, d.p1, d.p2, d.k3);
            let rows4: Vec<String> = (0..4)
                .map(|r| {
                    let m = &c.rig_from_camera;
                    format!("[{:?}, {:?}, {:?}, {:?}]", m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)])
                })
                .collect();
            let _ = writeln!(s, "rig_from_camera = [{}]\n", rows4.join(", "));
        }
        s
    }

    /// The nominal rig of DESIGN.md §1: bar 0.8 m high at x = 0, cameras at
    /// y = -0.45, 0, +0.45 m looking at (0.55, 0, 0), fx = fy = 1014 px at 2048x1536,
    /// K scaled for other resolutions. Camera order: cam0 at y = -0.45 (right), cam1
    /// centre, cam2 at +0.45 (left). Useful for tests and benchmarks.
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
        Ok(Self { cameras })
    }
}

/// rig_from_camera for a camera at `centre` whose optical axis passes through `target`,
/// image x axis horizontal (OpenCV axes).
#[must_use]
pub fn look_at(centre: &Vector3<f64>, target: &Vector3<f64>) -> Matrix4<f64> {
    let z = (target - centre).normalize();
    let up = Vector3::z();
    // Image x (right) is horizontal: perpendicular to the world up and the axis.
    let mut x = z.cross(&up);
    if x.norm() < 1e-9 {
        x = Vector3::y();
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 1>(0, 0).copy_from(&x);
    m.fixed_view_mut::<3, 1>(0, 1).copy_from(&y);
    m.fixed_view_mut::<3, 1>(0, 2).copy_from(&z);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(centre);
    m
}
