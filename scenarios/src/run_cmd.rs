//! `harvest-twin run SCENARIO [--perception pipeline|oracle] --out DIR [--seed N]`: the
//! closed loop (DESIGN §1). With the pipeline (the default) the renderer draws the three
//! cameras at every camera period and the perception crate finds the targets; with the
//! oracle the robot gets the ground truth (no rendering). Writes `DIR/report.json`,
//! `DIR/events.jsonl` (one line per cut, contact, release, landing, miss), plots
//! (`success_along_bed.svg`, `height_estimates.svg`, `latency_histogram.svg`), overlays
//! of sampled frames (`overlays/`) and `DIR/report.html`, the page to open.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;
use sim::oracle::OracleTargets;
use sim::runner::{RunConfig, RunOutcome};

use crate::Scenario;
use crate::closed_loop::{PerceptionLog, PipelineTargets};
use crate::perception_score::{Estimate, PerceptionReport, percentile};

/// Where the robot's targets come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Perception {
    /// The perception crate on the three rendered camera images (closed loop).
    #[default]
    Pipeline,
    /// Ground truth: the harvestable spears, with the scenario's `[oracle]` noise and
    /// latency (no rendering).
    Oracle,
}

impl Perception {
    /// Name in reports.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Pipeline => "pipeline",
            Self::Oracle => "oracle",
        }
    }
}

/// `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Scenario name.
    pub scenario: String,
    /// Seed used.
    pub seed: u64,
    /// Targets source (`pipeline` or `oracle`), also `perception.source`.
    pub targets_source: String,
    /// Spear counts.
    pub spears: SpearCounts,
    /// Harvest scores (DESIGN §6).
    pub harvest: HarvestReport,
    /// Perception scores against ground truth (DESIGN §6).
    pub perception: PerceptionReport,
    /// Timing (wall-clock figures: the only part of the report that differs between
    /// two runs of the same scenario and seed, with a fixed `run.pipeline_latency_s`).
    pub timing: Timing,
    /// The pipeline's calibration: `true`, or `online` with its attempts and its pose
    /// errors against the true mounts (`run.calibration`); `none` for the oracle.
    pub calibration: crate::online_calibration::CalibrationSummary,
    /// > 85 % success, <= 5 % collateral, <= 5 % harvested damage.
    pub economic_bar_cleared: bool,
    /// The scenario's `[gate]` checks that failed (empty: passed or no gate).
    pub gates_failed: Vec<String>,
    /// Each spear's fate, in the bed's order.
    pub fates: Vec<SpearFate>,
}

/// Spear counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpearCounts {
    /// All spears.
    pub total: usize,
    /// Harvestable spears.
    pub harvestable: usize,
}

/// Harvest scores.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HarvestReport {
    /// Harvestable spears in a tray undamaged / harvestable spears.
    pub success_rate: f64,
    /// Harvestable spears in a tray undamaged.
    pub harvested: usize,
    /// Harvestable spears not harvested.
    pub missed: usize,
    /// Non-target spears touched or cut / non-target spears.
    pub collateral_damage_rate: f64,
    /// Damaged / spears in a tray.
    pub harvested_damage_rate: f64,
    /// Harvested spears per second of the harvesting window.
    pub throughput_spears_per_s: f64,
    /// Mean swing duration (decision to release), s.
    pub mean_cycle_time_s: f64,
    /// RMS cut-height error of cut targets, mm.
    pub cut_height_error_mm_rmse: f64,
}

/// Timing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timing {
    /// Wall-clock time of the run, s.
    pub wall_s: f64,
    /// Simulated time, s.
    pub sim_s: f64,
    /// sim_s / wall_s.
    pub real_time_factor: f64,
    /// Median wall time of a three-camera render, ms (null for the oracle).
    pub render_ms_median: Option<f64>,
    /// Median wall time of a pipeline step, ms (null for the oracle).
    pub pipeline_ms_median: Option<f64>,
    /// Median of each pipeline stage, ms.
    pub pipeline_stage_ms_median: std::collections::BTreeMap<String, f64>,
    /// GPU adapter that rendered (null for the oracle).
    pub adapter: Option<String>,
}

