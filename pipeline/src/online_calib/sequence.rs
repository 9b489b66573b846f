//! Algorithm 1 over consecutive timesteps ([`calibrate_sequence`]): every timestep's
//! features and spatial matches, the first timestep alone for the mounts, temporal
//! matches and the rig's planar motion, tracks over all views, the rig bundle adjustment
//! ([`super::rig_ba`]) with the photometric refinement, and the last timestep's ground frame.

use super::config::{check_config, check_prior};
use super::detection::{Features, detect};
use super::geometry::{self, CamFromWorld};
use super::ground_frame::to_ground_frame;
use super::matching::{spatial_matches, temporal_matches};
use super::tracks::{MatchEdge, Track, build_tracks, drop_outliers, rmse_px, tracks_plane};
use super::views::{cam_from_rig, ground_point, normalise};
use super::{CalibReport, OnlineCalibConfig, OnlineCalibError, PAIRS, calibrate, calibrate_from_matches, refine, rig_ba};
use crate::calib::{Calibration, Camera};
use crate::stats::upper_median;
use image::GrayImage;
use nalgebra::{Matrix3, Point2, Vector2, Vector3};
use std::time::Instant;

/// The spatial matches of one timestep, per pair of [`PAIRS`], or the temporal matches of
/// one timestep to the next, per camera.
type MatchSet = [Vec<(usize, usize)>; 3];

/// Algorithm 1 over consecutive timesteps (2N and more views in one adjustment): the three
/// images of each timestep in `frames` (oldest first, one camera period apart), the prior
/// of the last. Returns the calibration of the last timestep in its rig ground frame.
///
/// 1. Every image: CLAHE and AKAZE; every timestep: the spatial matches of [`PAIRS`].
/// 2. The first timestep alone ([`calibrate_from_matches`]) starts the mounts.
/// 3. Each camera is matched to itself at the next timestep ([`temporal_matches`]); the
///    ground points of those matches give the rig's planar motion along the ground between
///    the timesteps, which starts the motions.
/// 4. Tracks are the connected components of all matches over the 3N views, triangulated
///    with the views' poses and gated.
/// 5. Rig bundle adjustment ([`rig_ba::adjust`]): three mounts shared by every timestep,
///    one rig motion per timestep, the points; outliers and the tracks off the ground
///    ([`OnlineCalibConfig::ground_track_m`]) dropped, adjusted again; then each ground
///    track's observations are aligned photometrically to its first (`refine`) and the
///    adjustment runs once more.
/// 6. Scale, ground plane and T_G as for one timestep, with the last timestep's cameras.
///
/// One frame is [`calibrate`]. The bar is rigid, so the adjustment constrains the three
/// mounts with every timestep's observations, and a ground point seen over several
/// timesteps is triangulated from more views.
///
/// # Errors
/// See [`OnlineCalibError`]; [`OnlineCalibError::Input`] for an empty `frames`.
pub fn calibrate_sequence(
    frames: &[[&GrayImage; 3]],
    prior: &Calibration,
    cfg: &OnlineCalibConfig,
) -> Result<(Calibration, CalibReport), OnlineCalibError> {
    let start = Instant::now();
    check_config(cfg)?;
    check_prior(prior)?;
    let Some(first) = frames.first() else {
        return Err(OnlineCalibError::Input("no timestep to calibrate from".into()));
    };
    if frames.len() == 1 {
        return calibrate(*first, prior, cfg);
    }
    let feats: Vec<Result<[Features; 3], OnlineCalibError>> = {
        use rayon::prelude::*;
        frames.par_iter().map(|f| detect(*f, prior, cfg)).collect()
    };
    let feats: Vec<[Features; 3]> = feats.into_iter().collect::<Result<_, _>>()?;
    let spatial: Vec<MatchSet> = feats.iter().map(|f| spatial_matches(f, prior, cfg)).collect();

    // The first timestep alone starts the mounts (world = its rig ground frame).
    let px0: [Vec<Point2<f64>>; 3] = [feats[0][0].px.clone(), feats[0][1].px.clone(), feats[0][2].px.clone()];
    let (calib0, report0) = calibrate_from_matches(&px0, &spatial[0], prior, cfg)?;
    let cams = &calib0.cameras;
    let mut mounts = cam_from_rig(&calib0);

    // Temporal matches per camera and the planar rig motion along the ground they imply
    // (pitch, roll and heave start at zero; the adjustment finds them).
    let (mut motions, temporal) = initial_motions(&feats, cams, cfg)?;

    // Tracks over all views (view 3k + c).
    let nk = frames.len();
    let nv = 3 * nk;
    let view_cams: Vec<Camera> = (0..nv).map(|v| cams[v % 3].clone()).collect();
    let norm: Vec<Vec<Vector2<f64>>> =
        (0..nv).map(|v| feats[v / 3][v % 3].px.iter().map(|p| normalise(&cams[v % 3], p)).collect()).collect();
    let edges = view_edges(&spatial, &temporal);
    let initial_poses = view_poses(&mounts, &motions);
    let mut tracks = build_tracks(&norm, &edges, &view_cams, &initial_poses, cfg.initial_gate_px);
    if tracks.len() < cfg.min_tracks {
        return Err(OnlineCalibError::TooFewTracks { found: tracks.len(), required: cfg.min_tracks });
    }
    let (rmse_initial_px, _) = rmse_px(&view_cams, &initial_poses, &tracks);

    // Rig bundle adjustment, outlier removal, once more.
    let images: Vec<&GrayImage> = (0..nv).map(|v| frames[v / 3][v % 3]).collect();
    let views = Views { cams, view_cams: &view_cams, images: &images };
    let (ba_iterations, refined_observations) = adjust_rig(&mut mounts, &mut motions, &mut tracks, &views, cfg)?;
    let poses = view_poses(&mounts, &motions);
    let (rmse_final_px, residuals) = rmse_px(&view_cams, &poses, &tracks);
    if !(rmse_initial_px.is_finite() && rmse_final_px.is_finite()) {
        return Err(OnlineCalibError::BundleAdjustment(format!("non-finite RMSE {rmse_initial_px} -> {rmse_final_px} px")));
    }
    let points: Vec<Vector3<f64>> = tracks.iter().map(|t| t.point).collect();
    let prior_poses = cam_from_rig(prior);
    let last = &poses[3 * (nk - 1)..];
    let (mut calibration, scale, plane_inliers) = to_ground_frame(cams, last, &points, &prior_poses, cfg)?;
    calibration.rig = prior.rig;
    let mut matches_per_pair: Vec<usize> = spatial.iter().flat_map(|m| m.iter().map(Vec::len)).collect();
    matches_per_pair.extend(temporal.iter().flat_map(|m| m.iter().map(Vec::len)));
    let report = CalibReport {
        views: nv,
        tracks: tracks.len(),
        residuals,
        rmse_initial_px,
        rmse_final_px,
        time_s: start.elapsed().as_secs_f64(),
        features_per_image: feats.iter().flat_map(|f| f.iter().map(|x| x.px.len())).collect(),
        matches_per_pair,
        inliers_per_pair: report0.inliers_per_pair,
        essential_used_per_pair: report0.essential_used_per_pair,
        ba_iterations: report0.ba_iterations + ba_iterations,
        plane_inliers,
        scale,
        timesteps: nk,
        refined_observations,
    };
    Ok((calibration, report))
}

