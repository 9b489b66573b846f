//! `harvest-twin run SCENARIO [--perception pipeline|oracle] --out DIR [--seed N]`: the
//! closed loop (docs/design.md §1). With the pipeline (the default) the renderer draws the three
//! cameras at every camera period and the perception crate finds the targets; with the
//! oracle the robot gets the ground truth (no rendering). Writes `DIR/report.json`,
//! `DIR/events.jsonl` (one line per cut, contact, release, landing, miss), the
//! pipeline's targets and tracks (`DIR/perception.json`), plots ([`plots`]:
//! `success_along_bed.svg`, `height_estimates.svg`, `latency_histogram.svg`), overlays
//! of sampled frames (`overlays/`: thesis figure 4.12, the ground-plane probability map
//! with hypotheses, tracks and targets above the three camera views) and
//! `DIR/report.html` ([`html`]), the page to open. The simulation itself is
//! [`crate::closed_loop`]'s.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use pipeline::track_report::TrackRecord;

use crate::Scenario;
use crate::closed_loop::{Perception, Report, RunResult, simulate_recorded};

pub mod html;
pub mod plots;

/// Runs a scenario and writes report.json, events.jsonl, the plots, the overlays and
/// report.html. Gate failures are in the returned report (`gates_failed`); the caller
/// decides the exit status.
///
/// # Errors
/// Simulation errors, or a file that cannot be written (named in the error).
pub fn run(scenario: &Scenario, perception: Perception, out: &Path, progress: bool) -> Result<Report> {
    run_recorded(scenario, perception, out, progress, None)
}

/// As [`run`], recording the closed loop into the MCAP file `record` (see
/// [`simulate_recorded`]).
///
/// # Errors
/// As [`run`] and [`simulate_recorded`].
pub fn run_recorded(scenario: &Scenario, perception: Perception, out: &Path, progress: bool, record: Option<&Path>) -> Result<Report> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    // A panic inside a dependency is this run's error, not a crash of the command.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| simulate_recorded(scenario, perception, progress, record)))
        .map_err(|p| anyhow::anyhow!("the run failed: panicked: {}", crate::panic_message(p.as_ref())))??;
    write_outputs(scenario, &result, out)?;
    Ok(result.report)
}

/// Writes a run's files into `out`.
///
/// # Errors
/// A file that cannot be written (named in the error).
pub fn write_outputs(scenario: &Scenario, result: &RunResult, out: &Path) -> Result<()> {
    let t0 = std::time::Instant::now();
    let outcome = &result.outcome;
    let path = out.join("events.jsonl");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path).with_context(|| format!("cannot create {}", path.display()))?);
    for e in &outcome.events {
        writeln!(f, "{}", serde_json::to_string(e)?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    f.flush().with_context(|| format!("cannot write {}", path.display()))?;
    let path = out.join("speed_profile.csv");
    let mut csv = String::from("t_s,rig_x_m,speed_m_per_s\n");
    for (t, x, v) in outcome.rig_path.knots().take_while(|k| k.0 <= outcome.sim_s + 1e-9) {
        csv.push_str(&format!("{t:.3},{x:.4},{v:.4}\n"));
    }
    if outcome.rig_path.is_constant() {
        let (t, x, v) = (outcome.sim_s, outcome.rig_path.x_at(outcome.sim_s), outcome.rig_path.last_speed_m_per_s());
        csv.push_str(&format!("{t:.3},{x:.4},{v:.4}\n"));
    }
    std::fs::write(&path, csv).with_context(|| format!("cannot write {}", path.display()))?;
    if result.log.frames > 0 {
        let path = out.join("perception.json");
        let doc = serde_json::json!({
            "frame": "world (base positions by odometry), metres",
            "targets": result.log.targets,
            "tracks": result.log.tracks.values().map(PerceptionTrack::of).collect::<Vec<_>>(),
            "failures": result.log.failures,
        });
        std::fs::write(&path, serde_json::to_string_pretty(&doc)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    }
    write_report(scenario, result, out)?;
    // report.json last, with the time the other files took.
    let mut report = result.report.clone();
    report.timing.breakdown_s.insert("report_writing".into(), t0.elapsed().as_secs_f64());
    let path = out.join("report.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// A track of `perception.json`: the closed loop's world-frame [`TrackRecord`] as its base
/// `xy_m`, its `height_m` (m) and its `length` (associated detections).
#[derive(serde::Serialize)]
struct PerceptionTrack {
    track_id: u64,
    xy_m: [f64; 2],
    height_m: f64,
    length: u32,
}

impl PerceptionTrack {
    fn of(t: &TrackRecord) -> Self {
        Self { track_id: t.track_id, xy_m: [t.state[0], t.state[1]], height_m: t.state[2], length: t.length }
    }
}

/// Writes the plots, the overlays and report.html into `out`.
///
/// # Errors
/// A file that cannot be written (named in the error).
pub fn write_report(scenario: &Scenario, result: &RunResult, out: &Path) -> Result<()> {
    let report = &result.report;
    let path = out.join("success_along_bed.svg");
    plots::along_bed(report, f64::from(scenario.bed.length_m), &path).with_context(|| format!("cannot write {}", path.display()))?;
    let path = out.join("speed_along_bed.svg");
    let robot_x_m = scenario.robot.mount_m[0];
    plots::speed_along_bed(report, &result.outcome.rig_path, robot_x_m, f64::from(scenario.bed.length_m), &path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    let path = out.join("height_estimates.svg");
    plots::heights(report, scenario, &path).with_context(|| format!("cannot write {}", path.display()))?;
    let latency = !result.log.step_ms.is_empty();
    if latency {
        let path = out.join("latency_histogram.svg");
        plots::latency(&result.log.step_ms, &path).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let mut overlays = Vec::new();
    if !result.log.overlays.is_empty() {
        let dir = out.join("overlays");
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for o in &result.log.overlays {
            let name = format!("overlays/frame_{:06}.png", o.frame);
            let path = out.join(&name);
            o.image.save(&path).with_context(|| format!("cannot write {}", path.display()))?;
            overlays.push((name, o.frame, o.t_s));
        }
    }
    let path = out.join("report.html");
    std::fs::write(&path, html::page(scenario, report, latency, &overlays)).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
