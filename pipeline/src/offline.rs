//! The offline runner behind `harvest-twin perceive`: runs the pipeline over a folder of
//! frames (`DIR/NNNNNN/cam0.png, cam1.png, cam2.png`, RGB8; other files such as the
//! renderer's depth and id images are ignored) and writes `OUT/tracks.json` and
//! `OUT/overlays/NNNNNN.png` for sampled frames.
//!
//! Frame times come from `DIR/times.csv` (`index,t_s`, optional header) when present,
//! else index / fps. A frame whose image is missing or unreadable is skipped with an
//! error naming the file; the other frames' results are kept and written.

use crate::calib::Calibration;
use crate::config::PipelineConfig;
use crate::decision::HarvestTarget;
use crate::pipeline::{Pipeline, PipelineError, StageTimings, TrackReport};
use crate::track_report::TrackRecord;
use image::RgbImage;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Offline-runner errors (fatal ones; per-frame failures are in [`PerceiveReport::failures`]).
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// The calibration is unusable.
    #[error(transparent)]
    Calib(#[from] crate::calib::CalibError),
    /// The pipeline could not be built.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// A file or folder could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The path.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// The config file is invalid.
    #[error("config {path}: {message}")]
    Config {
        /// The path.
        path: String,
        /// The parser's message (names the key).
        message: String,
    },
    /// No frame folders found.
    #[error("no frame folders (NNNNNN/cam0.png ...) in {0}")]
    NoFrames(String),
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> OfflineError {
    OfflineError::Io { path: path.display().to_string(), message: e.to_string() }
}

/// Options of one offline run.
#[derive(Debug, Clone)]
pub struct PerceiveOptions {
    /// Folder of frame folders.
    pub images_dir: PathBuf,
    /// Calibration TOML.
    pub calib_path: PathBuf,
    /// Output folder (created).
    pub out_dir: PathBuf,
    /// Frame rate when there is no `times.csv` (Hz).
    pub fps: f64,
    /// Pipeline configuration.
    pub config: PipelineConfig,
    /// Write an overlay every this many frames (0: none).
    pub overlay_every: usize,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
}

impl PerceiveOptions {
    /// Options with the defaults: 30 fps, default config, an overlay every 10 frames.
    #[must_use]
    pub fn new(images_dir: PathBuf, calib_path: PathBuf, out_dir: PathBuf) -> Self {
        Self { images_dir, calib_path, out_dir, fps: 30.0, config: PipelineConfig::default(), overlay_every: 10, progress: true }
    }
}

/// Reads a `pipeline.toml` (a [`PipelineConfig`]; unknown keys are errors).
///
/// # Errors
/// [`OfflineError::Io`], [`OfflineError::Config`].
pub fn load_config(path: &Path) -> Result<PipelineConfig, OfflineError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    let config: PipelineConfig =
        toml::from_str(&text).map_err(|e| OfflineError::Config { path: path.display().to_string(), message: e.to_string() })?;
    config.validate().map_err(|e| OfflineError::Config { path: path.display().to_string(), message: e.to_string() })?;
    Ok(config)
}

/// A track in `tracks.json` (the shared [`TrackRecord`]; the name is kept for callers).
pub type TrackJson = TrackRecord;

/// Timing summary in `tracks.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingJson {
    /// Median ms per stage.
    pub per_stage_median: BTreeMap<String, f64>,
    /// Median ms per whole timestep.
    pub per_timestep_median: f64,
}

/// The `tracks.json` document.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TracksJson {
    /// One entry per harvest decision; its `frame` is the index of the frame folder
    /// (`NNNNNN`) whose step decided it.
    pub targets: Vec<HarvestTarget>,
    /// Every track that became valid, at its last step (sorted by id).
    pub tracks: Vec<TrackRecord>,
    /// Timings.
    pub timing_ms: TimingJson,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct PerceiveReport {
    /// Frames found.
    pub frames_total: usize,
    /// Frames processed.
    pub frames_ok: usize,
    /// (frame index, error) of frames skipped.
    pub failures: Vec<(u64, String)>,
    /// The written document.
    pub tracks: TracksJson,
    /// Path of tracks.json.
    pub tracks_path: PathBuf,
}

/// Frame folders of `dir`: (index, path) sorted by index.
///
/// # Errors
/// [`OfflineError::Io`] when `dir` cannot be listed.
pub fn list_frames(dir: &Path) -> Result<Vec<(u64, PathBuf)>, OfflineError> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| io_err(dir, e))? {
        let e = e.map_err(|e| io_err(dir, e))?;
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        if !name.is_empty()
            && name.bytes().all(|b| b.is_ascii_digit())
            && e.path().is_dir()
            && let Ok(i) = name.parse::<u64>()
        {
            out.push((i, e.path()));
        }
    }
    out.sort();
    Ok(out)
}

/// Reads `times.csv` (`index,t_s`, optional header line).
///
/// # Errors
/// [`OfflineError::Io`] naming the line when a row does not parse.
pub fn read_times(path: &Path) -> Result<BTreeMap<u64, f64>, OfflineError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    let mut out = BTreeMap::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || (n == 0 && line.chars().next().is_some_and(|c| c.is_ascii_alphabetic())) {
            continue;
        }
        let mut it = line.split(',').map(str::trim);
        let (Some(a), Some(b)) = (it.next(), it.next()) else {
            return Err(io_err(path, format!("line {}: expected `index,t_s`", n + 1)));
        };
        let i: u64 = a.parse().map_err(|_| io_err(path, format!("line {}: bad index {a:?}", n + 1)))?;
        let t: f64 = b.parse().map_err(|_| io_err(path, format!("line {}: bad time {b:?}", n + 1)))?;
        if !t.is_finite() {
            return Err(io_err(path, format!("line {}: time {t} is not finite", n + 1)));
        }
        out.insert(i, t);
    }
    Ok(out)
}

