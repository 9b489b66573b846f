//! `harvest-twin bench`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

use crate::Scenario;

/// The benchmarks.
#[derive(Subcommand)]
pub enum BenchCommand {
    /// Milliseconds per three-camera frame set at 640x480, 1024x768 and 2048x1536,
    /// colour only and colour + depth + ids, readback included.
    Render {
        /// Scenario whose bed and lighting are rendered.
        #[arg(default_value = "scenarios/default.toml")]
        scenario: PathBuf,
        /// Frame sets timed per configuration, 1 to 10000.
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u16).range(1..=10000))]
        frames: u16,
        /// Only these resolutions, e.g. `--resolution 1024x768` (repeatable).
        #[arg(long, value_parser = parse_resolution)]
        resolution: Vec<(u32, u32)>,
    },
}

fn parse_resolution(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once('x').ok_or_else(|| format!("`{s}`: expected WIDTHxHEIGHT, e.g. 1024x768"))?;
    let (w, h): (u32, u32) =
        (w.parse().map_err(|_| format!("`{w}` is not a width"))?, h.parse().map_err(|_| format!("`{h}` is not a height"))?);
    // The range of `cameras.width` and `cameras.height`.
    if !((16..=8192).contains(&w) && (16..=8192).contains(&h)) {
        return Err(format!("`{s}`: width and height must each be in [16, 8192] pixels"));
    }
    Ok((w, h))
}

/// Runs a benchmark and prints its table and JSON.
///
/// # Errors
/// As [`crate::bench::render_bench`].
pub fn run(c: BenchCommand) -> Result<()> {
    let BenchCommand::Render { scenario, frames, resolution } = c;
    let sc = Scenario::load(&scenario)?;
    let res = if resolution.is_empty() { vec![(640, 480), (1024, 768), (2048, 1536)] } else { resolution };
    let (adapter, rows) = crate::bench::render_bench(&sc, &res, usize::from(frames))?;
    crate::outln!(
        "render benchmark on {adapter}, {} spears, {} frame sets each (ms per three-camera frame set, readback included)",
        rows.first().map_or(0, |r| r.spears),
        frames
    );
    crate::outln!(
        "{:>11} {:>14} {:>10} {:>10} {:>10} {:>26}  {}",
        "resolution",
        "outputs",
        "median_ms",
        "min_ms",
        "cpu_ms",
        "encode/raster/readback_ms",
        "gpu passes_ms (shadows/cameras)"
    );
    for r in &rows {
        let cpu = r.cpu_ms.map_or_else(|| "-".to_owned(), |c| format!("{c:.1}"));
        let split = format!("{:.1}/{:.1}/{:.1}", r.split_ms[0], r.split_ms[1], r.split_ms[2]);
        let passes =
            if r.pass_ms.is_empty() { "-".to_owned() } else { r.pass_ms.iter().map(|v| format!("{v:.1}")).collect::<Vec<_>>().join("/") };
        crate::outln!(
            "{:>11} {:>14} {:>10.1} {:>10.1} {:>10} {:>26}  {}",
            format!("{}x{}", r.width, r.height),
            r.outputs,
            r.median_ms,
            r.min_ms,
            cpu,
            split,
            passes
        );
    }
    crate::outln!("{}", serde_json::to_string(&rows)?);
    Ok(())
}
