//! Scoring and combining calibrations: the pose errors Algorithm 1 is scored on
//! ([`pose_errors`], docs/design.md §5.1) and the mean of successive updates ([`mean_calibration`]).

use super::OnlineCalibError;
use super::geometry;
use crate::calib::{Calibration, Camera};
use nalgebra::{Matrix4, Vector3};
use serde::{Deserialize, Serialize};

/// Differences between two calibrations of the same rig, in the quantities Algorithm 1 is
/// scored on (docs/design.md §5.1): the largest over camera pairs of the relative rotation (deg)
/// and relative translation (m) errors, and the largest over cameras of the height error
/// above the ground (m) and of the angle between the ground normals seen from the camera (deg).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseErrors {
    /// Largest relative-rotation error between camera pairs (deg).
    pub relative_rotation_deg: f64,
    /// Largest relative-translation error between camera pairs (m).
    pub relative_translation_m: f64,
    /// Largest camera-height error (m).
    pub height_m: f64,
    /// Largest error of the ground normal in camera coordinates (deg).
    pub normal_deg: f64,
}

/// Compares `est` with `truth` camera by camera (same order).
#[must_use]
pub fn pose_errors(est: &Calibration, truth: &Calibration) -> PoseErrors {
    let parts = |m: &Matrix4<f64>| (m.fixed_view::<3, 3>(0, 0).into_owned(), Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]));
    let mut e = PoseErrors { relative_rotation_deg: 0.0, relative_translation_m: 0.0, height_m: 0.0, normal_deg: 0.0 };
    let n = est.cameras.len().min(truth.cameras.len());
    for i in 0..n {
        let (ri, ci) = parts(&est.cameras[i].rig_from_camera);
        let (ti, di) = parts(&truth.cameras[i].rig_from_camera);
        e.height_m = e.height_m.max((ci.z - di.z).abs());
        let (ni, mi) = (ri.transpose() * Vector3::z(), ti.transpose() * Vector3::z());
        e.normal_deg = e.normal_deg.max(ni.angle(&mi).to_degrees());
        for j in i + 1..n {
            let (rj, cj) = parts(&est.cameras[j].rig_from_camera);
            let (tj, dj) = parts(&truth.cameras[j].rig_from_camera);
            let rot = geometry::rotation_angle_rad(&((ri.transpose() * rj).transpose() * (ti.transpose() * tj))).to_degrees();
            e.relative_rotation_deg = e.relative_rotation_deg.max(rot);
            let trans = (ri.transpose() * (cj - ci) - ti.transpose() * (dj - di)).norm();
            e.relative_translation_m = e.relative_translation_m.max(trans);
        }
    }
    e
}

/// The mean of successive calibrations of the same cameras: per camera, the chordal
/// mean of the rotations (the normalised sum of sign-aligned quaternions, exact for
/// small spreads) and the arithmetic mean of the centres; K and distortion of the last.
/// One update from one timestep is as noisy as its keypoints (see the module docs); the
/// bar is rigid and the ground changes slowly, so the mean of the last few updates is
/// closer to the truth than any one of them.
///
/// # Errors
/// [`OnlineCalibError::Input`] when `calibs` is empty or its calibrations differ in their
/// cameras; [`CalibError`] (as `Input`) when the mean pose no longer sees the ground.
pub fn mean_calibration(calibs: &[Calibration]) -> Result<Calibration, OnlineCalibError> {
    use nalgebra::{Quaternion, Rotation3, UnitQuaternion};
    let last = calibs.last().ok_or_else(|| OnlineCalibError::Input("no calibration to average".into()))?;
    if calibs.iter().any(|c| c.cameras.len() != last.cameras.len()) {
        return Err(OnlineCalibError::Input("calibrations with different numbers of cameras".into()));
    }
    let mut cameras = Vec::with_capacity(last.cameras.len());
    for (i, cam) in last.cameras.iter().enumerate() {
        let q_of = |m: &Matrix4<f64>| {
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned()))
        };
        let reference = q_of(&cam.rig_from_camera);
        let (mut sum, mut centre) = (Quaternion::new(0.0, 0.0, 0.0, 0.0), Vector3::zeros());
        for c in calibs {
            let m = &c.cameras[i].rig_from_camera;
            let q = q_of(m);
            // q and -q are the same rotation: add the one on the reference's side.
            sum += if q.coords.dot(&reference.coords) < 0.0 { -q.into_inner() } else { q.into_inner() };
            centre += Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
        }
        let mean_q =
            UnitQuaternion::try_new(sum, 1e-12).ok_or_else(|| OnlineCalibError::Input(format!("camera {i}: rotations cancel out")))?;
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(mean_q.to_rotation_matrix().matrix());
        let centre = centre / calibs.len() as f64;
        for k in 0..3 {
            m[(k, 3)] = centre[k];
        }
        if !m.iter().all(|v| v.is_finite()) {
            return Err(OnlineCalibError::Input(format!("camera {i}: non-finite mean pose")));
        }
        cameras.push(
            Camera::new(cam.name.clone(), cam.width, cam.height, cam.k, cam.distortion, m)
                .map_err(|e| OnlineCalibError::Input(e.to_string()))?,
        );
    }
    Ok(Calibration { cameras, rig: last.rig })
}
