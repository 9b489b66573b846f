//! The figures of one update, thesis table 4.4 ([`CalibReport`]).

use serde::{Deserialize, Serialize};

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
