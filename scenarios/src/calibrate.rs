//! `harvest-twin calibrate`: one online extrinsic calibration update
//! ([`pipeline::online_calib`], docs/design.md §5.1) from the three images of consecutive frame
//! folders (`--timesteps`, adjusted together; the calibration is the last frame's) and a
//! prior calibration: OUT/calibration.toml (the format [`pipeline::calib`] reads)
//! and OUT/report.json (thesis table 4.4: views, tracks, residuals, RMSE before and after
//! the bundle adjustment, time, features per image, matches per pair).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use pipeline::calib::{Calibration, FloatStyle, Rig};
use pipeline::online_calib::{self, CalibReport, OnlineCalibConfig};
use serde::Serialize;

/// What to calibrate from, and where to write (the arguments of `harvest-twin calibrate`).
#[derive(Debug, Clone)]
pub struct CalibrateOptions {
    /// Folder of frame folders `NNNNNN/cam0.png, ...`, or a render output folder
    /// holding `frames/`.
    pub images: PathBuf,
    /// Prior calibration TOML.
    pub prior: PathBuf,
    /// Output folder: calibration.toml and report.json.
    pub out: PathBuf,
    /// First frame index to calibrate from (default: the first frame folder).
    pub frame: Option<u64>,
    /// Consecutive frames adjusted together (default: 6, or as many consecutive frame
    /// folders as there are).
    pub timesteps: Option<usize>,
    /// Calibration parameters (TOML of `pipeline::online_calib::OnlineCalibConfig`).
    pub config: Option<PathBuf>,
}

/// What [`run`] did.
#[derive(Debug)]
pub struct CalibrateSummary {
    /// The frame calibrated (the last of the timesteps).
    pub frame: u64,
    /// Timesteps adjusted together.
    pub timesteps: usize,
    /// The calibration's report (also in report.json).
    pub report: CalibReport,
}

/// `report.json`.
#[derive(Debug, Serialize)]
struct ReportJson<'a> {
    /// The frame calibrated (the last of `frames`).
    frame: u64,
    frames: Vec<u64>,
    images: Vec<String>,
    prior: String,
    #[serde(flatten)]
    report: &'a CalibReport,
}

/// The camera-bar baseline `[rig] baseline_m` of the prior calibration file, if it has one.
///
/// # Errors
/// The key is present but not a positive finite number.
fn rig_baseline_m(path: &Path, rig: &Rig) -> Result<Option<f64>> {
    match rig.baseline_m {
        None => Ok(None),
        Some(b) if b.is_finite() && b > 0.0 => Ok(Some(b)),
        Some(b) => bail!("{}: rig.baseline_m = {b} must be a positive number (metres)", path.display()),
    }
}

fn load_grey(path: &Path) -> Result<image::GrayImage> {
    Ok(image::open(path).with_context(|| format!("cannot read image {}", path.display()))?.to_luma8())
}

/// The prior calibration and the calibration parameters (the baseline from the prior's
/// `[rig]` when the parameters have none).
fn load_prior_and_config(a: &CalibrateOptions) -> Result<(Calibration, OnlineCalibConfig)> {
    let prior_text = std::fs::read_to_string(&a.prior).with_context(|| format!("cannot read prior {}", a.prior.display()))?;
    let prior = Calibration::from_toml_str(&prior_text).with_context(|| format!("prior {}", a.prior.display()))?;
    let mut cfg = match &a.config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read config {}", p.display()))?;
            let cfg = toml::from_str::<OnlineCalibConfig>(&text).with_context(|| format!("config {}", p.display()))?;
            cfg.validate().with_context(|| format!("config {}", p.display()))?;
            cfg
        }
        None => OnlineCalibConfig::default(),
    };
    if cfg.baseline_m.is_none() {
        cfg.baseline_m = rig_baseline_m(&a.prior, &prior.rig)?;
    }
    Ok((prior, cfg))
}

