//! The closed loop's targets source (docs/design.md §1): at each camera period the renderer
//! draws the three cameras at the rig's pose (vibration included) from the physics'
//! spear states (standing spears, stumps, flying and carried pieces); the perception
//! pipeline gets only the three RGB images and the time stamp; its harvest targets are
//! mapped from its ground frame (the rig frame at the frame's time) into the world by
//! the tractor's odometry (nominal travel, no vibration: what a real machine knows),
//! and held back by the pipeline's latency (measured wall time of the step, or
//! `run.pipeline_latency_s`) before the robot may use them.
//!
//! Obstacles for the robot are the pipeline's valid tracks, as cylinders of the track's
//! estimated height from its base to its tip, leaning as the mean of its associated
//! hypotheses' triangulated tips says.
//!
//! With a recording attached ([`PipelineTargets::record_to`]) every frame goes into an
//! MCAP file: the three camera images and calibrations, the transforms world → rig →
//! cameras and rig → robot platform, the ground-truth spear pieces (standing, stumps,
//! flying and carried), and the pipeline's tracks and targets.

use std::collections::BTreeMap;

use glam::{Affine3A, Vec3};
use image::RgbImage;
use pipeline::track_report::TrackRecord;
use pipeline::{HarvestTarget, Pipeline, PipelineConfig, StageTimings};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use render::{Outputs, Renderer, SpearInstance};
use sim::SimError;
use sim::oracle::{TargetSource, ViewHorizon};
use sim::target::{Obstacle, Target};
use sim::world::WorldView;

use crate::Scenario;
use crate::closed_loop::faults::{FaultInjector, FaultReport};
use crate::closed_loop::online_calibration::OnlineCalibrator;
use crate::io::calibration::true_calibration;
use crate::io::mcap_out::{Cylinder, Recorder, SPEARS_TOPIC, TARGETS_TOPIC, TRACKS_TOPIC};

/// JPEG quality of the camera images in a run's recording.
pub const RECORD_JPEG_QUALITY: u8 = 90;

/// How far outside the bed (its length and width) a target may lie before the closed
/// loop refuses it as impossible, m: a base estimate's error is millimetres.
pub const BED_TOLERANCE_M: f64 = 0.05;

/// Radius given to obstacles built from tracks (the pipeline estimates no diameter), m.
pub const OBSTACLE_RADIUS_M: f32 = 0.007;

/// Largest horizontal reach of a spear's tip from its base taken as a lean, m; a
/// triangulated tip farther off is a mis-triangulation and is not used.
pub const MAX_LEAN_REACH_M: f64 = 0.15;

/// A harvest target as the pipeline issued it, in the world frame (by odometry).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct IssuedTarget {
    /// Track id.
    pub track_id: u64,
    /// Frame time of the decision, s.
    pub t_s: f64,
    /// Time from which the robot may use it (decision + latency), s.
    pub available_s: f64,
    /// Estimated base position, world frame, m.
    pub xy_m: [f64; 2],
    /// Estimated height, m.
    pub height_m: f64,
}

/// A frame kept for the report's overlays.
#[derive(Debug, Clone)]
pub struct OverlayFrame {
    /// Frame index.
    pub frame: u64,
    /// Time, s.
    pub t_s: f64,
    /// Ground overlay above the three camera views (thesis figure 4.12).
    pub image: RgbImage,
}

/// Everything the closed loop's perception did.
#[derive(Debug, Clone, Default)]
pub struct PerceptionLog {
    /// Targets, in order of decision.
    pub targets: Vec<IssuedTarget>,
    /// Valid tracks at their last estimate, by id, in the world frame: `state` is the
    /// base's world x, y (m, by odometry) and the height l (m); the covariance is the
    /// rig frame's, which the odometry's translation leaves unchanged.
    pub tracks: BTreeMap<u64, TrackRecord>,
    /// Wall time of each pipeline step, ms.
    pub step_ms: Vec<f64>,
    /// Stage timings of each step.
    pub stages: Vec<StageTimings>,
    /// Wall time of each three-camera render, ms.
    pub render_ms: Vec<f64>,
    /// Frames perceived.
    pub frames: u64,
    /// Frames whose pipeline step failed (frame, message); the loop goes on without them.
    pub failures: Vec<(u64, String)>,
    /// Sampled overlays.
    pub overlays: Vec<OverlayFrame>,
    /// What the faults did, and the targets refused.
    pub faults: FaultReport,
    /// Where each render's time went (encoding, rasterising by pass, readback).
    pub render_timing: Vec<render::RenderTiming>,
    /// Wall time of the frames by part, s.
    pub cost: FrameCost,
    /// The cameras' names, in render order.
    pub camera_names: Vec<String>,
    /// Each step checked against the ground truth, per harvestable spear (the failure
    /// analysis, `crate::perception_failures`).
    pub trace: crate::perception_failures::StageTrace,
    /// Each successful step as stages 3–5 take it (ground images, motion, geometry),
    /// kept only after [`PipelineTargets::keep_ground_steps`]: the input of
    /// [`crate::closed_loop::replay`].
    pub ground_steps: Vec<pipeline::GroundStep>,
}

