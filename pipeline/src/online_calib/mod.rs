//! Online extrinsic calibration (thesis §4.1.1, Algorithm 1; DESIGN §5.1): the three grey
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

use crate::akaze::{self, AkazeConfig, Descriptor};
use crate::calib::{CalibError, Calibration, Camera};
use geometry::{CamFromWorld, PlaneFit};
use image::GrayImage;
use kornia_3d::ba::{BaObservation, BaParams};
use kornia_3d::camera::PinholeCamera;
use kornia_3d::pose::{Pose3d, RansacParams};
use kornia_3d::ransac::RobustKernelKind;
use kornia_algebra::{Mat3F64, Vec2F64, Vec3F64};
use nalgebra::{Matrix3, Matrix4, Point2, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The spatial camera pairs of one timestep, in report order.
pub const PAIRS: [(usize, usize); 3] = [(0, 1), (1, 2), (0, 2)];

/// Parameters of the online calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OnlineCalibConfig {
    /// AKAZE detector. The thesis keeps the N = 200 strongest per image; the default keeps
    /// up to 2000 (about 1000 pass the threshold on rendered soil), since with 200 only about
    /// 30 matches per camera pair survive and some pairs fall below `min_matches`.
    pub akaze: AkazeConfig,
    /// CLAHE clip limit (OpenCV convention: multiple of the mean histogram bin).
    pub clahe_clip_limit: f64,
    /// CLAHE tiles per side.
    pub clahe_tiles: usize,
    /// A grey image whose standard deviation is below this (grey levels) is blank.
    pub min_image_std: f64,
    /// Fewest features per image.
    pub min_features: usize,
    /// Lowe's ratio: best Hamming distance < ratio × second best.
    pub ratio: f32,
    /// Guided matching: search radius (px) around the position the prior predicts for a
    /// feature in the other view (its ray meets the nominal ground z = 0 and is projected);
    /// `None`: brute force over the whole image. It must cover the prior's error (a
    /// degree of rotation moves the prediction by about 9 px at 1024x768).
    pub guide_radius_px: Option<f64>,
    /// Largest Hamming distance (bits of 486) of a match that has no second candidate
    /// in its search radius to run the ratio test against.
    pub max_hamming_bits: u32,
    /// Fewest cross-checked matches per pair.
    pub min_matches: usize,
    /// Sampson distance (px) of an essential-matrix inlier.
    pub ransac_threshold_px: f64,
    /// RANSAC iteration cap (adaptive below it).
    pub ransac_iterations: usize,
    /// Fewest essential inliers per pair.
    pub min_inliers: usize,
    /// Largest rotation (deg) between a pair's essential-matrix rotation and the prior's for
    /// the essential matrix to start the adjustment (beyond it the prior's relative pose does).
    pub max_prior_rotation_deg: f64,
    /// Reprojection error (px) above which a freshly triangulated observation is dropped.
    pub initial_gate_px: f64,
    /// Reprojection error (px) above which an observation is dropped after adjustment.
    pub outlier_px: f64,
    /// Huber knee of the bundle adjustment (px).
    pub huber_px: f64,
    /// Levenberg–Marquardt iterations per adjustment.
    pub ba_iterations: usize,
    /// Fewest tracks (points seen in ≥ 2 views).
    pub min_tracks: usize,
    /// The camera-bar distance between cam0's and cam2's centres (m); `None` takes it from the prior.
    pub baseline_m: Option<f64>,
    /// Ground-plane inlier distance (m).
    pub plane_inlier_m: f64,
    /// Ground-plane RANSAC samples.
    pub plane_iterations: usize,
    /// Fewest ground-plane inliers.
    pub min_plane_inliers: usize,
    /// Seed of both RANSACs (results are deterministic).
    pub seed: u64,
    /// Over several timesteps: after the first adjustment only the tracks within this
    /// distance (m) of the fitted ground plane are kept (`None`: all). Features on spears
    /// and leaves sit on silhouettes and thin edges that are not fixed 3D points and bias
    /// the rig's motion.
    pub ground_track_m: Option<f64>,
    /// Over several timesteps: after the adjustment, align each ground track's observations
    /// photometrically to its first (a 15 x 15 patch mapped through the ground plane) and
    /// adjust again; AKAZE's positions are about half a pixel off on these images.
    pub photometric_refinement: bool,
}

impl Default for OnlineCalibConfig {
    fn default() -> Self {
        Self {
            akaze: AkazeConfig { threshold: 0.0002, max_keypoints: 2000, ..AkazeConfig::default() },
            clahe_clip_limit: 2.0,
            clahe_tiles: 8,
            min_image_std: 2.0,
            min_features: 30,
            ratio: 0.8,
            guide_radius_px: Some(40.0),
            max_hamming_bits: 120,
            min_matches: 20,
            ransac_threshold_px: 1.0,
            ransac_iterations: 2000,
            min_inliers: 15,
            max_prior_rotation_deg: 5.0,
            initial_gate_px: 10.0,
            outlier_px: 2.0,
            huber_px: 1.0,
            ba_iterations: 30,
            min_tracks: 20,
            baseline_m: None,
            plane_inlier_m: 0.005,
            plane_iterations: 300,
            min_plane_inliers: 15,
            seed: 1,
            ground_track_m: Some(0.01),
            photometric_refinement: true,
        }
    }
}

