//! Step 6 of Algorithm 1: the monocular scale from the bar baseline, the ground plane of
//! the points, T_G, and yaw and horizontal origin from the prior.

use super::geometry::{self, CamFromWorld, PlaneFit};
use super::{OnlineCalibConfig, OnlineCalibError};
use crate::calib::{Calibration, Camera, Rig};
use nalgebra::{Matrix4, Vector2, Vector3};

/// Step 6: the monocular scale from the bar baseline (about cam0's centre), the ground
/// plane of `points` (world), T_G, and yaw and horizontal origin from the prior: the
/// cameras `poses` (camera from world) as a calibration in the rig ground frame, with the
/// scale applied and the plane's inlier count.
pub(super) fn to_ground_frame(
    cams: &[Camera],
    poses: &[CamFromWorld],
    points: &[Vector3<f64>],
    prior_poses: &[CamFromWorld],
    cfg: &OnlineCalibConfig,
) -> Result<(Calibration, f64, usize), OnlineCalibError> {
    let mut poses = poses.to_vec();
    let c0 = poses[0].centre();
    let baseline_m = cfg.baseline_m.unwrap_or_else(|| (prior_poses[2].centre() - prior_poses[0].centre()).norm());
    let scale = baseline_m / (poses[2].centre() - c0).norm().max(1e-12);
    for pose in &mut poses {
        let c = c0 + (pose.centre() - c0) * scale;
        pose.t = -(pose.r * c);
    }
    let points: Vec<Vector3<f64>> = points.iter().map(|p| c0 + (p - c0) * scale).collect();
    let plane: PlaneFit = geometry::fit_ground_plane(&points, cfg.plane_inlier_m, cfg.plane_iterations, cfg.seed)
        .ok_or(OnlineCalibError::GroundPlane { found: 0, required: cfg.min_plane_inliers })?;
    if plane.inliers < cfg.min_plane_inliers {
        return Err(OnlineCalibError::GroundPlane { found: plane.inliers, required: cfg.min_plane_inliers });
    }
    let n = plane.normal();
    let r_g = geometry::rotation_between(&n, &Vector3::z());
    let d = plane.c * n.z; // n·p = d on the plane
    let level = |p: &Vector3<f64>| r_g * p - Vector3::new(0.0, 0.0, d);
    let from: Vec<Vector2<f64>> = poses.iter().map(|p| level(&p.centre()).xy()).collect();
    let to: Vec<Vector2<f64>> = prior_poses.iter().map(|p| p.centre().xy()).collect();
    let (yaw, shift) = geometry::fit_yaw_shift(&from, &to);
    let r_yaw = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner();
    let mut t_g = Matrix4::identity();
    t_g.fixed_view_mut::<3, 3>(0, 0).copy_from(&(r_yaw * r_g));
    let offset_m = Vector3::new(shift.x, shift.y, 0.0) - r_yaw * Vector3::new(0.0, 0.0, d);
    t_g.fixed_view_mut::<3, 1>(0, 3).copy_from(&offset_m);
    if !(scale.is_finite() && t_g.iter().all(|v| v.is_finite())) {
        return Err(OnlineCalibError::BundleAdjustment(format!("non-finite ground frame (scale {scale})")));
    }
    let mut out = Vec::with_capacity(3);
    for (cam, pose) in cams.iter().zip(&poses) {
        let m = t_g * pose.world_from_camera();
        if !m.iter().all(|v| v.is_finite()) {
            return Err(OnlineCalibError::BundleAdjustment(format!("non-finite pose of {}", cam.name)));
        }
        out.push(Camera::new(cam.name.clone(), cam.width, cam.height, cam.k, cam.distortion, m)?);
    }
    Ok((Calibration::new(out, Rig::default()), scale, plane.inliers))
}
