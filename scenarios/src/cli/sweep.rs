//! `harvest-twin sweep` and `harvest-twin sweep-merge`.

use std::path::PathBuf;

use anyhow::Result;

use crate::io::out_dir::{Kind, Staged};
use crate::sweep::{GateFailure, SweepOptions};

/// Arguments of `harvest-twin sweep`.
#[derive(clap::Args)]
pub struct SweepArgs {
    /// Sweep file (TOML), e.g. sweeps/speed.toml.
    sweep: PathBuf,
    /// Output folder (created if missing; a re-run resumes, skipping finished runs).
    #[arg(long)]
    out: PathBuf,
    /// Runs in parallel, 1 to 256 (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    jobs: Option<u16>,
    /// Only this deterministic slice K/N of the runs (run index % N == K), for job arrays;
    /// `auto` or `auto/N` takes K (and N) from a Slurm array or a Kubernetes Indexed Job.
    #[arg(long, value_parser = super::shard::parse_shard, default_value = "0/1")]
    shard: super::shard::ShardArg,
    /// Run at most this many of the runs still to do, then write the outputs.
    #[arg(long)]
    max_runs: Option<usize>,
    /// Run the sweep file's `[quick]` subset (fewer seeds and values) instead.
    #[arg(long)]
    quick: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Start over in a folder that holds another sweep, another command's output or
    /// other files (refused otherwise).
    #[arg(long)]
    force: bool,
}

/// Arguments of `harvest-twin sweep-merge`.
#[derive(clap::Args)]
pub struct SweepMergeArgs {
    /// Output folder of the merged sweep.
    out: PathBuf,
    /// Output folders of the shards.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Replace an output folder that holds another command's output, other files, or
    /// one of the shards (refused otherwise).
    #[arg(long)]
    force: bool,
}

/// Runs (or resumes) the sweep, prints a summary and the failed gates.
///
/// # Errors
/// As [`crate::sweep::run_sweep`]; a failed gate of a recorded run.
pub fn run(a: &SweepArgs) -> Result<()> {
    let jobs = a.jobs.map_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get), usize::from);
    let shard = a.shard.resolve()?;
    let s = crate::sweep::run_sweep(&SweepOptions {
        sweep: a.sweep.clone(),
        out: a.out.clone(),
        jobs,
        shard,
        max_runs: a.max_runs,
        progress: !a.quiet,
        quick: a.quick,
        force: a.force,
    })?;
    crate::outln!(
        "sweep {}: {} runs done, {} skipped (already recorded), {} failed, of {} in shard {}/{}; {:.1} bed-metres in {:.1} s = {:.1} simulated bed-metres per wall-minute ({jobs} jobs) -> {}",
        a.sweep.display(),
        s.done,
        s.skipped,
        s.failed,
        s.planned,
        shard.0,
        shard.1,
        s.bed_m,
        s.wall_s,
        s.bed_m_per_wall_min,
        s.report.display()
    );
    print_failures(&s.gate_failures, &s.run_errors)
}

/// Merges the shards, prints a summary and the failed gates.
///
/// # Errors
/// As [`crate::sweep::merge`]; a failed gate of a recorded run.
pub fn merge(a: &SweepMergeArgs) -> Result<()> {
    let inputs: Vec<&std::path::Path> = a.dirs.iter().map(PathBuf::as_path).collect();
    let staged = Staged::begin(&a.out, Kind::SweepMerge, &inputs, a.force)?;
    let mut s = crate::sweep::merge(staged.dir(), &a.dirs)?;
    staged.commit()?;
    s.report = a.out.join("report.html");
    crate::outln!(
        "sweep-merge: {} of {} runs recorded ({} missing, {} duplicates dropped, {} failed) -> {}",
        s.recorded,
        s.planned,
        s.planned - s.recorded,
        s.duplicates,
        s.failed,
        s.report.display()
    );
    print_failures(&s.gate_failures, &s.run_errors)
}

/// Prints each run that failed with an error and each failed gate; an error when there
/// is one.
fn print_failures(failures: &[GateFailure], errors: &[(usize, String, String)]) -> Result<()> {
    for (run, key, e) in errors {
        eprintln!("ERROR run {run} ({key}): {e}");
    }
    if failures.is_empty() {
        if !errors.is_empty() {
            anyhow::bail!("{} run(s) failed with an error (recorded in runs.jsonl; a re-run does not repeat them)", errors.len());
        }
        return Ok(());
    }
    for f in failures {
        if f.pooled {
            eprintln!("FAILED point {}: {}", f.key, f.message);
        } else {
            eprintln!("FAILED run {} ({}): {}", f.run, f.key, f.message);
        }
    }
    let runs: std::collections::BTreeSet<usize> = failures.iter().filter(|f| !f.pooled).map(|f| f.run).collect();
    let points: std::collections::BTreeSet<&str> = failures.iter().filter(|f| f.pooled).map(|f| f.key.as_str()).collect();
    anyhow::bail!(
        "{} gate failure(s): {} run(s), {} pooled point(s); {} run(s) failed with an error",
        failures.len(),
        runs.len(),
        points.len(),
        errors.len()
    )
}