/// Why a calibration update was not produced (the caller keeps its previous calibration).
#[derive(Debug, thiserror::Error)]
pub enum OnlineCalibError {
    /// A parameter is out of range.
    #[error("online calibration config: {0}")]
    Config(String),
    /// The prior does not have three cameras or an image does not match its camera.
    #[error("input: {0}")]
    Input(String),
    /// An image has no texture.
    #[error("camera {camera}: image is blank (grey-level std {std:.2})")]
    BlankImage {
        /// Camera index.
        camera: usize,
        /// Standard deviation of the grey levels.
        std: f64,
    },
    /// AKAZE failed.
    #[error("camera {camera}: {source}")]
    Features {
        /// Camera index.
        camera: usize,
        /// The detector's error.
        source: akaze::AkazeError,
    },
    /// Too few features in an image.
    #[error("camera {camera}: {found} features, need {required}")]
    TooFewFeatures {
        /// Camera index.
        camera: usize,
        /// Features found.
        found: usize,
        /// Minimum.
        required: usize,
    },
    /// Too few matches (or essential inliers) between two cameras.
    #[error("cameras {a}-{b}: {found} {what}, need {required}")]
    TooFewMatches {
        /// First camera.
        a: usize,
        /// Second camera.
        b: usize,
        /// "matches" or "essential inliers".
        what: &'static str,
        /// Count found.
        found: usize,
        /// Minimum.
        required: usize,
    },
    /// Too few tracks survive triangulation and gating.
    #[error("{found} tracks, need {required}")]
    TooFewTracks {
        /// Tracks.
        found: usize,
        /// Minimum.
        required: usize,
    },
    /// The bundle adjustment failed.
    #[error("bundle adjustment: {0}")]
    BundleAdjustment(String),
    /// No ground plane among the points.
    #[error("ground plane: {found} inliers, need {required}")]
    GroundPlane {
        /// Inliers.
        found: usize,
        /// Minimum.
        required: usize,
    },
    /// The refined poses do not form a valid calibration.
    #[error(transparent)]
    Calibration(#[from] CalibError),
}

/// Figures of one update (thesis table 4.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibReport {
    /// Views adjusted.
    pub views: usize,
    /// Tracks (3D points) adjusted.
    pub tracks: usize,
    /// Observations (2D residuals) adjusted.
    pub residuals: usize,
    /// Reprojection RMSE before adjustment (px).
    pub rmse_initial_px: f64,
    /// Reprojection RMSE after adjustment (px).
    pub rmse_final_px: f64,
    /// Wall time of the update (s).
    pub time_s: f64,
    /// AKAZE features per image.
    pub features_per_image: Vec<usize>,
    /// Cross-checked ratio-test matches per pair ([`PAIRS`] order).
    pub matches_per_pair: Vec<usize>,
    /// Essential-matrix inliers per pair.
    pub inliers_per_pair: Vec<usize>,
    /// Per pair, whether the essential matrix's relative pose started the adjustment
    /// (false: its rotation was more than `max_prior_rotation_deg` from the prior's, the
    /// planar ambiguity, and the prior's relative pose started it).
    pub essential_used_per_pair: Vec<bool>,
    /// Bundle-adjustment iterations (all passes).
    pub ba_iterations: usize,
    /// Ground-plane inliers.
    pub plane_inliers: usize,
    /// Scale applied to the adjusted reconstruction to match the known baseline.
    pub scale: f64,
    /// Consecutive timesteps adjusted together (`views` = 3 × `timesteps`).
    pub timesteps: usize,
    /// Observations moved by the photometric refinement (several timesteps only).
    pub refined_observations: usize,
}

/// Features of one image: distorted pixel positions, normalised undistorted coordinates
/// and descriptors.
struct Features {
    px: Vec<Point2<f64>>,
    desc: Vec<Descriptor>,
}

fn check_config(cfg: &OnlineCalibConfig) -> Result<(), OnlineCalibError> {
    cfg.akaze.validate().map_err(|e| OnlineCalibError::Config(e.to_string()))?;
    let positive = [
        ("clahe_clip_limit", cfg.clahe_clip_limit),
        ("ransac_threshold_px", cfg.ransac_threshold_px),
        ("initial_gate_px", cfg.initial_gate_px),
        ("outlier_px", cfg.outlier_px),
        ("huber_px", cfg.huber_px),
        ("plane_inlier_m", cfg.plane_inlier_m),
        ("max_prior_rotation_deg", cfg.max_prior_rotation_deg),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(OnlineCalibError::Config(format!("{name} = {v} must be finite and > 0")));
        }
    }
    if !(cfg.ratio > 0.0 && cfg.ratio <= 1.0) {
        return Err(OnlineCalibError::Config(format!("ratio = {} must be in (0, 1]", cfg.ratio)));
    }
    if cfg.clahe_tiles == 0 || cfg.ransac_iterations == 0 || cfg.plane_iterations == 0 {
        return Err(OnlineCalibError::Config("clahe_tiles, ransac_iterations and plane_iterations must be > 0".into()));
    }
    if cfg.min_inliers < 5 || cfg.min_tracks < 6 || cfg.min_plane_inliers < 3 {
        return Err(OnlineCalibError::Config("min_inliers >= 5, min_tracks >= 6, min_plane_inliers >= 3".into()));
    }
    if let Some(b) = cfg.baseline_m
        && !(b.is_finite() && b > 0.0)
    {
        return Err(OnlineCalibError::Config(format!("baseline_m = {b} must be finite and > 0")));
    }
    if let Some(g) = cfg.ground_track_m
        && !(g.is_finite() && g > 0.0)
    {
        return Err(OnlineCalibError::Config(format!("ground_track_m = {g} must be finite and > 0")));
    }
    if let Some(r) = cfg.guide_radius_px
        && !(r.is_finite() && r > 0.0)
    {
        return Err(OnlineCalibError::Config(format!("guide_radius_px = {r} must be finite and > 0")));
    }
    Ok(())
}

/// CLAHE (kornia-imgproc) of a grey image.
///
/// # Errors
/// [`OnlineCalibError::Input`] when kornia rejects the size or the parameters.
pub fn clahe(img: &GrayImage, clip_limit: f64, tiles: usize) -> Result<GrayImage, OnlineCalibError> {
    use kornia_image::{Image, ImageSize};
    let size = ImageSize { width: img.width() as usize, height: img.height() as usize };
    let bad = |e: kornia_image::ImageError| OnlineCalibError::Input(format!("CLAHE: {e}"));
    let src = Image::<u8, 1>::new(size, img.as_raw().clone()).map_err(bad)?;
    let mut dst = Image::<u8, 1>::from_size_val(size, 0).map_err(bad)?;
    kornia_imgproc::clahe::clahe(&src, &mut dst, clip_limit, (tiles, tiles)).map_err(bad)?;
    GrayImage::from_raw(img.width(), img.height(), dst.into_vec()).ok_or_else(|| OnlineCalibError::Input("CLAHE output size".into()))
}

fn grey_std(img: &GrayImage) -> f64 {
    let n = img.as_raw().len().max(1) as f64;
    let mean = img.as_raw().iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    (img.as_raw().iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n).sqrt()
}

/// Brute-force Hamming matches from `a` to `b` passing the ratio test and the cross-check
/// (b's best match in `a` is the same feature).
#[must_use]
pub fn match_descriptors(a: &[Descriptor], b: &[Descriptor], ratio: f32) -> Vec<(usize, usize)> {
    let best_two = |q: &Descriptor, set: &[Descriptor]| {
        let (mut i1, mut d1, mut d2) = (usize::MAX, u32::MAX, u32::MAX);
        for (i, d) in set.iter().enumerate() {
            let h = akaze::hamming(q, d);
            if h < d1 {
                (d2, d1, i1) = (d1, h, i);
            } else if h < d2 {
                d2 = h;
            }
        }
        (i1, d1, d2)
    };
    let back: Vec<usize> = b.iter().map(|q| best_two(q, a).0).collect();
    a.iter()
        .enumerate()
        .filter_map(|(i, q)| {
            let (j, d1, d2) = best_two(q, b);
            let passes = j != usize::MAX && (d2 == u32::MAX || (d1 as f32) < ratio * d2 as f32);
            (passes && back[j] == i).then_some((i, j))
        })
        .collect()
}

/// Where the prior expects the feature at pixel `q` of camera `from` in camera `to`: its
/// ray meets the nominal ground z = 0 and is projected (the scene is mostly ground).
#[must_use]
pub fn predict_via_ground(from: &Camera, to: &Camera, q: &Point2<f64>) -> Option<Point2<f64>> {
    let p = ground_point(from, q)?;
    to.project(&p).filter(|x| x.x >= 0.0 && x.y >= 0.0 && x.x < f64::from(to.width) && x.y < f64::from(to.height))
}

