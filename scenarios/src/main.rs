//! `harvest-twin`: the digital twin of a robotic green-asparagus harvester.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use scenarios::Scenario;

mod calibrate_cmd;
mod perceive_cmd;

#[derive(Parser)]
#[command(
    name = "harvest-twin",
    version,
    about = "Digital twin of a robotic green-asparagus harvester: procedural beds, three rendered cameras, the delta robot and the real perception in the loop"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a pass of the rig along the bed: RGB, depth and id images per camera and
    /// frame, ground_truth.json and the true calibration.toml.
    Render(RenderArgs),
    /// Run the closed loop over the bed: cameras rendered at 30 Hz, the perception
    /// pipeline, the robot and the physics (or ground-truth targets with `--perception
    /// oracle`): DIR/report.json, DIR/events.jsonl, plots, overlays and DIR/report.html.
    Run(RunArgs),
    /// Run the perception pipeline over a folder of frames (e.g. OUT/frames of `render`):
    /// OUT/tracks.json with harvest targets, tracks and stage timings, and overlays.
    Perceive(perceive_cmd::PerceiveArgs),
    /// Calibrate the three cameras' extrinsics from the images of one frame (online
    /// calibration, DESIGN §5.1) starting from a prior calibration: OUT/calibration.toml
    /// and OUT/report.json (views, tracks, residuals, RMSE before/after, time).
    Calibrate(calibrate_cmd::CalibrateArgs),
    /// Generate a domain-randomised synthetic dataset: COCO instance masks and
    /// keypoints, RGB/depth pairs, and a manifest of every drawn parameter.
    Dataset(DatasetArgs),
    /// Benchmarks (figures printed as a table and JSON).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Run a scenario sweep (a grid of dotted-key overrides of a base scenario, each
    /// point with every seed): DIR/runs.jsonl (resumable), DIR/summary.csv, plots,
    /// Pareto fronts and DIR/report.html; exits non-zero when a run fails a gate.
    Sweep(SweepArgs),
    /// Join the output folders of sweep shards into OUT (runs.jsonl, summary, plots,
    /// report); exits non-zero when a run fails a gate.
    SweepMerge(SweepMergeArgs),
}

#[derive(clap::Args)]
struct SweepArgs {
    /// Sweep file (TOML), e.g. sweeps/speed.toml.
    sweep: PathBuf,
    /// Output folder (created if missing; a re-run resumes, skipping finished runs).
    #[arg(long)]
    out: PathBuf,
    /// Runs in parallel (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Only this deterministic slice K/N of the runs (run index % N == K), for job arrays.
    #[arg(long, value_parser = parse_shard, default_value = "0/1")]
    shard: (usize, usize),
    /// Run at most this many of the runs still to do, then write the outputs.
    #[arg(long)]
    max_runs: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(clap::Args)]
struct SweepMergeArgs {
    /// Output folder of the merged sweep.
    out: PathBuf,
    /// Output folders of the shards.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
}

fn print_gate_failures(failures: &[scenarios::sweep::GateFailure]) -> Result<()> {
    if failures.is_empty() {
        return Ok(());
    }
    for f in failures {
        eprintln!("FAILED run {} ({}): {}", f.run, f.key, f.message);
    }
    let runs: std::collections::BTreeSet<usize> = failures.iter().map(|f| f.run).collect();
    anyhow::bail!("{} gate failure(s) in {} run(s)", failures.len(), runs.len())
}

