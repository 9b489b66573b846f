//! Wheel-encoder odometry ([`Pipeline::step_with_odometry`]) on a ray-cast rig path whose
//! speed varies, against the truth of the path: the rig-frame spear bases and the true
//! travel of every step.
//!
//! The path (30 Hz): 0.5 m/s, up to 2 m/s at 2.5 m/s² (five times the tractor's ~0.5 m/s²,
//! to keep the sequence short), a few frames at 2 m/s, back down to 0.5 m/s at 2.5 m/s²;
//! 1.85 m in 49 frames past seven harvestable spears. The encoder reads the true travel
//! plus seeded Gaussian noise of σ = 1 % of the travel + 1 mm.
//!
//! One rendering of the path feeds every pipeline run (the rendering is most of the
//! cost): with the noisy encoder and with the flow alone ([`Pipeline::step`]), each on
//! every frame, with one frame dropped at 2 m/s, and in a flow outage (no flow point
//! passes the eigenvalue threshold); and with an exact encoder (σ = 0).
//!
//! Observed (this seed): the fused U_k is off the true ground displacement by 0.44 mm RMS
//! along x against the encoder's 1.25 mm (the flow alone: 0.09 mm; the fusion weighs
//! the flow by its reported variance, which has the (1 mm)² floor of
//! `flow.min_motion_variance_m2`, so it gives the encoder ~40 % of the weight); valid
//! tracks in view within 1.7 mm of the spears and those predicted behind the region
//! within 5.4 mm (flow alone 2.6 mm); every spear targeted once within 1.6 mm. On the
//! smooth profile the flow alone copes as well; after the dropped frame it does not, and
//! in a flow outage only the encoder keeps the spears (see the tests).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use pipeline::flow::GroundMotion;
use pipeline::ground::GroundGrid;
use pipeline::synthetic::{SyntheticSpear, render};
use pipeline::{Calibration, GroundReplay, GroundStep, Odometry, Pipeline, PipelineConfig, PipelineError, StepOutput};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::sync::OnceLock;

/// Frame rate, Hz.
const HZ: f64 = 30.0;
/// Acceleration of the speed ramps, m/s².
const ACCEL: f64 = 2.5;
/// The frame not delivered in the dropped-frame runs: at 2 m/s, so that the step after it
/// travels twice as far as the one before (131.9 mm against 62.5 mm).
const DROPPED: [usize; 1] = [21];

/// Bounds on the distance of a valid track to the nearest true spear base, m: in the
/// region of interest (where detections update it) and behind it (predicted with U_k
/// alone, so the sum of the motion errors since it left).
const IN_VIEW_BOUND_M: f64 = 0.003;
const BEHIND_BOUND_M: f64 = 0.010;
/// Behind the region when U_k is the encoder's alone: a random walk of the encoder's
/// noise (~1.3 mm a step, up to ~40 steps: σ ≈ 8 mm).
const BEHIND_ENCODER_ONLY_BOUND_M: f64 = 0.025;
/// Bound on a harvest target's distance to its spear's base, m.
const TARGET_BOUND_M: f64 = 0.003;

/// The speed at each frame, m/s.
fn speeds() -> Vec<f64> {
    let dv = ACCEL / HZ;
    let mut v = vec![0.5; 4];
    while v[v.len() - 1] < 2.0 - 1e-9 {
        v.push((v[v.len() - 1] + dv).min(2.0));
    }
    v.extend([2.0; 3]);
    while v[v.len() - 1] > 0.5 + 1e-9 {
        v.push((v[v.len() - 1] - dv).max(0.5));
    }
    v.extend([0.5; 6]);
    v
}

/// The rig's x at each frame (world frame, m): the speed's exact integral (linear between frames).
fn rig_path() -> Vec<f64> {
    let v = speeds();
    let mut x = vec![0.0];
    for k in 1..v.len() {
        x.push(x[k - 1] + 0.5 * (v[k - 1] + v[k]) / HZ);
    }
    x
}