/// One spear's fate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpearFate {
    /// Spear id.
    pub id: u32,
    /// Base position, world frame, m.
    pub base_m: [f64; 2],
    /// True height, m.
    pub height_m: f64,
    /// In the harvest window and upright enough.
    pub harvestable: bool,
    /// Where it ended.
    pub fate: sim::outcome::Fate,
    /// Damaged (bent, bruised, or hit water too fast).
    pub damaged: bool,
    /// A target of the source was associated with it.
    pub targeted: bool,
    /// A target matched it within the perception match radius.
    pub detected: bool,
    /// Estimated height of the matched target, m.
    pub estimated_height_m: Option<f64>,
    /// Cut height above the base, m.
    pub cut_height_m: Option<f64>,
    /// Touched by the tool while not the target.
    pub collateral_contact: bool,
}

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
    let mut calibration = crate::online_calibration::CalibrationSummary::truth();
    let (outcome, targets, tracks, latencies, log, adapter) = match perception {
        Perception::Oracle => {
            let mut source = OracleTargets::new(&bed, &scenario.tractor, &scenario.oracle, seed);
            let outcome = sim::runner::run(&config, &mut source, &mut on_progress).context("running the harvester")?;
            let targets: Vec<Estimate> = source
                .targets()
                .iter()
                .map(|t| Estimate { xy_m: [f64::from(t.cut_point_m.x), f64::from(t.cut_point_m.y)], height_m: f64::from(t.height_m) })
                .collect();
            let lat = vec![scenario.oracle.latency_s * 1e3; targets.len()];
            calibration.source = "none".into();
            (outcome, targets, Vec::new(), lat, PerceptionLog::default(), None)
        }
        Perception::Pipeline => {
            let frames = f64::from(scenario.duration_s()) * f64::from(scenario.run.camera_rate_hz);
            let overlay_frames = OVERLAY_FRACTIONS.iter().map(|f| (f * frames).round() as u64).collect();
            let mut source = PipelineTargets::new(scenario, &bed, overlay_frames)?;
            if let Some(path) = record {
                source.record_to(path)?;
            }
            let adapter = source.adapter_name().to_owned();
            let outcome = sim::runner::run(&config, &mut source, &mut on_progress).context("running the closed loop")?;
            source.finish_recording()?;
            if let Some(online) = source.online_calibration() {
                calibration = online.summary();
            }
            let log = source.into_log();
            let targets: Vec<Estimate> = log.targets.iter().map(|t| Estimate { xy_m: t.xy_m, height_m: t.height_m }).collect();
            let tracks: Vec<Estimate> = log.tracks.values().map(|t| Estimate { xy_m: t.xy_m, height_m: t.height_m }).collect();
            let lat: Vec<f64> = match scenario.run.pipeline_latency_s {
                Some(l) => vec![l * 1e3; log.step_ms.len()],
                None => log.step_ms.clone(),
            };
            (outcome, targets, tracks, lat, log, Some(adapter))
        }
    };
    let wall_s = wall.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let (mut perception_report, matched) = crate::perception_score::score(perception.name(), &bed, &targets, &tracks, &latencies);
    perception_report.frames = log.frames;
    perception_report.frames_failed = log.failures.len();
    let s = &outcome.scores;
    let fates = bed
        .spears
        .iter()
        .zip(&outcome.spears)
        .zip(&matched)
        .map(|((sp, o), m)| SpearFate {
            id: sp.id,
            base_m: [f64::from(sp.base_m.x), f64::from(sp.base_m.y)],
            height_m: f64::from(sp.height_m),
            harvestable: sp.harvestable,
            fate: o.fate,
            damaged: o.damaged,
            targeted: o.targeted,
            detected: m.is_some(),
            estimated_height_m: m.and_then(|j| targets.get(j)).map(|t| t.height_m),
            cut_height_m: o.cut_height_m,
            collateral_contact: o.collateral_contact,
        })
        .collect();
    let mut stage_ms = std::collections::BTreeMap::new();
    if !log.stages.is_empty() {
        for (k, name) in log.stages[0].named().iter().map(|(n, _)| *n).enumerate() {
            let v: Vec<f64> = log.stages.iter().map(|st| st.named()[k].1).collect();
            stage_ms.insert(name.to_owned(), percentile(&v, 0.5));
        }
    }
    let mut report = Report {
        scenario: scenario.name.clone(),
        seed,
        targets_source: perception.name().into(),
        spears: SpearCounts { total: s.total, harvestable: s.harvestable },
        harvest: HarvestReport {
            success_rate: s.success_rate,
            harvested: s.harvested,
            missed: s.missed,
            collateral_damage_rate: s.collateral_damage_rate,
            harvested_damage_rate: s.harvested_damage_rate,
            throughput_spears_per_s: s.throughput_spears_per_s,
            mean_cycle_time_s: s.mean_cycle_time_s,
            cut_height_error_mm_rmse: s.cut_height_error_mm_rmse,
        },
        perception: perception_report,
        timing: Timing {
            wall_s,
            sim_s: outcome.sim_s,
            real_time_factor: if wall_s > 0.0 { outcome.sim_s / wall_s } else { 0.0 },
            render_ms_median: (!log.render_ms.is_empty()).then(|| percentile(&log.render_ms, 0.5)),
            pipeline_ms_median: (!log.step_ms.is_empty()).then(|| percentile(&log.step_ms, 0.5)),
            pipeline_stage_ms_median: stage_ms,
            adapter,
        },
        calibration,
        economic_bar_cleared: s.economic_bar_cleared,
        gates_failed: Vec::new(),
        fates,
    };
    report.gates_failed = scenario.gate.failures(&serde_json::to_value(&report)?);
    Ok(RunResult { report, outcome, log })
}

