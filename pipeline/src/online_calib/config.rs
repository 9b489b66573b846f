//! Parameters of the online calibration ([`OnlineCalibConfig`], with the reasons for
//! their defaults) and the checks of the parameters and of the prior every entry point runs.

use super::OnlineCalibError;
use crate::akaze::AkazeConfig;
use crate::calib::Calibration;
use serde::{Deserialize, Serialize};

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
    /// photometrically to its first (a 19 x 19 patch mapped through the ground plane) and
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

impl OnlineCalibConfig {
    /// Checks every value's range (each entry point of the calibration does too).
    ///
    /// # Errors
    /// [`OnlineCalibError::Config`] naming the first value out of its range.
    pub fn validate(&self) -> Result<(), OnlineCalibError> {
        check_config(self)
    }
}

pub(super) fn check_config(cfg: &OnlineCalibConfig) -> Result<(), OnlineCalibError> {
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
    // Upper bounds keep a mistyped value from running for hours or exhausting memory.
    let capped: [(&str, f64, f64); 16] = [
        ("clahe_clip_limit", cfg.clahe_clip_limit, 100.0),
        ("clahe_tiles", cfg.clahe_tiles as f64, 64.0),
        ("min_image_std", cfg.min_image_std, 255.0),
        ("min_features", cfg.min_features as f64, 1e6),
        ("min_matches", cfg.min_matches as f64, 1e6),
        ("ransac_threshold_px", cfg.ransac_threshold_px, 1000.0),
        ("ransac_iterations", cfg.ransac_iterations as f64, 1e6),
        ("max_prior_rotation_deg", cfg.max_prior_rotation_deg, 180.0),
        ("initial_gate_px", cfg.initial_gate_px, 1000.0),
        ("outlier_px", cfg.outlier_px, 1000.0),
        ("huber_px", cfg.huber_px, 1000.0),
        ("ba_iterations", cfg.ba_iterations as f64, 1000.0),
        ("plane_inlier_m", cfg.plane_inlier_m, 1.0),
        ("plane_iterations", cfg.plane_iterations as f64, 1e6),
        ("akaze.max_keypoints", cfg.akaze.max_keypoints as f64, 1e6),
        ("guide_radius_px", cfg.guide_radius_px.unwrap_or(0.0), 1e4),
    ];
    for (name, v, hi) in capped {
        if !(v.is_finite() && v <= hi) {
            return Err(OnlineCalibError::Config(format!("{name} = {v} must be at most {hi}")));
        }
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

pub(super) fn check_prior(prior: &Calibration) -> Result<(), OnlineCalibError> {
    if prior.cameras.len() != 3 {
        return Err(OnlineCalibError::Input(format!("the prior has {} cameras, the calibration needs 3", prior.cameras.len())));
    }
    Ok(())
}
