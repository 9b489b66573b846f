//! `harvest-twin render`.

use std::path::PathBuf;

use anyhow::Result;

use crate::Scenario;
use crate::io::out_dir::{Kind, Staged};
use crate::render_pass::RenderPass;

/// Arguments of `harvest-twin render`.
#[derive(clap::Args)]
pub struct RenderArgs {
    /// Scenario file (TOML), e.g. scenarios/default.toml.
    scenario: PathBuf,
    /// Output folder (created if missing; replaced whole when the pass succeeds, left
    /// as it was when it fails).
    #[arg(long)]
    out: PathBuf,
    /// Seed (overrides the scenario's run.seed).
    #[arg(long, allow_negative_numbers = true)]
    seed: Option<u64>,
    /// Number of frames (default: the whole pass over the bed).
    #[arg(long, allow_negative_numbers = true)]
    frames: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Replace an output folder that holds another command's output, other files, or
    /// this command's own input (refused otherwise).
    #[arg(long)]
    force: bool,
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
    let pass = sc.pass_frame_count();
    let n = a.frames.unwrap_or_else(|| sc.frame_count());
    if n == 0 || n > pass {
        let asked =
            if a.frames.is_some() { format!("--frames {n}") } else { format!("run.duration_s = {} s ({n} frames)", sc.duration_s()) };
        anyhow::bail!(
            "{asked}: the pass over the bed of {} has {pass} frames ({:.2} s at {} Hz over {} m); ask for 1 to {pass}",
            a.scenario.display(),
            sc.pass_duration_s(),
            sc.run.camera_rate_hz,
            sc.bed.length_m
        );
    }
    let staged = Staged::begin(&a.out, Kind::Render, &[&a.scenario], a.force)?;
    let summary = crate::render_pass::run(&RenderPass { scenario: &sc, out: staged.dir(), frames: a.frames, progress: !a.quiet })?;
    staged.commit()?;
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
