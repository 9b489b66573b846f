//! Online extrinsic calibration (thesis §4.1.1, Algorithm 1; docs/design.md §5.1): the three grey
//! images of one timestep ([`calibrate`]) or of several consecutive ones
//! ([`calibrate_sequence`], the default of the closed loop and of `harvest-twin calibrate`)
//! and a prior calibration (nominal or previous poses, known K and distortion) in, refined
//! `rig_from_camera` poses in the rig ground frame out, with the figures of thesis table
//! 4.4 ([`CalibReport`]).
//!
//! Algorithm 1, line by line, and where this differs:
//! 1. CLAHE per image (kornia-imgproc `clahe`), then the strongest AKAZE features
//!    ([`crate::akaze`]). The thesis keeps 200; here the default is up to 2000 above a
//!    threshold of 0.0002 (OpenCV's 0.001 finds too few corners on rendered soil): with
//!    200 per image, 10–20 % of them match between views 0.45 m apart, too few for the
//!    geometry ([`OnlineCalibConfig::akaze`] restores the thesis's N);
//! 2. Hamming matching between the spatial pairs cam0–cam1, cam1–cam2, cam0–cam2 with
//!    Lowe's ratio test and a cross-check. By default it is guided by the prior even at the
//!    first timestep ([`match_guided`]): a feature is compared only with the features
//!    within [`OnlineCalibConfig::guide_radius_px`] of where its ray, met with the nominal
//!    ground z = 0, projects in the other view; brute force ([`match_descriptors`]) when
//!    the radius is `None`. Over several timesteps ([`calibrate_sequence`]) each camera
//!    is also matched to itself at the next timestep, guided by the median image flow of
//!    its strongest features; the thesis's cross pairs between different cameras at
//!    different timesteps are not matched directly, they join through the tracks;
//! 3. per pair, the 5-point essential matrix in RANSAC (kornia-3d `ransac_essential_5pt`,
//!    Sampson distance in px, seeded), decomposed (kornia-3d `decompose_essential`) and
//!    disambiguated by cheirality. The scene is mostly ground, where the 5-point solution
//!    is two-fold ambiguous: a rotation more than [`OnlineCalibConfig::max_prior_rotation_deg`]
//!    from the prior's is that ambiguity, and the prior's relative pose starts the
//!    adjustment instead ([`CalibReport::essential_used_per_pair`]). cam1 and cam2 start
//!    from cam0's prior pose and the prior's baseline lengths;
//! 4. tracks are the connected components of the pairwise inlier matches (one feature per
//!    view); each is triangulated by DLT and gated at [`OnlineCalibConfig::initial_gate_px`];
//! 5. bundle adjustment of the poses (cam0 fixed: the gauge) and the points with a Huber
//!    loss on undistorted normalised coordinates (kornia-3d `bundle_adjust_schur`; K and
//!    the distortion are known and fixed, so one unit pinhole serves the three cameras);
//!    observations beyond [`OnlineCalibConfig::outlier_px`] are dropped and the
//!    adjustment re-run (at most three passes);
//! 6. the monocular scale from the known bar baseline ‖c₂ − c₀‖
//!    ([`OnlineCalibConfig::baseline_m`], else the prior's); the ground plane
//!    z = ax + by + c fitted to the points by RANSAC and least squares on its inliers
//!    (spears and clutter are off the plane); T_G rotates the plane normal onto z and puts
//!    the plane at z = 0; yaw and the horizontal origin, which the ground cannot observe,
//!    are those of the prior (a least-squares fit of the camera centres' x, y to the
//!    prior's).
//!
//! Over N consecutive timesteps ([`calibrate_sequence`], Algorithm 1's 2N views), step 5 is
//! a rig adjustment ([`rig_ba`]): the three mounts are shared by every timestep, each
//! timestep has its own rig motion, and the result is the last timestep's calibration.
//!
//! Accuracy: exact correspondences give the poses to 1e-5 deg; keypoint noise of 0.1 px
//! stays inside 0.1 deg / 2 mm; on rendered soil (1024x768, one timestep, ~200–290
//! tracks, keypoint error about 0.5 px) the errors are 0.13–0.37 deg between cameras,
//! 2–6 mm, 1–8 mm in height and 0.1–0.35 deg in the ground normal (tests/tests/online_calibration.rs).
//! The adjustment is at its minimum there (re-running it moves nothing): a mostly planar
//! scene seen from a 0.9 m bar is this sensitive to keypoint noise (exact synthetic
//! ground points with 0.5 px noise, ~490 three-view tracks: up to 0.14 deg, 2.2 mm,
//! 2.9 mm). More observations per update are the lever. Over several timesteps, features
//! on spears and leaves bias the rig's motion: their silhouettes and thin edges are not
//! fixed 3D points (with them, the rig appeared to pitch by 0.03 deg per frame on a rig
//! that does not), so after the first adjustment only the tracks within
//! [`OnlineCalibConfig::ground_track_m`] of the ground are kept. AKAZE's positions are
//! about half a pixel off on these images; the photometric refinement
//! ([`OnlineCalibConfig::photometric_refinement`]) aligns each ground track's observations
//! to its first through the ground plane and the adjustment runs again. Six timesteps (18
//! views, about 1300–1600 ground tracks) then give at most 0.053 deg, 0.8 mm, 1.0 mm and
//! 0.044 deg in the ground normal with a final RMSE of 0.24–0.28 px on the same renders,
//! the vibrating rig included, inside the bounds of 0.1 deg / 2 mm / 2 mm / 0.1 deg /
//! 0.3 px (without the refinement: 0.08 deg, 0.9 mm, 1.7 mm, 0.09 deg, 0.43–0.48 px).
//!
//! Hand-written here (nalgebra): DLT triangulation, cheirality selection (kornia's
//! `triangulate_matched_points` applies parallax and midpoint-gap gates tuned for SLAM that
//! would drop the short-baseline ground points), guided matching, the plane fit and T_G,
//! and the inverse of the Brown–Conrady model. Degenerate input (blank images, too few
//! features, matches, inliers, tracks or plane points) returns a typed
//! [`OnlineCalibError`]; the caller then keeps its previous calibration.