/// Step 3 of the sequence: each camera matched to itself at the next timestep, and the
/// rig motions (camera from world of the rig at each timestep, the first the identity)
/// chained from the planar motion those matches' ground points imply.
fn initial_motions(
    feats: &[[Features; 3]],
    cams: &[Camera],
    cfg: &OnlineCalibConfig,
) -> Result<(Vec<CamFromWorld>, Vec<MatchSet>), OnlineCalibError> {
    let nk = feats.len();
    let mut motions = vec![CamFromWorld { r: Matrix3::identity(), t: Vector3::zeros() }; nk];
    let mut temporal: Vec<MatchSet> = Vec::with_capacity(nk - 1);
    for k in 1..nk {
        let per_cam: MatchSet = [0, 1, 2].map(|c| temporal_matches(&feats[k - 1][c], &feats[k][c], cfg));
        let (mut from, mut to) = (Vec::new(), Vec::new());
        for (c, m) in per_cam.iter().enumerate() {
            for &(i, j) in m {
                if let (Some(a), Some(b)) = (ground_point(&cams[c], &feats[k - 1][c].px[i]), ground_point(&cams[c], &feats[k][c].px[j])) {
                    from.push(a.xy());
                    to.push(b.xy());
                }
            }
        }
        let step = planar_motion(&from, &to).ok_or(OnlineCalibError::TooFewMatches {
            a: 0,
            b: 0,
            what: "temporal matches",
            found: from.len(),
            required: cfg.min_matches,
        })?;
        let prev = motions[k - 1];
        motions[k] = CamFromWorld { r: step.r * prev.r, t: step.r * prev.t + step.t };
        temporal.push(per_cam);
    }
    Ok((motions, temporal))
}

/// The match edges between views (view 3k + c): every timestep's spatial pairs, then every
/// camera's temporal matches from timestep k to k + 1.
fn view_edges<'a>(spatial: &'a [MatchSet], temporal: &'a [MatchSet]) -> Vec<MatchEdge<'a>> {
    let mut edges: Vec<MatchEdge<'_>> = Vec::new();
    for (k, pairs) in spatial.iter().enumerate() {
        for (&(a, b), m) in PAIRS.iter().zip(pairs) {
            edges.push((3 * k + a, 3 * k + b, m.as_slice()));
        }
    }
    for (k, per_cam) in temporal.iter().enumerate() {
        for (c, m) in per_cam.iter().enumerate() {
            edges.push((3 * k + c, 3 * (k + 1) + c, m.as_slice()));
        }
    }
    edges
}

/// The pose of every view (view 3k + c: mount c composed with motion k).
fn view_poses(mounts: &[CamFromWorld], motions: &[CamFromWorld]) -> Vec<CamFromWorld> {
    (0..3 * motions.len()).map(|v| rig_ba::view_pose(&mounts[v % 3], &motions[v / 3])).collect()
}

