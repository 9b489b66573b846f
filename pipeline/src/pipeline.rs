//! The per-timestep pipeline object (thesis Algorithm 2): stages 1–5 over three camera
//! images, with per-stage wall-clock timings.
//!
//! Precomputed once per calibration: each camera's ground warp map (the ROI only, with
//! distortion) and the crop of its image that the ROI covers, so that a timestep maps
//! colours only inside the crop and gathers the ground grid. Cameras run in parallel
//! (rayon) within each stage.
//!
//! Ground motion U_k (stage 4a): [`Pipeline::step`] measures it with the optical flow
//! alone, seeded with the previous step's U_k (a constant-speed guess) and falling back
//! to it when the flow tracks too few points. [`Pipeline::step_with_odometry`] also takes
//! the wheel encoder's travel since the previous step ([`Odometry`]): the flow is seeded
//! with the encoder's displacement (minus the travel along x) and the U_k that the tracker
//! predicts with fuses the two along x by inverse-variance weighting, or is the encoder's
//! alone when the flow did not measure ([`Odometry::fuse`]).

use crate::calib::{Calibration, Camera};
use crate::config::PipelineConfig;
use crate::decision::{HarvestTarget, decide};
use crate::flow::{FlowError, FlowState, GroundMotion, ground_motion};
use crate::ground::{GroundError, GroundGrid, GroundWarpMap};
use crate::hypotheses::{
    CameraGeometry, HeadSampler, HypothesisError, HypothesisOutput, find_hypotheses_with_head_samplers, find_hypotheses_with_heads,
};
use crate::odometry::{Odometry, OdometryError};
use crate::probability::{ColourModel, ProbabilityError};
pub use crate::track_report::TrackReport;
use crate::tracking::{Tracker, TrackingError};
use image::{GrayImage, RgbImage};
use nalgebra::Matrix3;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Pipeline errors (one variant per stage).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Not three cameras / images.
    #[error("pipeline needs 3 cameras, calibration has {0}")]
    CameraCount(usize),
    /// Image count differs from camera count.
    #[error("step got {got} images for {want} cameras")]
    ImageCount {
        /// Images given.
        got: usize,
        /// Cameras.
        want: usize,
    },
    /// A configuration value out of its range.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// Stage 1.
    #[error("camera {camera}: probability map: {cause}")]
    Probability {
        /// Camera name.
        camera: String,
        /// Cause (in the message, not a `source()`, so that a printed chain says it once).
        cause: ProbabilityError,
    },
    /// Stage 2.
    #[error(transparent)]
    Ground(#[from] GroundError),
    /// Stage 3.
    #[error(transparent)]
    Hypotheses(#[from] HypothesisError),
    /// Stage 4a.
    #[error(transparent)]
    Flow(#[from] FlowError),
    /// Stage 4b.
    #[error(transparent)]
    Tracking(#[from] TrackingError),
    /// A wheel-encoder reading that is not finite, or whose standard deviation is
    /// negative or too large to square.
    #[error(transparent)]
    Odometry(#[from] OdometryError),
    /// A worker panicked while holding a buffer.
    #[error("internal buffer poisoned by a panic")]
    Poisoned,
    /// Time stamps must increase.
    #[error("time stamp {t_s} s is not after the previous {prev_s} s")]
    Time {
        /// This step's time.
        t_s: f64,
        /// Previous step's time.
        prev_s: f64,
    },
}

/// Wall-clock milliseconds of each stage of one step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageTimings {
    /// Stage 1: colour model (PCA) fit on each camera's ROI crop, and the map of the pixels the warp samples.
    pub probability_ms: f64,
    /// Stage 2: warps onto the ground grid (probability, and luminance for the flow).
    pub ground_projection_ms: f64,
    /// Stage 3: threshold, closing, labelling, blobs, hypotheses.
    pub hypotheses_ms: f64,
    /// Stage 4a: optical flow.
    pub flow_ms: f64,
    /// Stage 4b: Kalman tracking.
    pub tracking_ms: f64,
    /// Stage 5: decision.
    pub decision_ms: f64,
    /// Whole step.
    pub total_ms: f64,
}

impl StageTimings {
    /// (name, ms) pairs in stage order.
    #[must_use]
    pub fn named(&self) -> [(&'static str, f64); 6] {
        [
            ("probability", self.probability_ms),
            ("ground_projection", self.ground_projection_ms),
            ("hypotheses", self.hypotheses_ms),
            ("flow", self.flow_ms),
            ("tracking", self.tracking_ms),
            ("decision", self.decision_ms),
        ]
    }
}

/// The result of one timestep.
#[derive(Debug, Clone)]
pub struct StepOutput {
    /// Step counter (0-based).
    pub frame: u64,
    /// Time stamp (s).
    pub t_s: f64,
    /// Stage 3 diagnostics (blobs, hypotheses, masks).
    pub hypotheses: HypothesisOutput,
    /// U_k used for the prediction into this step: the flow's, fused with the wheel
    /// encoder's along x when the step had an [`Odometry`].
    pub motion: GroundMotion,
    /// Live tracks after the step.
    pub tracks: Vec<TrackReport>,
    /// Targets decided in this step.
    pub new_targets: Vec<HarvestTarget>,
    /// (track id, index into `hypotheses.hypotheses`, squared Mahalanobis distance) of
    /// each association of this step.
    pub associations: Vec<(u64, usize, f64)>,
    /// Per-stage timings.
    pub timings: StageTimings,
    /// Per-camera probability ground images (grid size).
    pub ground: Vec<GrayImage>,
    /// Per-camera head-map ground images (grid size, [`HeadSampler::ground_image`])
    /// after [`Pipeline::set_head_maps_always`], else empty (the walk reads the head cue
    /// cell by cell).
    pub head_ground: Vec<GrayImage>,
    /// Colour models fitted this step (per camera).
    pub colour_models: Vec<ColourModel>,
}

/// The perception pipeline of one rig.
#[derive(Debug)]
pub struct Pipeline {
    cameras: Vec<Camera>,
    geometry: Vec<CameraGeometry>,
    config: PipelineConfig,
    grid: GroundGrid,
    warp: Vec<GroundWarpMap>,
    /// Make whole head ground images at every step (for kept steps).
    head_maps_always: bool,
    /// Reused per-camera probability buffers (crop size).
    buffers: Vec<std::sync::Mutex<Vec<u8>>>,
    flow_grid: GroundGrid,
    flow_warp: Vec<GroundWarpMap>,
    tracker: Tracker,
    prev_flow: Option<Vec<u8>>,
    /// The flow's pyramids: this step's previous pyramid is the last step's next one.
    flow_state: std::sync::Mutex<FlowState>,
    last_motion_m: [f64; 2],
    prev_t_s: Option<f64>,
    frame: u64,
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// Stage 1's output for one camera: the colour model, the head model (when the head cue
/// is read and the image has one) and the probability map of the crop pixels the ground
/// warp samples.
struct CameraMaps1 {
    model: ColourModel,
    head_model: Option<ColourModel>,
    probability: Vec<u8>,
}

/// Stage 2's output: the per-camera probability (and head-map) ground images, the mean
/// luminance on the flow grid, and stage 1's colour models passed through.
struct GroundImages {
    ground: Vec<GrayImage>,
    head_ground: Vec<GrayImage>,
    head_models: Vec<Option<ColourModel>>,
    flow_img: Vec<u8>,
    models: Vec<ColourModel>,
}

/// Stage 3's result with its wall time (ms).
type TimedHypotheses = (Result<HypothesisOutput, HypothesisError>, f64);

/// Stage 4a's result with its wall time (ms).
type TimedMotion = (Result<GroundMotion, FlowError>, f64);

/// What the pipeline derives from a calibration: the warp maps onto the ground grid and
/// the flow grid, and each camera's foot point and height.
struct CameraMaps {
    warp: Vec<GroundWarpMap>,
    flow_warp: Vec<GroundWarpMap>,
    geometry: Vec<CameraGeometry>,
}

impl CameraMaps {
    fn new(calibration: &Calibration, grid: &GroundGrid, flow_grid: &GroundGrid) -> Result<Self, PipelineError> {
        if calibration.cameras.len() != 3 {
            return Err(PipelineError::CameraCount(calibration.cameras.len()));
        }
        let warp = calibration.cameras.par_iter().map(|c| GroundWarpMap::new(c, grid)).collect::<Result<Vec<_>, _>>()?;
        let flow_warp =
            calibration.cameras.par_iter().map(|c| GroundWarpMap::new_full_image(c, flow_grid)).collect::<Result<Vec<_>, _>>()?;
        let geometry = calibration.cameras.iter().map(|c| CameraGeometry { foot_m: c.foot_m(), height_m: c.centre_m().z }).collect();
        Ok(Self { warp, flow_warp, geometry })
    }
}

impl Pipeline {
    /// Builds the pipeline: validates the camera count, builds the grids and the warp maps.
    ///
    /// # Errors
    /// [`PipelineError::Config`] (a value out of range), [`PipelineError::CameraCount`],
    /// [`PipelineError::Ground`] (region not in view).
    pub fn new(calibration: &Calibration, config: PipelineConfig) -> Result<Self, PipelineError> {
        config.validate()?;
        let grid = GroundGrid::new(&config.ground)?;
        let g = &config.ground;
        let flow_grid = GroundGrid::from_bounds(g.x_min_m, g.x_max_m, g.y_min_m, g.y_max_m, config.flow.m_per_px)?;
        let CameraMaps { warp, flow_warp, geometry } = CameraMaps::new(calibration, &grid, &flow_grid)?;
        let buffers = (0..3).map(|_| std::sync::Mutex::new(Vec::new())).collect();
        Ok(Self {
            cameras: calibration.cameras.clone(),
            geometry,
            config,
            grid,
            warp,
            head_maps_always: false,
            buffers,
            flow_grid,
            flow_warp,
            tracker: Tracker::new(),
            prev_flow: None,
            flow_state: std::sync::Mutex::new(FlowState::new()),
            last_motion_m: [0.0, 0.0],
            prev_t_s: None,
            frame: 0,
        })
    }

    /// Replaces the calibration (e.g. an update of [`crate::online_calib`]): rebuilds the
    /// warp maps and the camera geometry, keeps the tracks, the flow history and the frame
    /// count. On error the pipeline keeps its previous calibration unchanged.
    ///
    /// # Errors
    /// [`PipelineError::CameraCount`], [`PipelineError::Ground`] (region not in view).
    pub fn set_calibration(&mut self, calibration: &Calibration) -> Result<(), PipelineError> {
        let CameraMaps { warp, flow_warp, geometry } = CameraMaps::new(calibration, &self.grid, &self.flow_grid)?;
        self.cameras.clone_from(&calibration.cameras);
        self.warp = warp;
        self.flow_warp = flow_warp;
        self.geometry = geometry;
        Ok(())
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    /// The ground grid of the region of interest.
    #[must_use]
    pub fn grid(&self) -> &GroundGrid {
        &self.grid
    }

    /// The cameras.
    #[must_use]
    pub fn cameras(&self) -> &[Camera] {
        &self.cameras
    }

    /// The tracker (live tracks).
    #[must_use]
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// The ground homographies H_i (diagnostics).
    #[must_use]
    pub fn homographies(&self) -> Vec<Matrix3<f64>> {
        self.cameras.iter().map(Camera::ground_homography).collect()
    }

    /// One timestep on the three camera images taken at `t_s`, with U_k from the optical
    /// flow alone ([`Pipeline::step_with_odometry`] with no reading).
    ///
    /// # Errors
    /// [`PipelineError::ImageCount`], [`PipelineError::Time`], and each stage's error
    /// (e.g. [`GroundError::ImageSize`] for an image of the wrong size).
    pub fn step(&mut self, images: &[&RgbImage], t_s: f64) -> Result<StepOutput, PipelineError> {
        self.step_with_odometry(images, t_s, None)
    }

    /// One timestep on the three camera images taken at `t_s`, with the wheel encoder's
    /// reading of the rig's travel since the previous step, if there is one.
    ///
    /// With a reading, the optical flow is seeded with the encoder's displacement of the
    /// ground (u = -`travel_m`; v keeps the previous step's) instead of the previous
    /// step's U_k, and the step's U_k ([`StepOutput::motion`], what the tracker predicts
    /// with) is [`Odometry::fuse`] of the flow's: along x the inverse-variance weighting
    /// of flow and encoder, or the encoder's alone (variance `sigma_m`²) when the flow
    /// tracked too few points; along y the flow's. That U_k is `measured`, and so the
    /// guess of a next step without a reading. At the first step (no previous image, no
    /// flow) a reading gives U_k along x too; there are no tracks yet to predict.
    /// With `None` this is exactly [`Pipeline::step`].
    ///
    /// # Errors
    /// [`PipelineError::Odometry`] for a reading that is not finite or has a negative
    /// `sigma_m` ([`Odometry::validate`]; checked with the images and the time, before
    /// anything runs, so the pipeline is left unchanged), and those of [`Pipeline::step`].
    pub fn step_with_odometry(&mut self, images: &[&RgbImage], t_s: f64, odometry: Option<Odometry>) -> Result<StepOutput, PipelineError> {
        let t_all = Instant::now();
        self.check_step_inputs(images, t_s)?;
        if let Some(o) = &odometry {
            o.validate()?;
        }
        let mut timings = StageTimings::default();

        // Stage 1: colour model (PCA) of each camera's ROI crop, and the map of the
        // pixels the ground warp samples.
        let t = Instant::now();
        let stage1 = self.probability_maps(images)?;
        timings.probability_ms = ms(t);

        // Stage 2: ground projection of the maps (precomputed bilinear gathers) and of the
        // luminance for the flow.
        let t = Instant::now();
        let GroundImages { ground, head_ground, head_models, flow_img, models } = self.ground_images(images, stage1)?;
        timings.ground_projection_ms = ms(t);

        // Stage 3 and 4a are independent: run them side by side.
        let t = Instant::now();
        // The flow's guess of U_k: the encoder's along x when there is a reading, else
        // the previous step's.
        let guess_m = odometry.map_or(self.last_motion_m, |o| [o.ground_displacement_m(), self.last_motion_m[1]]);
        // The walk's head cue, read cell by cell (none when the configuration is off).
        let heads: Vec<HeadSampler<'_>> = if self.config.hypotheses.uses_head_map() {
            (0..3).map(|i| HeadSampler { image: images[i], warp: &self.warp[i], model: head_models[i].as_ref() }).collect()
        } else {
            Vec::new()
        };
        let ((hyp, hyp_ms), (motion, flow_ms)) = self.hypotheses_and_motion(&ground, &heads, &flow_img, guess_m);
        let hyp = hyp?;
        let motion = motion?;
        let motion = match &odometry {
            Some(o) => o.fuse(&motion),
            None => motion,
        };
        timings.hypotheses_ms = hyp_ms;
        timings.flow_ms = flow_ms;
        let _ = ms(t);

        // Stages 4b and 5: tracking and the decision.
        let (associations, new_targets) =
            track_and_decide(&mut self.tracker, &hyp, &motion, &self.grid, &self.config, (self.frame, t_s), &mut timings)?;

        if motion.measured {
            self.last_motion_m = motion.displacement_m;
        }
        self.prev_flow = Some(flow_img);
        self.prev_t_s = Some(t_s);
        let frame = self.frame;
        self.frame += 1;
        let tracks = self.tracker.tracks.iter().map(TrackReport::of).collect();
        timings.total_ms = ms(t_all);
        Ok(StepOutput {
            frame,
            t_s,
            hypotheses: hyp,
            motion,
            tracks,
            new_targets,
            associations,
            timings,
            ground,
            head_ground,
            colour_models: models,
        })
    }

    /// Makes the whole head ground images ([`StepOutput::head_ground`]) at every step,
    /// whether or not the configuration's toe-end walk reads the head cue, so that steps
    /// kept as [`GroundStep`]s can be replayed with `hypotheses.toe_end_head_threshold`
    /// on. They hold, cell for cell, the values the walk reads, so the step's hypotheses
    /// are unchanged by it.
    pub fn set_head_maps_always(&mut self, on: bool) {
        self.head_maps_always = on;
    }

    /// Each camera's ground foot point and height, as stage 3 uses them (they follow
    /// [`Pipeline::set_calibration`]).
    #[must_use]
    pub fn geometry(&self) -> &[CameraGeometry] {
        &self.geometry
    }

    /// The checks of [`Pipeline::step`]'s images and time: a finite time after the
    /// previous step's, one image per camera, each of its camera's size.
    fn check_step_inputs(&self, images: &[&RgbImage], t_s: f64) -> Result<(), PipelineError> {
        if !t_s.is_finite() {
            return Err(PipelineError::Time { t_s, prev_s: self.prev_t_s.unwrap_or(f64::NAN) });
        }
        if images.len() != self.cameras.len() {
            return Err(PipelineError::ImageCount { got: images.len(), want: self.cameras.len() });
        }
        if let Some(prev) = self.prev_t_s
            && (t_s.is_nan() || t_s <= prev)
        {
            return Err(PipelineError::Time { t_s, prev_s: prev });
        }
        for (img, cam) in images.iter().zip(&self.cameras) {
            if img.width() != cam.width || img.height() != cam.height {
                return Err(GroundError::ImageSize {
                    camera: cam.name.clone(),
                    got_w: img.width(),
                    got_h: img.height(),
                    want_w: cam.width,
                    want_h: cam.height,
                }
                .into());
            }
        }
        Ok(())
    }

    /// Stage 1 per camera (in parallel): the colour model fitted on the ROI crop and the
    /// probability map of the crop pixels the warp samples, in the camera's reused buffer;
    /// the head model too when the head cue is read or kept (an image whose head
    /// reference does not stand apart from its soil has none: its head cue is 0).
    fn probability_maps(&self, images: &[&RgbImage]) -> Result<Vec<CameraMaps1>, PipelineError> {
        let pcfg = &self.config.probability;
        let with_head = self.head_maps_always || self.config.hypotheses.uses_head_map();
        (0..3)
            .into_par_iter()
            .map(|i| {
                let wm = &self.warp[i];
                let err = |cause| PipelineError::Probability { camera: self.cameras[i].name.clone(), cause };
                let (model, head_model) = if with_head {
                    ColourModel::fit_with_head(images[i], wm.crop, pcfg).map_err(err)?
                } else {
                    (ColourModel::fit(images[i], wm.crop, pcfg).map_err(err)?, None)
                };
                let mut buf = std::mem::take(&mut *self.buffers[i].lock().map_err(|_| PipelineError::Poisoned)?);
                buf.resize(wm.crop.2 as usize * wm.crop.3 as usize, 0);
                model.map_crop_spans(images[i], wm.crop, &wm.row_spans, &mut buf).map_err(err)?;
                Ok(CameraMaps1 { model, head_model, probability: buf })
            })
            .collect::<Result<Vec<_>, PipelineError>>()
    }

    /// Stage 2: each camera's probability map warped onto the ground grid (and, after
    /// [`Pipeline::set_head_maps_always`], its whole head ground image) and the mean of
    /// the three cameras' luminance on the flow grid; the colour models are passed
    /// through and the buffers go back to their slots for the next step.
    fn ground_images(&self, images: &[&RgbImage], stage1: Vec<CameraMaps1>) -> Result<GroundImages, PipelineError> {
        let (gw, gh) = (self.grid.width_px, self.grid.height_px);
        let fsize = self.flow_grid.width_px as usize * self.flow_grid.height_px as usize;
        let stage2: Vec<(GrayImage, Option<GrayImage>, Vec<u8>)> = (0..3)
            .into_par_iter()
            .map(|i| {
                let mut g = GrayImage::new(gw, gh);
                self.warp[i].warp_into(&stage1[i].probability, &mut g)?;
                let head = self
                    .head_maps_always
                    .then(|| HeadSampler { image: images[i], warp: &self.warp[i], model: stage1[i].head_model.as_ref() }.ground_image());
                let mut f = vec![0u8; fsize];
                self.flow_warp[i].warp_luma(images[i].as_raw(), &mut f)?;
                Ok((g, head, f))
            })
            .collect::<Result<Vec<_>, GroundError>>()?;
        let mut models = Vec::with_capacity(3);
        let mut head_models = Vec::with_capacity(3);
        for (i, m) in stage1.into_iter().enumerate() {
            models.push(m.model);
            head_models.push(m.head_model);
            if let Ok(mut slot) = self.buffers[i].lock() {
                *slot = m.probability;
            }
        }
        let mut ground = Vec::with_capacity(3);
        let mut head_ground = Vec::new();
        let mut flow_img = vec![0u16; fsize];
        for (g, h, f) in stage2 {
            ground.push(g);
            head_ground.extend(h);
            for (a, b) in flow_img.iter_mut().zip(&f) {
                *a += u16::from(*b);
            }
        }
        let flow_img: Vec<u8> = flow_img.iter().map(|v| (v / 3) as u8).collect();
        Ok(GroundImages { ground, head_ground, head_models, flow_img, models })
    }

    /// Stages 3 and 4a side by side: the hypotheses of the ground images and U_k from the
    /// previous step's flow image to this one's, seeded with `guess_m` (unmeasured at the
    /// first step), each with its wall time (ms).
    fn hypotheses_and_motion(
        &self,
        ground: &[GrayImage],
        heads: &[HeadSampler<'_>],
        flow_img: &[u8],
        guess_m: [f64; 2],
    ) -> (TimedHypotheses, TimedMotion) {
        let flow_cfg = &self.config.flow;
        rayon::join(
            || {
                let t = Instant::now();
                (find_hypotheses_with_head_samplers(ground, heads, &self.geometry, &self.grid, &self.config.hypotheses), ms(t))
            },
            || {
                let t = Instant::now();
                let m = match &self.prev_flow {
                    // FlowState reuses its pyramid only when `prev` is the image it was
                    // built from, so the result is the stateless call's; a poisoned lock
                    // just costs the reuse.
                    Some(prev) => match self.flow_state.lock() {
                        Ok(mut st) => st.ground_motion(prev, flow_img, &self.flow_grid, guess_m, flow_cfg),
                        Err(_) => ground_motion(prev, flow_img, &self.flow_grid, guess_m, flow_cfg),
                    },
                    None => Ok(GroundMotion::unmeasured([0.0, 0.0], flow_cfg.min_motion_variance_m2)),
                };
                (m, ms(t))
            },
        )
    }
}

/// A step's associations (as [`crate::tracking::TrackingDiagnostics::associations`]) and its new targets.
type TrackedAndDecided = (Vec<(u64, usize, f64)>, Vec<HarvestTarget>);

/// Stages 4b and 5 of a step (shared by [`Pipeline::step`] and [`GroundReplay::step`]):
/// the tracker's step on the hypotheses and U_k, then the decision at (frame, t_s); the
/// associations and the new targets, with both stages' wall times put in `timings`.
fn track_and_decide(
    tracker: &mut Tracker,
    hyp: &HypothesisOutput,
    motion: &GroundMotion,
    grid: &GroundGrid,
    config: &PipelineConfig,
    (frame, t_s): (u64, f64),
    timings: &mut StageTimings,
) -> Result<TrackedAndDecided, PipelineError> {
    let t = Instant::now();
    let diag = tracker.step(&hyp.hypotheses, motion, grid, &config.tracking)?;
    timings.tracking_ms = ms(t);
    let t = Instant::now();
    let new_targets = decide(tracker, frame, t_s, &config.decision);
    timings.decision_ms = ms(t);
    Ok((diag.associations, new_targets))
}

/// What stages 3–5 take of a timestep, as stages 1, 2 and 4a made it: the per-camera
/// probability ground images, the ground motion U_k and the cameras' geometry. A run's
/// steps kept this way ([`StepOutput::ground`], [`StepOutput::motion`],
/// [`Pipeline::geometry`]) can be run again through [`GroundReplay`] with other
/// thresholds of those stages, without the images.
#[derive(Debug, Clone)]
pub struct GroundStep {
    /// Time stamp, s.
    pub t_s: f64,
    /// Per-camera probability ground images (the grid's size).
    pub ground: Vec<GrayImage>,
    /// Per-camera head-map ground images ([`StepOutput::head_ground`]); empty when the
    /// run made none.
    pub head_ground: Vec<GrayImage>,
    /// U_k from the previous step to this one.
    pub motion: GroundMotion,
    /// Each camera's ground foot point and height at this step.
    pub geometry: Vec<CameraGeometry>,
}

/// Stages 3 (hypotheses), 4b (tracking) and 5 (decision) over [`GroundStep`]s: the same
/// computation as [`Pipeline::step`] from the ground images on, so that a run's steps
/// replayed with the run's own configuration give its tracks and targets exactly, and
/// with other `hypotheses`, `tracking` or `decision` thresholds give what the pipeline
/// would have done with them (the `probability`, `ground` and `flow` sections act before
/// the ground images and are not replayed: the grid must be the one the steps were made
/// on).
#[derive(Debug, Clone)]
pub struct GroundReplay {
    config: PipelineConfig,
    grid: GroundGrid,
    tracker: Tracker,
    prev_t_s: Option<f64>,
    frame: u64,
}

impl GroundReplay {
    /// A replay with `config` (validated; its `ground` section gives the grid).
    ///
    /// # Errors
    /// [`PipelineError::Config`], [`PipelineError::Ground`].
    pub fn new(config: PipelineConfig) -> Result<Self, PipelineError> {
        config.validate()?;
        let grid = GroundGrid::new(&config.ground)?;
        Ok(Self { config, grid, tracker: Tracker::new(), prev_t_s: None, frame: 0 })
    }

    /// The ground grid.
    #[must_use]
    pub fn grid(&self) -> &GroundGrid {
        &self.grid
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    /// One step; the output's `colour_models` is empty and its stage 1, 2 and 4a
    /// timings are zero (those stages are not run).
    ///
    /// # Errors
    /// [`PipelineError::Time`] (not after the previous step), [`PipelineError::Hypotheses`]
    /// (not three images of the grid's size or three cameras), [`PipelineError::Tracking`].
    pub fn step(&mut self, input: &GroundStep) -> Result<StepOutput, PipelineError> {
        let t_all = Instant::now();
        let t_s = input.t_s;
        if !t_s.is_finite() || self.prev_t_s.is_some_and(|p| t_s <= p) {
            return Err(PipelineError::Time { t_s, prev_s: self.prev_t_s.unwrap_or(f64::NAN) });
        }
        let mut timings = StageTimings::default();
        let t = Instant::now();
        if self.config.hypotheses.uses_head_map() && input.head_ground.is_empty() {
            return Err(PipelineError::Hypotheses(HypothesisError::BadInput(format!(
                "hypotheses.toe_end_head_threshold {} reads head maps, and the step at t = {t_s} s was kept without them \
                 (the run's own configuration had the walk on the probability alone)",
                self.config.hypotheses.toe_end_head_threshold
            ))));
        }
        let hyp = find_hypotheses_with_heads(&input.ground, &input.head_ground, &input.geometry, &self.grid, &self.config.hypotheses)?;
        timings.hypotheses_ms = ms(t);
        let (associations, new_targets) =
            track_and_decide(&mut self.tracker, &hyp, &input.motion, &self.grid, &self.config, (self.frame, t_s), &mut timings)?;
        self.prev_t_s = Some(t_s);
        let frame = self.frame;
        self.frame += 1;
        timings.total_ms = ms(t_all);
        Ok(StepOutput {
            frame,
            t_s,
            hypotheses: hyp,
            motion: input.motion,
            tracks: self.tracker.tracks.iter().map(TrackReport::of).collect(),
            new_targets,
            associations,
            timings,
            ground: input.ground.clone(),
            head_ground: input.head_ground.clone(),
            colour_models: Vec::new(),
        })
    }
}
