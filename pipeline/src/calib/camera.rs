//! One calibrated camera: intrinsics K, Brown–Conrady distortion and its pose in the rig
//! (= ground) frame, validated on construction, with the projections and the ground
//! homography of thesis §4.1.2.2.
//!
//! The rig frame is the ground frame (z = 0 on the nominal ground plane, x along travel,
//! y left, z up), so the thesis's T_G is the identity and
//! P_i = K_i [I|0] camera_from_rig; H_i = [p1 p2 p4] maps ground (x, y, 1) to pixels.
//! Camera frames follow OpenCV (x right, y down, z forward).

use super::CalibError;
use nalgebra::{Matrix3, Matrix4, Point2, Vector2, Vector3};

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
        if self.width > 16384 || self.height > 16384 {
            return Err(CalibError::BadValue {
                camera,
                message: format!("width {} x height {} px: each must be in [1, 16384] px", self.width, self.height),
            });
        }
        // Name the first non-finite entry by its key in the file (the key is spelt only
        // then: the online calibration builds cameras in its loops).
        let d = &self.distortion;
        let dist = [d.k1, d.k2, d.p1, d.p2, d.k3];
        let bad = (0..9)
            .map(|i| (i / 3, i % 3))
            .find(|&rc| !self.k[rc].is_finite())
            .map(|(r, c)| (format!("k[{r}][{c}]"), self.k[(r, c)]))
            .or_else(|| {
                (0..16)
                    .map(|i| (i / 4, i % 4))
                    .find(|&rc| !self.rig_from_camera[rc].is_finite())
                    .map(|(r, c)| (format!("rig_from_camera[{r}][{c}]"), self.rig_from_camera[(r, c)]))
            })
            .or_else(|| dist.iter().position(|v| !v.is_finite()).map(|i| (format!("distortion[{i}]"), dist[i])));
        if let Some((key, v)) = bad {
            return Err(CalibError::BadValue { camera, message: format!("`{key}` = {v} is not a finite number") });
        }
        // The ranges a real lens has (the renderer's `cameras.distortion` bound), and a
        // focal length of at most a million pixels.
        for (i, v) in dist.into_iter().enumerate() {
            if v.abs() > 10.0 {
                return Err(CalibError::BadValue { camera, message: format!("`distortion[{i}]` = {v}: |value| must be at most 10") });
            }
        }
        for (key, v) in [("k[0][0]", self.k[(0, 0)]), ("k[1][1]", self.k[(1, 1)])] {
            if v.abs() > 1e6 {
                return Err(CalibError::BadValue { camera, message: format!("`{key}` = {v}: a focal length must be at most 1e6 px") });
            }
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