pub mod geometry;
mod refine;
pub mod rig_ba;

mod config;
mod detection;
mod error;
mod evaluation;
mod ground_frame;
mod matching;
mod priors;
mod report;
mod sequence;
mod solver;
#[cfg(test)]
mod tests;
mod tracks;
mod views;

pub use config::OnlineCalibConfig;
pub use detection::{Correspondences, clahe, correspondences};
pub use error::OnlineCalibError;
pub use evaluation::{PoseErrors, mean_calibration, pose_errors};
pub use matching::{Guide, match_descriptors, match_guided, predict_via_ground};
pub use priors::perturb;
pub use report::CalibReport;
pub use sequence::calibrate_sequence;
pub use solver::calibrate_from_matches;

use crate::calib::Calibration;
use image::GrayImage;
use std::time::Instant;

/// The spatial camera pairs of one timestep, in report order.
pub const PAIRS: [(usize, usize); 3] = [(0, 1), (1, 2), (0, 2)];

/// One update from three grey images (cam0, cam1, cam2 of one timestep) and the prior
/// calibration (nominal or previous poses, known K and distortion): [`correspondences`]
/// then [`calibrate_from_matches`]. `time_s` of the report covers both.
///
/// # Errors
/// See [`OnlineCalibError`]; on any error the caller keeps its previous calibration.
pub fn calibrate(
    images: [&GrayImage; 3],
    prior: &Calibration,
    cfg: &OnlineCalibConfig,
) -> Result<(Calibration, CalibReport), OnlineCalibError> {
    let start = Instant::now();
    let c = correspondences(images, prior, cfg)?;
    let (calib, mut report) = calibrate_from_matches(&c.px, &c.matches, prior, cfg)?;
    report.time_s = start.elapsed().as_secs_f64();
    Ok((calib, report))
}
