//! `harvest-twin tune`.

use std::path::PathBuf;

use anyhow::Result;

use crate::sweep::tune::{TuneOptions, run_tune};

/// Arguments of `harvest-twin tune`.
#[derive(clap::Args)]
pub struct TuneArgs {
    /// Tune file (TOML), e.g. sweeps/tune.toml.
    tune: PathBuf,
    /// Output folder (replaced whole when the tune finishes).
    #[arg(long)]
    out: PathBuf,
    /// Threads for the replays, 1 to 256 (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    jobs: Option<u16>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Replace an output folder that holds another command's output or other files
    /// (refused otherwise).
    #[arg(long)]
    force: bool,
}

/// Runs the tune and prints the choice with its figures on both seed sets.
///
/// # Errors
/// As [`run_tune`].
pub fn run(a: &TuneArgs) -> Result<()> {
    let jobs = a.jobs.map_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get), usize::from);
    let r = run_tune(&TuneOptions { tune: a.tune.clone(), out: a.out.clone(), jobs, progress: !a.quiet, force: a.force })?;
    let c = &r.points[r.chosen];
    let fig = |p: &crate::sweep::points::PooledPerception| {
        format!(
            "recall {:.1} % ({}/{}), precision {:.1} % ({}/{})",
            100.0 * p.recall,
            p.matched,
            p.harvestable,
            100.0 * p.precision,
            p.matched,
            p.targets
        )
    };
    crate::outln!("tune {}: {} points in {:.0} s; chosen {}", a.tune.display(), r.points.len(), r.wall_s, r.chosen_because);
    crate::outln!("  chosen, tuning seeds:   {}", fig(&c.tuning));
    crate::outln!("  chosen, held-out seeds: {}", fig(&c.held_out));
    crate::outln!("  base,   held-out seeds: {}", fig(&r.base.held_out));
    crate::outln!("-> {}", a.out.display());
    Ok(())
}
