//! One closed-loop run of a scenario, nothing written: the bed generated, the harvester
//! simulated with the robot's targets from the chosen source (the pipeline on the
//! rendered cameras, or the oracle), and the run scored into its [`Report`].

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use sim::oracle::OracleTargets;
use sim::runner::{RunConfig, RunOutcome, RunTiming};

use crate::Scenario;
use crate::closed_loop::online_calibration::CalibrationSummary;
use crate::closed_loop::perception::Perception;
use crate::closed_loop::report::{HarvestReport, OptimumReport, Report, RobotsReport, SpearCounts, SpearFate, Timing};
use crate::closed_loop::targets::{PerceptionLog, PipelineTargets};
use crate::losses::{Breakdown, Loss};
use crate::perception_score::{Estimate, PerceptionReport, percentile};

/// A whole run: the report, the simulation's outcome and the perception's log.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The report (also report.json).
    pub report: Report,
    /// Per-spear outcomes and events.
    pub outcome: RunOutcome,
    /// The pipeline's log (empty for the oracle).
    pub log: PerceptionLog,
}

/// Overlays kept for the report: frames at these fractions of the pass.
const OVERLAY_FRACTIONS: [f64; 4] = [0.2, 0.4, 0.6, 0.8];

/// What the harvester did with one targets source, before scoring.
struct Perceived {
    outcome: RunOutcome,
    /// The targets the robot got.
    targets: Vec<Estimate>,
    /// The pipeline's valid tracks (none for the oracle).
    tracks: Vec<Estimate>,
    /// Latency of each step or target, ms.
    latencies_ms: Vec<f64>,
    log: PerceptionLog,
    adapter: Option<String>,
    calibration: CalibrationSummary,
    /// The run's wall-time split.
    run_timing: RunTiming,
    /// Wall time of the run itself (setup excluded), s.
    run_s: f64,
}

/// Runs a scenario and returns the report and the full outcome (nothing written).
///
/// # Errors
/// Bed generation, renderer or pipeline set-up, invalid robot/tractor parameters.
pub fn simulate(scenario: &Scenario, perception: Perception, progress: bool) -> Result<(Report, RunOutcome)> {
    let r = simulate_full(scenario, perception, progress)?;
    Ok((r.report, r.outcome))
}

/// Runs a scenario and returns everything it produced (nothing written).
///
/// # Errors
/// As [`simulate`].
pub fn simulate_full(scenario: &Scenario, perception: Perception, progress: bool) -> Result<RunResult> {
    simulate_recorded(scenario, perception, progress, None)
}

/// As [`simulate_full`], and with the pipeline records every frame into the MCAP file
/// `record` (camera images, calibration, transforms including the robot's platform,
/// ground-truth spear pieces, the pipeline's tracks and targets).
///
/// # Errors
/// As [`simulate`]; a recording asked of the oracle (it renders nothing); a recording
/// that cannot be written.
pub fn simulate_recorded(scenario: &Scenario, perception: Perception, progress: bool, record: Option<&Path>) -> Result<RunResult> {
    simulate_with(scenario, perception, progress, record, false)
}

/// As [`simulate_full`] with the pipeline, keeping every step's [`pipeline::GroundStep`]
/// in the log (`log.ground_steps`, about 3.6 MB a step with the head maps): the run that
/// [`crate::closed_loop::replay`] replays.
///
/// # Errors
/// As [`simulate`].
pub fn simulate_keeping_ground_steps(scenario: &Scenario, progress: bool) -> Result<RunResult> {
    simulate_with(scenario, Perception::Pipeline, progress, None, true)
}