/// Wall time the closed loop's frames spent in each part, s (sums over the run).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct FrameCost {
    /// Uploading each frame's spear instances to the renderer.
    pub upload_s: f64,
    /// Rendering the three cameras, readback and lens distortion included.
    pub render_s: f64,
    /// Turning the renders into images and applying the faults.
    pub images_s: f64,
    /// The online calibration's observation of each frame.
    pub online_calibration_s: f64,
    /// The pipeline's steps.
    pub pipeline_s: f64,
    /// Writing the MCAP recording.
    pub recording_s: f64,
    /// The rest: issuing targets, tracks and obstacles, and the overlays.
    pub bookkeeping_s: f64,
}

impl FrameCost {
    /// The sum of the parts, s.
    #[must_use]
    pub fn total_s(&self) -> f64 {
        self.upload_s + self.render_s + self.images_s + self.online_calibration_s + self.pipeline_s + self.recording_s + self.bookkeeping_s
    }
}

/// Seconds since `*mark`, moving `*mark` to now.
fn lap(mark: &mut std::time::Instant) -> f64 {
    let now = std::time::Instant::now();
    let dt = (now - *mark).as_secs_f64();
    *mark = now;
    dt
}

/// Renderer + pipeline as the robot's targets source.
pub struct PipelineTargets<'b> {
    bed: &'b scenes::Bed,
    renderer: Renderer,
    lighting: render::LightingParams,
    rig_from_cameras: Vec<Affine3A>,
    names: Vec<String>,
    pipeline: Pipeline,
    period_s: f64,
    fixed_latency_s: Option<f64>,
    seed: u64,
    /// The rig's nominal travel as of the last frame.
    rig_path: scenes::RigPath,
    /// The wheel encoder the pipeline gets its travel from.
    encoder: WheelEncoder,
    cut_height_m: f64,
    pending: Vec<Target>,
    obstacles: Vec<Obstacle>,
    obstacle_of_track: BTreeMap<u64, usize>,
    /// Per track: the sum of its associated hypotheses' (tip − base) in x, y (m) and
    /// their count; the mean is the spear's lean, which makes its obstacle reach over.
    lean_of_track: BTreeMap<u64, ([f64; 2], u32)>,
    overlay_at: Vec<u64>,
    log: PerceptionLog,
    recorder: Option<(std::path::PathBuf, Recorder<std::io::BufWriter<std::fs::File>>)>,
    online: Option<OnlineCalibrator>,
    faults: FaultInjector,
    /// The bed's extent a target must lie in: x from, x to, |y| up to, m.
    bed_extent_m: [f64; 3],
    /// Keep each step's [`pipeline::GroundStep`] in the log.
    keep_ground_steps: bool,
}

/// Why the closed loop refuses a target the pipeline emitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Refusal {
    /// A coordinate or the height is not finite.
    NonFinite,
    /// Outside the bed (with [`BED_TOLERANCE_M`]).
    OutsideBed,
    /// The same track, or within 2 mm of an earlier target.
    Duplicate,
}

/// The extent a target must lie in: x from, x to, |y| up to (world frame, m).
pub(crate) fn bed_extent_m(scenario: &Scenario) -> [f64; 3] {
    [-BED_TOLERANCE_M, f64::from(scenario.bed.length_m) + BED_TOLERANCE_M, 0.5 * f64::from(scenario.bed.width_m) + BED_TOLERANCE_M]
}

