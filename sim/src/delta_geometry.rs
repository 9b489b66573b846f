//! Closed-form inverse and forward kinematics of a rotary delta robot.
//!
//! The parametrisation is the standard one of the widely copied tutorial formulation
//! (Trossen Robotics forum, "Delta robot kinematics"): base triangle side `f`, effector
//! triangle side `e`, upper (motor-driven) arm length `rf`, forearm (parallelogram) length
//! `re`. The robot base frame has its origin in the plane of the three motor axes at the
//! centre of the base triangle, z up (the effector hangs at negative z), and arm 1 pointing
//! along -y; arms 2 and 3 follow at +120 degrees and -120 degrees about z. A joint angle of
//! zero holds an upper arm horizontal; positive angles swing it down.
//!
//! Differences to the tutorial: everything is in SI units and `f64`, and tan 30 degrees is
//! exact (the tutorial rounds it to 0.57735, which moves angles by about 1e-4 degrees).

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// tan 30 degrees, exact.
const TAN30: f64 = 0.577_350_269_189_625_8;
/// sin 120 degrees.
const SIN120: f64 = 0.866_025_403_784_438_6;
/// cos 120 degrees.
const COS120: f64 = -0.5;

/// Geometry of a rotary delta robot (standard parametrisation, metres).
///
/// The defaults describe an industrial delta of the ABB IRB 360 class: about 1.13 m
/// working diameter at the working depth, see [`DeltaGeometry::default`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeltaGeometry {
    /// Side of the equilateral base triangle through the three motor axes, metres.
    /// Default 0.60 m.
    pub base_side_m: f64,
    /// Side of the equilateral effector triangle through the forearm ends, metres.
    /// Default 0.10 m.
    pub effector_side_m: f64,
    /// Upper (motor-driven) arm length, metres. Default 0.40 m.
    pub upper_arm_m: f64,
    /// Forearm (parallelogram) length, metres. Default 0.95 m.
    pub forearm_m: f64,
}

impl Default for DeltaGeometry {
    /// An IRB 360-class geometry: with the default joint limits its reach at the working
    /// depth (about 0.9–1.1 m below the motor plane) has a radius of more than 0.56 m,
    /// i.e. a working diameter of about 1.13 m, which covers a 1 m bed.
    fn default() -> Self {
        Self { base_side_m: 0.60, effector_side_m: 0.10, upper_arm_m: 0.40, forearm_m: 0.95 }
    }
}

impl DeltaGeometry {
    /// The tutorial's example robot (e = 115, f = 457.3, re = 232, rf = 112 mm).
    #[must_use]
    pub fn tutorial_example() -> Self {
        Self { base_side_m: 0.4573, effector_side_m: 0.115, upper_arm_m: 0.112, forearm_m: 0.232 }
    }

    /// Checks that every length is finite and positive.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] naming the first offending field.
    pub fn validate(&self) -> Result<(), SimError> {
        let fields = [
            ("robot.geometry.base_side_m", self.base_side_m),
            ("robot.geometry.effector_side_m", self.effector_side_m),
            ("robot.geometry.upper_arm_m", self.upper_arm_m),
            ("robot.geometry.forearm_m", self.forearm_m),
        ];
        for (name, value) in fields {
            if !(value.is_finite() && value > 0.0) {
                return Err(SimError::InvalidParameter { name, value, reason: "must be a positive length in metres" });
            }
        }
        Ok(())
    }

    /// Inverse kinematics: effector centre `p` (base frame, metres) to the three joint
    /// angles (radians).
    ///
    /// # Errors
    /// [`SimError::Unreachable`] when a forearm cannot reach its upper arm.
    pub fn inverse(&self, p: DVec3) -> Result<[f64; 3], SimError> {
        let unreachable = SimError::Unreachable { x_m: p.x, y_m: p.y, z_m: p.z };
        let t1 = self.angle_yz(p.x, p.y, p.z).ok_or(unreachable.clone())?;
        let t2 = self.angle_yz(p.x * COS120 + p.y * SIN120, p.y * COS120 - p.x * SIN120, p.z).ok_or(unreachable.clone())?;
        let t3 = self.angle_yz(p.x * COS120 - p.y * SIN120, p.y * COS120 + p.x * SIN120, p.z).ok_or(unreachable)?;
        Ok([t1, t2, t3])
    }