/// [`simulate_recorded`], keeping the ground steps if `keep_ground_steps`.
fn simulate_with(
    scenario: &Scenario,
    perception: Perception,
    progress: bool,
    record: Option<&Path>,
    keep_ground_steps: bool,
) -> Result<RunResult> {
    if record.is_some() && perception == Perception::Oracle {
        anyhow::bail!("--record needs the cameras: use --perception pipeline (the oracle renders nothing)");
    }
    let seed = scenario.run.seed;
    let bed = scenes::generate(&scenario.bed, seed).context("generating the bed")?;
    let bar = crate::progress::bar(progress, 1000, perception.name());
    let config = RunConfig {
        bed: &bed,
        tractor: &scenario.tractor,
        robot: &scenario.robot,
        physics: &scenario.physics,
        duration_s: scenario.run.duration_s.map(f64::from),
    };
    let wall = Instant::now();
    let mut on_progress = |f: f64| bar.set_position((f * 1000.0) as u64);
    let perceived = match perception {
        Perception::Oracle => run_oracle(scenario, &config, &mut on_progress)?,
        Perception::Pipeline => run_pipeline(scenario, &config, &mut on_progress, record, keep_ground_steps)?,
    };
    let wall_s = wall.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let scoring = Instant::now();
    let trace = matches!(perception, Perception::Pipeline).then_some(&perceived.log.trace);
    let (mut perception_report, matched) =
        score_perception(perception.name(), &bed, &perceived, trace, &scenario.pipeline).context("scenario [pipeline.ground]")?;
    perception_report.frames = perceived.log.frames;
    perception_report.frames_failed = perceived.log.failures.len();
    let window = &scenario.pipeline.decision;
    let breakdown = crate::losses::breakdown(&bed, &perceived.outcome, &perceived.tracks, (window.min_height_m, window.max_height_m));
    let fates = spear_fates(&bed, &perceived, &matched, &breakdown.per_spear);
    let mut report = build_report(scenario, perception, (perceived.outcome.sim_s, wall_s), perception_report, fates, breakdown, &perceived);
    report.timing.breakdown_s.insert("scoring".into(), scoring.elapsed().as_secs_f64());
    if scenario.run.optimum {
        let searching = Instant::now();
        let o = sim::cut_order::bed_optimum(&bed, &perceived.outcome.rig_path, &scenario.robot, sim::cut_order::OPTIMUM_BUDGET)
            .context("the offline optimum")?;
        let wall_s = searching.elapsed().as_secs_f64();
        report.timing.breakdown_s.insert("optimum".into(), wall_s);
        let h = &mut report.harvest;
        h.scheduler_efficiency = Some(if o.cuttable == 0 { 1.0 } else { h.harvested as f64 / o.cuttable as f64 });
        h.optimum = Some(OptimumReport { harvestable_cuttable: o.cuttable, method: o.method, evaluations: o.evaluations, wall_s });
    }
    report.gates_failed = scenario.gate.failures(&serde_json::to_value(&report)?);
    Ok(RunResult { report, outcome: perceived.outcome, log: perceived.log })
}

/// The targets, valid tracks and latencies a run's perception produced, to be scored.
pub(crate) struct PerceivedEstimates<'a> {
    /// The targets the robot got (world frame).
    pub(crate) targets: &'a [Estimate],
    /// The valid tracks at their last estimate (world frame).
    pub(crate) tracks: &'a [Estimate],
    /// Latency of each step or target, ms.
    pub(crate) latencies_ms: &'a [f64],
}

impl<'a> From<&'a Perceived> for PerceivedEstimates<'a> {
    fn from(p: &'a Perceived) -> Self {
        Self { targets: &p.targets, tracks: &p.tracks, latencies_ms: &p.latencies_ms }
    }
}

/// The perception scores of a run ([`crate::perception_score::score`]) and, with the
/// pipeline's `trace`, its failure analysis under `config`'s decision window and grid;
/// per bed spear, the target matched to it.
///
/// # Errors
/// `config.ground` does not make a grid.
pub(crate) fn score_perception<'a>(
    source: &str,
    bed: &scenes::Bed,
    perceived: impl Into<PerceivedEstimates<'a>>,
    trace: Option<&crate::perception_failures::StageTrace>,
    config: &pipeline::PipelineConfig,
) -> Result<(PerceptionReport, Vec<Option<usize>>), pipeline::ground::GroundError> {
    let p = perceived.into();
    let (mut report, matched) = crate::perception_score::score(source, bed, p.targets, p.tracks, p.latencies_ms);
    if let Some(trace) = trace {
        let grid = pipeline::ground::GroundGrid::new(&config.ground)?;
        let window = &config.decision;
        report.failures =
            Some(crate::perception_failures::analyse(bed, trace, p.targets, &matched, (window.min_height_m, window.max_height_m), &grid));
    }
    Ok((report, matched))
}