/// Seven harvestable spears (0.21–0.24 m) along 0.7–2.2 m, alternating sides.
fn spears() -> Vec<SyntheticSpear> {
    [[0.7, 0.05], [0.95, -0.25], [1.2, 0.3], [1.45, -0.05], [1.7, 0.25], [1.95, -0.3], [2.2, 0.1]]
        .iter()
        .enumerate()
        .map(|(i, &base_m)| SyntheticSpear { base_m, height_m: 0.21 + 0.005 * i as f64, diameter_m: 0.012, taper: 0.75 })
        .collect()
}

/// A standard normal sample (Box–Muller).
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The encoder's standard deviation for a travel, m: 1 % plus 1 mm.
fn encoder_sigma_m(travel_m: f64) -> f64 {
    0.01 * travel_m.abs() + 0.001
}

#[derive(Clone, Copy, PartialEq)]
enum Encoder {
    None,
    Noisy,
    Exact,
}

/// One step of a run after the first: the true travel, the encoder's reading (if fed)
/// and the step's U_k.
struct Step {
    travel_m: f64,
    odometry: Option<Odometry>,
    motion: GroundMotion,
}

/// What a run did, measured against the truth.
struct Record {
    steps: Vec<Step>,
    /// Largest distance of a valid track in the region (behind it) to the nearest spear base, m.
    worst_in_view_m: f64,
    worst_behind_m: f64,
    /// Per harvest target: (nearest spear, distance to its base, m).
    targets: Vec<(usize, f64)>,
    /// Whether [`GroundReplay`] of the run's ground steps gave its decisions at every step.
    replay_matches: bool,
}

impl Record {
    fn motion_errors_m(&self) -> Vec<f64> {
        self.steps.iter().map(|s| s.motion.displacement_m[0] + s.travel_m).collect()
    }

    fn encoder_errors_m(&self) -> Vec<f64> {
        self.steps.iter().filter_map(|s| s.odometry.map(|o| o.travel_m - s.travel_m)).collect()
    }

    fn summary(&self) -> String {
        let t: Vec<_> = self.targets.iter().map(|(i, e)| format!("{i}:{:.1}", e * 1e3)).collect();
        format!(
            "U_k x error RMS {:.3} mm (max {:.3}), encoder {}; worst valid track in view {:.2} mm, behind {:.2} mm; targets (spear:mm) {}",
            rms(&self.motion_errors_m()) * 1e3,
            max_abs(&self.motion_errors_m()) * 1e3,
            if self.encoder_errors_m().is_empty() {
                "none".to_string()
            } else {
                format!("RMS {:.3} mm", rms(&self.encoder_errors_m()) * 1e3)
            },
            self.worst_in_view_m * 1e3,
            self.worst_behind_m * 1e3,
            t.join(" ")
        )
    }
}

struct Run {
    encoder: Encoder,
    dropped: &'static [usize],
    pipeline: Pipeline,
    replay: GroundReplay,
    last_frame: Option<usize>,
    record: Record,
}

/// The runs over the one rendering of the path.
struct Runs {
    odometry: Record,
    flow_alone: Record,
    exact: Record,
    odometry_dropped: Record,
    flow_alone_dropped: Record,
    odometry_outage: Record,
    flow_alone_outage: Record,
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, b| a.max(b.abs()))
}

