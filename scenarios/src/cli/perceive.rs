//! `harvest-twin perceive`: the perception pipeline over a folder of frames
//! (the offline runner of the `pipeline` crate, [`pipeline::offline`]).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use crate::io::out_dir::{Kind, Staged};

/// Arguments of `harvest-twin perceive`.
#[derive(clap::Args)]
pub struct PerceiveArgs {
    /// Folder of frame folders `NNNNNN/cam0.png, cam1.png, cam2.png` (e.g. OUT/frames of
    /// `harvest-twin render`); frame times from `DIR/times.csv` if present.
    #[arg(long)]
    pub images: PathBuf,
    /// Calibration TOML (e.g. OUT/calibration.toml of `harvest-twin render`).
    #[arg(long)]
    pub calib: PathBuf,
    /// Output folder: tracks.json and overlays/ (replaced whole when at least one frame
    /// was processed, left as it was otherwise).
    #[arg(long)]
    pub out: PathBuf,
    /// Frame rate (Hz) when DIR has no times.csv.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Pipeline thresholds (TOML of `pipeline::PipelineConfig`; unknown keys are errors).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write an overlay every this many frames (0: none).
    #[arg(long, default_value_t = 10)]
    pub overlay_every: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Replace an output folder that holds another command's output, other files, or
    /// this command's own input (refused otherwise).
    #[arg(long)]
    pub force: bool,
}

/// Runs the command; prints a summary. Unreadable frames are reported by name and make
/// the command fail after the other frames' results are written.
///
/// # Errors
/// Bad calibration, config or folders, and any skipped frame.
pub fn run(a: &PerceiveArgs) -> Result<()> {
    if !(a.fps.is_finite() && a.fps > 0.0 && a.fps <= 1000.0) {
        bail!("--fps {}: must be in (0, 1000] Hz", a.fps);
    }
    let config = match &a.config {
        Some(p) => pipeline::offline::load_config(p)?,
        None => pipeline::PipelineConfig::default(),
    };
    let mut inputs: Vec<&std::path::Path> = vec![&a.images, &a.calib];
    inputs.extend(a.config.as_deref());
    let staged = Staged::begin(&a.out, Kind::Perceive, &inputs, a.force)?;
    let mut opts = pipeline::offline::PerceiveOptions::new(a.images.clone(), a.calib.clone(), staged.dir().to_owned());
    opts.fps = a.fps;
    opts.config = config;
    opts.overlay_every = a.overlay_every;
    opts.progress = !a.quiet;
    let report = pipeline::offline::perceive_folder(&opts).with_context(|| format!("perceive {}", a.images.display()))?;
    // Each failed frame was reported by the runner as it failed.
    if report.frames_ok == 0 {
        bail!(
            "none of the {} frames of {} could be processed; {} is left as it was",
            report.frames_total,
            a.images.display(),
            a.out.display()
        );
    }
    staged.commit()?;
    let tracks_path = a.out.join("tracks.json");
    let t = &report.tracks.timing_ms;
    crate::outln!(
        "perceived {}/{} frames: {} targets, {} valid tracks, median {:.1} ms per timestep -> {}",
        report.frames_ok,
        report.frames_total,
        report.tracks.targets.len(),
        report.tracks.tracks.len(),
        t.per_timestep_median,
        tracks_path.display()
    );
    for (name, ms) in &t.per_stage_median {
        crate::outln!("  {name:18} {ms:8.2} ms");
    }
    if !report.failures.is_empty() {
        bail!(
            "{} of {} frames could not be processed (results of the others are in {})",
            report.failures.len(),
            report.frames_total,
            tracks_path.display()
        );
    }
    Ok(())
}
