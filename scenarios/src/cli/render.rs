//! `harvest-twin render`.

use std::path::PathBuf;

use anyhow::Result;

use crate::Scenario;
use crate::render_pass::RenderPass;

/// Arguments of `harvest-twin render`.
#[derive(clap::Args)]
pub struct RenderArgs {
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

/// Renders the pass and prints a summary.
///
/// # Errors
/// As [`crate::render_pass::run`].
pub fn run(a: &RenderArgs) -> Result<()> {
    let mut sc = Scenario::load(&a.scenario)?;
    if let Some(seed) = a.seed {
        sc.run.seed = seed;
    }
    super::args::create_out(&a.out)?;
    let summary = crate::render_pass::run(&RenderPass { scenario: &sc, out: &a.out, frames: a.frames, progress: !a.quiet })?;
    crate::outln!(
        "rendered {} frames of `{}` on {} in {:.1} s (median {:.1} ms per three-camera frame set incl. readback) -> {}",
        summary.frames,
        sc.name,
        summary.adapter,
        summary.wall_s,
        summary.render_ms_median,
        a.out.display()
    );
    Ok(())
}
