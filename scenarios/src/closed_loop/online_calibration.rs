//! `run.calibration = "online"`: the closed loop's pipeline starts from the true camera
//! mounts perturbed by `run.calibration_error_rad` / `run.calibration_error_m` and the
//! online extrinsic calibration ([`pipeline::online_calib`], docs/design.md §5.1) refines it at
//! `run.calibration_rate_hz` beside the per-timestep pipeline. Each update starts from the
//! current calibration; a successful one replaces the pipeline's calibration
//! ([`pipeline::Pipeline::set_calibration`]), a failed one is logged and the previous
//! calibration stays. The closed loop's time is simulated, so the update runs in the
//! frame's step and costs no simulated time. The pipeline runs with the mean of the last
//! `run.calibration_window` successful updates: one update's estimate is as noisy as its
//! keypoints, and the bar is rigid. Each update adjusts `run.calibration_timesteps`
//! consecutive frames together (the update frame and the ones just before it,
//! [`online_calib::calibrate_sequence`]); the grey images of those earlier frames are kept
//! until the update, and only those.

use image::RgbImage;
use pipeline::calib::Calibration;
use pipeline::online_calib::{self, OnlineCalibConfig};
use pipeline::{Pipeline, PipelineError};

use crate::Scenario;
use crate::scenario::CalibrationSource;

/// One calibration attempt of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CalibrationUpdate {
    /// Frame index.
    pub frame: u64,
    /// Final reprojection RMSE (px) of a successful update.
    pub rmse_final_px: Option<f64>,
    /// Tracks of a successful update.
    pub tracks: Option<usize>,
    /// Views (3 per timestep) of a successful update.
    pub views: Option<usize>,
    /// Why an update failed (the previous calibration stayed).
    pub error: Option<String>,
}

/// `report.json`'s `calibration`: where the pipeline's calibration came from and, for
/// an online one, every attempt and the pose errors against the renderer's true mounts.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CalibrationSummary {
    /// `true` (the renderer's calibration) or `online`.
    pub source: String,
    /// Every attempt, in frame order (empty for `true`).
    pub updates: Vec<CalibrationUpdate>,
    /// Errors of the starting prior against the true mounts (null for `true`).
    pub error_initial: Option<online_calib::PoseErrors>,
    /// Errors of the calibration the run ended with (null for `true`).
    pub error_final: Option<online_calib::PoseErrors>,
}

impl CalibrationSummary {
    /// The summary of a run with the true calibration.
    #[must_use]
    pub fn truth() -> Self {
        Self { source: "true".into(), updates: Vec::new(), error_initial: None, error_final: None }
    }
}

/// The online calibration of a closed-loop run.
#[derive(Debug)]
pub struct OnlineCalibrator {
    cfg: OnlineCalibConfig,
    period_frames: u64,
    truth: Calibration,
    initial: Calibration,
    current: Calibration,
    window: usize,
    recent: std::collections::VecDeque<Calibration>,
    timesteps: usize,
    /// Grey images of the frames just before the next update (frame index, cam0..cam2).
    earlier: std::collections::VecDeque<(u64, [image::GrayImage; 3])>,
    /// Every attempt, in frame order.
    pub updates: Vec<CalibrationUpdate>,
}

impl OnlineCalibrator {
    /// `None` unless `run.calibration = "online"`; otherwise the perturbed starting prior of
    /// `truth` (seeded by `run.seed`). The bar baseline that fixes the scale is the true
    /// rig's (a mechanical constant).
    ///
    /// # Errors
    /// A perturbation that leaves a camera without the ground in view.
    pub fn new(scenario: &Scenario, truth: &Calibration) -> anyhow::Result<Option<Self>> {
        let run = &scenario.run;
        if run.calibration != CalibrationSource::Online {
            return Ok(None);
        }
        let current = online_calib::perturb(truth, run.calibration_error_rad, run.calibration_error_m, run.seed)
            .map_err(|e| anyhow::anyhow!("run.calibration_error_rad / run.calibration_error_m: {e}"))?;
        let baseline_m = match truth.cameras.as_slice() {
            [first, .., last] => Some((last.centre_m() - first.centre_m()).norm()),
            _ => None,
        };
        let cfg = OnlineCalibConfig { baseline_m, seed: run.seed, ..OnlineCalibConfig::default() };
        let period_frames = (f64::from(run.camera_rate_hz) / run.calibration_rate_hz).round().max(1.0) as u64;
        Ok(Some(Self {
            cfg,
            period_frames,
            truth: truth.clone(),
            initial: current.clone(),
            current,
            window: run.calibration_window.max(1),
            recent: std::collections::VecDeque::new(),
            timesteps: run.calibration_timesteps.max(1),
            earlier: std::collections::VecDeque::new(),
            updates: Vec::new(),
        }))
    }

    /// The attempts so far and the starting and current pose errors against the truth.
    #[must_use]
    pub fn summary(&self) -> CalibrationSummary {
        CalibrationSummary {
            source: "online".into(),
            updates: self.updates.clone(),
            error_initial: Some(online_calib::pose_errors(&self.initial, &self.truth)),
            error_final: Some(online_calib::pose_errors(&self.current, &self.truth)),
        }
    }

    /// The calibration the pipeline runs with now.
    #[must_use]
    pub fn current(&self) -> &Calibration {
        &self.current
    }

    /// Frames between two updates.
    #[must_use]
    pub fn period_frames(&self) -> u64 {
        self.period_frames
    }