fn load_rgb(path: &Path) -> Result<RgbImage, String> {
    image::open(path).map(|i| i.to_rgb8()).map_err(|e| format!("{}: {e}", path.display()))
}

/// The median of `v` (mean of the middle pair), 0 for an empty list (no timesteps).
fn median(v: &mut [f64]) -> f64 {
    crate::stats::median(v).unwrap_or(0.0)
}

/// Summarises timings into medians.
#[must_use]
pub fn timing_summary(all: &[StageTimings]) -> TimingJson {
    let mut per_stage_median = BTreeMap::new();
    for (k, (name, _)) in StageTimings::default().named().iter().enumerate() {
        let mut v: Vec<f64> = all.iter().map(|t| t.named()[k].1).collect();
        per_stage_median.insert((*name).to_string(), median(&mut v));
    }
    let mut tot: Vec<f64> = all.iter().map(|t| t.total_ms).collect();
    TimingJson { per_stage_median, per_timestep_median: median(&mut tot) }
}

/// Runs the pipeline over a folder and writes `tracks.json` and overlays.
///
/// # Errors
/// Fatal problems only ([`OfflineError`]); unreadable frames are reported in
/// [`PerceiveReport::failures`] and skipped.
pub fn perceive_folder(opts: &PerceiveOptions) -> Result<PerceiveReport, OfflineError> {
    let calib = Calibration::load(&opts.calib_path)?;
    let mut pipeline = Pipeline::new(&calib, opts.config.clone())?;
    let frames = list_frames(&opts.images_dir)?;
    if frames.is_empty() {
        return Err(OfflineError::NoFrames(opts.images_dir.display().to_string()));
    }
    let times_path = opts.images_dir.join("times.csv");
    let times = if times_path.exists() { Some(read_times(&times_path)?) } else { None };
    if !(opts.fps.is_finite() && opts.fps > 0.0) {
        return Err(OfflineError::Config { path: "--fps".into(), message: format!("{} is not a positive frame rate", opts.fps) });
    }
    std::fs::create_dir_all(&opts.out_dir).map_err(|e| io_err(&opts.out_dir, e))?;
    let overlay_dir = opts.out_dir.join("overlays");
    if opts.overlay_every > 0 {
        std::fs::create_dir_all(&overlay_dir).map_err(|e| io_err(&overlay_dir, e))?;
    }
    let bar = if opts.progress && frames.len() > 1 {
        let b = indicatif::ProgressBar::new(frames.len() as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template("perceive {bar:40} {pos}/{len} frames  {elapsed} (eta {eta})") {
            b.set_style(style);
        }
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut targets = Vec::new();
    let mut valid_tracks: BTreeMap<u64, TrackReport> = BTreeMap::new();
    let mut timings = Vec::new();
    let mut failures = Vec::new();
    let mut ok = 0usize;
    for (n, (index, dir)) in frames.iter().enumerate() {
        bar.inc(1);
        let t_s = match &times {
            Some(t) => match t.get(index) {
                Some(&t) => t,
                None => {
                    failures.push((*index, format!("{}: no time for frame {index}", times_path.display())));
                    continue;
                }
            },
            None => *index as f64 / opts.fps,
        };
        let imgs: Result<Vec<RgbImage>, String> = (0..3).map(|c| load_rgb(&dir.join(format!("cam{c}.png")))).collect();
        let imgs = match imgs {
            Ok(v) => v,
            Err(e) => {
                bar.suspend(|| eprintln!("frame {index}: {e}"));
                failures.push((*index, e));
                continue;
            }
        };
        let refs: Vec<&RgbImage> = imgs.iter().collect();
        let step = match pipeline.step(&refs, t_s) {
            Ok(s) => s,
            Err(e) => {
                let msg = format!("{}: {e}", dir.display());
                bar.suspend(|| eprintln!("frame {index}: {msg}"));
                failures.push((*index, msg));
                continue;
            }
        };
        ok += 1;
        timings.push(step.timings);
        // A target's frame is the frame folder's index (the pipeline counts its steps, which
        // fall behind the folders after a skipped frame or when the folders start above 0).
        targets.extend(step.new_targets.iter().map(|t| HarvestTarget { frame: *index, ..t.clone() }));
        for t in &step.tracks {
            if t.valid {
                valid_tracks.insert(t.track_id, t.clone());
            }
        }
        if opts.overlay_every > 0 && n % opts.overlay_every == 0 {
            let marks: Vec<HarvestTarget> = step
                .tracks
                .iter()
                .filter(|t| t.targeted)
                .map(|t| t.as_harvest_target(*index, t_s, opts.config.decision.cut_height_m))
                .collect();
            let img = crate::overlay::compose_overlay(&step, pipeline.grid(), pipeline.cameras(), &refs, &marks);
            let path = overlay_dir.join(format!("{index:06}.png"));
            if let Err(e) = img.save(&path) {
                return Err(io_err(&path, e));
            }
        }
    }
    bar.finish_and_clear();
    let doc = TracksJson { targets, tracks: valid_tracks.into_values().map(|t| t.record).collect(), timing_ms: timing_summary(&timings) };
    let tracks_path = opts.out_dir.join("tracks.json");
    let text = serde_json::to_string_pretty(&doc).map_err(|e| io_err(&tracks_path, e))?;
    std::fs::write(&tracks_path, text).map_err(|e| io_err(&tracks_path, e))?;
    Ok(PerceiveReport { frames_total: frames.len(), frames_ok: ok, failures, tracks: doc, tracks_path })
}