    /// The angle of arm 1 for an effector at (x0, y0, z0) in that arm's frame.
    fn angle_yz(&self, x0: f64, y0: f64, z0: f64) -> Option<f64> {
        if z0.abs() < 1e-12 || !(x0.is_finite() && y0.is_finite() && z0.is_finite()) {
            return None;
        }
        let rf = self.upper_arm_m;
        let re = self.forearm_m;
        let y1 = -0.5 * TAN30 * self.base_side_m;
        let y0 = y0 - 0.5 * TAN30 * self.effector_side_m;
        // The elbow lies on the circle of the upper arm and on the sphere of the forearm;
        // intersecting both in the arm's plane gives the line z = a + b y.
        let a = (x0 * x0 + y0 * y0 + z0 * z0 + rf * rf - re * re - y1 * y1) / (2.0 * z0);
        let b = (y1 - y0) / z0;
        let d = -(a + b * y1) * (a + b * y1) + rf * (b * b * rf + rf);
        if d < 0.0 {
            return None;
        }
        let yj = (y1 - a * b - d.sqrt()) / (b * b + 1.0);
        let zj = a + b * yj;
        let theta = (-zj).atan2(y1 - yj);
        theta.is_finite().then_some(theta)
    }

    /// The three arms as line segments for a platform at `p` with joint angles
    /// `theta` (base frame, metres): per arm, (motor axis point, elbow, forearm's lower
    /// end). Arm 1 lies along -y, arms 2 and 3 at +120° and -120° about z.
    #[must_use]
    pub fn arm_points(&self, theta: [f64; 3], p: DVec3) -> [[DVec3; 3]; 3] {
        let rb = 0.5 * TAN30 * self.base_side_m;
        let re = 0.5 * TAN30 * self.effector_side_m;
        let rf = self.upper_arm_m;
        let dirs = [DVec3::new(0.0, -1.0, 0.0), DVec3::new(SIN120, -COS120, 0.0), DVec3::new(-SIN120, -COS120, 0.0)];
        std::array::from_fn(|i| {
            let d = dirs[i];
            let motor = d * rb;
            let elbow = d * (rb + rf * theta[i].cos()) - DVec3::Z * (rf * theta[i].sin());
            [motor, elbow, p + d * re]
        })
    }

    /// Forward kinematics: joint angles (radians) to the effector centre (base frame, metres).
    /// Of the two assemblies, the one below the base is returned.
    ///
    /// # Errors
    /// [`SimError::NoAssembly`] when the three forearm spheres do not meet.
    pub fn forward(&self, theta: [f64; 3]) -> Result<DVec3, SimError> {
        let no_assembly = SimError::NoAssembly(theta[0], theta[1], theta[2]);
        let rf = self.upper_arm_m;
        let re = self.forearm_m;
        let t = (self.base_side_m - self.effector_side_m) * TAN30 / 2.0;
        let (sin30, tan60) = (0.5, 3.0_f64.sqrt());
        // Elbows, shifted towards the centre by the effector's inset so that the problem
        // becomes the intersection of three spheres of radius re.
        let y1 = -(t + rf * theta[0].cos());
        let z1 = -rf * theta[0].sin();
        let y2 = (t + rf * theta[1].cos()) * sin30;
        let x2 = y2 * tan60;
        let z2 = -rf * theta[1].sin();
        let y3 = (t + rf * theta[2].cos()) * sin30;
        let x3 = -y3 * tan60;
        let z3 = -rf * theta[2].sin();
        let dnm = (y2 - y1) * x3 - (y3 - y1) * x2;
        if dnm.abs() < 1e-15 {
            return Err(no_assembly);
        }
        let w1 = y1 * y1 + z1 * z1;
        let w2 = x2 * x2 + y2 * y2 + z2 * z2;
        let w3 = x3 * x3 + y3 * y3 + z3 * z3;
        let a1 = (z2 - z1) * (y3 - y1) - (z3 - z1) * (y2 - y1);
        let b1 = -((w2 - w1) * (y3 - y1) - (w3 - w1) * (y2 - y1)) / 2.0;
        let a2 = -(z2 - z1) * x3 + (z3 - z1) * x2;
        let b2 = ((w2 - w1) * x3 - (w3 - w1) * x2) / 2.0;
        let a = a1 * a1 + a2 * a2 + dnm * dnm;
        let b = 2.0 * (a1 * b1 + a2 * (b2 - y1 * dnm) - z1 * dnm * dnm);
        let c = (b2 - y1 * dnm) * (b2 - y1 * dnm) + b1 * b1 + dnm * dnm * (z1 * z1 - re * re);
        let d = b * b - 4.0 * a * c;
        if d < 0.0 {
            return Err(no_assembly);
        }
        let z0 = -0.5 * (b + d.sqrt()) / a;
        let x0 = (a1 * z0 + b1) / dnm;
        let y0 = (a2 * z0 + b2) / dnm;
        let p = DVec3::new(x0, y0, z0);
        if p.is_finite() { Ok(p) } else { Err(no_assembly) }
    }

