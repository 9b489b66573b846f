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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};

    /// A change of one camera's pose: a rotation (rig frame, about the camera centre) of
    /// `angle_deg` about `axis`, and a shift of the centre by `shift_m` (rig frame).
    #[derive(Clone, Copy)]
    struct Change {
        axis: Vector3<f64>,
        angle_deg: f64,
        shift_m: Vector3<f64>,
    }

    const NONE: Change = Change { axis: Vector3::new(1.0, 0.0, 0.0), angle_deg: 0.0, shift_m: Vector3::new(0.0, 0.0, 0.0) };

    fn rotation(c: &Change) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Unit::new_normalize(c.axis), c.angle_deg.to_radians())
    }

    /// The nominal rig (cameras on the bar along y at x = 0, z = 0.8 m, 0.45 m apart) with
    /// each camera changed as given: R' = Rot R, c' = c + shift.
    fn changed(truth: &Calibration, changes: [Change; 3]) -> Calibration {
        let mut est = truth.clone();
        for (cam, ch) in est.cameras.iter_mut().zip(&changes) {
            let r = rotation(ch).into_inner() * cam.rig_from_camera.fixed_view::<3, 3>(0, 0);
            cam.rig_from_camera.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
            for k in 0..3 {
                cam.rig_from_camera[(k, 3)] += ch.shift_m[k];
            }
        }
        est
    }

    fn assert_errors(est: &Calibration, truth: &Calibration, want: PoseErrors, what: &str) {
        let got = pose_errors(est, truth);
        // Angles: acos of a unit dot product near 1 resolves about 2e-8 rad (1e-6 deg).
        let (deg, m) = (1e-5, 1e-10);
        assert!((got.relative_rotation_deg - want.relative_rotation_deg).abs() < deg, "{what}: {got:?} vs {want:?}");
        assert!((got.relative_translation_m - want.relative_translation_m).abs() < m, "{what}: {got:?} vs {want:?}");
        assert!((got.height_m - want.height_m).abs() < m, "{what}: {got:?} vs {want:?}");
        assert!((got.normal_deg - want.normal_deg).abs() < deg, "{what}: {got:?} vs {want:?}");
    }

    /// Closed forms for one changed camera k of the nominal rig. Relative rotation: the
    /// pair error is Rⱼᵀ Rot Rⱼ (or its inverse), of angle α. Ground normal in camera
    /// coordinates: the angle between z and Rotᵀ z, cos = cos α + (1 - cos α) (a·z)²
    /// (Rodrigues). Height: the shift's z. Relative translation: the baseline b (along y)
    /// in the frame camera's coordinates; a shifted camera moves it by the shift, a rotated
    /// frame camera turns it by α about a, a chord of 2 sin(α/2) |b × a|, and the shift
    /// turns with it (|Rotᵀ(b - s) - b| = |s| when a ∥ b).
    #[test]
    fn one_camera_changed_gives_the_change_as_errors() {
        let truth = Calibration::nominal(1024, 768).unwrap();
        let alpha_deg: f64 = 0.3;
        let alpha = alpha_deg.to_radians();
        let shift_m = 0.002;
        let centres: Vec<Vector3<f64>> = truth
            .cameras
            .iter()
            .map(|c| Vector3::new(c.rig_from_camera[(0, 3)], c.rig_from_camera[(1, 3)], c.rig_from_camera[(2, 3)]))
            .collect();
        let axes = [Vector3::x(), Vector3::y(), Vector3::z(), Vector3::new(1.0, 2.0, 2.0) / 3.0];
        for k in 0..3 {
            // Longest baseline for which camera k is the frame camera (pairs k < j).
            let frame_baselines: Vec<Vector3<f64>> = (k + 1..3).map(|j| centres[j] - centres[k]).collect();
            for axis in axes {
                let mut changes = [NONE; 3];
                changes[k] = Change { axis, angle_deg: alpha_deg, ..NONE };
                let cos_n = alpha.cos() + (1.0 - alpha.cos()) * axis.z * axis.z;
                let chord = frame_baselines.iter().map(|b| 2.0 * (alpha / 2.0).sin() * b.cross(&axis).norm()).fold(0.0, f64::max);
                let want = PoseErrors {
                    relative_rotation_deg: alpha_deg,
                    relative_translation_m: chord,
                    height_m: 0.0,
                    normal_deg: cos_n.clamp(-1.0, 1.0).acos().to_degrees(),
                };
                assert_errors(&changed(&truth, changes), &truth, want, &format!("camera {k}, rotation about {axis:?}"));
            }
            for dir in [Vector3::x(), Vector3::y(), Vector3::z(), Vector3::new(2.0, -1.0, 2.0) / 3.0] {
                let mut changes = [NONE; 3];
                changes[k] = Change { shift_m: dir * shift_m, ..NONE };
                let want = PoseErrors {
                    relative_rotation_deg: 0.0,
                    relative_translation_m: shift_m,
                    height_m: (dir.z * shift_m).abs(),
                    normal_deg: 0.0,
                };
                assert_errors(&changed(&truth, changes), &truth, want, &format!("camera {k}, shift along {dir:?}"));
            }
            // Both, the rotation about the bar (y, parallel to every baseline).
            let mut changes = [NONE; 3];
            changes[k] = Change { axis: Vector3::y(), angle_deg: alpha_deg, shift_m: Vector3::new(0.0, 0.0, shift_m) };
            let want =
                PoseErrors { relative_rotation_deg: alpha_deg, relative_translation_m: shift_m, height_m: shift_m, normal_deg: alpha_deg };
            assert_errors(&changed(&truth, changes), &truth, want, &format!("camera {k}, rotation and shift"));
        }
        // Unchanged: no error at all.
        assert_errors(
            &truth,
            &truth,
            PoseErrors { relative_rotation_deg: 0.0, relative_translation_m: 0.0, height_m: 0.0, normal_deg: 0.0 },
            "unchanged",
        );
    }

    /// Different changes per camera: cam0 turned 0.3° about the bar (y), cam1 shifted 2 mm
    /// along x, cam2 turned 0.5° about z and lifted 2 mm. Pair errors (closed forms as
    /// above): rotation 0.3° (0-1), 0.5° (1-2) and, for 0-2, the angle of Rot₂ᵀ Rot₀,
    /// cos(θ/2) = cos(α₀/2) cos(α₂/2) for perpendicular axes (quaternion product);
    /// translation 2 mm for 0-1 and 0-2 (cam0's turn about the bar leaves the baselines as
    /// they are and turns the shifts, keeping their length) and |s₂ - s₁| = 2√2 mm for 1-2.
    /// Normal: 0.3° (cam0; a turn about z keeps the vertical). Height: 2 mm (cam2).
    #[test]
    fn different_changes_per_camera_give_the_largest_pair_errors() {
        let truth = Calibration::nominal(1024, 768).unwrap();
        let s = 0.002;
        let changes = [
            Change { axis: Vector3::y(), angle_deg: 0.3, ..NONE },
            Change { shift_m: Vector3::new(s, 0.0, 0.0), ..NONE },
            Change { axis: Vector3::z(), angle_deg: 0.5, shift_m: Vector3::new(0.0, 0.0, s) },
        ];
        let half = |d: f64| (d.to_radians() / 2.0).cos();
        let rot_02 = (2.0 * (half(0.3) * half(0.5)).acos()).to_degrees();
        let want =
            PoseErrors { relative_rotation_deg: rot_02.max(0.5), relative_translation_m: 2f64.sqrt() * s, height_m: s, normal_deg: 0.3 };
        assert!(rot_02 > 0.5, "{rot_02}");
        assert_errors(&changed(&truth, changes), &truth, want, "per camera");
    }
}
