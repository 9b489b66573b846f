//! `harvest-twin run SCENARIO --perception oracle --out DIR [--seed N]`: tractor, robot
//! and physics with targets from a perception source, no rendering. Writes
//! `DIR/report.json`, `DIR/events.jsonl` (one line per cut, contact, release, landing,
//! miss) and `DIR/success_along_bed.svg`.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;
use sim::oracle::{OracleTargets, TargetSource};
use sim::runner::{RunConfig, RunOutcome};

use crate::Scenario;

/// Where the robot's targets come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Perception {
    /// Ground truth: the harvestable spears, with the scenario's `[oracle]` noise and
    /// latency.
    Oracle,
}

impl Perception {
    /// Name in reports.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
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
    /// Targets source.
    pub perception: String,
    /// Spear counts.
    pub spears: SpearCounts,
    /// Harvest scores (DESIGN §6).
    pub harvest: HarvestReport,
    /// Timing.
    pub timing: Timing,
    /// > 85 % success, <= 5 % collateral, <= 5 % harvested damage.
    pub economic_bar_cleared: bool,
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
}

/// Runs a scenario and returns the report and the full outcome (nothing written).
///
/// # Errors
/// Bed generation or invalid robot/tractor parameters.
pub fn simulate(scenario: &Scenario, perception: Perception, progress: bool) -> Result<(Report, RunOutcome)> {
    let seed = scenario.run.seed;
    let bed = scenes::generate(&scenario.bed, seed).context("generating the bed")?;
    let mut source: Box<dyn TargetSource> = match perception {
        Perception::Oracle => Box::new(OracleTargets::new(&bed, &scenario.tractor, &scenario.oracle, seed)),
    };
    let bar = crate::progress::bar(progress, 1000, "run");
    let config = RunConfig { bed: &bed, tractor: &scenario.tractor, robot: &scenario.robot, physics: &scenario.physics };
    let wall = Instant::now();
    let outcome =
        sim::runner::run(&config, source.as_mut(), &mut |f| bar.set_position((f * 1000.0) as u64)).context("running the harvester")?;
    let wall_s = wall.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let s = &outcome.scores;
    let report = Report {
        scenario: scenario.name.clone(),
        seed,
        perception: perception.name().into(),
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
        timing: Timing { wall_s, sim_s: outcome.sim_s, real_time_factor: if wall_s > 0.0 { outcome.sim_s / wall_s } else { 0.0 } },
        economic_bar_cleared: s.economic_bar_cleared,
    };
    Ok((report, outcome))
}

/// Runs a scenario and writes report.json, events.jsonl and success_along_bed.svg.
///
/// # Errors
/// Simulation errors, or a file that cannot be written (named in the error).
pub fn run(scenario: &Scenario, perception: Perception, out: &Path, progress: bool) -> Result<Report> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let (report, outcome) = simulate(scenario, perception, progress)?;
    let path = out.join("report.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    let path = out.join("events.jsonl");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path).with_context(|| format!("cannot create {}", path.display()))?);
    for e in &outcome.events {
        writeln!(f, "{}", serde_json::to_string(e)?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    f.flush().with_context(|| format!("cannot write {}", path.display()))?;
    let path = out.join("success_along_bed.svg");
    plot_success(&outcome, scenario.bed.length_m.into(), &path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(report)
}

/// Bin width of the success plot, m.
const PLOT_BIN_M: f64 = 0.5;

/// Success rate per half metre of bed (harvestable spears binned by their x).
fn plot_success(outcome: &RunOutcome, length_m: f64, path: &Path) -> Result<()> {
    use plotters::prelude::*;
    let bins = ((length_m / PLOT_BIN_M).ceil() as usize).max(1);
    let mut counts = vec![(0usize, 0usize); bins];
    for s in outcome.spears.iter().filter(|s| s.harvestable) {
        let i = ((s.x_m / PLOT_BIN_M).floor().max(0.0) as usize).min(bins - 1);
        counts[i].0 += 1;
        if s.fate == sim::outcome::Fate::InTray && !s.damaged {
            counts[i].1 += 1;
        }
    }
    let root = SVGBackend::new(path, (900, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("harvest success along the bed", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..(bins as f64 * PLOT_BIN_M), 0.0..1.05)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart.configure_mesh().x_desc("bed x (m)").y_desc("success rate").draw().map_err(|e| anyhow::anyhow!("{e}"))?;
    let points: Vec<(f64, f64)> =
        counts.iter().enumerate().filter(|(_, c)| c.0 > 0).map(|(i, c)| ((i as f64 + 0.5) * PLOT_BIN_M, c.1 as f64 / c.0 as f64)).collect();
    chart.draw_series(LineSeries::new(points.clone(), &BLUE)).map_err(|e| anyhow::anyhow!("{e}"))?;
    chart.draw_series(points.iter().map(|&p| Circle::new(p, 4, BLUE.filled()))).map_err(|e| anyhow::anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