/// Whether a target of `track_id` at world `xy` with `height_m` is refused, given the
/// targets issued before it and the bed's extent ([`bed_extent_m`]).
pub(crate) fn refusal(issued: &[IssuedTarget], extent_m: [f64; 3], track_id: u64, xy: [f64; 2], height_m: f64) -> Option<Refusal> {
    if !(xy[0].is_finite() && xy[1].is_finite() && height_m.is_finite()) {
        return Some(Refusal::NonFinite);
    }
    let [x0, x1, half_w] = extent_m;
    if !(x0..=x1).contains(&xy[0]) || xy[1].abs() > half_w {
        return Some(Refusal::OutsideBed);
    }
    if issued.iter().any(|t| t.track_id == track_id || (t.xy_m[0] - xy[0]).hypot(t.xy_m[1] - xy[1]) < 0.002) {
        return Some(Refusal::Duplicate);
    }
    None
}

/// World position of a rig-ground-frame point at `t_s` on the rig's nominal travel
/// `rig` (what the robot's controller knows from the wheel encoder between the frame
/// and the cut), m.
pub fn world_by_odometry(rig: &scenes::RigPath, t_s: f64, x_m: f64, y_m: f64) -> [f64; 2] {
    if rig.is_constant() { [x_m + rig.start_x_m() + rig.last_speed_m_per_s() * t_s, y_m] } else { [x_m + rig.x_at(t_s), y_m] }
}

/// A valid track's record in the world frame by odometry at `t_s` (`None` when its
/// position or height is not finite): what [`PerceptionLog::tracks`] keeps.
pub(crate) fn world_track(rig: &scenes::RigPath, t_s: f64, tr: &pipeline::TrackReport) -> Option<TrackRecord> {
    let xy = world_by_odometry(rig, t_s, tr.state[0], tr.state[1]);
    let h = tr.state[2];
    (xy[0].is_finite() && xy[1].is_finite() && h.is_finite()).then(|| TrackRecord { state: [xy[0], xy[1], h], ..tr.record.clone() })
}

impl<'b> PipelineTargets<'b> {
    /// A source for `scenario` over `bed`, with the renderer's true calibration. Keeps
    /// overlays of the frames listed in `overlay_frames`.
    ///
    /// # Errors
    /// No GPU adapter, an invalid camera or pipeline configuration.
    pub fn new(scenario: &Scenario, bed: &'b scenes::Bed, overlay_frames: Vec<u64>) -> anyhow::Result<Self> {
        use anyhow::Context;
        let mounts = &bed.enclosure.rig.cameras;
        let mut renderer = Renderer::new(&scenario.cameras, mounts.len()).context("creating the renderer")?;
        renderer.load_bed(bed).context("uploading the bed")?;
        let calibration = true_calibration(scenario, bed).context("building the true calibration of the rendered cameras")?;
        let config: PipelineConfig = scenario.pipeline.clone();
        let cut_height_m = config.decision.cut_height_m;
        let online = OnlineCalibrator::new(scenario, &calibration)?;
        let pipeline = Pipeline::new(online.as_ref().map_or(&calibration, |o| o.current()), config).context("scenario [pipeline]")?;
        Ok(Self {
            bed,
            renderer,
            lighting: scenario.lighting.clone(),
            rig_from_cameras: mounts.iter().map(scenes::CameraMount::rig_from_camera).collect(),
            names: mounts.iter().map(|c| c.name.clone()).collect(),
            pipeline,
            period_s: 1.0 / f64::from(scenario.run.camera_rate_hz),
            fixed_latency_s: scenario.run.pipeline_latency_s,
            seed: scenario.run.seed,
            rig_path: scenario.tractor.initial_path(),
            encoder: WheelEncoder::new(f64::from(scenario.tractor.encoder_noise_m_per_m), scenario.run.seed),
            cut_height_m,
            pending: Vec::new(),
            obstacles: Vec::new(),
            obstacle_of_track: BTreeMap::new(),
            lean_of_track: BTreeMap::new(),
            overlay_at: overlay_frames,
            log: PerceptionLog { camera_names: mounts.iter().map(|c| c.name.clone()).collect(), ..PerceptionLog::default() },
            recorder: None,
            online,
            faults: FaultInjector::new(&scenario.faults, scenario.run.seed),
            bed_extent_m: bed_extent_m(scenario),
            keep_ground_steps: false,
        })
    }