/// Where the ray of pixel `q` of `cam` meets the ground z = 0 of the rig frame (m), or
/// None when it does not point down.
fn ground_point(cam: &Camera, q: &Point2<f64>) -> Option<Vector3<f64>> {
    let n = normalise(cam, q);
    let m = &cam.rig_from_camera;
    let r = m.fixed_view::<3, 3>(0, 0);
    let c = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    let d = r * Vector3::new(n.x, n.y, 1.0);
    (d.z < -1e-9).then(|| c + d * (-c.z / d.z))
}

/// Predicted positions for guided matching: `a_in_b[i]` is where feature i of view a is
/// expected in view b, `b_in_a[j]` the converse; `a_px`, `b_px` the features' positions.
#[derive(Debug, Clone, Copy)]
pub struct Guide<'a> {
    /// Predictions of a's features in b (px).
    pub a_in_b: &'a [Option<Point2<f64>>],
    /// Predictions of b's features in a (px).
    pub b_in_a: &'a [Option<Point2<f64>>],
    /// a's feature positions (px).
    pub a_px: &'a [Point2<f64>],
    /// b's feature positions (px).
    pub b_px: &'a [Point2<f64>],
    /// Search radius (px).
    pub radius_px: f64,
}

/// Features bucketed on a grid of `cell_px` cells for radius queries.
struct Buckets {
    cell_px: f64,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<usize>>,
}

impl Buckets {
    fn new(px: &[Point2<f64>], cell_px: f64) -> Self {
        let max_x = px.iter().map(|p| p.x).fold(0.0, f64::max);
        let max_y = px.iter().map(|p| p.y).fold(0.0, f64::max);
        let cols = (max_x / cell_px) as usize + 1;
        let rows = (max_y / cell_px) as usize + 1;
        let mut cells = vec![Vec::new(); cols * rows];
        for (i, p) in px.iter().enumerate() {
            if p.x >= 0.0 && p.y >= 0.0 {
                cells[(p.y / cell_px) as usize * cols + (p.x / cell_px) as usize].push(i);
            }
        }
        Self { cell_px, cols, rows, cells }
    }

    /// Indices of the features within `radius` of `q`.
    fn near<'s>(&'s self, px: &'s [Point2<f64>], q: Point2<f64>, radius: f64) -> impl Iterator<Item = usize> + 's {
        let lo = |v: f64| ((v - radius) / self.cell_px).floor().max(0.0) as usize;
        let (c0, r0) = (lo(q.x), lo(q.y));
        let c1 = (((q.x + radius) / self.cell_px).floor().max(0.0) as usize).min(self.cols - 1);
        let r1 = (((q.y + radius) / self.cell_px).floor().max(0.0) as usize).min(self.rows - 1);
        (r0..=r1)
            .flat_map(move |r| (c0..=c1).map(move |c| r * self.cols + c))
            .filter(|&k| k < self.cells.len())
            .flat_map(move |k| self.cells[k].iter().copied())
            .filter(move |&j| (px[j] - q).norm_squared() <= radius * radius)
    }
}

/// Guided Hamming matching: each feature is compared only with the other view's features
/// within [`Guide::radius_px`] of its predicted position; the best passes the ratio test
/// against the second best in that radius (or, alone there, `max_hamming_bits`), and
/// the match is kept when it is mutual (the same pair wins in both directions).
#[must_use]
pub fn match_guided(a: &[Descriptor], b: &[Descriptor], guide: &Guide<'_>, ratio: f32, max_hamming_bits: u32) -> Vec<(usize, usize)> {
    let radius = guide.radius_px;
    let best = |q: &Descriptor, pred: Option<Point2<f64>>, set: &[Descriptor], px: &[Point2<f64>], buckets: &Buckets| {
        let pred = pred?;
        let (mut i1, mut d1, mut d2) = (usize::MAX, u32::MAX, u32::MAX);
        for j in buckets.near(px, pred, radius) {
            let h = akaze::hamming(q, &set[j]);
            if h < d1 {
                (d2, d1, i1) = (d1, h, j);
            } else if h < d2 {
                d2 = h;
            }
        }
        let passes = i1 != usize::MAX && d1 <= max_hamming_bits && (d2 == u32::MAX || (d1 as f32) < ratio * d2 as f32);
        passes.then_some(i1)
    };
    let cell = radius.max(8.0);
    let (ba, bb) = (Buckets::new(guide.a_px, cell), Buckets::new(guide.b_px, cell));
    let back: Vec<Option<usize>> =
        b.iter().enumerate().map(|(j, q)| best(q, guide.b_in_a.get(j).copied().flatten(), a, guide.a_px, &ba)).collect();
    a.iter()
        .enumerate()
        .filter_map(|(i, q)| {
            let j = best(q, guide.a_in_b.get(i).copied().flatten(), b, guide.b_px, &bb)?;
            (back[j] == Some(i)).then_some((i, j))
        })
        .collect()
}

/// Keypoints and matches of one timestep (steps 1 and 2 of Algorithm 1).
#[derive(Debug, Clone, PartialEq)]
pub struct Correspondences {
    /// Distorted keypoint positions per camera (px).
    pub px: [Vec<Point2<f64>>; 3],
    /// Index pairs per camera pair ([`PAIRS`] order).
    pub matches: [Vec<(usize, usize)>; 3],
}

/// Steps 1 and 2: CLAHE, AKAZE and (guided or brute-force) matching of the three images.
///
/// # Errors
/// [`OnlineCalibError::Input`] (sizes), [`OnlineCalibError::BlankImage`],
/// [`OnlineCalibError::Features`], [`OnlineCalibError::TooFewFeatures`], [`OnlineCalibError::Config`].
pub fn correspondences(images: [&GrayImage; 3], prior: &Calibration, cfg: &OnlineCalibConfig) -> Result<Correspondences, OnlineCalibError> {
    check_config(cfg)?;
    check_prior(prior)?;
    let feats = detect(images, prior, cfg)?;
    let matches = spatial_matches(&feats, prior, cfg);
    let [f0, f1, f2] = feats;
    Ok(Correspondences { px: [f0.px, f1.px, f2.px], matches })
}

/// Step 1 for one timestep: size and blank checks, CLAHE and AKAZE of each image (the
/// three in parallel; the error reported is the lowest camera's).
fn detect(images: [&GrayImage; 3], prior: &Calibration, cfg: &OnlineCalibConfig) -> Result<[Features; 3], OnlineCalibError> {
    use rayon::prelude::*;
    let results: Vec<Result<Features, OnlineCalibError>> =
        images.par_iter().enumerate().map(|(i, img)| detect_one(i, img, &prior.cameras[i], cfg)).collect();
    let feats = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    feats.try_into().map_err(|_| OnlineCalibError::Input("three images".into()))
}

