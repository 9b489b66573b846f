//! # pipeline — the harvester's perception (thesis chapter 4, docs/design.md §5.2)
//!
//! The crate that would run on the real harvester: three RGB images and a time stamp in,
//! tracks and harvest targets in the rig ground frame out. It depends on image and linear
//! algebra crates only — never on the twin's scenes, render or sim crates (a test checks).
//!
//! Stages (each a public function over plain types with its own error type):
//! 1. [`probability`] — YCbCr, gamma, PCA second axis → probability map;
//! 2. [`ground`] — H_i = [p1 p2 p4] warp onto a 1 mm ground grid over the ROI;
//! 3. [`hypotheses`] — blobs, TLS lines, triples, eq. 4.1–4.3, Steiner covariance, heights;
//! 4. [`flow`] + [`tracking`] — U_k from pyramidal LK (fused along x with the wheel
//!    encoder's travel when [`Pipeline::step_with_odometry`] gets an [`Odometry`],
//!    see [`odometry`]), Kalman filter per track;
//! 5. [`decision`] — harvest targets, cut point 2 cm above ground.
//!
//! For the extrinsic calibration (docs/design.md §5.1), [`akaze`] detects and describes features and
//! [`online_calib`] runs Algorithm 1 (essential matrices, bundle adjustment, ground plane).
//!
//! [`Pipeline`] runs them per timestep; [`offline`] runs a folder of frames
//! (`harvest-twin perceive`). All thresholds are in [`config::PipelineConfig`].

/// Calls `$avx2(args..)` (a function compiled with `#[target_feature(enable = "avx2")]`)
/// when the CPU has AVX2, else `$base(args..)`: the one place the crate's run-time kernel
/// dispatch (and its `unsafe`) is written. Both must compute the same result.
macro_rules! avx2_or {
    ($avx2:path, $base:path, $($arg:expr),* $(,)?) => {{
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") {
                #[allow(unsafe_code)]
                // SAFETY: the CPU supports AVX2 (checked just above), the only requirement
                // of calling a function compiled with `target_feature(enable = "avx2")`.
                unsafe {
                    $avx2($($arg),*)
                }
            } else {
                $base($($arg),*)
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            $base($($arg),*)
        }
    }};
}

pub mod akaze;
pub mod calib;
pub mod config;
pub mod decision;
pub mod flow;
pub mod ground;
pub mod hypotheses;
pub mod odometry;
pub mod offline;
pub mod online_calib;
pub mod overlay;
pub mod pipeline;
pub mod probability;
pub mod stats;
pub mod synthetic;
pub mod track_report;
pub mod tracking;

pub use calib::{CalibError, Calibration, Camera};
pub use config::PipelineConfig;
pub use decision::HarvestTarget;
pub use odometry::{Odometry, OdometryError};
pub use pipeline::{GroundReplay, GroundStep, Pipeline, PipelineError, StageTimings, StepOutput, TrackReport};