    /// On update frames, calibrates from `images` (cam0..cam2) and the frames kept just
    /// before it, and swaps the pipeline's calibration on success; on the
    /// `run.calibration_timesteps - 1` frames before an update, keeps their grey images;
    /// otherwise does nothing. Frames must come in order, one camera period apart.
    pub fn observe(&mut self, frame: u64, images: &[RgbImage], pipeline: &mut Pipeline) {
        let until_update = (self.period_frames - frame % self.period_frames) % self.period_frames;
        let until_next = if until_update == 0 { self.period_frames } else { until_update };
        let keep = until_next < self.timesteps as u64;
        if until_update != 0 && !keep {
            return;
        }
        let grey = grey_triple(images);
        if until_update == 0 {
            let update = match grey.as_ref().map_err(Clone::clone).and_then(|g| self.update(frame, g, pipeline)) {
                Ok(r) => CalibrationUpdate {
                    frame,
                    rmse_final_px: Some(r.rmse_final_px),
                    tracks: Some(r.tracks),
                    views: Some(r.views),
                    error: None,
                },
                Err(e) => CalibrationUpdate { frame, rmse_final_px: None, tracks: None, views: None, error: Some(e) },
            };
            self.updates.push(update);
        }
        match grey {
            Ok(g) if keep => self.earlier.push_back((frame, g)),
            Ok(_) => {}
            Err(_) => self.earlier.clear(), // no consecutive frames across a bad one
        }
        while self.earlier.len() >= self.timesteps {
            self.earlier.pop_front();
        }
    }

    fn update(
        &mut self,
        frame: u64,
        current: &[image::GrayImage; 3],
        pipeline: &mut Pipeline,
    ) -> Result<online_calib::CalibReport, String> {
        // The kept frames directly before this one (consecutive), oldest first.
        let first = frame.saturating_sub(self.timesteps as u64 - 1);
        let mut frames: Vec<[&image::GrayImage; 3]> =
            self.earlier.iter().filter(|(f, _)| *f >= first && *f < frame).map(|(_, [a, b, c])| [a, b, c]).collect();
        let [a, b, c] = current;
        frames.push([a, b, c]);
        let (calib, report) = online_calib::calibrate_sequence(&frames, &self.current, &self.cfg).map_err(|e| e.to_string())?;
        // The pipeline runs with the mean of the last `run.calibration_window` updates.
        let mut recent = self.recent.clone();
        recent.push_back(calib);
        while recent.len() > self.window {
            recent.pop_front();
        }
        let mean = online_calib::mean_calibration(recent.make_contiguous()).map_err(|e| e.to_string())?;
        pipeline.set_calibration(&mean).map_err(|e: PipelineError| e.to_string())?;
        self.recent = recent;
        self.current = mean;
        Ok(report)
    }
}

/// The grey images of cam0..cam2.
fn grey_triple(images: &[RgbImage]) -> Result<[image::GrayImage; 3], String> {
    let n = images.len();
    images.iter().map(image::imageops::grayscale).collect::<Vec<_>>().try_into().map_err(|_| format!("{n} images, the calibration needs 3"))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn online_scenario() -> Scenario {
        let mut sc = Scenario::default();
        sc.run.calibration = CalibrationSource::Online;
        sc.run.calibration_rate_hz = 10.0;
        sc
    }

    #[test]
    fn the_starting_prior_is_the_truth_perturbed_by_the_configured_error() {
        let sc = online_scenario();
        let truth = Calibration::nominal(sc.cameras.width, sc.cameras.height).unwrap();
        let o = OnlineCalibrator::new(&sc, &truth).unwrap().unwrap();
        assert_eq!(o.period_frames(), 3);
        for (est, tru) in o.current().cameras.iter().zip(&truth.cameras) {
            let shift_m = (est.centre_m() - tru.centre_m()).norm();
            assert!((shift_m - sc.run.calibration_error_m).abs() < 1e-12, "{shift_m}");
            let r = est.rig_from_camera.fixed_view::<3, 3>(0, 0).transpose() * tru.rig_from_camera.fixed_view::<3, 3>(0, 0);
            let angle = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
            assert!((angle - sc.run.calibration_error_rad).abs() < 1e-9, "{angle}");
        }
        let mut off = sc.clone();
        off.run.calibration = CalibrationSource::True;
        assert!(OnlineCalibrator::new(&off, &truth).unwrap().is_none());
    }

    #[test]
    fn a_failed_update_keeps_the_previous_calibration() {
        let sc = online_scenario();
        let truth = Calibration::nominal(sc.cameras.width, sc.cameras.height).unwrap();
        let mut o = OnlineCalibrator::new(&sc, &truth).unwrap().unwrap();
        let start = o.current().clone();
        let mut pipeline = Pipeline::new(&start, pipeline::PipelineConfig::default()).unwrap();
        let blank = vec![RgbImage::from_pixel(sc.cameras.width, sc.cameras.height, image::Rgb([70, 50, 40])); 3];
        o.observe(1, &blank, &mut pipeline); // not an update frame
        assert!(o.updates.is_empty());
        o.observe(3, &blank, &mut pipeline);
        assert_eq!(o.updates.len(), 1);
        let u = &o.updates[0];
        assert!(u.error.as_deref().is_some_and(|e| e.contains("blank")), "{u:?}");
        assert_eq!(u.rmse_final_px, None);
        assert_eq!(o.current(), &start);
        assert_eq!(pipeline.cameras(), start.cameras.as_slice());
    }
}