/// Step 1 for camera `i`'s image.
fn detect_one(i: usize, img: &GrayImage, cam: &Camera, cfg: &OnlineCalibConfig) -> Result<Features, OnlineCalibError> {
    if (img.width(), img.height()) != (cam.width, cam.height) {
        return Err(OnlineCalibError::Input(format!(
            "image {i} is {}x{}, camera {} is {}x{}",
            img.width(),
            img.height(),
            cam.name,
            cam.width,
            cam.height
        )));
    }
    let std = grey_std(img);
    if std < cfg.min_image_std {
        return Err(OnlineCalibError::BlankImage { camera: i, std });
    }
    let eq = clahe(img, cfg.clahe_clip_limit, cfg.clahe_tiles)?;
    let (kps, desc) = akaze::detect_and_describe(&eq, &cfg.akaze).map_err(|source| OnlineCalibError::Features { camera: i, source })?;
    if kps.len() < cfg.min_features {
        return Err(OnlineCalibError::TooFewFeatures { camera: i, found: kps.len(), required: cfg.min_features });
    }
    let px = kps.iter().map(|k| Point2::new(f64::from(k.x_px), f64::from(k.y_px))).collect();
    Ok(Features { px, desc })
}

/// Step 2 for one timestep: the matches of each of [`PAIRS`], guided by the prior's ground
/// prediction or brute force.
fn spatial_matches(feats: &[Features; 3], prior: &Calibration, cfg: &OnlineCalibConfig) -> [Vec<(usize, usize)>; 3] {
    PAIRS.map(|(a, b)| match cfg.guide_radius_px {
        Some(radius_px) => {
            let (ca, cb) = (&prior.cameras[a], &prior.cameras[b]);
            let ab: Vec<Option<Point2<f64>>> = feats[a].px.iter().map(|q| predict_via_ground(ca, cb, q)).collect();
            let ba: Vec<Option<Point2<f64>>> = feats[b].px.iter().map(|q| predict_via_ground(cb, ca, q)).collect();
            let guide = Guide { a_in_b: &ab, b_in_a: &ba, a_px: &feats[a].px, b_px: &feats[b].px, radius_px };
            match_guided(&feats[a].desc, &feats[b].desc, &guide, cfg.ratio, cfg.max_hamming_bits)
        }
        None => match_descriptors(&feats[a].desc, &feats[b].desc, cfg.ratio),
    })
}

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
    let spatial: Vec<[Vec<(usize, usize)>; 3]> = feats.iter().map(|f| spatial_matches(f, prior, cfg)).collect();

    // The first timestep alone starts the mounts (world = its rig ground frame).
    let px0: [Vec<Point2<f64>>; 3] = [feats[0][0].px.clone(), feats[0][1].px.clone(), feats[0][2].px.clone()];
    let (calib0, report0) = calibrate_from_matches(&px0, &spatial[0], prior, cfg)?;
    let cams = &calib0.cameras;
    let mut mounts = cam_from_rig(&calib0);

    // Temporal matches per camera and the planar rig motion along the ground they imply
    // (pitch, roll and heave start at zero; the adjustment finds them).
    let nk = frames.len();
    let mut motions = vec![CamFromWorld { r: Matrix3::identity(), t: Vector3::zeros() }; nk];
    let mut temporal: Vec<[Vec<(usize, usize)>; 3]> = Vec::with_capacity(nk - 1);
    for k in 1..nk {
        let per_cam: [Vec<(usize, usize)>; 3] = [0, 1, 2].map(|c| temporal_matches(&feats[k - 1][c], &feats[k][c], cfg));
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

    // Tracks over all views (view 3k + c).
    let nv = 3 * nk;
    let view_cams: Vec<Camera> = (0..nv).map(|v| cams[v % 3].clone()).collect();
    let norm: Vec<Vec<Vector2<f64>>> =
        (0..nv).map(|v| feats[v / 3][v % 3].px.iter().map(|p| normalise(&cams[v % 3], p)).collect()).collect();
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
    let view_poses = |mounts: &[CamFromWorld], motions: &[CamFromWorld]| -> Vec<CamFromWorld> {
        (0..nv).map(|v| rig_ba::view_pose(&mounts[v % 3], &motions[v / 3])).collect()
    };
    let initial_poses = view_poses(&mounts, &motions);
    let mut tracks = build_tracks(&norm, &edges, &view_cams, &initial_poses, cfg.initial_gate_px);
    if tracks.len() < cfg.min_tracks {
        return Err(OnlineCalibError::TooFewTracks { found: tracks.len(), required: cfg.min_tracks });
    }
    let (rmse_initial_px, _) = rmse_px(&view_cams, &initial_poses, &tracks);

    // Rig bundle adjustment, outlier removal, once more.
    let mean_f = cams.iter().map(|c| 0.5 * (c.k[(0, 0)] + c.k[(1, 1)])).sum::<f64>() / 3.0;
    let params = rig_ba::RigBaParams { huber: cfg.huber_px / mean_f, max_iterations: cfg.ba_iterations, cost_tolerance: 1e-10 };
    let mut ba_iterations = 0;
    let mut refined_observations = 0;
    for round in 0..2 {
        if round == 1 {
            // Photometric refinement of the ground tracks' observations, then adjust again.
            if !cfg.photometric_refinement {
                break;
            }
            let Some(plane) = tracks_plane(&tracks, cfg) else { break };
            let n = plane.normal();
            let images: Vec<&GrayImage> = (0..nv).map(|v| frames[v / 3][v % 3]).collect();
            refined_observations =
                refine::refine_ground_observations(&mut tracks, &images, &view_cams, &view_poses(&mounts, &motions), &n, plane.c * n.z);
        }
        for pass in 0..3 {
            let mut points: Vec<Vector3<f64>> = tracks.iter().map(|t| t.point).collect();
            let obs: Vec<rig_ba::RigObservation> = tracks
                .iter()
                .enumerate()
                .flat_map(|(p, t)| {
                    t.obs.iter().map(move |(v, x)| rig_ba::RigObservation { camera: v % 3, timestep: v / 3, point: p, x: *x })
                })
                .collect();
            ba_iterations +=
                rig_ba::adjust(&mut mounts, &mut motions, &mut points, &obs, &params).map_err(OnlineCalibError::BundleAdjustment)?;
            for (t, p) in tracks.iter_mut().zip(points) {
                t.point = p;
            }
            let before: usize = tracks.iter().map(|t| t.obs.len()).sum();
            drop_outliers(&mut tracks, &view_cams, &view_poses(&mounts, &motions), cfg.outlier_px);
            if let Some(max_m) = cfg.ground_track_m
                && pass == 0
                && round == 0
            {
                // Only the ground: spear silhouettes and leaf edges are not fixed 3D points.
                if let Some(plane) = tracks_plane(&tracks, cfg) {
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
    let poses = view_poses(&mounts, &motions);
    let (rmse_final_px, residuals) = rmse_px(&view_cams, &poses, &tracks);
    if !(rmse_initial_px.is_finite() && rmse_final_px.is_finite()) {
        return Err(OnlineCalibError::BundleAdjustment(format!("non-finite RMSE {rmse_initial_px} -> {rmse_final_px} px")));
    }
    let points: Vec<Vector3<f64>> = tracks.iter().map(|t| t.point).collect();
    let prior_poses = cam_from_rig(prior);
    let last = &poses[3 * (nk - 1)..];
    let (calibration, scale, plane_inliers) = to_ground_frame(cams, last, &points, &prior_poses, cfg)?;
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

/// Camera-from-rig poses of a calibration's cameras.
fn cam_from_rig(calib: &Calibration) -> Vec<CamFromWorld> {
    calib.cameras.iter().map(|c| CamFromWorld::from_world_from_camera(&c.rig_from_camera)).collect()
}

/// The ground plane (RANSAC, then least squares) through the tracks' points.
fn tracks_plane(tracks: &[Track], cfg: &OnlineCalibConfig) -> Option<PlaneFit> {
    let points: Vec<Vector3<f64>> = tracks.iter().map(|t| t.point).collect();
    geometry::fit_ground_plane(&points, cfg.plane_inlier_m, cfg.plane_iterations, cfg.seed)
}

/// The median (upper middle) of a non-empty list.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Matches of one camera's features between consecutive timesteps: brute force among
/// the strongest 300 of each, the median image flow of those matches, then guided matching
/// of every feature around its position moved by that flow (within
/// [`OnlineCalibConfig::guide_radius_px`], 40 px when brute force is configured).
fn temporal_matches(a: &Features, b: &Features, cfg: &OnlineCalibConfig) -> Vec<(usize, usize)> {
    let (na, nb) = (a.px.len().min(300), b.px.len().min(300));
    let coarse = match_descriptors(&a.desc[..na], &b.desc[..nb], cfg.ratio);
    if coarse.is_empty() {
        return Vec::new();
    }
    let flow = Vector2::new(
        median(coarse.iter().map(|&(i, j)| b.px[j].x - a.px[i].x).collect()),
        median(coarse.iter().map(|&(i, j)| b.px[j].y - a.px[i].y).collect()),
    );
    let ab: Vec<Option<Point2<f64>>> = a.px.iter().map(|p| Some(p + flow)).collect();
    let ba: Vec<Option<Point2<f64>>> = b.px.iter().map(|p| Some(p - flow)).collect();
    let guide = Guide { a_in_b: &ab, b_in_a: &ba, a_px: &a.px, b_px: &b.px, radius_px: cfg.guide_radius_px.unwrap_or(40.0) };
    match_guided(&a.desc, &b.desc, &guide, cfg.ratio, cfg.max_hamming_bits)
}

/// The planar rig motion (yaw about z, x-y shift; rig at k from rig at k − 1) taking ground
/// points `from` onto `to` (m): the points moving within 10 mm of the median shift (ground,
/// not spears), fitted in least squares. None below 8 such points.
fn planar_motion(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> Option<CamFromWorld> {
    if from.len() < 8 {
        return None;
    }
    let shift = Vector2::new(
        median(from.iter().zip(to).map(|(a, b)| b.x - a.x).collect()),
        median(from.iter().zip(to).map(|(a, b)| b.y - a.y).collect()),
    );
    let (f, t): (Vec<Vector2<f64>>, Vec<Vector2<f64>>) =
        from.iter().zip(to).filter(|(a, b)| (*b - *a - shift).norm() < 0.01).map(|(a, b)| (*a, *b)).unzip();
    if f.len() < 8 {
        return None;
    }
    let (yaw, t_xy) = geometry::fit_yaw_shift(&f, &t);
    let r = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner();
    (yaw.is_finite() && t_xy.iter().all(|v| v.is_finite())).then_some(CamFromWorld { r, t: Vector3::new(t_xy.x, t_xy.y, 0.0) })
}

fn check_prior(prior: &Calibration) -> Result<(), OnlineCalibError> {
    if prior.cameras.len() != 3 {
        return Err(OnlineCalibError::Input(format!("the prior has {} cameras, the calibration needs 3", prior.cameras.len())));
    }
    Ok(())
}

fn normalise(cam: &Camera, p: &Point2<f64>) -> Vector2<f64> {
    let k = &cam.k;
    let y = (p.y - k[(1, 2)]) / k[(1, 1)];
    let x = (p.x - k[(0, 2)] - k[(0, 1)] * y) / k[(0, 0)];
    let (xu, yu) = geometry::undistort_normalised(&cam.distortion, x, y);
    Vector2::new(xu, yu)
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

/// Pixel-scaled squared error of one observation (px²): the normalised residual times fx, fy.
fn sq_err_px(cam: &Camera, pose: &CamFromWorld, p: &Vector3<f64>, x: &Vector2<f64>) -> Option<f64> {
    geometry::residual(pose, p, x).map(|r| (r.x * cam.k[(0, 0)]).powi(2) + (r.y * cam.k[(1, 1)]).powi(2))
}

/// Matches between two views: (view a, view b, feature index pairs).
type MatchEdge<'a> = (usize, usize, &'a [(usize, usize)]);

struct Track {
    point: Vector3<f64>,
    obs: Vec<(usize, Vector2<f64>)>,
}

fn rmse_px(cams: &[Camera], poses: &[CamFromWorld], tracks: &[Track]) -> (f64, usize) {
    let (mut se, mut n) = (0.0, 0usize);
    for t in tracks {
        for (c, x) in &t.obs {
            if let Some(e) = sq_err_px(&cams[*c], &poses[*c], &t.point, x) {
                se += e;
                n += 1;
            }
        }
    }
    ((se / n.max(1) as f64).sqrt(), n)
}

/// Drops the observations reprojecting beyond `limit_px` (`cams[view]` scales the error to
/// pixels), then the tracks left with fewer than two.
fn drop_outliers(tracks: &mut Vec<Track>, cams: &[Camera], poses: &[CamFromWorld], limit_px: f64) {
    let limit_sq = limit_px * limit_px;
    for t in tracks.iter_mut() {
        let point = t.point;
        t.obs.retain(|(v, x)| sq_err_px(&cams[*v], &poses[*v], &point, x).is_some_and(|e| e <= limit_sq));
    }
    tracks.retain(|t| t.obs.len() >= 2);
}

/// Tracks: the connected components of the matches `edges` (view a, view b, index pairs)
/// over the features `norm` of every view (normalised coordinates), keeping the components
/// with at most one feature per view and at least two views, triangulated by DLT with the
/// views' `poses` and kept when every observation reprojects within `gate_px`
/// (`cams[view]` scales the error to pixels).
fn build_tracks(norm: &[Vec<Vector2<f64>>], edges: &[MatchEdge<'_>], cams: &[Camera], poses: &[CamFromWorld], gate_px: f64) -> Vec<Track> {
    let mut offset = Vec::with_capacity(norm.len() + 1);
    offset.push(0usize);
    for v in norm {
        offset.push(offset[offset.len() - 1] + v.len());
    }
    let total = offset[norm.len()];
    let mut parent: Vec<usize> = (0..total).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for &(a, b, pairs) in edges {
        for &(i, j) in pairs {
            let (ra, rb) = (find(&mut parent, offset[a] + i), find(&mut parent, offset[b] + j));
            parent[ra] = rb;
        }
    }
    let mut members: std::collections::BTreeMap<usize, Vec<usize>> = std::collections::BTreeMap::new();
    for n in 0..total {
        let r = find(&mut parent, n);
        members.entry(r).or_default().push(n);
    }
    let view_of = |n: usize| offset.partition_point(|&o| o <= n) - 1;
    let gate_sq = gate_px * gate_px;
    let mut tracks = Vec::new();
    let mut seen = vec![false; norm.len()];
    for nodes in members.values() {
        if nodes.len() < 2 {
            continue;
        }
        seen.iter_mut().for_each(|s| *s = false);
        if nodes.iter().any(|&n| std::mem::replace(&mut seen[view_of(n)], true)) {
            continue; // two features of one view: an inconsistent track
        }
        let obs: Vec<(usize, Vector2<f64>)> = nodes.iter().map(|&n| (view_of(n), norm[view_of(n)][n - offset[view_of(n)]])).collect();
        let Some(point) = geometry::triangulate(poses, &obs) else { continue };
        let ok = obs.iter().all(|(v, x)| sq_err_px(&cams[*v], &poses[*v], &point, x).is_some_and(|e| e < gate_sq));
        if ok {
            tracks.push(Track { point, obs });
        }
    }
    tracks
}

/// The chain from step 3 on, for features already detected and matched: `px` are the
/// (distorted) keypoint positions of each camera, `matches` the index pairs of each of
/// [`PAIRS`]. [`calibrate`] calls it after AKAZE and matching; it also serves synthetic
/// correspondences.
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
        let m = &matches[p];
        if m.len() < cfg.min_matches {
            return Err(OnlineCalibError::TooFewMatches { a, b, what: "matches", found: m.len(), required: cfg.min_matches });
        }
        // Undistorted pixels: K times the normalised coordinates.
        let upx = |c: usize, x: &Vector2<f64>| {
            let h = cams[c].k * Vector3::new(x.x, x.y, 1.0);
            Vec2F64::new(h.x / h.z, h.y / h.z)
        };
        let x1: Vec<Vec2F64> = m.iter().map(|&(i, _)| upx(a, &norm[a][i])).collect();
        let x2: Vec<Vec2F64> = m.iter().map(|&(_, j)| upx(b, &norm[b][j])).collect();
        let params = RansacParams {
            max_iterations: cfg.ransac_iterations,
            threshold: cfg.ransac_threshold_px,
            min_inliers: cfg.min_inliers,
            random_seed: Some(cfg.seed),
            refit: false,
        };
        let fit = kornia_3d::pose::ransac_essential_5pt(&x1, &x2, &to_kornia_mat(&cams[a].k), &to_kornia_mat(&cams[b].k), &params)
            .map_err(|_| OnlineCalibError::TooFewMatches { a, b, what: "essential inliers", found: 0, required: cfg.min_inliers })?;
        inliers[p] = m.iter().zip(&fit.inliers).filter(|(_, ok)| **ok).map(|(ij, _)| *ij).collect();
        if inliers[p].len() < cfg.min_inliers {
            return Err(OnlineCalibError::TooFewMatches {
                a,
                b,
                what: "essential inliers",
                found: inliers[p].len(),
                required: cfg.min_inliers,
            });
        }
        let cands = kornia_3d::pose::decompose_essential(&fit.model).ok_or(OnlineCalibError::TooFewMatches {
            a,
            b,
            what: "essential inliers",
            found: 0,
            required: cfg.min_inliers,
        })?;
        let cands: [(Matrix3<f64>, Vector3<f64>); 4] = cands.map(|(r, t)| (from_kornia_mat(&r), Vector3::new(t.x, t.y, t.z)));
        let n1: Vec<Vector2<f64>> = inliers[p].iter().map(|&(i, _)| norm[a][i]).collect();
        let n2: Vec<Vector2<f64>> = inliers[p].iter().map(|&(_, j)| norm[b][j]).collect();
        let (r, t, _) = geometry::select_by_cheirality(&cands, &n1, &n2);
        let r_prior = prior_poses[b].r * prior_poses[a].r.transpose();
        let rotation_deg = geometry::rotation_angle_rad(&(r * r_prior.transpose())).to_degrees();
        // A mostly planar scene leaves the 5-point solution two-fold ambiguous (the twisted
        // pair of a homography): a rotation far from the prior's is that ambiguity, and the
        // prior's relative pose starts the adjustment instead (the inliers still hold).
        essential_used[p] = rotation_deg <= cfg.max_prior_rotation_deg;
        relative[p] = if essential_used[p] {
            (geometry::nearest_rotation(&r), t.normalize())
        } else {
            let t_prior = prior_poses[b].t - r_prior * prior_poses[a].t;
            (r_prior, t_prior.normalize())
        };
    }

    // Initial poses: cam0 from the prior, cam1 and cam2 from the essential matrices with
    // the prior's baseline lengths.
    let mut poses = prior_poses.clone();
    for (p, b) in [(0usize, 1usize), (2, 2)] {
        let (r, t_dir) = relative[p];
        let t_prior = prior_poses[b].t - prior_poses[b].r * prior_poses[0].r.transpose() * prior_poses[0].t;
        poses[b] = CamFromWorld { r: r * poses[0].r, t: r * poses[0].t + t_dir * t_prior.norm() };
    }

    // Step 4: tracks = connected components of the inlier matches, one feature per view.
    let edges: Vec<MatchEdge<'_>> = PAIRS.iter().zip(&inliers).map(|(&(a, b), m)| (a, b, m.as_slice())).collect();
    let tracks = build_tracks(&norm, &edges, cams, &poses, cfg.initial_gate_px);
    if tracks.len() < cfg.min_tracks {
        return Err(OnlineCalibError::TooFewTracks { found: tracks.len(), required: cfg.min_tracks });
    }
    let mut tracks = tracks;
    let (rmse_initial_px, _) = rmse_px(cams, &poses, &tracks);

    // Step 5: bundle adjustment, outlier removal, once more.
    let mean_f = cams.iter().map(|c| 0.5 * (c.k[(0, 0)] + c.k[(1, 1)])).sum::<f64>() / 3.0;
    let mut ba_iterations = 0;
    for pass in 0..3 {
        ba_iterations += bundle_adjust(&mut poses, &mut tracks, cfg, mean_f)?;
        let before: usize = tracks.iter().map(|t| t.obs.len()).sum();
        drop_outliers(&mut tracks, cams, &poses, cfg.outlier_px);
        let after: usize = tracks.iter().map(|t| t.obs.len()).sum();
        if tracks.len() < cfg.min_tracks {
            return Err(OnlineCalibError::TooFewTracks { found: tracks.len(), required: cfg.min_tracks });
        }
        if after == before || pass == 2 {
            break;
        }
    }
    let (rmse_final_px, residuals) = rmse_px(cams, &poses, &tracks);

    if !(rmse_initial_px.is_finite() && rmse_final_px.is_finite()) {
        return Err(OnlineCalibError::BundleAdjustment(format!("non-finite RMSE {rmse_initial_px} -> {rmse_final_px} px")));
    }
    let points: Vec<Vector3<f64>> = tracks.iter().map(|t| t.point).collect();
    let (calibration, scale, plane_inliers) = to_ground_frame(cams, &poses, &points, &prior_poses, cfg)?;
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

/// Step 6: the monocular scale from the bar baseline (about cam0's centre), the ground
/// plane of `points` (world), T_G, and yaw and horizontal origin from the prior: the
/// cameras `poses` (camera from world) as a calibration in the rig ground frame, with the
/// scale applied and the plane's inlier count.
fn to_ground_frame(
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
    Ok((Calibration { cameras: out }, scale, plane.inliers))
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

/// Differences between two calibrations of the same rig, in the quantities Algorithm 1 is
/// scored on (DESIGN §5.1): the largest over camera pairs of the relative rotation (deg)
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
    Ok(Calibration { cameras })
}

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
    Ok(Calibration { cameras })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::calib::Distortion;

    #[test]
    fn the_mean_of_noisy_calibrations_is_closer_to_the_truth_than_each() {
        let truth = Calibration::nominal(1024, 768).unwrap();
        let noisy: Vec<Calibration> = (1..=16u64).map(|seed| perturb(&truth, 0.5f64.to_radians(), 0.005, seed).unwrap()).collect();
        let single = pose_errors(&noisy[0], &truth);
        let mean = pose_errors(&mean_calibration(&noisy).unwrap(), &truth);
        // 16 independent perturbations of fixed size in random directions: about 1/4 of it.
        assert!(mean.relative_rotation_deg < 0.5 * single.relative_rotation_deg, "{single:?} -> {mean:?}");
        assert!(mean.relative_translation_m < 0.5 * single.relative_translation_m, "{single:?} -> {mean:?}");
        assert!(mean.normal_deg < 0.5 * single.normal_deg, "{single:?} -> {mean:?}");
        // The mean of one calibration is itself; of none, an error.
        let one = mean_calibration(std::slice::from_ref(&truth)).unwrap();
        for (a, b) in one.cameras.iter().zip(&truth.cameras) {
            assert!((a.rig_from_camera - b.rig_from_camera).abs().max() < 1e-12);
        }
        assert!(matches!(mean_calibration(&[]), Err(OnlineCalibError::Input(_))));
    }

    /// The nominal rig with a mildly distorting lens on each camera.
    fn rig() -> Calibration {
        let mut c = Calibration::nominal(1024, 768).unwrap();
        for cam in &mut c.cameras {
            cam.distortion = Distortion { k1: -0.08, k2: 0.02, p1: 0.0005, p2: -0.0003, k3: 0.0 };
        }
        c
    }

    /// Ground points on z = 0 and "spear" points above it, projected into the three views.
    fn synthetic(truth: &Calibration) -> (Correspondences, usize) {
        let mut rng = geometry::XorShift(99);
        let mut pts = Vec::new();
        for i in 0..500 {
            let x = 0.15 + rng.below(10_000) as f64 / 10_000.0 * 0.8;
            let y = -0.5 + rng.below(10_000) as f64 / 10_000.0;
            let z = if i % 10 == 0 { 0.03 + rng.below(100) as f64 / 100.0 * 0.2 } else { 0.0 };
            pts.push(Vector3::new(x, y, z));
        }
        let mut px: [Vec<Point2<f64>>; 3] = Default::default();
        let mut ids: [Vec<usize>; 3] = Default::default();
        for (c, cam) in truth.cameras.iter().enumerate() {
            for (i, p) in pts.iter().enumerate() {
                if let Some(q) = cam.project(p)
                    && q.x > 5.0
                    && q.y > 5.0
                    && q.x < f64::from(cam.width) - 5.0
                    && q.y < f64::from(cam.height) - 5.0
                {
                    px[c].push(q);
                    ids[c].push(i);
                }
            }
        }
        let mut matches: [Vec<(usize, usize)>; 3] = Default::default();
        for (p, &(a, b)) in PAIRS.iter().enumerate() {
            for (ia, id) in ids[a].iter().enumerate() {
                if let Some(ib) = ids[b].iter().position(|j| j == id) {
                    matches[p].push((ia, ib));
                }
            }
        }
        (Correspondences { px, matches }, pts.len())
    }

    #[test]
    fn synthetic_three_views_recover_the_true_poses_exactly() {
        let truth = rig();
        let (Correspondences { px, matches }, _) = synthetic(&truth);
        let prior = perturb(&truth, 1f64.to_radians(), 0.01, 5).unwrap();
        let before = pose_errors(&prior, &truth);
        let cfg = OnlineCalibConfig {
            baseline_m: Some((truth.cameras[2].centre_m() - truth.cameras[0].centre_m()).norm()),
            ..OnlineCalibConfig::default()
        };
        let (est, report) = calibrate_from_matches(&px, &matches, &prior, &cfg).unwrap();
        let e = pose_errors(&est, &truth);
        println!("prior {before:?}\nestimate {e:?}\n{report:?}");
        assert!(before.relative_rotation_deg > 0.5, "the prior is perturbed");
        assert!(e.relative_rotation_deg < 1e-4, "{e:?}");
        assert!(e.relative_translation_m < 1e-6, "{e:?}");
        assert!(e.height_m < 1e-6, "{e:?}");
        assert!(e.normal_deg < 1e-4, "{e:?}");
        assert!(report.rmse_final_px < 1e-3, "{report:?}");
        assert!(report.rmse_initial_px >= report.rmse_final_px);
        assert_eq!(report.views, 3);
        assert!(report.tracks > 200);
    }

    /// Keypoint noise of σ = 0.1 px (sum of 12 uniforms) and half the matches of each pair:
    /// the estimate stays inside the bounds. The errors grow faster than the noise:
    /// at σ = 0.5 px the same test measures 0.30 deg, 2.1 mm, 5.2 mm, 0.23 deg, which is the
    /// size of the errors on rendered soil (one timestep, ~250 tracks).
    #[test]
    fn synthetic_noise_of_a_tenth_of_a_pixel_stays_inside_the_bounds() {
        let truth = rig();
        let (Correspondences { mut px, mut matches }, _) = synthetic(&truth);
        let mut rng = geometry::XorShift(1234);
        let sigma = 0.1;
        let mut gauss = || (0..12).map(|_| rng.below(1_000_001) as f64 / 1e6).sum::<f64>() - 6.0;
        for view in &mut px {
            for q in view.iter_mut() {
                q.x += sigma * gauss();
                q.y += sigma * gauss();
            }
        }
        for (p, m) in matches.iter_mut().enumerate() {
            let keep = m.len() / 2;
            m.truncate(keep.max(if p == 2 { 60 } else { 120 }).min(m.len()));
        }
        let prior = perturb(&truth, 1f64.to_radians(), 0.01, 5).unwrap();
        let cfg = OnlineCalibConfig {
            baseline_m: Some((truth.cameras[2].centre_m() - truth.cameras[0].centre_m()).norm()),
            ..OnlineCalibConfig::default()
        };
        let (est, report) = calibrate_from_matches(&px, &matches, &prior, &cfg).unwrap();
        let e = pose_errors(&est, &truth);
        println!("noisy estimate {e:?}\n{report:?}");
        assert!(e.relative_rotation_deg < 0.1, "{e:?}");
        assert!(e.relative_translation_m < 0.002, "{e:?}");
        assert!(e.height_m < 0.002, "{e:?}");
        assert!(e.normal_deg < 0.1, "{e:?}");
        assert!(report.rmse_final_px < 0.2, "{report:?}");
    }

    #[test]
    fn too_few_matches_is_a_typed_error() {
        let truth = rig();
        let (Correspondences { px, mut matches }, _) = synthetic(&truth);
        matches[1].truncate(5);
        let err = calibrate_from_matches(&px, &matches, &truth, &OnlineCalibConfig::default()).unwrap_err();
        assert!(matches!(err, OnlineCalibError::TooFewMatches { a: 1, b: 2, .. }), "{err}");
    }

    #[test]
    fn blank_images_are_a_typed_error() {
        let truth = rig();
        let img = GrayImage::from_pixel(1024, 768, image::Luma([90]));
        let err = calibrate([&img, &img, &img], &truth, &OnlineCalibConfig::default()).unwrap_err();
        assert!(matches!(err, OnlineCalibError::BlankImage { camera: 0, .. }), "{err}");
    }

    #[test]
    fn a_sequence_needs_a_timestep_and_reports_the_first_blank_camera() {
        let truth = rig();
        let err = calibrate_sequence(&[], &truth, &OnlineCalibConfig::default()).unwrap_err();
        assert!(matches!(err, OnlineCalibError::Input(_)), "{err}");
        let blank = GrayImage::from_pixel(1024, 768, image::Luma([90]));
        let err =
            calibrate_sequence(&[[&blank, &blank, &blank], [&blank, &blank, &blank]], &truth, &OnlineCalibConfig::default()).unwrap_err();
        assert!(matches!(err, OnlineCalibError::BlankImage { camera: 0, .. }), "{err}");
    }

    /// Ground points moved by a known yaw and shift, a fifth of them (spears, mismatches)
    /// moved elsewhere: the planar motion is the known one.
    #[test]
    fn planar_motion_recovers_the_ground_motion_despite_outliers() {
        let (yaw, shift) = (0.004f64, Vector2::new(-0.0333, 0.0008));
        let (s, c) = yaw.sin_cos();
        let mut from = Vec::new();
        let mut to = Vec::new();
        for i in 0..200 {
            let p = Vector2::new(-0.3 + 0.003 * f64::from(i), 0.2 * (f64::from(i) * 0.7).sin());
            let q = Vector2::new(c * p.x - s * p.y, s * p.x + c * p.y) + shift;
            from.push(p);
            to.push(if i % 5 == 0 { q + Vector2::new(0.02 + 0.001 * f64::from(i % 7), -0.015) } else { q });
        }
        let m = planar_motion(&from, &to).unwrap();
        let got_yaw = m.r[(1, 0)].atan2(m.r[(0, 0)]);
        assert!((got_yaw - yaw).abs() < 1e-9, "{got_yaw}");
        assert!((m.t.xy() - shift).norm() < 1e-9 && m.t.z == 0.0, "{}", m.t);
        assert!(planar_motion(&from[..7], &to[..7]).is_none());
    }

    #[test]
    fn clahe_equalises_a_low_contrast_ramp() {
        // A ramp over 40 grey levels: CLAHE must stretch it and keep its order.
        let img = GrayImage::from_fn(128, 128, |x, _| image::Luma([100 + (x * 40 / 128) as u8]));
        let out = clahe(&img, 40.0, 1).unwrap();
        let row: Vec<u8> = (0..128).map(|x| out.get_pixel(x, 64).0[0]).collect();
        assert!(row.windows(2).all(|w| w[0] <= w[1]), "{row:?}");
        assert!(row[127] - row[0] > 200, "{row:?}");
    }

    #[test]
    fn the_ground_prediction_maps_a_ground_point_onto_its_projection() {
        let c = rig();
        for &(x, y) in &[(0.5, 0.0), (0.4, -0.2), (0.7, 0.25)] {
            let p = Vector3::new(x, y, 0.0);
            let (qa, qb) = (c.cameras[0].project(&p).unwrap(), c.cameras[2].project(&p).unwrap());
            let pred = predict_via_ground(&c.cameras[0], &c.cameras[2], &qa).unwrap();
            assert!((pred - qb).norm() < 1e-6, "{pred} vs {qb}");
        }
        // A ray above the horizon meets no ground.
        assert_eq!(predict_via_ground(&c.cameras[0], &c.cameras[2], &Point2::new(512.0, -5000.0)), None);
    }

    #[test]
    fn guided_matching_searches_only_near_the_prediction() {
        // Two features in a, each with an identical twin in b: one near its predicted
        // position, one far away. Brute force finds every query ambiguous; the guide finds
        // the near twin only.
        let mut a = vec![[0u8; akaze::DESCRIPTOR_BYTES]; 2];
        a[0][0] = 0xff;
        a[1][7] = 0xff;
        let b = vec![a[0], a[1], a[0], a[1]];
        assert!(match_descriptors(&a, &b, 0.8).is_empty());
        let a_px = [Point2::new(100.0, 100.0), Point2::new(300.0, 200.0)];
        let b_px = [Point2::new(110.0, 95.0), Point2::new(600.0, 400.0), Point2::new(700.0, 50.0), Point2::new(290.0, 210.0)];
        // The prior's prediction: a shift of (+12, -4) px from a to b and back.
        let a_in_b: Vec<Option<Point2<f64>>> = a_px.iter().map(|p| Some(Point2::new(p.x + 12.0, p.y - 4.0))).collect();
        let b_in_a: Vec<Option<Point2<f64>>> = b_px.iter().map(|p| Some(Point2::new(p.x - 12.0, p.y + 4.0))).collect();
        let guide = Guide { a_in_b: &a_in_b, b_in_a: &b_in_a, a_px: &a_px, b_px: &b_px, radius_px: 30.0 };
        assert_eq!(match_guided(&a, &b, &guide, 0.8, 120), vec![(0, 0), (1, 3)]);
        // A radius that does not reach the twins finds nothing; no prediction, nothing.
        let tight = Guide { radius_px: 2.0, ..guide };
        assert!(match_guided(&a, &b, &tight, 0.8, 120).is_empty());
        let none = vec![None; 2];
        let blind = Guide { a_in_b: &none, ..guide };
        assert!(match_guided(&a, &b, &blind, 0.8, 120).is_empty());
    }

    #[test]
    fn matching_keeps_only_mutual_unambiguous_pairs() {
        let mut a = vec![[0u8; akaze::DESCRIPTOR_BYTES]; 3];
        a[1][0] = 0xff;
        a[2][5] = 0xff;
        let mut b = a.clone();
        b[0][10] = 0x01; // one bit from a[0]
        let m = match_descriptors(&a, &b, 0.8);
        assert_eq!(m, vec![(0, 0), (1, 1), (2, 2)]);
        // A duplicate in b makes a[2] ambiguous: the ratio test drops it.
        b.push(b[2]);
        let m = match_descriptors(&a, &b, 0.8);
        assert_eq!(m, vec![(0, 0), (1, 1)]);
    }
}