/// The run with ground-truth targets (the scenario's `[oracle]` noise and latency).
fn run_oracle(scenario: &Scenario, config: &RunConfig<'_>, on_progress: &mut dyn FnMut(f64)) -> Result<Perceived> {
    let mut source = OracleTargets::new(config.bed, &scenario.oracle, scenario.run.seed);
    let t = Instant::now();
    let (outcome, run_timing) = sim::runner::run_timed(config, &mut source, on_progress).context("running the harvester")?;
    let run_s = t.elapsed().as_secs_f64();
    let targets: Vec<Estimate> = source
        .targets_on(&outcome.rig_path)
        .iter()
        .map(|t| Estimate { xy_m: [f64::from(t.cut_point_m.x), f64::from(t.cut_point_m.y)], height_m: f64::from(t.height_m) })
        .collect();
    let latencies_ms = vec![scenario.oracle.latency_s * 1e3; targets.len()];
    let mut calibration = CalibrationSummary::truth();
    calibration.source = "none".into();
    Ok(Perceived {
        outcome,
        targets,
        tracks: Vec::new(),
        latencies_ms,
        log: PerceptionLog::default(),
        adapter: None,
        calibration,
        run_timing,
        run_s,
    })
}

/// The closed loop: the pipeline on the rendered cameras, recorded into `record`, its
/// ground steps kept if `keep_ground_steps`.
fn run_pipeline(
    scenario: &Scenario,
    config: &RunConfig<'_>,
    on_progress: &mut dyn FnMut(f64),
    record: Option<&Path>,
    keep_ground_steps: bool,
) -> Result<Perceived> {
    let frames = f64::from(scenario.duration_s()) * f64::from(scenario.run.camera_rate_hz);
    let overlay_frames = OVERLAY_FRACTIONS.iter().map(|f| (f * frames).round() as u64).collect();
    let mut source = PipelineTargets::new(scenario, config.bed, overlay_frames)?;
    if let Some(path) = record {
        source.record_to(path)?;
    }
    if keep_ground_steps {
        source.keep_ground_steps();
    }
    let adapter = source.adapter_name().to_owned();
    let t = Instant::now();
    let (outcome, run_timing) = sim::runner::run_timed(config, &mut source, on_progress).context("running the closed loop")?;
    let run_s = t.elapsed().as_secs_f64();
    source.finish_recording()?;
    let calibration = source.online_calibration().map_or_else(CalibrationSummary::truth, |online| online.summary());
    let log = source.into_log();
    let targets: Vec<Estimate> = log.targets.iter().map(|t| Estimate { xy_m: t.xy_m, height_m: t.height_m }).collect();
    let tracks: Vec<Estimate> = log.tracks.values().map(|t| Estimate { xy_m: [t.state[0], t.state[1]], height_m: t.state[2] }).collect();
    let latencies_ms: Vec<f64> = match scenario.run.pipeline_latency_s {
        Some(l) => vec![l * 1e3; log.step_ms.len()],
        None => log.step_ms.clone(),
    };
    Ok(Perceived { outcome, targets, tracks, latencies_ms, log, adapter: Some(adapter), calibration, run_timing, run_s })
}

/// Each spear's fate, in the bed's order; `matched` is the target matched to each spear.
fn spear_fates(bed: &scenes::Bed, p: &Perceived, matched: &[Option<usize>], losses: &[Option<Loss>]) -> Vec<SpearFate> {
    bed.spears
        .iter()
        .zip(&p.outcome.spears)
        .zip(matched)
        .zip(losses)
        .map(|(((sp, o), m), loss)| SpearFate {
            id: sp.id,
            base_m: [f64::from(sp.base_m.x), f64::from(sp.base_m.y)],
            height_m: f64::from(sp.height_m),
            harvestable: sp.harvestable,
            fate: o.fate,
            damaged: o.damaged,
            targeted: o.targeted,
            detected: m.is_some(),
            estimated_height_m: m.and_then(|j| p.targets.get(j)).map(|t| t.height_m),
            cut_height_m: o.cut_height_m,
            collateral_contact: o.collateral_contact,
            robot: o.robot,
            loss: *loss,
        })
        .collect()
}

