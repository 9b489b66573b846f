//! The calibration's cameras as the solver uses them: a pixel's undistorted normalised
//! coordinates, where its ray meets the nominal ground, and the cameras' poses as
//! camera-from-rig.

use super::geometry::{CamFromWorld, undistort_normalised};
use crate::calib::{Calibration, Camera};
use nalgebra::{Point2, Vector2, Vector3};

/// Undistorted normalised coordinates of pixel `p` of `cam` (K⁻¹, then the inverse of
/// the Brown–Conrady model).
pub(super) fn normalise(cam: &Camera, p: &Point2<f64>) -> Vector2<f64> {
    let k = &cam.k;
    let y = (p.y - k[(1, 2)]) / k[(1, 1)];
    let x = (p.x - k[(0, 2)] - k[(0, 1)] * y) / k[(0, 0)];
    let (xu, yu) = undistort_normalised(&cam.distortion, x, y);
    Vector2::new(xu, yu)
}

/// Where the ray of pixel `q` of `cam` meets the ground z = 0 of the rig frame (m), or
/// None when it does not point down.
pub(super) fn ground_point(cam: &Camera, q: &Point2<f64>) -> Option<Vector3<f64>> {
    let n = normalise(cam, q);
    let m = &cam.rig_from_camera;
    let r = m.fixed_view::<3, 3>(0, 0);
    let c = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    let d = r * Vector3::new(n.x, n.y, 1.0);
    (d.z < -1e-9).then(|| c + d * (-c.z / d.z))
}

/// Camera-from-rig poses of a calibration's cameras.
pub(super) fn cam_from_rig(calib: &Calibration) -> Vec<CamFromWorld> {
    calib.cameras.iter().map(|c| CamFromWorld::from_world_from_camera(&c.rig_from_camera)).collect()
}
