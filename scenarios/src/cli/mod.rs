//! The command line of `harvest-twin`: one clap argument struct and a thin `run` per
//! command (each module below), which turns the arguments into the command's options,
//! calls the command and prints its summary.

use anyhow::Result;
use clap::{Parser, Subcommand};

pub mod bench;
pub mod calibrate;
pub mod dataset;
pub mod perceive;
pub mod render;
pub mod run;
pub mod shard;
pub mod sweep;
pub mod tune;

/// The command line.
#[derive(Parser)]
#[command(
    name = "harvest-twin",
    version,
    about = "Digital twin of a robotic green-asparagus harvester: procedural beds, three rendered cameras, the delta robot and the real perception in the loop"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The commands.
#[derive(Subcommand)]
pub enum Command {
    /// Render a pass of the rig along the bed: RGB, depth and id images per camera and
    /// frame, ground_truth.json and the true calibration.toml.
    Render(render::RenderArgs),
    /// Run the closed loop over the bed: cameras rendered at 30 Hz, the perception
    /// pipeline, the robot and the physics (or ground-truth targets with `--perception
    /// oracle`): DIR/report.json, DIR/events.jsonl, plots, overlays and DIR/report.html.
    Run(run::RunArgs),
    /// Run the perception pipeline over a folder of frames (e.g. OUT/frames of `render`):
    /// OUT/tracks.json with harvest targets, tracks and stage timings, and overlays.
    Perceive(perceive::PerceiveArgs),
    /// Calibrate the three cameras' extrinsics from the images of one frame (online
    /// calibration, docs/design.md §5.1) starting from a prior calibration: OUT/calibration.toml
    /// and OUT/report.json (views, tracks, residuals, RMSE before/after, time).
    Calibrate(calibrate::CalibrateArgs),
    /// Generate a domain-randomised synthetic dataset: COCO instance masks and
    /// keypoints, RGB/depth pairs, and a manifest of every drawn parameter.
    Dataset(dataset::DatasetArgs),
    /// Benchmarks (figures printed as a table and JSON).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Run a scenario sweep (a grid of dotted-key overrides of a base scenario, each
    /// point with every seed): DIR/runs.jsonl (resumable), DIR/summary.csv, plots,
    /// Pareto fronts and DIR/report.html; exits non-zero when a run fails a gate.
    Sweep(sweep::SweepArgs),
    /// Search the perception's thresholds (pipeline.hypotheses/tracking/decision keys) on
    /// one set of seeds and report the chosen setting on a disjoint set: DIR/tune.json,
    /// DIR/tuned.toml (the chosen configuration), DIR/tune.md and a recall-precision plot.
    Tune(tune::TuneArgs),
    /// Join the output folders of sweep shards into OUT (runs.jsonl, summary, plots,
    /// report); exits non-zero when a run fails a gate.
    SweepMerge(sweep::SweepMergeArgs),
}

/// Runs the command of a parsed command line.
///
/// # Errors
/// The command's error, or a failed gate (after every output is written).
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render(a) => render::run(&a),
        Command::Run(a) => run::run(&a),
        Command::Perceive(a) => perceive::run(&a),
        Command::Calibrate(a) => calibrate::run(&a),
        Command::Dataset(a) => dataset::run(&a),
        Command::Sweep(a) => sweep::run(&a),
        Command::SweepMerge(a) => sweep::merge(&a),
        Command::Tune(a) => tune::run(&a),
        Command::Bench(c) => bench::run(c),
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser as _;

    use super::Cli;

    /// `sweep --jobs` outside 1..=256 is refused by the parser, naming the flag and the
    /// range (0 used to run with "(0 jobs)", 100000 to hang).
    #[test]
    fn sweep_jobs_out_of_range_are_refused() {
        for jobs in ["0", "257", "100000"] {
            let Err(e) = Cli::try_parse_from(["harvest-twin", "sweep", "s.toml", "--out", "o", "--jobs", jobs]) else {
                panic!("--jobs {jobs} was accepted");
            };
            let msg = e.to_string();
            assert!(msg.contains("--jobs"), "{jobs}: {msg}");
        }
        for jobs in ["1", "256"] {
            assert!(Cli::try_parse_from(["harvest-twin", "sweep", "s.toml", "--out", "o", "--jobs", jobs]).is_ok(), "{jobs}");
        }
    }
}
