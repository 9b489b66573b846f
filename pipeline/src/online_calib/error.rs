//! Why a calibration update was not produced ([`OnlineCalibError`]).

use crate::akaze;
use crate::calib::CalibError;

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
    #[error("camera {camera}: {cause}")]
    Features {
        /// Camera index.
        camera: usize,
        /// The detector's error (in the message, not a `source()`).
        cause: akaze::AkazeError,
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