/// Runs a scenario and writes report.json, events.jsonl, the plots, the overlays and
/// report.html. Gate failures are in the returned report (`gates_failed`); the caller
/// decides the exit status.
///
/// # Errors
/// Simulation errors, or a file that cannot be written (named in the error).
pub fn run(scenario: &Scenario, perception: Perception, out: &Path, progress: bool) -> Result<Report> {
    run_recorded(scenario, perception, out, progress, None)
}

/// As [`run`], recording the closed loop into the MCAP file `record` (see
/// [`simulate_recorded`]).
///
/// # Errors
/// As [`run`] and [`simulate_recorded`].
pub fn run_recorded(scenario: &Scenario, perception: Perception, out: &Path, progress: bool, record: Option<&Path>) -> Result<Report> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let result = simulate_recorded(scenario, perception, progress, record)?;
    write_outputs(scenario, &result, out)?;
    Ok(result.report)
}

/// Writes a run's files into `out`.
///
/// # Errors
/// A file that cannot be written (named in the error).
pub fn write_outputs(scenario: &Scenario, result: &RunResult, out: &Path) -> Result<()> {
    let (report, outcome) = (&result.report, &result.outcome);
    let path = out.join("report.json");
    std::fs::write(&path, serde_json::to_string_pretty(report)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    let path = out.join("events.jsonl");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path).with_context(|| format!("cannot create {}", path.display()))?);
    for e in &outcome.events {
        writeln!(f, "{}", serde_json::to_string(e)?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    f.flush().with_context(|| format!("cannot write {}", path.display()))?;
    if result.log.frames > 0 {
        let path = out.join("perception.json");
        let doc = serde_json::json!({
            "frame": "world (base positions by odometry), metres",
            "targets": result.log.targets,
            "tracks": result.log.tracks.values().collect::<Vec<_>>(),
            "failures": result.log.failures,
        });
        std::fs::write(&path, serde_json::to_string_pretty(&doc)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    }
    crate::run_report::write(scenario, result, out)
}