    /// Keeps every successful step's [`pipeline::GroundStep`] in the log, with its head
    /// maps so that replays can turn the toe-end walk's head cue on (about 3.6 MB a step
    /// with the default 0.6 m x 1 m grid at 1 mm).
    pub fn keep_ground_steps(&mut self) {
        self.keep_ground_steps = true;
        self.pipeline.set_head_maps_always(true);
    }

    /// The online calibration of a `run.calibration = "online"` run (its attempts so far).
    #[must_use]
    pub fn online_calibration(&self) -> Option<&OnlineCalibrator> {
        self.online.as_ref()
    }

    /// Records every frame into the MCAP file `path` (created or replaced).
    ///
    /// # Errors
    /// The file cannot be created.
    pub fn record_to(&mut self, path: &std::path::Path) -> anyhow::Result<()> {
        use anyhow::Context;
        let f = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let rec = Recorder::new(std::io::BufWriter::new(f)).with_context(|| format!("cannot write {}", path.display()))?;
        self.recorder = Some((path.to_owned(), rec));
        Ok(())
    }

    /// Finishes the recording, if any (its summary and indexes).
    ///
    /// # Errors
    /// The file cannot be written.
    pub fn finish_recording(&mut self) -> anyhow::Result<()> {
        use anyhow::Context;
        if let Some((path, rec)) = self.recorder.take() {
            rec.finish().with_context(|| format!("cannot write {}", path.display()))?;
        }
        Ok(())
    }