#[derive(clap::Args)]
struct DatasetArgs {
    /// Dataset configuration (TOML), e.g. scenarios/dataset.toml.
    config: PathBuf,
    /// Output folder (created if missing; a re-run resumes, skipping finished samples).
    #[arg(long)]
    out: PathBuf,
    /// Number of samples (overrides the config's `samples`).
    #[arg(long)]
    samples: Option<usize>,
    /// Dataset seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Only this deterministic slice K/N of the samples (K in 0..N), for job arrays.
    #[arg(long, value_parser = parse_shard, default_value = "0/1")]
    shard: (usize, usize),
    /// Also write one MCAP recording per sample (Foxglove schemas) under DIR/mcap/.
    #[arg(long)]
    mcap: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s.split_once('/').ok_or_else(|| format!("`{s}`: expected K/N, e.g. 0/4"))?;
    let k: usize = k.parse().map_err(|_| format!("`{k}` is not a shard index"))?;
    let n: usize = n.parse().map_err(|_| format!("`{n}` is not a shard count"))?;
    if n == 0 || k >= n {
        return Err(format!("shard {k}/{n}: K must be in 0..N"));
    }
    Ok((k, n))
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Milliseconds per three-camera frame set at 640x480, 1024x768 and 2048x1536,
    /// colour only and colour + depth + ids, readback included.
    Render {
        /// Scenario whose bed and lighting are rendered.
        #[arg(default_value = "scenarios/default.toml")]
        scenario: PathBuf,
        /// Frame sets timed per configuration.
        #[arg(long, default_value_t = 20)]
        frames: usize,
        /// Only these resolutions, e.g. `--resolution 1024x768` (repeatable).
        #[arg(long, value_parser = parse_resolution)]
        resolution: Vec<(u32, u32)>,
    },
}

fn parse_resolution(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once('x').ok_or_else(|| format!("`{s}`: expected WIDTHxHEIGHT, e.g. 1024x768"))?;
    Ok((w.parse().map_err(|_| format!("`{w}` is not a width"))?, h.parse().map_err(|_| format!("`{h}` is not a height"))?))
}

