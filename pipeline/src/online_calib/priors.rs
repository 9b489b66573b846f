//! Perturbed priors for tests, benches and sweeps of the calibration ([`perturb`]).

use super::geometry;
use crate::calib::{CalibError, Calibration, Camera};
use nalgebra::Vector3;

/// Perturbs each camera of `calib` by a rotation of `angle_rad` about a per-camera axis and
/// a shift of `shift_m` along a per-camera direction (deterministic in `seed`): a prior for
/// tests, benches and sweeps of the calibration.
///
/// # Errors
/// [`CalibError`] when a perturbed camera no longer sees the ground.
pub fn perturb(calib: &Calibration, angle_rad: f64, shift_m: f64, seed: u64) -> Result<Calibration, CalibError> {
    let mut rng = geometry::XorShift(seed | 1);
    let mut unit = || {
        let v = Vector3::new(rng.below(2001) as f64 - 1000.0, rng.below(2001) as f64 - 1000.0, rng.below(2001) as f64 - 1000.0);
        if v.norm() < 1.0 { Vector3::x() } else { v.normalize() }
    };
    let mut cameras = Vec::with_capacity(calib.cameras.len());
    for cam in &calib.cameras {
        let axis = nalgebra::Unit::new_normalize(unit());
        let dr = nalgebra::Rotation3::from_axis_angle(&axis, angle_rad).into_inner();
        let shift = unit() * shift_m;
        let mut m = cam.rig_from_camera;
        let r = dr * m.fixed_view::<3, 3>(0, 0).into_owned();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        for k in 0..3 {
            m[(k, 3)] += shift[k];
        }
        cameras.push(Camera::new(cam.name.clone(), cam.width, cam.height, cam.k, cam.distortion, m)?);
    }
    Ok(Calibration { cameras, rig: calib.rig })
}