/// The frame folders to calibrate from: `--timesteps` consecutive ones from `--frame`.
fn select_frames(frames_dir: &Path, frame: Option<u64>, timesteps: Option<usize>) -> Result<Vec<(u64, PathBuf)>> {
    let frames = pipeline::offline::list_frames(frames_dir).with_context(|| format!("images {}", frames_dir.display()))?;
    let start = match frame {
        Some(f) => frames.iter().position(|(i, _)| *i == f).with_context(|| format!("{}: no frame folder {f:06}", frames_dir.display()))?,
        None => {
            if frames.is_empty() {
                bail!("{}: no frame folders (NNNNNN/cam0.png ...)", frames_dir.display());
            }
            0
        }
    };
    // Consecutive frame folders from the first on.
    let run = frames[start..].iter().enumerate().take_while(|(k, (i, _))| *i == frames[start].0 + *k as u64).count();
    let timesteps = match timesteps {
        Some(0) => bail!("--timesteps 0: at least one frame is needed"),
        Some(t) if t > run => {
            bail!("--timesteps {t}: {} has only {run} consecutive frame folder(s) from {:06}", frames_dir.display(), frames[start].0)
        }
        Some(t) => t,
        None => run.min(6),
    };
    Ok(frames[start..start + timesteps].to_vec())
}

/// The grey images of each used frame, in the prior's camera order, and their paths.
fn load_images(a: &CalibrateOptions, prior: &Calibration, used: &[(u64, PathBuf)]) -> Result<(Vec<[image::GrayImage; 3]>, Vec<PathBuf>)> {
    let mut paths: Vec<PathBuf> = Vec::with_capacity(3 * used.len());
    let mut images: Vec<[image::GrayImage; 3]> = Vec::with_capacity(used.len());
    for (_, dir) in used {
        let p: Vec<PathBuf> = prior.cameras.iter().map(|c| dir.join(format!("{}.png", c.name))).collect();
        let grey = p.iter().map(|p| load_grey(p)).collect::<Result<Vec<_>>>()?;
        for ((img, path), cam) in grey.iter().zip(&p).zip(&prior.cameras) {
            if (img.width(), img.height()) != (cam.width, cam.height) {
                bail!(
                    "image {} is {} x {} px, but camera {} of the prior {} is {} x {} px: use a prior of the images' resolution",
                    path.display(),
                    img.width(),
                    img.height(),
                    cam.name,
                    a.prior.display(),
                    cam.width,
                    cam.height
                );
            }
        }
        let n = grey.len();
        images.push(grey.try_into().map_err(|_| anyhow::anyhow!("prior {}: {n} cameras, the calibration needs 3", a.prior.display()))?);
        paths.extend(p);
    }
    Ok((images, paths))
}

/// Runs one calibration update and writes OUT/calibration.toml and OUT/report.json.
///
/// # Errors
/// Unreadable or malformed inputs (the error names the file or key), and a calibration
/// that fails (e.g. blank images, too few matches: the prior stays the calibration).
pub fn run(a: &CalibrateOptions) -> Result<CalibrateSummary> {
    let (prior, cfg) = load_prior_and_config(a)?;
    let frames_dir = if a.images.join("frames").is_dir() { a.images.join("frames") } else { a.images.clone() };
    let used = select_frames(&frames_dir, a.frame, a.timesteps)?;
    let timesteps = used.len();
    let index = used[timesteps - 1].0;
    let (images, paths) = load_images(a, &prior, &used)?;
    let refs: Vec<[&image::GrayImage; 3]> = images.iter().map(|[x, y, z]| [x, y, z]).collect();
    let (calib, report) = online_calib::calibrate_sequence(&refs, &prior, &cfg).with_context(|| {
        format!("calibrating frames {:06}..={index:06} of {} (the prior stays the calibration)", used[0].0, frames_dir.display())
    })?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let header = [
        format!(
            "Online extrinsic calibration (harvest-twin calibrate) of frame {index:06} of {} ({timesteps} timesteps), prior {}.",
            frames_dir.display(),
            a.prior.display()
        ),
        "Rig frame = ground frame: z normal to the fitted ground plane, yaw and origin from the prior.".to_owned(),
    ];
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let out = Calibration::new(calib.cameras, Rig { bar_height_m: None, baseline_m: cfg.baseline_m });
    let toml = out.to_toml_with(&header, FloatStyle::Debug);
    let calib_path = a.out.join("calibration.toml");
    std::fs::write(&calib_path, toml).with_context(|| format!("cannot write {}", calib_path.display()))?;
    let doc = ReportJson {
        frame: index,
        frames: used.iter().map(|(i, _)| *i).collect(),
        images: paths.iter().map(|p| p.display().to_string()).collect(),
        prior: a.prior.display().to_string(),
        report: &report,
    };
    let report_path = a.out.join("report.json");
    let json = serde_json::to_string_pretty(&doc).context("serialising report.json")?;
    std::fs::write(&report_path, json).with_context(|| format!("cannot write {}", report_path.display()))?;
    Ok(CalibrateSummary { frame: index, timesteps, report })
}
