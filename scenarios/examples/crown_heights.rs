//! Per-camera toe heights of the hypotheses at harvestable spears, against the truth:
//! one JSON line per (step, spear, hypothesis within the match radius), with whether each
//! camera's blob also reaches another spear's base (a merged toe).
//!
//!   cargo run --release -p scenarios --example crown_heights -- SCENARIO SEED [SEED...] > out.jsonl

use anyhow::{Context, Result};
use scenarios::closed_loop::replay::KeptRun;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().context("usage: crown_heights SCENARIO SEED...")?;
    let mut scenario = scenarios::Scenario::load(std::path::Path::new(path))?;
    scenario.run.pipeline_latency_s = Some(0.02);
    for seed in &args[1..] {
        scenario.run.seed = seed.parse()?;
        let run = KeptRun::new(&scenario, false)?;
        let mut replay = pipeline::GroundReplay::new(scenario.pipeline.clone())?;
        let rig = &run.rig_path;
        for s in &run.steps {
            let Ok(step) = replay.step(s) else { continue };
            let x0 = scenarios::closed_loop::targets::world_by_odometry(rig, s.t_s, 0.0, 0.0)[0];
            for (i, sp) in run.bed.spears.iter().enumerate().filter(|(_, sp)| sp.harvestable) {
                let p = nalgebra::Vector2::new(f64::from(sp.base_m.x) - x0, f64::from(sp.base_m.y));
                let others: Vec<(usize, nalgebra::Vector2<f64>)> = run
                    .bed
                    .spears
                    .iter()
                    .enumerate()
                    .filter(|(j, o)| *j != i && (f64::from(o.base_m.x) - x0 - p.x).hypot(f64::from(o.base_m.y) - p.y) < 0.08)
                    .map(|(j, o)| (j, nalgebra::Vector2::new(f64::from(o.base_m.x) - x0, f64::from(o.base_m.y))))
                    .collect();
                let nearest = others.iter().map(|(_, q)| (q - p).norm()).fold(f64::INFINITY, f64::min);
                for h in step.hypotheses.hypotheses.iter().filter(|h| (h.mean_m - p).norm() < 0.01) {
                    let merged: Vec<Vec<usize>> = h
                        .blobs
                        .iter()
                        .map(|&b| {
                            let blob = &step.hypotheses.blobs[b];
                            others.iter().filter(|(_, q)| blob.pixels_m.iter().any(|px| (px - q).norm() < 0.006)).map(|(j, _)| *j).collect()
                        })
                        .collect();
                    let rays: Vec<[f64; 5]> = h
                        .blobs
                        .iter()
                        .map(|&b| {
                            let blob = &step.hypotheses.blobs[b];
                            let g = &s.geometry[blob.camera];
                            let end = blob.centroid_m + blob.direction * blob.extent_m.1;
                            [g.foot_m.x, g.foot_m.y, g.height_m, end.x, end.y]
                        })
                        .collect();
                    let truncated: Vec<bool> = h.blobs.iter().map(|&b| step.hypotheses.blobs[b].truncated).collect();
                    println!(
                        "{}",
                        serde_json::json!({
                            "seed": scenario.run.seed, "t_s": s.t_s, "spear": i, "true_h": sp.height_m, "tilt": sp.tilt_rad,
                            "nearest_m": nearest, "accepted": h.accepted(), "rejection": h.rejection.map(|r| format!("{r:?}")),
                            "h": h.height_m, "hi": h.heights_m, "truncated": truncated, "merged": merged,
                            "err_m": (h.mean_m - p).norm(), "rays": rays, "mean": [h.mean_m.x, h.mean_m.y], "base": [p.x, p.y],
                            "tip": h.tip_m.map(|t| [t.x, t.y, t.z]),
                        })
                    );
                }
            }
        }
        eprintln!("seed {seed} done");
    }
    Ok(())
}