    /// Records what the cameras and the physics show at this frame.
    fn record_frame(&mut self, view: &WorldView<'_>, shots: &[render::CameraImage]) -> anyhow::Result<()> {
        use anyhow::Context;
        let bed = self.bed;
        let Some((path, rec)) = self.recorder.as_mut() else { return Ok(()) };
        let ctx = || format!("cannot write {}", path.display());
        let t_ns = (view.t_s * 1e9).round().max(0.0) as u64;
        let cams: Vec<(String, Affine3A)> = shots.iter().map(|c| (c.name.clone(), c.world_from_camera)).collect();
        let robot = Affine3A::from_translation(view.platform_rig_m.as_vec3());
        rec.transforms(&view.world_from_rig, &cams, &[("robot_platform", robot)], t_ns).with_context(ctx)?;
        for c in shots {
            // JPEG (quality 90): a run's recording is for looking at; PNG would be
            // about 2 MB per image at 1024x768, JPEG is about a tenth of it.
            let mut jpeg = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, RECORD_JPEG_QUALITY)
                .encode(&c.rgb, c.width, c.height, image::ExtendedColorType::Rgb8)
                .context("encoding a camera image as JPEG")?;
            rec.camera_encoded(c, &jpeg, "jpeg", t_ns).with_context(ctx)?;
        }
        let pieces: Vec<Cylinder> = view
            .pieces
            .iter()
            .filter_map(|p| {
                let s = bed.spears.get(p.index)?;
                let mut c = Cylinder::spear(s);
                c.base_m = p.world_from_shape.transform_point3(s.point_at(p.s_range[0]));
                c.tip_m = p.world_from_shape.transform_point3(s.point_at(p.s_range[1]));
                c.diameter_m = 2.0 * s.radius_at(p.s_range[0]);
                Some(c)
            })
            .collect();
        rec.cylinders(SPEARS_TOPIC, "spears", "world", &pieces, t_ns).with_context(ctx)
    }

    /// Records the pipeline's tracks and targets so far, at `t_s`.
    fn record_perception(&mut self, t_s: f64) -> anyhow::Result<()> {
        let t0 = std::time::Instant::now();
        let r = self.record_perception_untimed(t_s);
        self.log.cost.recording_s += t0.elapsed().as_secs_f64();
        r
    }

    /// [`Self::record_perception`] without its timing.
    fn record_perception_untimed(&mut self, t_s: f64) -> anyhow::Result<()> {
        use anyhow::Context;
        let Some((path, rec)) = self.recorder.as_mut() else { return Ok(()) };
        let t_ns = (t_s * 1e9).round().max(0.0) as u64;
        let upright = |xy: [f64; 2], h: f64, d: f32, rgba: [f32; 4]| Cylinder {
            base_m: Vec3::new(xy[0] as f32, xy[1] as f32, 0.0),
            tip_m: Vec3::new(xy[0] as f32, xy[1] as f32, h.max(0.005) as f32),
            diameter_m: d,
            taper: 1.0,
            rgba,
        };
        let tracks: Vec<Cylinder> =
            self.log.tracks.values().map(|t| upright([t.state[0], t.state[1]], t.state[2], 0.02, [1.0, 0.6, 0.1, 0.5])).collect();
        let targets: Vec<Cylinder> =
            self.log.targets.iter().map(|t| upright(t.xy_m, self.cut_height_m, 0.03, [1.0, 0.0, 1.0, 0.8])).collect();
        rec.cylinders(TRACKS_TOPIC, "tracks", "world", &tracks, t_ns).with_context(|| format!("cannot write {}", path.display()))?;
        rec.cylinders(TARGETS_TOPIC, "targets", "world", &targets, t_ns).with_context(|| format!("cannot write {}", path.display()))
    }

    /// Name of the GPU adapter.
    #[must_use]
    pub fn adapter_name(&self) -> &str {
        self.renderer.adapter_name()
    }

    /// What the perception did so far.
    #[must_use]
    pub fn log(&self) -> &PerceptionLog {
        &self.log
    }

    /// Takes the log out.
    #[must_use]
    pub fn into_log(mut self) -> PerceptionLog {
        self.log.faults = self.faults.report().clone();
        self.log
    }

    /// Whether the closed loop refuses a target the pipeline emitted: non-finite, outside
    /// the bed, or a duplicate (the same track, or within 2 mm of an earlier target).
    /// Each refusal is counted in the report's `faults`.
    fn refuse(&mut self, track_id: u64, xy: [f64; 2], height_m: f64) -> bool {
        let Some(why) = refusal(&self.log.targets, self.bed_extent_m, track_id, xy, height_m) else { return false };
        let r = self.faults.report_mut();
        match why {
            Refusal::NonFinite => r.targets_non_finite += 1,
            Refusal::OutsideBed => r.targets_outside_bed += 1,
            Refusal::Duplicate => r.targets_duplicate += 1,
        }
        true
    }

    /// World position of a rig-ground-frame point at `t_s` by odometry, m.
    fn to_world(&self, t_s: f64, x_m: f64, y_m: f64) -> [f64; 2] {
        world_by_odometry(&self.rig_path, t_s, x_m, y_m)
    }

    fn instances(&self, view: &WorldView<'_>) -> Vec<SpearInstance> {
        let mut out = Vec::with_capacity(view.pieces.len() + self.bed.stubs.len());
        for p in &view.pieces {
            let Some(s) = self.bed.spears.get(p.index) else { continue };
            let mut inst = SpearInstance::standing(s);
            inst.world_from_shape = p.world_from_shape;
            inst.s_range = p.s_range;
            out.push(inst);
        }
        out.extend(self.bed.stubs.iter().map(SpearInstance::standing));
        out
    }
}

