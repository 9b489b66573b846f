//! `harvest-twin run`.

use std::path::PathBuf;

use anyhow::Result;

use crate::Scenario;
use crate::closed_loop::Perception;
use crate::io::out_dir::{Kind, Staged};

/// Arguments of `harvest-twin run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Scenario file (TOML), e.g. scenarios/default.toml.
    scenario: PathBuf,
    /// Where the robot's targets come from: the perception pipeline on the rendered
    /// cameras (closed loop), or the ground truth (no rendering).
    #[arg(long, value_enum, default_value = "pipeline")]
    perception: Perception,
    /// Output folder (created if missing; replaced whole when the run completes, left as
    /// it was when it fails).
    #[arg(long)]
    out: PathBuf,
    /// Seed (overrides the scenario's run.seed).
    #[arg(long, allow_negative_numbers = true)]
    seed: Option<u64>,
    /// Record the closed loop into this MCAP file (Foxglove schemas): camera images,
    /// calibration, transforms with the robot, ground truth, tracks and targets.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Also search the offline optimum of the pass: report.json `harvest.optimum` and
    /// `harvest.scheduler_efficiency` (sets the scenario's `run.optimum`).
    #[arg(long)]
    optimum: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Replace an output folder that holds another command's output, other files, or
    /// this command's own input (refused otherwise).
    #[arg(long)]
    force: bool,
}

/// Runs the scenario, prints a summary and the failed gates.
///
/// # Errors
/// As [`crate::run::run_recorded`]; a failed gate of the scenario.
pub fn run(a: &RunArgs) -> Result<()> {
    let mut sc = Scenario::load(&a.scenario)?;
    if let Some(seed) = a.seed {
        sc.run.seed = seed;
    }
    sc.run.optimum |= a.optimum;
    let staged = Staged::begin(&a.out, Kind::Run, &[&a.scenario], a.force)?;
    // A recording inside the output folder is written into the staged folder too.
    let record = a.record.as_deref().map(|p| staged.map(p));
    let r = crate::run::run_recorded(&sc, a.perception, staged.dir(), !a.quiet, record.as_deref())?;
    staged.commit()?;
    crate::outln!(
        "`{}` seed {} ({}): success {:.1} % ({} of {}), collateral {:.1} %, harvested damage {:.1} %, {:.2} spears/s; recall {:.1} %, precision {:.1} %; real-time factor {:.2}; economic bar {}",
        r.scenario,
        r.seed,
        r.targets_source,
        100.0 * r.harvest.success_rate,
        r.harvest.harvested,
        r.spears.harvestable,
        100.0 * r.harvest.collateral_damage_rate,
        100.0 * r.harvest.harvested_damage_rate,
        r.harvest.throughput_spears_per_s,
        100.0 * r.perception.recall,
        100.0 * r.perception.precision,
        r.timing.real_time_factor,
        if r.economic_bar_cleared { "cleared" } else { "not cleared" },
    );
    crate::outln!(
        "ground speed {:.2} m/s mean ({} speed): {:.0} m of bed and {:.0} harvested spears per hour",
        r.harvest.mean_speed_m_per_s,
        match sc.tractor.speed_control {
            scenes::SpeedControl::Constant => "constant",
            scenes::SpeedControl::Adaptive => "adaptive",
        },
        r.harvest.bed_m_per_hour,
        r.harvest.spears_per_hour
    );
    if let Some(o) = &r.harvest.optimum {
        crate::outln!(
            "offline optimum ({}): {} of {} harvestable spears cuttable; scheduler efficiency {:.1} %",
            o.method_name(),
            o.harvestable_cuttable,
            r.spears.harvestable,
            100.0 * r.harvest.scheduler_efficiency.unwrap_or(0.0)
        );
    }
    crate::outln!("report: {}", a.out.join("report.html").display());
    if let Some(path) = &a.record {
        crate::outln!("recording: {}", path.display());
    }
    if !r.gates_failed.is_empty() {
        for g in &r.gates_failed {
            eprintln!("FAILED {g}");
        }
        anyhow::bail!("{} gate(s) of {} failed", r.gates_failed.len(), a.scenario.display());
    }
    Ok(())
}