/// Distance of a rig-frame point to the nearest spear base at rig x `rig_x_m`, and that spear.
fn nearest_spear(spears: &[SyntheticSpear], rig_x_m: f64, x: f64, y: f64) -> (usize, f64) {
    spears
        .iter()
        .enumerate()
        .map(|(i, s)| (i, (s.base_m[0] - rig_x_m - x).hypot(s.base_m[1] - y)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap()
}

/// What a step decided (as in `ground_replay.rs`).
fn decided(s: &StepOutput) -> String {
    format!("{:?} {:?} {:?} {:?}", s.hypotheses.hypotheses, s.associations, s.tracks, s.new_targets)
}

impl Run {
    fn new(calib: &Calibration, config: &PipelineConfig, encoder: Encoder, dropped: &'static [usize]) -> Self {
        let mut pipeline = Pipeline::new(calib, config.clone()).unwrap();
        // The replay below reads the head cue from the kept head ground images.
        pipeline.set_head_maps_always(true);
        Self {
            encoder,
            dropped,
            pipeline,
            replay: GroundReplay::new(config.clone()).unwrap(),
            last_frame: None,
            record: Record { steps: Vec::new(), worst_in_view_m: 0.0, worst_behind_m: 0.0, targets: Vec::new(), replay_matches: true },
        }
    }

    /// Frame `k` (rendered at `rig[k]`), unless dropped; `noise` is the frame's standard
    /// normal sample of the encoder noise.
    fn step(&mut self, k: usize, images: &[&image::RgbImage], rig: &[f64], noise: f64, spears: &[SyntheticSpear], grid: &GroundGrid) {
        if self.dropped.contains(&k) {
            return;
        }
        let travel_m = self.last_frame.map_or(0.0, |j| rig[k] - rig[j]);
        let odometry = match self.encoder {
            Encoder::None => None,
            Encoder::Noisy => {
                let sigma_m = encoder_sigma_m(travel_m);
                Some(Odometry { travel_m: travel_m + sigma_m * noise, sigma_m })
            }
            Encoder::Exact => Some(Odometry { travel_m, sigma_m: 0.0 }),
        };
        let t_s = k as f64 / HZ;
        let out = match odometry {
            None => self.pipeline.step(images, t_s).unwrap(),
            Some(o) => self.pipeline.step_with_odometry(images, t_s, Some(o)).unwrap(),
        };
        let kept = GroundStep {
            t_s,
            ground: out.ground.clone(),
            head_ground: out.head_ground.clone(),
            motion: out.motion,
            geometry: self.pipeline.geometry().to_vec(),
        };
        self.record.replay_matches &= decided(&self.replay.step(&kept).unwrap()) == decided(&out);
        if self.last_frame.is_some() {
            self.record.steps.push(Step { travel_m, odometry, motion: out.motion });
        }
        self.last_frame = Some(k);
        let rec = &mut self.record;
        for t in out.tracks.iter().filter(|t| t.valid) {
            let (x, y) = (t.state[0], t.state[1]);
            let (_, d) = nearest_spear(spears, rig[k], x, y);
            let worst = if grid.contains(&nalgebra::Vector2::new(x, y)) { &mut rec.worst_in_view_m } else { &mut rec.worst_behind_m };
            *worst = worst.max(d);
        }
        rec.targets.extend(out.new_targets.iter().map(|t| nearest_spear(spears, rig[k], t.x_m, t.y_m)));
    }
}

/// Renders the path once and runs every pipeline over it (shared by the tests).
fn runs() -> &'static Runs {
    static RUNS: OnceLock<Runs> = OnceLock::new();
    RUNS.get_or_init(|| {
        let calib = Calibration::nominal(800, 600).unwrap();
        let spears = spears();
        let rig = rig_path();
        let config = PipelineConfig::default();
        let grid = GroundGrid::new(&config.ground).unwrap();
        // A flow outage (e.g. featureless soil): no window passes the eigenvalue threshold.
        let mut outage = config.clone();
        outage.flow.min_eigen_threshold = 1.0;
        let mut runs = [
            Run::new(&calib, &config, Encoder::Noisy, &[]),
            Run::new(&calib, &config, Encoder::None, &[]),
            Run::new(&calib, &config, Encoder::Exact, &[]),
            Run::new(&calib, &config, Encoder::Noisy, &DROPPED),
            Run::new(&calib, &config, Encoder::None, &DROPPED),
            Run::new(&calib, &outage, Encoder::Noisy, &[]),
            Run::new(&calib, &outage, Encoder::None, &[]),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for k in 0..rig.len() {
            let images: Vec<_> = calib.cameras.par_iter().map(|c| render(c, rig[k], &spears)).collect();
            let refs: Vec<_> = images.iter().collect();
            let noise = gauss(&mut rng);
            for r in &mut runs {
                r.step(k, &refs, &rig, noise, &spears, &grid);
            }
        }
        let [odometry, flow_alone, exact, odometry_dropped, flow_alone_dropped, odometry_outage, flow_alone_outage] =
            runs.map(|r| r.record);
        Runs { odometry, flow_alone, exact, odometry_dropped, flow_alone_dropped, odometry_outage, flow_alone_outage }
    })
}

/// Every spear targeted exactly once, within [`TARGET_BOUND_M`] of its base.
fn assert_every_spear_targeted_once(name: &str, r: &Record) {
    let n = spears().len();
    for i in 0..n {
        let hits: Vec<_> = r.targets.iter().filter(|t| t.0 == i).collect();
        assert_eq!(hits.len(), 1, "{name}: spear {i} targeted {} times: {}", hits.len(), r.summary());
        assert!(hits[0].1 < TARGET_BOUND_M, "{name}: spear {i}'s target {:.2} mm off: {}", hits[0].1 * 1e3, r.summary());
    }
    assert_eq!(r.targets.len(), n, "{name}: {}", r.summary());
}

/// The run's valid tracks within the bounds of the spear bases.
fn assert_tracks_on_the_spears(name: &str, r: &Record, behind_bound_m: f64) {
    assert!(r.worst_in_view_m < IN_VIEW_BOUND_M, "{name}: a valid track in view is off: {}", r.summary());
    assert!(r.worst_behind_m < behind_bound_m, "{name}: a valid track behind the region is off: {}", r.summary());
}

#[test]
fn the_encoder_keeps_every_spear_tracked_through_the_speed_changes() {
    let runs = runs();
    let r = &runs.odometry;
    eprintln!("with the encoder: {}", r.summary());
    eprintln!("flow alone:       {}", runs.flow_alone.summary());
    assert_eq!(r.steps.len(), rig_path().len() - 1);
    assert!(r.steps.iter().all(|s| s.motion.measured && s.odometry.is_some()));
    assert_every_spear_targeted_once("encoder", r);
    assert_tracks_on_the_spears("encoder", r, BEHIND_BOUND_M);
    // The fused U_k is no worse than the encoder along x: on average below the
    // encoder's actual errors and its stated σ.
    let (fused, enc) = (r.motion_errors_m(), r.encoder_errors_m());
    let sigma: Vec<f64> = r.steps.iter().map(|s| encoder_sigma_m(s.travel_m)).collect();
    assert!(rms(&fused) <= rms(&enc) && rms(&fused) <= rms(&sigma), "{}", r.summary());
    let mean_abs = |v: &[f64]| v.iter().map(|x| x.abs()).sum::<f64>() / v.len() as f64;
    assert!(mean_abs(&fused) <= mean_abs(&enc), "{}", r.summary());
    // The fused variance is below both inputs', so at most the encoder's.
    assert!(r.steps.iter().all(|s| s.motion.variance_m2[0] <= s.odometry.unwrap().sigma_m.powi(2)));
    // Replaying the run's ground steps (with the fused U_k) repeats it.
    assert!(r.replay_matches);
    // On this smooth profile the flow alone copes too (a statement of fact, not a
    // requirement of the encoder input): its tracks stay within the same bounds.
    assert_every_spear_targeted_once("flow alone", &runs.flow_alone);
    assert_tracks_on_the_spears("flow alone", &runs.flow_alone, BEHIND_BOUND_M);
}

#[test]
fn an_exact_encoder_is_used_as_is() {
    let r = &runs().exact;
    eprintln!("exact encoder: {}", r.summary());
    for s in &r.steps {
        let o = s.odometry.unwrap();
        assert_eq!((s.motion.displacement_m[0], s.motion.variance_m2[0]), (-o.travel_m, 0.0), "{:?}", s.motion);
        assert!(s.motion.measured);
    }
    assert_every_spear_targeted_once("exact encoder", r);
    assert_tracks_on_the_spears("exact encoder", r, BEHIND_BOUND_M);
    assert!(r.replay_matches);
}

/// A dropped frame at 2 m/s: the next step travels 131.9 mm where the previous one
/// travelled 62.5 mm. The flow measures that step either way, but seeded with it as the
/// constant-speed guess of the following steps (66.7 mm), the flow alone tracks too few
/// points there and falls back to the stale 131.9 mm for three steps, so the valid
/// tracks behind the region run ~200 mm off their spears. Seeded with the encoder's
/// travel, the flow measures every step.
#[test]
fn after_a_dropped_frame_the_encoder_guess_keeps_u_k_right_where_the_constant_speed_guess_fails() {
    let runs = runs();
    let (r, alone) = (&runs.odometry_dropped, &runs.flow_alone_dropped);
    eprintln!("dropped frame, with the encoder: {}", r.summary());
    eprintln!("dropped frame, flow alone:       {}", alone.summary());
    assert_eq!(r.steps.len(), rig_path().len() - 1 - DROPPED.len());
    assert!(max_abs(&r.motion_errors_m()) < 0.003, "{}", r.summary());
    assert!(rms(&r.motion_errors_m()) <= rms(&r.encoder_errors_m()), "{}", r.summary());
    assert_every_spear_targeted_once("encoder, dropped frame", r);
    assert_tracks_on_the_spears("encoder, dropped frame", r, BEHIND_BOUND_M);
    assert!(r.replay_matches);
    // The flow alone, as it is today: some step after the gap is off by more than 50 mm
    // (the stale guess, unmeasured), and some valid track by more than 20 mm.
    let worst = alone.steps.iter().map(|s| (s.motion.displacement_m[0] + s.travel_m).abs()).fold(0.0, f64::max);
    assert!(worst > 0.05, "{}", alone.summary());
    assert!(alone.steps.iter().any(|s| !s.motion.measured), "{}", alone.summary());
    assert!(alone.worst_behind_m > 0.02, "{}", alone.summary());
}

/// No flow point tracks: U_k along x is the encoder's reading with its variance, and
/// still measured; without the encoder U_k is the unmeasured zero fallback and most
/// spears are lost.
#[test]
fn in_a_flow_outage_the_encoder_alone_carries_the_tracker() {
    let runs = runs();
    let (r, alone) = (&runs.odometry_outage, &runs.flow_alone_outage);
    eprintln!("flow outage, with the encoder: {}", r.summary());
    eprintln!("flow outage, flow alone:       {}", alone.summary());
    let min_tracked = PipelineConfig::default().flow.min_tracked_points;
    for s in &r.steps {
        let o = s.odometry.unwrap();
        assert!(s.motion.tracked_points < min_tracked, "the outage leaves the flow unmeasured: {:?}", s.motion);
        assert_eq!((s.motion.displacement_m[0], s.motion.variance_m2[0]), (-o.travel_m, o.sigma_m * o.sigma_m), "{:?}", s.motion);
        assert!(s.motion.measured);
    }
    assert_every_spear_targeted_once("encoder, flow outage", r);
    assert_tracks_on_the_spears("encoder, flow outage", r, BEHIND_ENCODER_ONLY_BOUND_M);
    assert!(r.replay_matches);
    assert!(alone.steps.iter().all(|s| !s.motion.measured && s.motion.displacement_m == [0.0, 0.0]));
    assert!(alone.targets.len() < spears().len(), "{}", alone.summary());
}

#[test]
fn a_bad_reading_is_refused_by_name_and_leaves_the_pipeline_unchanged() {
    let calib = Calibration::nominal(800, 600).unwrap();
    let images: Vec<_> = calib.cameras.par_iter().map(|c| render(c, 0.0, &spears())).collect();
    let refs: Vec<_> = images.iter().collect();
    let mut p = Pipeline::new(&calib, PipelineConfig::default()).unwrap();
    for (travel_m, sigma_m, field) in [
        (f64::NAN, 0.001, "travel_m"),
        (f64::NEG_INFINITY, 0.001, "travel_m"),
        (0.03, -0.001, "sigma_m"),
        (0.03, f64::INFINITY, "sigma_m"),
        (0.03, f64::NAN, "sigma_m"),
    ] {
        let err = p.step_with_odometry(&refs, 0.0, Some(Odometry { travel_m, sigma_m })).unwrap_err();
        let PipelineError::Odometry(e) = &err else { panic!("{err:?}") };
        assert_eq!(e.field, field, "{err}");
        assert!(err.to_string().contains(field), "{err}");
    }
    // Nothing ran: the next step is the first, at the same time stamp.
    let out = p.step_with_odometry(&refs, 0.0, Some(Odometry { travel_m: 0.0, sigma_m: 0.001 })).unwrap();
    assert_eq!(out.frame, 0);
    assert!(out.motion.displacement_m.iter().chain(&out.motion.variance_m2).all(|v| v.is_finite()));
}