/// Where the run's wall time went, s: the setup (bed, renderer, pipeline), each part of
/// the closed loop's frames, the scheduling and the physics; `other` is the rest of
/// `wall_s` (the loop itself, polling targets).
fn wall_breakdown(wall_s: f64, p: &Perceived) -> BTreeMap<String, f64> {
    let c = &p.log.cost;
    let rt = &p.run_timing;
    let mut b = BTreeMap::new();
    let parts = [
        ("setup", (wall_s - p.run_s).max(0.0)),
        ("frame_upload", c.upload_s),
        ("render", c.render_s),
        ("frame_images", c.images_s),
        ("online_calibration", c.online_calibration_s),
        ("pipeline", c.pipeline_s),
        ("recording", c.recording_s),
        ("frame_bookkeeping", c.bookkeeping_s),
        ("scheduling", rt.scheduling_s),
        ("physics", rt.physics_s),
    ];
    let mut sum = 0.0;
    for (k, v) in parts {
        b.insert(k.to_owned(), v);
        sum += v;
    }
    b.insert("other".to_owned(), (wall_s - sum).max(0.0));
    b
}

/// The median of each part of a render over the frames, ms: encoding, waiting for the
/// rasteriser, readback (of which lens distortion), and, where the device has
/// timestamps, the GPU time of the shadow pass and of each camera's pass.
fn render_medians(log: &PerceptionLog) -> BTreeMap<String, f64> {
    let r = &log.render_timing;
    let mut m = BTreeMap::new();
    if r.is_empty() {
        return m;
    }
    let med = |f: &dyn Fn(&render::RenderTiming) -> Option<f64>| {
        let v: Vec<f64> = r.iter().filter_map(f).collect();
        (v.len() == r.len()).then(|| percentile(&v, 0.5))
    };
    let mut put = |k: String, v: Option<f64>| {
        if let Some(v) = v {
            m.insert(k, v);
        }
    };
    put("encode".into(), med(&|t| Some(t.encode_ms)));
    put("gpu_wait".into(), med(&|t| Some(t.gpu_ms)));
    put("readback".into(), med(&|t| Some(t.readback_ms)));
    put("distortion".into(), med(&|t| Some(t.distortion_ms)));
    put("shadow_pass".into(), med(&|t| t.shadow_pass_ms));
    for (i, name) in log.camera_names.iter().enumerate() {
        put(format!("camera_pass.{name}"), med(&|t| t.camera_pass_ms.get(i).copied()));
    }
    m
}

/// The median of each pipeline stage over the steps, ms.
fn stage_medians(log: &PerceptionLog) -> BTreeMap<String, f64> {
    let mut stage_ms = BTreeMap::new();
    if !log.stages.is_empty() {
        for (k, name) in log.stages[0].named().iter().map(|(n, _)| *n).enumerate() {
            let v: Vec<f64> = log.stages.iter().map(|st| st.named()[k].1).collect();
            stage_ms.insert(name.to_owned(), percentile(&v, 0.5));
        }
    }
    stage_ms
}

/// What each robot harvested, and the swings refused to keep them apart.
fn robots_report(scenario: &Scenario, outcome: &sim::runner::RunOutcome) -> RobotsReport {
    let robots = scenario.robot.robots();
    let mut harvested_by_robot = vec![0; robots.len()];
    for o in outcome.spears.iter().filter(|o| o.harvestable && o.fate == sim::outcome::Fate::InTray && !o.damaged) {
        if let Some(n) = o.robot.and_then(|k| harvested_by_robot.get_mut(k)) {
            *n += 1;
        }
    }
    RobotsReport {
        count: robots.len(),
        mounts_m: robots.iter().map(|r| r.mount_m).collect(),
        harvested_by_robot,
        swings_refused_for_clearance: outcome.swings_refused_for_clearance,
    }
}