impl PipelineTargets<'_> {
    /// One frame: render, perceive, issue targets (the body of [`TargetSource::observe`]),
    /// adding each part's wall time to the log's [`FrameCost`].
    fn observe_frame(&mut self, view: &WorldView<'_>) -> Result<(), SimError> {
        let frame = self.log.frames;
        self.log.frames += 1;
        self.rig_path.clone_from(view.rig_path);
        let mut mark = std::time::Instant::now();
        let instances = self.instances(view);
        self.renderer.set_spears(&instances);
        self.log.cost.upload_s += lap(&mut mark);
        let frame_seed = self.seed.wrapping_mul(1_000_003).wrapping_add(frame);
        let lighting = self.faults.lighting(&self.lighting, view.t_s);
        let mounts = self.faults.mounts(&self.rig_from_cameras, view.t_s);
        let shots = self
            .renderer
            .render(view.world_from_rig, &mounts, &self.names, &lighting, Outputs::RGB, frame_seed)
            .map_err(|e| SimError::Source(format!("rendering frame {frame} at t = {:.3} s: {e}", view.t_s)))?;
        let render_s = lap(&mut mark);
        self.log.cost.render_s += render_s;
        self.log.render_ms.push(render_s * 1e3);
        self.log.render_timing.push(self.renderer.last_timing());
        let source_err = |e: anyhow::Error| SimError::Source(format!("{e:#}"));
        self.record_frame(view, &shots).map_err(source_err)?;
        self.log.cost.recording_s += lap(&mut mark);
        let images: Vec<RgbImage> = shots
            .into_iter()
            .map(|c| {
                RgbImage::from_raw(c.width, c.height, c.rgb).ok_or_else(|| SimError::Source(format!("camera {}: short image", c.name)))
            })
            .collect::<Result<_, _>>()?;
        // A camera that delivers nothing: the step is skipped, the tracks predicted across it.
        let Some(images) = self.faults.images(images, view.t_s) else {
            self.log.cost.images_s += lap(&mut mark);
            return self.record_perception(view.t_s).map_err(source_err);
        };
        self.log.cost.images_s += lap(&mut mark);
        if let Some(online) = &mut self.online {
            online.observe(frame, &images, &mut self.pipeline);
            self.log.cost.online_calibration_s += lap(&mut mark);
        }
        let refs: Vec<&RgbImage> = images.iter().collect();
        // The time stamp the machine knows (the frame's time, or a jittered one), used by
        // the pipeline and by the odometry alike.
        let t = self.faults.stamp(view.t_s);
        let odometry = self.encoder.measure(view.rig_path.x_at(view.t_s));
        let step = self.pipeline.step_with_odometry(&refs, t, odometry);
        self.log.cost.pipeline_s += lap(&mut mark);
        let step = match step {
            Ok(s) => s,
            Err(e) => {
                self.log.failures.push((frame, e.to_string()));
                self.faults.report_mut().pipeline_errors += 1;
                return self.record_perception(view.t_s).map_err(source_err);
            }
        };
        self.log.step_ms.push(step.timings.total_ms);
        self.log.stages.push(step.timings);
        if self.keep_ground_steps {
            let geometry = self.pipeline.geometry().to_vec();
            self.log.ground_steps.push(pipeline::GroundStep {
                t_s: t,
                ground: step.ground.clone(),
                head_ground: step.head_ground.clone(),
                motion: step.motion,
                geometry,
            });
        }
        let rig_x0_m = self.to_world(t, 0.0, 0.0)[0];
        let threshold = self.pipeline.config().hypotheses.probability_threshold;
        self.log.trace.observe(self.bed, self.pipeline.grid(), &step, rig_x0_m, threshold);
        let latency = self.fixed_latency_s.unwrap_or(step.timings.total_ms * 1e-3);
        for tg in &step.new_targets {
            let xy = self.to_world(t, tg.x_m, tg.y_m);
            if self.refuse(tg.track_id, xy, tg.height_m) {
                continue;
            }
            let issued = IssuedTarget { track_id: tg.track_id, t_s: t, available_s: t + latency, xy_m: xy, height_m: tg.height_m };
            self.log.targets.push(issued);
            self.pending.push(Target {
                id: (tg.track_id & u64::from(u32::MAX)) as u32,
                cut_point_m: Vec3::new(xy[0] as f32, xy[1] as f32, self.cut_height_m as f32),
                height_m: tg.height_m as f32,
                available_s: issued.available_s,
            });
        }
        for &(track_id, hi, _) in &step.associations {
            let Some(hyp) = step.hypotheses.hypotheses.get(hi) else { continue };
            let Some(tip) = hyp.tip_m else { continue };
            let d = [tip.x - hyp.mean_m.x, tip.y - hyp.mean_m.y];
            // A tip more than a spear's length from its base is a mis-triangulation.
            if d.iter().all(|v| v.is_finite()) && d[0].hypot(d[1]) < MAX_LEAN_REACH_M {
                let e = self.lean_of_track.entry(track_id).or_insert(([0.0; 2], 0));
                e.0[0] += d[0];
                e.0[1] += d[1];
                e.1 += 1;
            }
        }
        for tr in step.tracks.iter().filter(|tr| tr.valid) {
            let Some(record) = world_track(&self.rig_path, t, tr) else { continue };
            let [x, y, h] = record.state;
            let xy = [x, y];
            // The odometry is a translation, so the lean is the same in both frames.
            let lean = self.lean_of_track.get(&tr.track_id).map_or([0.0; 2], |(s, n)| [s[0] / f64::from(*n), s[1] / f64::from(*n)]);
            self.log.tracks.insert(tr.track_id, record);
            let o = Obstacle {
                id: (tr.track_id & u64::from(u32::MAX)) as u32,
                base_m: Vec3::new(xy[0] as f32, xy[1] as f32, 0.0),
                tip_m: Vec3::new((xy[0] + lean[0]) as f32, (xy[1] + lean[1]) as f32, h.max(0.0) as f32),
                radius_m: OBSTACLE_RADIUS_M,
            };
            match self.obstacle_of_track.get(&tr.track_id) {
                Some(&i) => self.obstacles[i] = o,
                None => {
                    self.obstacle_of_track.insert(tr.track_id, self.obstacles.len());
                    self.obstacles.push(o);
                }
            }
        }
        if self.overlay_at.contains(&frame) {
            let marks: Vec<HarvestTarget> =
                step.tracks.iter().filter(|tr| tr.targeted).map(|tr| tr.as_harvest_target(step.frame, t, self.cut_height_m)).collect();
            let image = pipeline::overlay::compose_overlay(&step, self.pipeline.grid(), self.pipeline.cameras(), &refs, &marks);
            self.log.overlays.push(OverlayFrame { frame, t_s: t, image });
        }
        self.record_perception(t).map_err(source_err)
    }
}