/// What the rig adjustment sees of the views: the three cameras, the camera of every
/// view and every view's grey image.
struct Views<'a> {
    cams: &'a [Camera],
    view_cams: &'a [Camera],
    images: &'a [&'a GrayImage],
}

/// Step 5 of the sequence: the rig bundle adjustment with outlier removal (at most three
/// passes; after the first, only the ground tracks are kept), then, with
/// [`OnlineCalibConfig::photometric_refinement`], the ground tracks' observations refined
/// photometrically and the adjustment run again. Returns the iterations of every
/// adjustment and the refined observations.
fn adjust_rig(
    mounts: &mut [CamFromWorld],
    motions: &mut [CamFromWorld],
    tracks: &mut Vec<Track>,
    views: &Views<'_>,
    cfg: &OnlineCalibConfig,
) -> Result<(usize, usize), OnlineCalibError> {
    let mean_f = views.cams.iter().map(|c| 0.5 * (c.k[(0, 0)] + c.k[(1, 1)])).sum::<f64>() / 3.0;
    let params = rig_ba::RigBaParams { huber: cfg.huber_px / mean_f, max_iterations: cfg.ba_iterations, cost_tolerance: 1e-10 };
    let mut ba_iterations = 0;
    let mut refined_observations = 0;
    for round in 0..2 {
        if round == 1 {
            // Photometric refinement of the ground tracks' observations, then adjust again.
            if !cfg.photometric_refinement {
                break;
            }
            let Some(plane) = tracks_plane(tracks, cfg) else { break };
            let n = plane.normal();
            refined_observations =
                refine::refine_ground_observations(tracks, views.images, views.view_cams, &view_poses(mounts, motions), &n, plane.c * n.z);
        }
        for pass in 0..3 {
            ba_iterations += adjust_once(mounts, motions, tracks, &params)?;
            let before: usize = tracks.iter().map(|t| t.obs.len()).sum();
            drop_outliers(tracks, views.view_cams, &view_poses(mounts, motions), cfg.outlier_px);
            if let Some(max_m) = cfg.ground_track_m
                && pass == 0
                && round == 0
            {
                // Only the ground: spear silhouettes and leaf edges are not fixed 3D points.
                if let Some(plane) = tracks_plane(tracks, cfg) {
                    tracks.retain(|t| plane.distance_m(&t.point) <= max_m);
                }
            }
            let after: usize = tracks.iter().map(|t| t.obs.len()).sum();
            if tracks.len() < cfg.min_tracks {
                return Err(OnlineCalibError::TooFewTracks { found: tracks.len(), required: cfg.min_tracks });
            }
            if after == before || pass == 2 {
                break;
            }
        }
    }
    Ok((ba_iterations, refined_observations))
}

/// One rig adjustment of the mounts, motions and the tracks' points; returns its iterations.
fn adjust_once(
    mounts: &mut [CamFromWorld],
    motions: &mut [CamFromWorld],
    tracks: &mut [Track],
    params: &rig_ba::RigBaParams,
) -> Result<usize, OnlineCalibError> {
    let mut points: Vec<Vector3<f64>> = tracks.iter().map(|t| t.point).collect();
    let obs: Vec<rig_ba::RigObservation> = tracks
        .iter()
        .enumerate()
        .flat_map(|(p, t)| t.obs.iter().map(move |(v, x)| rig_ba::RigObservation { camera: v % 3, timestep: v / 3, point: p, x: *x }))
        .collect();
    let iterations = rig_ba::adjust(mounts, motions, &mut points, &obs, params).map_err(OnlineCalibError::BundleAdjustment)?;
    for (t, p) in tracks.iter_mut().zip(points) {
        t.point = p;
    }
    Ok(iterations)
}

/// The planar rig motion (yaw about z, x-y shift; rig at k from rig at k − 1) taking ground
/// points `from` onto `to` (m): the points moving within 10 mm of the median shift (ground,
/// not spears), fitted in least squares. None below 8 such points.
pub(super) fn planar_motion(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> Option<CamFromWorld> {
    if from.len() < 8 {
        return None;
    }
    let mut dx: Vec<f64> = from.iter().zip(to).map(|(a, b)| b.x - a.x).collect();
    let mut dy: Vec<f64> = from.iter().zip(to).map(|(a, b)| b.y - a.y).collect();
    let (Some(sx), Some(sy)) = (upper_median(&mut dx), upper_median(&mut dy)) else { return None };
    let shift = Vector2::new(sx, sy);
    let (f, t): (Vec<Vector2<f64>>, Vec<Vector2<f64>>) =
        from.iter().zip(to).filter(|(a, b)| (*b - *a - shift).norm() < 0.01).map(|(a, b)| (*a, *b)).unzip();
    if f.len() < 8 {
        return None;
    }
    let (yaw, t_xy) = geometry::fit_yaw_shift(&f, &t);
    let r = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner();
    (yaw.is_finite() && t_xy.iter().all(|v| v.is_finite())).then_some(CamFromWorld { r, t: Vector3::new(t_xy.x, t_xy.y, 0.0) })
}
