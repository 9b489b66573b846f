//! Targets sources: where the robot's targets come from. [`OracleTargets`] hands the
//! robot the ground truth (the harvestable spears), optionally with position noise and
//! latency, so that the robot can be measured alone; the perception pipeline (a later
//! issue) implements the same trait.

use glam::Vec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::target::{Obstacle, Target};
use crate::world::WorldView;

/// Where a run's targets come from.
///
/// A source that perceives (cameras and the pipeline) asks for a [`frame_period_s`]
/// and is shown the world at each frame through [`observe`], before it is polled at
/// that instant.
///
/// [`frame_period_s`]: TargetSource::frame_period_s
/// [`observe`]: TargetSource::observe
pub trait TargetSource {
    /// Name for reports (`"oracle"`, `"pipeline"`).
    fn name(&self) -> &str;
    /// Period at which the source looks at the world, s; `None`: it never does.
    fn frame_period_s(&self) -> Option<f64> {
        None
    }
    /// The world at a frame time (called at the first physics step at or after each
    /// multiple of [`frame_period_s`](TargetSource::frame_period_s)).
    ///
    /// # Errors
    /// Whatever stops the source (e.g. a renderer or pipeline failure); the run stops
    /// with it.
    fn observe(&mut self, view: &WorldView<'_>) -> Result<(), SimError> {
        let _ = view;
        Ok(())
    }
    /// Targets that became available at or before `t_s` and were not returned before;
    /// `rig` is the rig's travel (committed at least up to `t_s`).
    fn poll(&mut self, t_s: f64, rig: &scenes::RigPath) -> Vec<Target>;
    /// How far ahead the source has seen: every harvestable spear whose base passed
    /// rig-frame x [`ViewHorizon::rig_x_m`] at least [`ViewHorizon::latency_s`] ago
    /// has been reported (what the speed control may assume about the unseen bed).
    fn view_horizon(&self) -> ViewHorizon;
    /// Everything standing that the tool should avoid, as far as the source knows.
    fn obstacles(&self) -> &[Obstacle];
}

/// How far ahead a [`TargetSource`] has seen ([`TargetSource::view_horizon`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewHorizon {
    /// Rig-frame x at which a spear becomes visible, m.
    pub rig_x_m: f64,
    /// Delay from a spear passing that x to its target reaching the robot, s.
    pub latency_s: f64,
}

/// Settings of the oracle (scenario section `[oracle]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OracleParams {
    /// Standard deviation of the target position error in x and y, m. Default 0.
    pub position_noise_m: f64,
    /// Delay from a spear entering the cameras' view to its target reaching the
    /// robot, s. Default 0.
    pub latency_s: f64,
    /// Rig-frame x at which a spear enters the cameras' view, m. Default 0.85 (the far
    /// edge of the viewed ground region).
    pub view_far_x_m: f64,
    /// Blade height above the ground the targets ask for, m. Default 0.02.
    pub cut_height_m: f64,
}

impl Default for OracleParams {
    fn default() -> Self {
        Self { position_noise_m: 0.0, latency_s: 0.0, view_far_x_m: 0.85, cut_height_m: 0.02 }
    }
}

impl OracleParams {
    /// Checks the values a scenario file can get wrong: `position_noise_m` in
    /// [0, 0.1] m, `latency_s` in [0, 10] s, `view_far_x_m` in [-2, 3] m (rig frame),
    /// `cut_height_m` in (0, 0.1] m.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] naming the key.
    pub fn validate(&self) -> Result<(), SimError> {
        let checks = [
            ("oracle.position_noise_m", self.position_noise_m, (0.0..=0.1).contains(&self.position_noise_m), "must be in [0, 0.1] m"),
            ("oracle.latency_s", self.latency_s, (0.0..=10.0).contains(&self.latency_s), "must be in [0, 10] s"),
            ("oracle.view_far_x_m", self.view_far_x_m, (-2.0..=3.0).contains(&self.view_far_x_m), "must be in [-2, 3] m"),
            ("oracle.cut_height_m", self.cut_height_m, self.cut_height_m > 0.0 && self.cut_height_m <= 0.1, "must be in (0, 0.1] m"),
        ];
        for (name, value, ok, reason) in checks {
            if !ok {
                return Err(SimError::InvalidParameter { name, value, reason });
            }
        }
        Ok(())
    }
}

