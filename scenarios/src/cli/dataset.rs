//! `harvest-twin dataset`.

use std::path::PathBuf;

use anyhow::Result;

use crate::dataset::{DatasetConfig, DatasetRun};

/// Arguments of `harvest-twin dataset`.
#[derive(clap::Args)]
pub struct DatasetArgs {
    /// Dataset configuration (TOML), e.g. scenarios/dataset.toml.
    config: PathBuf,
    /// Output folder (created if missing; a re-run with the same configuration resumes,
    /// skipping finished samples; one of another configuration is refused).
    #[arg(long)]
    out: PathBuf,
    /// Number of samples (overrides the config's `samples`).
    #[arg(long, allow_negative_numbers = true)]
    samples: Option<usize>,
    /// Dataset seed (overrides the config's `seed`).
    #[arg(long, allow_negative_numbers = true)]
    seed: Option<u64>,
    /// Only this deterministic slice K/N of the samples (K in 0..N), for job arrays;
    /// `auto` or `auto/N` takes K (and N) from a Slurm array or a Kubernetes Indexed Job.
    #[arg(long, value_parser = super::shard::parse_shard, default_value = "0/1")]
    shard: super::shard::ShardArg,
    /// Also write one MCAP recording per sample (Foxglove schemas) under DIR/mcap/.
    #[arg(long)]
    mcap: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Start over in a folder that holds a dataset of another configuration, another
    /// command's output or other files (refused otherwise).
    #[arg(long)]
    force: bool,
}

/// Generates (or resumes) the dataset and prints a summary.
///
/// # Errors
/// An invalid configuration (naming the file and key), or as [`crate::dataset::run`].
pub fn run(a: &DatasetArgs) -> Result<()> {
    let shard = a.shard.resolve()?;
    let mut cfg = DatasetConfig::load(&a.config)?;
    if let Some(n) = a.samples {
        cfg.samples = n;
    }
    if let Some(seed) = a.seed {
        cfg.seed = seed;
    }
    cfg.formats.mcap |= a.mcap;
    cfg.validate().map_err(|m| anyhow::anyhow!("{}: {m}", a.config.display()))?;
    let s = crate::dataset::run(&DatasetRun { config: &cfg, out: &a.out, shard, progress: !a.quiet, limit: None, force: a.force })?;
    crate::outln!(
        "dataset: {} samples written, {} already there, {:.1} s ({:.2} samples/s) -> {}",
        s.written,
        s.skipped,
        s.wall_s,
        s.samples_per_s,
        a.out.display()
    );
    Ok(())
}