/// How fast a pass went over the bed.
struct Pace {
    /// Bed length / the time the rig origin took from x = 0 to x = `length_m`, m/s.
    mean_speed_m_per_s: f64,
    /// `harvested` per hour of that time.
    spears_per_hour: f64,
    /// That time, s.
    over_bed_s: f64,
}

impl Pace {
    /// The pace of `rig` over a bed of `length_m` (m) that gave `harvested` spears.
    fn of(rig: &scenes::RigPath, length_m: f64, harvested: usize) -> Self {
        let over_bed_s = rig.time_at_x(length_m) - rig.time_at_x(0.0);
        if over_bed_s.is_finite() && over_bed_s > 0.0 {
            Self { mean_speed_m_per_s: length_m / over_bed_s, spears_per_hour: harvested as f64 * 3600.0 / over_bed_s, over_bed_s }
        } else {
            Self { mean_speed_m_per_s: rig.last_speed_m_per_s(), spears_per_hour: 0.0, over_bed_s: 0.0 }
        }
    }
}

/// The report of a run, its gates not yet checked.
fn build_report(
    scenario: &Scenario,
    perception: Perception,
    (sim_s, wall_s): (f64, f64),
    perception_report: PerceptionReport,
    fates: Vec<SpearFate>,
    breakdown: Breakdown,
    p: &Perceived,
) -> Report {
    let s = &p.outcome.scores;
    let log = &p.log;
    let in_tray = p.outcome.spears.iter().filter(|o| o.fate == sim::outcome::Fate::InTray).count();
    let in_tray_damaged = p.outcome.spears.iter().filter(|o| o.fate == sim::outcome::Fate::InTray && o.damaged).count();
    let ci = crate::stats::wilson95;
    let pace = Pace::of(&p.outcome.rig_path, f64::from(scenario.bed.length_m), s.harvested);
    Report {
        scenario: scenario.name.clone(),
        seed: scenario.run.seed,
        targets_source: perception.name().into(),
        spears: SpearCounts { total: s.total, harvestable: s.harvestable },
        harvest: HarvestReport {
            success_rate: s.success_rate,
            success_ci95: ci(s.harvested, s.harvestable),
            harvested: s.harvested,
            harvestable: s.harvestable,
            missed: s.missed,
            collateral_damage_rate: s.collateral_damage_rate,
            collateral_damage_ci95: ci(breakdown.collateral.damaged, breakdown.collateral.non_target),
            harvested_damage_rate: s.harvested_damage_rate,
            harvested_damage_ci95: ci(in_tray_damaged, in_tray),
            in_tray,
            in_tray_damaged,
            throughput_spears_per_s: s.throughput_spears_per_s,
            mean_speed_m_per_s: pace.mean_speed_m_per_s,
            bed_m_per_hour: pace.mean_speed_m_per_s * 3600.0,
            over_bed_s: pace.over_bed_s,
            spears_per_hour: pace.spears_per_hour,
            mean_cycle_time_s: s.mean_cycle_time_s,
            cut_height_error_mm_rmse: s.cut_height_error_mm_rmse,
            losses: breakdown.losses,
            collateral: breakdown.collateral,
            robots: robots_report(scenario, &p.outcome),
            optimum: None,
            scheduler_efficiency: None,
        },
        perception: perception_report,
        timing: Timing {
            wall_s,
            sim_s,
            real_time_factor: if wall_s > 0.0 { sim_s / wall_s } else { 0.0 },
            render_ms_median: (!log.render_ms.is_empty()).then(|| percentile(&log.render_ms, 0.5)),
            pipeline_ms_median: (!log.step_ms.is_empty()).then(|| percentile(&log.step_ms, 0.5)),
            pipeline_stage_ms_median: stage_medians(log),
            breakdown_s: wall_breakdown(wall_s, p),
            render_ms_median_by_part: render_medians(log),
            adapter: p.adapter.clone(),
        },
        calibration: p.calibration.clone(),
        economic_bar_cleared: s.economic_bar_cleared,
        faults: log.faults.clone(),
        gates_failed: Vec::new(),
        fates,
    }
}