#[derive(clap::Args)]
struct RenderArgs {
    /// Scenario file (TOML), e.g. scenarios/default.toml.
    scenario: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Seed (overrides the scenario's run.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Number of frames (default: the whole pass over the bed).
    #[arg(long)]
    frames: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(clap::Args)]
struct RunArgs {
    /// Scenario file (TOML), e.g. scenarios/default.toml.
    scenario: PathBuf,
    /// Where the robot's targets come from: the perception pipeline on the rendered
    /// cameras (closed loop), or the ground truth (no rendering).
    #[arg(long, value_enum, default_value = "pipeline")]
    perception: scenarios::run_cmd::Perception,
    /// Output folder (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Seed (overrides the scenario's run.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Record the closed loop into this MCAP file (Foxglove schemas): camera images,
    /// calibration, transforms with the robot, ground truth, tracks and targets.
    #[arg(long)]
    record: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Render(a) => {
            let mut sc = Scenario::load(&a.scenario)?;
            if let Some(seed) = a.seed {
                sc.run.seed = seed;
            }
            std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
            let summary = scenarios::render_cmd::run(&scenarios::render_cmd::RenderPass {
                scenario: &sc,
                out: &a.out,
                frames: a.frames,
                progress: !a.quiet,
            })?;
            scenarios::outln!(
                "rendered {} frames of `{}` on {} in {:.1} s (median {:.1} ms per three-camera frame set incl. readback) -> {}",
                summary.frames,
                sc.name,
                summary.adapter,
                summary.wall_s,
                summary.render_ms_median,
                a.out.display()
            );
        }
        Command::Run(a) => {
            let mut sc = Scenario::load(&a.scenario)?;
            if let Some(seed) = a.seed {
                sc.run.seed = seed;
            }
            let r = scenarios::run_cmd::run_recorded(&sc, a.perception, &a.out, !a.quiet, a.record.as_deref())?;
            scenarios::outln!(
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
            scenarios::outln!("report: {}", a.out.join("report.html").display());
            if let Some(path) = &a.record {
                scenarios::outln!("recording: {}", path.display());
            }
            if !r.gates_failed.is_empty() {
                for g in &r.gates_failed {
                    eprintln!("FAILED {g}");
                }
                anyhow::bail!("{} gate(s) of {} failed", r.gates_failed.len(), a.scenario.display());
            }
        }
        Command::Perceive(a) => perceive_cmd::run(&a)?,
        Command::Calibrate(a) => calibrate_cmd::run(&a)?,
        Command::Dataset(a) => {
            let mut cfg = scenarios::dataset::DatasetConfig::load(&a.config)?;
            if let Some(n) = a.samples {
                cfg.samples = n;
            }
            if let Some(seed) = a.seed {
                cfg.seed = seed;
            }
            cfg.formats.mcap |= a.mcap;
            cfg.validate().map_err(|m| anyhow::anyhow!("{}: {m}", a.config.display()))?;
            std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
            let s = scenarios::dataset::run(&scenarios::dataset::DatasetRun {
                config: &cfg,
                out: &a.out,
                shard: a.shard,
                progress: !a.quiet,
                limit: None,
            })?;
            scenarios::outln!(
                "dataset: {} samples written, {} already there, {:.1} s ({:.2} samples/s) -> {}",
                s.written,
                s.skipped,
                s.wall_s,
                s.samples_per_s,
                a.out.display()
            );
        }
        Command::Sweep(a) => {
            let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get));
            let s = scenarios::sweep::run_sweep(&scenarios::sweep::SweepOptions {
                sweep: a.sweep.clone(),
                out: a.out.clone(),
                jobs,
                shard: a.shard,
                max_runs: a.max_runs,
                progress: !a.quiet,
            })?;
            scenarios::outln!(
                "sweep {}: {} runs done, {} skipped (already recorded), {} failed, of {} in shard {}/{}; {:.1} bed-metres in {:.1} s = {:.1} simulated bed-metres per wall-minute ({jobs} jobs) -> {}",
                a.sweep.display(),
                s.done,
                s.skipped,
                s.failed,
                s.planned,
                a.shard.0,
                a.shard.1,
                s.bed_m,
                s.wall_s,
                s.bed_m_per_wall_min,
                s.report.display()
            );
            print_gate_failures(&s.gate_failures)?;
        }
        Command::SweepMerge(a) => {
            let s = scenarios::sweep::merge(&a.out, &a.dirs)?;
            scenarios::outln!(
                "sweep-merge: {} of {} runs recorded ({} missing, {} duplicates dropped, {} failed) -> {}",
                s.recorded,
                s.planned,
                s.planned - s.recorded,
                s.duplicates,
                s.failed,
                s.report.display()
            );
            print_gate_failures(&s.gate_failures)?;
        }
        Command::Bench(BenchCommand::Render { scenario, frames, resolution }) => {
            let sc = Scenario::load(&scenario)?;
            let res = if resolution.is_empty() { vec![(640, 480), (1024, 768), (2048, 1536)] } else { resolution };
            let (adapter, rows) = scenarios::bench_cmd::render_bench(&sc, &res, frames.max(1))?;
            scenarios::outln!(
                "render benchmark on {adapter}, {} spears, {} frame sets each (ms per three-camera frame set, readback included)",
                rows.first().map_or(0, |r| r.spears),
                frames
            );
            scenarios::outln!(
                "{:>11} {:>14} {:>10} {:>10} {:>10} {:>26}",
                "resolution",
                "outputs",
                "median_ms",
                "min_ms",
                "cpu_ms",
                "encode/raster/readback_ms"
            );
            for r in &rows {
                let cpu = r.cpu_ms.map_or_else(|| "-".to_owned(), |c| format!("{c:.1}"));
                let split = format!("{:.1}/{:.1}/{:.1}", r.split_ms[0], r.split_ms[1], r.split_ms[2]);
                scenarios::outln!(
                    "{:>11} {:>14} {:>10.1} {:>10.1} {:>10} {:>26}",
                    format!("{}x{}", r.width, r.height),
                    r.outputs,
                    r.median_ms,
                    r.min_ms,
                    cpu,
                    split
                );
            }
            scenarios::outln!("{}", serde_json::to_string(&rows)?);
        }
    }
    Ok(())
}