/// Ground-truth targets: every harvestable spear, cut point at the requested height on
/// its centreline, available once its base has passed the far edge of the cameras'
/// view (`view_far_x_m`, rig frame) plus the latency.
#[derive(Debug, Clone)]
pub struct OracleTargets {
    /// The targets (without their availability) and each one's spear base x (world,
    /// m), in order of base x.
    targets: Vec<(Target, f32)>,
    view_far_x_m: f64,
    latency_s: f64,
    next: usize,
    obstacles: Vec<Obstacle>,
}

impl OracleTargets {
    /// Targets for a bed. Deterministic in `seed`.
    #[must_use]
    pub fn new(bed: &scenes::Bed, params: &OracleParams, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0a_c1e0);
        let noise = Normal::new(0.0, params.position_noise_m.max(0.0)).ok();
        let mut targets: Vec<(Target, f32)> = bed
            .spears
            .iter()
            .filter(|s| s.harvestable)
            .map(|s| {
                // Centreline point at the cut height (bisection along s).
                let h = params.cut_height_m as f32;
                let (mut lo, mut hi) = (0.0_f32, 1.0_f32);
                for _ in 0..30 {
                    let mid = 0.5 * (lo + hi);
                    if s.height_at(mid) < h { lo = mid } else { hi = mid }
                }
                let mut p = s.point_at(0.5 * (lo + hi));
                if let Some(n) = noise.filter(|_| params.position_noise_m > 0.0) {
                    p += Vec3::new(n.sample(&mut rng) as f32, n.sample(&mut rng) as f32, 0.0);
                }
                (Target { id: s.id, cut_point_m: p, height_m: s.height_m, available_s: f64::INFINITY }, s.base_m.x)
            })
            .collect();
        // In order of base x: the order in which the view's edge passes them.
        targets.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.id.cmp(&b.0.id)));
        let obstacles =
            bed.spears.iter().map(|s| Obstacle { id: s.id, base_m: s.base_m, tip_m: s.tip_m, radius_m: 0.5 * s.diameter_m }).collect();
        Self { targets, view_far_x_m: params.view_far_x_m, latency_s: params.latency_s, next: 0, obstacles }
    }

    /// When the `k`-th target becomes available on `rig`, s: its base passes the view's
    /// far edge (at t = 0 for those already past it), plus the latency.
    fn available_s(&self, k: usize, rig: &scenes::RigPath) -> f64 {
        // The travel in f32 from the base's x, as the scenario gives both.
        let d = f64::from(self.targets[k].1 - rig.start_x_m() as f32) - self.view_far_x_m;
        rig.time_to_travel(d).max(0.0) + self.latency_s
    }

    /// All targets with their availability on `rig`, in order of availability.
    #[must_use]
    pub fn targets_on(&self, rig: &scenes::RigPath) -> Vec<Target> {
        let mut all: Vec<Target> =
            (0..self.targets.len()).map(|k| Target { available_s: self.available_s(k, rig), ..self.targets[k].0 }).collect();
        all.sort_by(|a, b| a.available_s.total_cmp(&b.available_s).then(a.id.cmp(&b.id)));
        all
    }
}

impl TargetSource for OracleTargets {
    fn name(&self) -> &str {
        "oracle"
    }

    fn poll(&mut self, t_s: f64, rig: &scenes::RigPath) -> Vec<Target> {
        let mut out = Vec::new();
        while self.next < self.targets.len() {
            let available_s = self.available_s(self.next, rig);
            if available_s > t_s {
                break;
            }
            out.push(Target { available_s, ..self.targets[self.next].0 });
            self.next += 1;
        }
        out.sort_by(|a, b| a.available_s.total_cmp(&b.available_s).then(a.id.cmp(&b.id)));
        out
    }

    fn view_horizon(&self) -> ViewHorizon {
        ViewHorizon { rig_x_m: self.view_far_x_m, latency_s: self.latency_s }
    }

    fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }
}
