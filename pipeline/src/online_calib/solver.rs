//! Steps 3 to 5 of Algorithm 1 for one timestep ([`calibrate_from_matches`]): per camera
//! pair the 5-point essential matrix in RANSAC (kornia-3d), cheirality and the prior
//! check; the initial poses; the tracks; kornia-3d's Schur bundle adjustment with outlier
//! removal; then the ground frame of step 6.

use super::config::{check_config, check_prior};
use super::geometry::{self, CamFromWorld};
use super::ground_frame::to_ground_frame;
use super::tracks::{MatchEdge, Track, build_tracks, drop_outliers, rmse_px};
use super::views::{cam_from_rig, normalise};
use super::{CalibReport, OnlineCalibConfig, OnlineCalibError, PAIRS};
use crate::calib::{Calibration, Camera};
use kornia_3d::ba::{BaObservation, BaParams};
use kornia_3d::camera::PinholeCamera;
use kornia_3d::pose::{Pose3d, RansacParams};
use kornia_3d::ransac::RobustKernelKind;
use kornia_algebra::{Mat3F64, Vec2F64, Vec3F64};
use nalgebra::{Matrix3, Point2, Vector2, Vector3};
use std::time::Instant;

/// The chain from step 3 on, for features already detected and matched: `px` are the
/// (distorted) keypoint positions of each camera, `matches` the index pairs of each of
/// [`PAIRS`]. [`super::calibrate`] calls it after AKAZE and matching; it also serves
/// synthetic correspondences. The result keeps the prior's [`crate::calib::Rig`].
///
/// # Errors
/// See [`OnlineCalibError`].
pub fn calibrate_from_matches(
    px: &[Vec<Point2<f64>>; 3],
    matches: &[Vec<(usize, usize)>; 3],
    prior: &Calibration,
    cfg: &OnlineCalibConfig,
) -> Result<(Calibration, CalibReport), OnlineCalibError> {
    let start = Instant::now();
    check_config(cfg)?;
    check_prior(prior)?;
    let cams = &prior.cameras;
    let norm: Vec<Vec<Vector2<f64>>> = (0..3).map(|c| px[c].iter().map(|p| normalise(&cams[c], p)).collect()).collect();
    let prior_poses = cam_from_rig(prior);

    // Step 3: 5-point essential matrix in RANSAC per pair, cheirality, prior check.
    let mut inliers: [Vec<(usize, usize)>; 3] = Default::default();
    let mut relative: [(Matrix3<f64>, Vector3<f64>); 3] = [(Matrix3::identity(), Vector3::zeros()); 3];
    let mut essential_used = [false; 3];
    for (p, &(a, b)) in PAIRS.iter().enumerate() {
        let pair = PairViews { a, b, cam_a: &cams[a], cam_b: &cams[b], norm_a: &norm[a], norm_b: &norm[b] };
        let pose = relative_pose(&pair, &matches[p], &prior_poses, cfg)?;
        (inliers[p], relative[p], essential_used[p]) = (pose.inliers, pose.relative, pose.essential_used);
    }

    // Initial poses: cam0 from the prior, cam1 and cam2 from the essential matrices with
    // the prior's baseline lengths.
    let mut poses = initial_poses(&prior_poses, &relative);

    // Step 4: tracks = connected components of the inlier matches, one feature per view.
    let edges: Vec<MatchEdge<'_>> = PAIRS.iter().zip(&inliers).map(|(&(a, b), m)| (a, b, m.as_slice())).collect();
    let tracks = build_tracks(&norm, &edges, cams, &poses, cfg.initial_gate_px);
    if tracks.len() < cfg.min_tracks {
        return Err(OnlineCalibError::TooFewTracks { found: tracks.len(), required: cfg.min_tracks });
    }
    let mut tracks = tracks;
    let (rmse_initial_px, _) = rmse_px(cams, &poses, &tracks);

    // Step 5: bundle adjustment, outlier removal, once more.
    let ba_iterations = adjust_dropping_outliers(&mut poses, &mut tracks, cams, cfg)?;
    let (rmse_final_px, residuals) = rmse_px(cams, &poses, &tracks);

    if !(rmse_initial_px.is_finite() && rmse_final_px.is_finite()) {
        return Err(OnlineCalibError::BundleAdjustment(format!("non-finite RMSE {rmse_initial_px} -> {rmse_final_px} px")));
    }
    let points: Vec<Vector3<f64>> = tracks.iter().map(|t| t.point).collect();
    let (mut calibration, scale, plane_inliers) = to_ground_frame(cams, &poses, &points, &prior_poses, cfg)?;
    calibration.rig = prior.rig;
    let report = CalibReport {
        views: 3,
        tracks: tracks.len(),
        residuals,
        rmse_initial_px,
        rmse_final_px,
        time_s: start.elapsed().as_secs_f64(),
        features_per_image: px.iter().map(Vec::len).collect(),
        matches_per_pair: matches.iter().map(Vec::len).collect(),
        inliers_per_pair: inliers.iter().map(Vec::len).collect(),
        essential_used_per_pair: essential_used.to_vec(),
        ba_iterations,
        plane_inliers,
        scale,
        timesteps: 1,
        refined_observations: 0,
    };
    Ok((calibration, report))
}