impl TargetSource for PipelineTargets<'_> {
    fn name(&self) -> &str {
        "pipeline"
    }

    fn frame_period_s(&self) -> Option<f64> {
        Some(self.period_s)
    }

    fn observe(&mut self, view: &WorldView<'_>) -> Result<(), SimError> {
        let t0 = std::time::Instant::now();
        let before = self.log.cost.total_s();
        let r = self.observe_frame(view);
        let c = &mut self.log.cost;
        c.bookkeeping_s += (t0.elapsed().as_secs_f64() - (c.total_s() - before)).max(0.0);
        r
    }

    fn poll(&mut self, t_s: f64, _rig: &scenes::RigPath) -> Vec<Target> {
        if self.pending.is_empty() {
            return Vec::new();
        }
        let (ready, later): (Vec<Target>, Vec<Target>) = self.pending.drain(..).partition(|tg| tg.available_s <= t_s);
        self.pending = later;
        ready
    }

    fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// A spear is seen once it enters the ground region's far edge; its target follows
    /// `min_track_length` frames later (one more for the association), plus the
    /// pipeline's latency (the fixed one, else 50 ms).
    fn view_horizon(&self) -> ViewHorizon {
        let c = self.pipeline.config();
        let frames = f64::from(c.tracking.min_track_length + 1);
        ViewHorizon { rig_x_m: c.ground.x_max_m, latency_s: frames * self.period_s + self.fixed_latency_s.unwrap_or(0.05) }
    }
}

/// The harvester's wheel encoder: the rig's travel since the previous pipeline step,
/// with a Gaussian error of `noise_m_per_m` times the travel (standard deviation).
#[derive(Debug, Clone)]
pub(crate) struct WheelEncoder {
    noise_m_per_m: f64,
    rng: ChaCha8Rng,
    /// The true rig x at the previous measurement, m.
    last_x_m: Option<f64>,
}

impl WheelEncoder {
    /// An encoder with relative error `noise_m_per_m`, its noise seeded by `seed`.
    pub(crate) fn new(noise_m_per_m: f64, seed: u64) -> Self {
        Self { noise_m_per_m: noise_m_per_m.max(0.0), rng: ChaCha8Rng::seed_from_u64(seed ^ 0x0e4c_0de5), last_x_m: None }
    }

    /// The travel measured from the previous call to the rig at true x `x_m` (m);
    /// `None` at the first call.
    pub(crate) fn measure(&mut self, x_m: f64) -> Option<pipeline::Odometry> {
        let last = self.last_x_m.replace(x_m)?;
        let travel = x_m - last;
        let sigma_m = self.noise_m_per_m * travel.abs();
        let noise = Normal::new(0.0, 1.0).map_or(0.0, |n| n.sample(&mut self.rng));
        Some(pipeline::Odometry { travel_m: travel + sigma_m * noise, sigma_m })
    }
}