    /// The Jacobian d(effector position)/d(joint angles) at `theta`; columns are the
    /// joints. Closed form: each forearm keeps the (inset) effector at distance `re`
    /// from its elbow E_i(θ_i), so (p − E_i)·(∂p/∂θ_j − δ_ij E_i′) = 0, i.e.
    /// A J = diag((p − E_i)·E_i′) with the rows of A the vectors p − E_i.
    ///
    /// # Errors
    /// [`SimError::NoAssembly`] when the forward kinematics fails at `theta` or the
    /// pose is singular (a forearm perpendicular to its elbow's motion).
    pub fn jacobian(&self, theta: [f64; 3]) -> Result<[DVec3; 3], SimError> {
        let p = self.forward(theta)?;
        let rf = self.upper_arm_m;
        let t = (self.base_side_m - self.effector_side_m) * TAN30 / 2.0;
        let half_sqrt3 = 0.5 * 3.0_f64.sqrt();
        // Elbows (shifted by the inset, as in `forward`) and their derivatives.
        let elbow = |i: usize| -> (DVec3, DVec3) {
            let (s, c) = theta[i].sin_cos();
            let r = t + rf * c;
            match i {
                0 => (DVec3::new(0.0, -r, -rf * s), DVec3::new(0.0, rf * s, -rf * c)),
                1 => (DVec3::new(r * half_sqrt3, 0.5 * r, -rf * s), DVec3::new(-rf * s * half_sqrt3, -0.5 * rf * s, -rf * c)),
                _ => (DVec3::new(-r * half_sqrt3, 0.5 * r, -rf * s), DVec3::new(rf * s * half_sqrt3, -0.5 * rf * s, -rf * c)),
            }
        };
        let (e, de): (Vec<DVec3>, Vec<DVec3>) = (0..3).map(elbow).unzip();
        let rows = [p - e[0], p - e[1], p - e[2]];
        // A has the rows p - E_i: its transpose has them as columns.
        let a = DMat3::from_cols(rows[0], rows[1], rows[2]).transpose();
        if a.determinant().abs() < 1e-15 {
            return Err(SimError::NoAssembly(theta[0], theta[1], theta[2]));
        }
        let inv = a.inverse();
        let mut cols = [DVec3::ZERO; 3];
        for (j, col) in cols.iter_mut().enumerate() {
            // Column j of A⁻¹ D: A⁻¹'s column j scaled by D_jj.
            *col = inv.col(j) * rows[j].dot(de[j]);
        }
        if cols.iter().all(|c| c.is_finite()) { Ok(cols) } else { Err(SimError::NoAssembly(theta[0], theta[1], theta[2])) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (joint angles in degrees, effector position in mm) from the issue.
    const PUBLISHED: [([f64; 3], [f64; 3]); 6] = [
        ([0.0, 0.0, 0.0], [0.0, 0.0, -96.859]),
        ([30.0, 30.0, 30.0], [0.0, 0.0, -180.431]),
        ([-20.0, 10.0, 40.0], [26.913, -36.637, -120.027]),
        ([45.0, 0.0, 0.0], [0.0, 48.092, -131.177]),
        ([36.068, 36.068, 36.068], [0.0, 0.0, -200.0]),
        ([33.511, 34.264, 67.216], [50.0, -30.0, -220.0]),
    ];

    #[test]
    fn forward_matches_published_values() {
        let g = DeltaGeometry::tutorial_example();
        for (deg, mm) in PUBLISHED {
            let p = g.forward(deg.map(f64::to_radians)).unwrap_or_else(|e| panic!("{deg:?}: {e}"));
            let want = DVec3::from_array(mm) * 1e-3;
            // Published positions are rounded to 1e-3 mm, and angles to 1e-3 deg; the
            // positions derived from rounded angles differ by up to ~1e-3 mm.
            let tol_m = if deg.iter().all(|d| d.fract() == 0.0) { 1e-6 } else { 5e-6 };
            assert!((p - want).abs().max_element() < tol_m, "{deg:?}: {p:?} vs {want:?}");
        }
    }

    #[test]
    fn inverse_matches_published_values() {
        let g = DeltaGeometry::tutorial_example();
        for (deg, mm) in PUBLISHED {
            let theta = g.inverse(DVec3::from_array(mm) * 1e-3).unwrap_or_else(|e| panic!("{mm:?}: {e}"));
            for (t, d) in theta.iter().zip(deg) {
                assert!((t.to_degrees() - d).abs() < 1e-3, "{mm:?}: {theta:?} vs {deg:?}");
            }
        }
    }

    #[test]
    fn forward_of_inverse_is_identity_over_the_workspace() {
        let g = DeltaGeometry::default();
        let mut checked = 0;
        for ix in -10..=10 {
            for iy in -10..=10 {
                for iz in 0..=8 {
                    let p = DVec3::new(f64::from(ix) * 0.055, f64::from(iy) * 0.055, -0.75 - f64::from(iz) * 0.05);
                    if let Ok(theta) = g.inverse(p) {
                        let q = g.forward(theta).unwrap_or_else(|e| panic!("{p:?}: {e}"));
                        assert!((q - p).length() < 1e-9, "{p:?} -> {theta:?} -> {q:?}");
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 3000, "only {checked} points were reachable");
    }

    #[test]
    fn unreachable_points_are_errors_not_nan() {
        let g = DeltaGeometry::default();
        assert!(matches!(g.inverse(DVec3::new(0.0, 0.0, -3.0)), Err(SimError::Unreachable { .. })));
        assert!(g.inverse(DVec3::new(f64::NAN, 0.0, -1.0)).is_err());
        assert!(g.inverse(DVec3::ZERO).is_err());
    }

    #[test]
    fn jacobian_maps_joint_rates_to_effector_velocity() {
        let g = DeltaGeometry::default();
        let theta = [0.4, 0.5, 0.6];
        let j = g.jacobian(theta).unwrap_or_else(|e| panic!("{e}"));
        let rate = [0.3, -0.2, 0.1];
        let v = j[0] * rate[0] + j[1] * rate[1] + j[2] * rate[2];
        let dt = 1e-7;
        let p0 = g.forward(theta).unwrap_or_else(|e| panic!("{e}"));
        let p1 = g.forward([theta[0] + rate[0] * dt, theta[1] + rate[1] * dt, theta[2] + rate[2] * dt]).unwrap_or_else(|e| panic!("{e}"));
        assert!(((p1 - p0) / dt - v).length() < 1e-5);
    }

    #[test]
    fn the_arm_points_keep_the_arm_lengths() {
        let g = DeltaGeometry::default();
        for p in [DVec3::new(0.0, 0.0, -1.0), DVec3::new(0.3, -0.2, -0.95), DVec3::new(-0.25, 0.3, -1.1)] {
            let theta = g.inverse(p).unwrap_or_else(|e| panic!("{e}"));
            for [motor, elbow, wrist] in g.arm_points(theta, p) {
                assert!(((elbow - motor).length() - g.upper_arm_m).abs() < 1e-9);
                assert!(((wrist - elbow).length() - g.forearm_m).abs() < 1e-9, "forearm {} at {p}", (wrist - elbow).length());
            }
        }
    }

    #[test]
    fn closed_form_jacobian_matches_central_differences_over_the_workspace() {
        let g = DeltaGeometry::default();
        const H: f64 = 1e-6;
        let mut checked = 0;
        for a in [-0.3, 0.0, 0.4, 0.9] {
            for b in [-0.2, 0.3, 0.8] {
                for c in [-0.1, 0.5, 1.0] {
                    let theta = [a, b, c];
                    let Ok(j) = g.jacobian(theta) else { continue };
                    for i in 0..3 {
                        let (mut plus, mut minus) = (theta, theta);
                        plus[i] += H;
                        minus[i] -= H;
                        let fd = (g.forward(plus).unwrap_or_else(|e| panic!("{e}")) - g.forward(minus).unwrap_or_else(|e| panic!("{e}")))
                            / (2.0 * H);
                        assert!((fd - j[i]).length() < 1e-6 * fd.length().max(1.0), "theta {theta:?} joint {i}: {fd} vs {}", j[i]);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked >= 30, "only {checked} poses assembled");
    }
}
