//! A closed-loop run's perception computed again from its kept ground steps
//! ([`pipeline::GroundReplay`]) with other thresholds of stages 3–5 (hypotheses,
//! tracking, decision), and scored against the bed like the run itself: what `tune`
//! searches over without rendering again.
//!
//! The robot does not change what the cameras see before the perception has decided
//! (it cuts behind the cameras' region of interest), so a replay with the run's own
//! configuration gives the run's targets exactly ([`KeptRun::check`]), and a replay with
//! other thresholds gives what the closed loop would have perceived with them. The
//! targets go through the closed loop's own refusals and odometry, the valid tracks
//! into the same records, every step into the same failure analysis.

use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};
use pipeline::track_report::TrackRecord;
use pipeline::{GroundReplay, GroundStep, PipelineConfig};

use crate::Scenario;
use crate::closed_loop::simulation::{PerceivedEstimates, score_perception, simulate_keeping_ground_steps};
use crate::closed_loop::targets::{IssuedTarget, bed_extent_m, refusal, world_by_odometry, world_track};
use crate::perception_failures::StageTrace;
use crate::perception_score::{Estimate, PerceptionReport};

/// A closed-loop run with the pipeline, kept for replays.
#[derive(Debug, Clone)]
pub struct KeptRun {
    /// The scenario run.
    pub scenario: Scenario,
    /// Its bed.
    pub bed: scenes::Bed,
    /// Every successful step as stages 3–5 take it.
    pub steps: Vec<GroundStep>,
    /// The closed loop's own perception report.
    pub perception: PerceptionReport,
    /// The targets the closed loop issued (world frame).
    pub targets: Vec<Estimate>,
    /// The rig's travel over the run (the odometry the targets were placed by).
    pub rig_path: scenes::RigPath,
}

/// A replay's perception.
#[derive(Debug, Clone)]
pub struct Replayed {
    /// Scored like a run's (`failures` included; the latencies are the run's fixed
    /// latency, or zero).
    pub perception: PerceptionReport,
    /// The targets (world frame).
    pub targets: Vec<Estimate>,
}

impl KeptRun {
    /// Runs `scenario` in the closed loop with the pipeline, keeping its ground steps.
    ///
    /// # Errors
    /// As [`crate::closed_loop::simulate`].
    pub fn new(scenario: &Scenario, progress: bool) -> Result<Self> {
        let r = simulate_keeping_ground_steps(scenario, progress)?;
        let bed = scenes::generate(&scenario.bed, scenario.run.seed).context("generating the bed")?;
        let targets = r.log.targets.iter().map(|t| Estimate { xy_m: t.xy_m, height_m: t.height_m }).collect();
        Ok(Self {
            scenario: scenario.clone(),
            bed,
            steps: r.log.ground_steps,
            perception: r.report.perception,
            targets,
            rig_path: r.outcome.rig_path,
        })
    }

    /// Memory the kept steps' ground images take, bytes.
    #[must_use]
    pub fn ground_bytes(&self) -> usize {
        self.steps.iter().flat_map(|s| s.ground.iter().chain(&s.head_ground)).map(|g| g.as_raw().len()).sum()
    }

    /// The replay with the run's own configuration gives the run's targets exactly.
    ///
    /// # Errors
    /// It does not (naming the seed and the first difference), or the replay fails.
    pub fn check(&self) -> Result<()> {
        let again = self.replay(&self.scenario.pipeline)?;
        if again.targets != self.targets {
            let first =
                again.targets.iter().zip(&self.targets).position(|(a, b)| a != b).unwrap_or(again.targets.len().min(self.targets.len()));
            bail!(
                "seed {}: the replay of the run's own configuration issued {} targets, the closed loop {} (first difference at target {first}): \
                 the ground steps do not hold what the perception saw",
                self.scenario.run.seed,
                again.targets.len(),
                self.targets.len()
            );
        }
        Ok(())
    }

    /// The run's perception again with `config` (its `probability`, `ground` and `flow`
    /// sections must be the run's: they act before the kept ground images).
    ///
    /// # Errors
    /// `config` differs from the run's before the ground images, or is invalid.
    pub fn replay(&self, config: &PipelineConfig) -> Result<Replayed> {
        let own = &self.scenario.pipeline;
        if config.probability != own.probability || config.ground != own.ground || config.flow != own.flow {
            bail!(
                "a replay changes only [pipeline.hypotheses], [pipeline.tracking] and [pipeline.decision]: the other sections act before the kept ground images"
            );
        }
        let mut replay = GroundReplay::new(config.clone()).context("[pipeline]")?;
        let rig = &self.rig_path;
        let extent = bed_extent_m(&self.scenario);
        let threshold = config.hypotheses.probability_threshold;
        let mut issued: Vec<IssuedTarget> = Vec::new();
        let mut tracks: BTreeMap<u64, TrackRecord> = BTreeMap::new();
        let mut trace = StageTrace::default();
        let mut failed = 0;
        for s in &self.steps {
            // A step that fails is skipped, as the closed loop skips it.
            let Ok(step) = replay.step(s) else {
                failed += 1;
                continue;
            };
            trace.observe(&self.bed, replay.grid(), &step, world_by_odometry(rig, s.t_s, 0.0, 0.0)[0], threshold);
            for tg in &step.new_targets {
                let xy = world_by_odometry(rig, s.t_s, tg.x_m, tg.y_m);
                if refusal(&issued, extent, tg.track_id, xy, tg.height_m).is_none() {
                    issued.push(IssuedTarget { track_id: tg.track_id, t_s: s.t_s, available_s: s.t_s, xy_m: xy, height_m: tg.height_m });
                }
            }
            for tr in step.tracks.iter().filter(|tr| tr.valid) {
                if let Some(record) = world_track(rig, s.t_s, tr) {
                    tracks.insert(tr.track_id, record);
                }
            }
        }
        let targets: Vec<Estimate> = issued.iter().map(|t| Estimate { xy_m: t.xy_m, height_m: t.height_m }).collect();
        let tracks: Vec<Estimate> = tracks.values().map(|t| Estimate { xy_m: [t.state[0], t.state[1]], height_m: t.state[2] }).collect();
        let latencies_ms: Vec<f64> = self.scenario.run.pipeline_latency_s.map(|l| vec![l * 1e3; self.steps.len()]).unwrap_or_default();
        let estimates = PerceivedEstimates { targets: &targets, tracks: &tracks, latencies_ms: &latencies_ms };
        let (mut perception, _) = score_perception("pipeline", &self.bed, estimates, Some(&trace), config).context("[pipeline.ground]")?;
        perception.frames = self.perception.frames;
        perception.frames_failed = self.perception.frames_failed + failed;
        Ok(Replayed { perception, targets })
    }
}
