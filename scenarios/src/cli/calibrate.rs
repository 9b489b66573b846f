//! `harvest-twin calibrate`.

use std::path::PathBuf;

use anyhow::Result;

use crate::calibrate::CalibrateOptions;
use crate::io::out_dir::{Kind, Staged};

/// Arguments of `harvest-twin calibrate`.
#[derive(clap::Args)]
pub struct CalibrateArgs {
    /// Folder of frame folders `NNNNNN/cam0.png, cam1.png, cam2.png` (OUT/frames of
    /// `harvest-twin render`; a render output folder holding `frames/` is accepted too).
    #[arg(long)]
    pub images: PathBuf,
    /// Prior calibration TOML (nominal or previous poses, the known K and distortion).
    /// Its `[rig] baseline_m`, when present, is the camera-bar baseline that fixes the scale.
    #[arg(long)]
    pub prior: PathBuf,
    /// Output folder: calibration.toml and report.json.
    #[arg(long)]
    pub out: PathBuf,
    /// First frame index to calibrate from (default: the first frame folder).
    #[arg(long)]
    pub frame: Option<u64>,
    /// Consecutive frames (from `--frame` on) adjusted together; the calibration is that
    /// of the last. Default: 6, or as many consecutive frame folders as there are.
    #[arg(long)]
    pub timesteps: Option<usize>,
    /// Calibration parameters (TOML of `pipeline::online_calib::OnlineCalibConfig`;
    /// unknown keys are errors).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Replace an output folder that holds another command's output, other files, or
    /// this command's own input (refused otherwise).
    #[arg(long)]
    pub force: bool,
}

/// Runs the calibration and prints a summary.
///
/// # Errors
/// As [`crate::calibrate::run`].
pub fn run(a: &CalibrateArgs) -> Result<()> {
    let mut inputs: Vec<&std::path::Path> = vec![&a.images, &a.prior];
    inputs.extend(a.config.as_deref());
    let staged = Staged::begin(&a.out, Kind::Calibrate, &inputs, a.force)?;
    let opts = CalibrateOptions {
        images: a.images.clone(),
        prior: a.prior.clone(),
        out: staged.dir().to_owned(),
        frame: a.frame,
        timesteps: a.timesteps,
        config: a.config.clone(),
    };
    let s = crate::calibrate::run(&opts)?;
    staged.commit()?;
    let report = &s.report;
    crate::outln!(
        "calibrated frame {:06} ({} timesteps): {} views, {} tracks, {} residuals, RMSE {:.3} -> {:.3} px, {:.1} ms; features {:?}, matches {:?} -> {}",
        s.frame,
        s.timesteps,
        report.views,
        report.tracks,
        report.residuals,
        report.rmse_initial_px,
        report.rmse_final_px,
        report.time_s * 1e3,
        report.features_per_image,
        report.matches_per_pair,
        a.out.display()
    );
    Ok(())
}