/// The two views of one camera pair: indices, cameras and normalised feature coordinates.
struct PairViews<'a> {
    a: usize,
    b: usize,
    cam_a: &'a Camera,
    cam_b: &'a Camera,
    norm_a: &'a [Vector2<f64>],
    norm_b: &'a [Vector2<f64>],
}

/// The outcome of step 3 for one pair.
struct PairPose {
    /// The essential inliers among the pair's matches.
    inliers: Vec<(usize, usize)>,
    /// Rotation and unit translation from view a to view b that start the adjustment.
    relative: (Matrix3<f64>, Vector3<f64>),
    /// Whether `relative` is the essential matrix's (false: the prior's).
    essential_used: bool,
}

/// Step 3 for one pair: the essential inliers among `m`, the relative pose (rotation,
/// unit translation) that starts the adjustment, and whether it is the essential matrix's
/// (false: the prior's, see [`OnlineCalibConfig::max_prior_rotation_deg`]).
fn relative_pose(
    pair: &PairViews<'_>,
    m: &[(usize, usize)],
    prior_poses: &[CamFromWorld],
    cfg: &OnlineCalibConfig,
) -> Result<PairPose, OnlineCalibError> {
    let (a, b) = (pair.a, pair.b);
    if m.len() < cfg.min_matches {
        return Err(OnlineCalibError::TooFewMatches { a, b, what: "matches", found: m.len(), required: cfg.min_matches });
    }
    // Undistorted pixels: K times the normalised coordinates.
    let upx = |cam: &Camera, x: &Vector2<f64>| {
        let h = cam.k * Vector3::new(x.x, x.y, 1.0);
        Vec2F64::new(h.x / h.z, h.y / h.z)
    };
    let x1: Vec<Vec2F64> = m.iter().map(|&(i, _)| upx(pair.cam_a, &pair.norm_a[i])).collect();
    let x2: Vec<Vec2F64> = m.iter().map(|&(_, j)| upx(pair.cam_b, &pair.norm_b[j])).collect();
    let params = RansacParams {
        max_iterations: cfg.ransac_iterations,
        threshold: cfg.ransac_threshold_px,
        min_inliers: cfg.min_inliers,
        random_seed: Some(cfg.seed),
        refit: false,
    };
    let fit = kornia_3d::pose::ransac_essential_5pt(&x1, &x2, &to_kornia_mat(&pair.cam_a.k), &to_kornia_mat(&pair.cam_b.k), &params)
        .map_err(|_| OnlineCalibError::TooFewMatches { a, b, what: "essential inliers", found: 0, required: cfg.min_inliers })?;
    let inliers: Vec<(usize, usize)> = m.iter().zip(&fit.inliers).filter(|(_, ok)| **ok).map(|(ij, _)| *ij).collect();
    if inliers.len() < cfg.min_inliers {
        return Err(OnlineCalibError::TooFewMatches { a, b, what: "essential inliers", found: inliers.len(), required: cfg.min_inliers });
    }
    let cands = kornia_3d::pose::decompose_essential(&fit.model).ok_or(OnlineCalibError::TooFewMatches {
        a,
        b,
        what: "essential inliers",
        found: 0,
        required: cfg.min_inliers,
    })?;
    let cands: [(Matrix3<f64>, Vector3<f64>); 4] = cands.map(|(r, t)| (from_kornia_mat(&r), Vector3::new(t.x, t.y, t.z)));
    let n1: Vec<Vector2<f64>> = inliers.iter().map(|&(i, _)| pair.norm_a[i]).collect();
    let n2: Vec<Vector2<f64>> = inliers.iter().map(|&(_, j)| pair.norm_b[j]).collect();
    let (r, t, _) = geometry::select_by_cheirality(&cands, &n1, &n2);
    let r_prior = prior_poses[b].r * prior_poses[a].r.transpose();
    let rotation_deg = geometry::rotation_angle_rad(&(r * r_prior.transpose())).to_degrees();
    // A mostly planar scene leaves the 5-point solution two-fold ambiguous (the twisted
    // pair of a homography): a rotation far from the prior's is that ambiguity, and the
    // prior's relative pose starts the adjustment instead (the inliers still hold).
    let essential_used = rotation_deg <= cfg.max_prior_rotation_deg;
    let relative = if essential_used {
        (geometry::nearest_rotation(&r), t.normalize())
    } else {
        let t_prior = prior_poses[b].t - r_prior * prior_poses[a].t;
        (r_prior, t_prior.normalize())
    };
    Ok(PairPose { inliers, relative, essential_used })
}

/// cam0 from the prior, cam1 and cam2 from the relative poses of pairs 0–1 and 0–2 with
/// the prior's baseline lengths.
fn initial_poses(prior_poses: &[CamFromWorld], relative: &[(Matrix3<f64>, Vector3<f64>); 3]) -> Vec<CamFromWorld> {
    let mut poses = prior_poses.to_vec();
    for (p, b) in [(0usize, 1usize), (2, 2)] {
        let (r, t_dir) = relative[p];
        let t_prior = prior_poses[b].t - prior_poses[b].r * prior_poses[0].r.transpose() * prior_poses[0].t;
        poses[b] = CamFromWorld { r: r * poses[0].r, t: r * poses[0].t + t_dir * t_prior.norm() };
    }
    poses
}

/// Step 5: bundle adjustment, then the observations beyond `outlier_px` dropped and the
/// adjustment run again, at most three passes; returns the iterations of all passes.
fn adjust_dropping_outliers(
    poses: &mut [CamFromWorld],
    tracks: &mut Vec<Track>,
    cams: &[Camera],
    cfg: &OnlineCalibConfig,
) -> Result<usize, OnlineCalibError> {
    let mean_f = cams.iter().map(|c| 0.5 * (c.k[(0, 0)] + c.k[(1, 1)])).sum::<f64>() / 3.0;
    let mut ba_iterations = 0;
    for pass in 0..3 {
        ba_iterations += bundle_adjust(poses, tracks, cfg, mean_f)?;
        let before: usize = tracks.iter().map(|t| t.obs.len()).sum();
        drop_outliers(tracks, cams, poses, cfg.outlier_px);
        let after: usize = tracks.iter().map(|t| t.obs.len()).sum();
        if tracks.len() < cfg.min_tracks {
            return Err(OnlineCalibError::TooFewTracks { found: tracks.len(), required: cfg.min_tracks });
        }
        if after == before || pass == 2 {
            break;
        }
    }
    Ok(ba_iterations)
}

fn to_kornia_mat(m: &Matrix3<f64>) -> Mat3F64 {
    let mut a = [0.0; 9];
    a.copy_from_slice(m.as_slice());
    Mat3F64::from_cols_array(&a)
}

fn from_kornia_mat(m: &Mat3F64) -> Matrix3<f64> {
    let a: [f64; 9] = (*m).into();
    Matrix3::from_column_slice(&a)
}

/// kornia-3d's Schur bundle adjustment on normalised coordinates (unit pinhole), cam0 fixed.
fn bundle_adjust(
    poses: &mut [CamFromWorld],
    tracks: &mut [Track],
    cfg: &OnlineCalibConfig,
    mean_f: f64,
) -> Result<usize, OnlineCalibError> {
    let kposes: Vec<Pose3d> = poses.iter().map(|p| Pose3d::new(to_kornia_mat(&p.r), Vec3F64::new(p.t.x, p.t.y, p.t.z))).collect();
    let points: Vec<Vec3F64> = tracks.iter().map(|t| Vec3F64::new(t.point.x, t.point.y, t.point.z)).collect();
    let mut obs = Vec::new();
    for (i, t) in tracks.iter().enumerate() {
        for (c, x) in &t.obs {
            obs.push(BaObservation {
                pose_idx: *c,
                point_idx: i,
                pixel: [x.x as f32, x.y as f32],
                fixed_pose: *c == 0,
                ..BaObservation::default()
            });
        }
    }
    let camera = PinholeCamera { fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0, k1: 0.0, k2: 0.0, p1: 0.0, p2: 0.0 };
    let knee = cfg.huber_px / mean_f;
    let params = BaParams {
        max_iterations: cfg.ba_iterations,
        robust: RobustKernelKind::Huber,
        robust_scale_sq: (knee * knee) as f32,
        cost_tolerance: 1e-10,
        ..BaParams::default()
    };
    let res = kornia_3d::ba_schur::bundle_adjust_schur(&kposes, &points, &obs, &camera, &params)
        .map_err(|e| OnlineCalibError::BundleAdjustment(e.to_string()))?;
    let finite = res.poses.iter().all(|k| {
        let (r, t): ([f64; 9], _) = (k.rotation.into(), k.translation);
        r.iter().all(|v| v.is_finite()) && t.x.is_finite() && t.y.is_finite() && t.z.is_finite()
    }) && res.points.iter().all(|k| k.x.is_finite() && k.y.is_finite() && k.z.is_finite());
    if !finite || res.poses.len() != poses.len() || res.points.len() != tracks.len() {
        return Err(OnlineCalibError::BundleAdjustment("the solver returned non-finite or missing poses or points".into()));
    }
    for (p, k) in poses.iter_mut().zip(&res.poses) {
        *p = CamFromWorld {
            r: geometry::nearest_rotation(&from_kornia_mat(&k.rotation)),
            t: Vector3::new(k.translation.x, k.translation.y, k.translation.z),
        };
    }
    for (t, k) in tracks.iter_mut().zip(&res.points) {
        t.point = Vector3::new(k.x, k.y, k.z);
    }
    Ok(res.iterations)
}
