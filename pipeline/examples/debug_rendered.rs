//! Debug: per-frame hypotheses and tracks of a rendered pass in world coordinates.
//! `debug_rendered RENDER_OUT [pipeline.toml]` (reads frames/, calibration.toml, ground_truth.json)
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs, clippy::print_stdout)]

use pipeline::offline::{list_frames, load_config};
use pipeline::{Calibration, Pipeline, PipelineConfig};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let out = std::path::PathBuf::from(&a[1]);
    let cfg = a.get(2).map_or_else(PipelineConfig::default, |c| load_config(std::path::Path::new(c)).unwrap());
    let gt: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("ground_truth.json")).unwrap()).unwrap();
    let calib = Calibration::from_file(&out.join("calibration.toml")).unwrap();
    let mut p = Pipeline::new(&calib, cfg).unwrap();
    for (k, (i, dir)) in list_frames(&out.join("frames")).unwrap().iter().enumerate() {
        let ox = gt["frames"][k]["world_from_rig"][0][3].as_f64().unwrap();
        let imgs: Vec<_> = (0..3).map(|c| image::open(dir.join(format!("cam{c}.png"))).unwrap().to_rgb8()).collect();
        let refs: Vec<_> = imgs.iter().collect();
        let s = p.step(&refs, *i as f64 / 30.0).unwrap();
        let acc: Vec<String> = s
            .hypotheses
            .hypotheses
            .iter()
            .map(|h| {
                format!(
                    "({:.3},{:.3}) h{:.3} [{:.0},{:.0},{:.0}] {:?}",
                    h.mean_m.x + ox,
                    h.mean_m.y,
                    h.height_m,
                    h.heights_m[0] * 1e3,
                    h.heights_m[1] * 1e3,
                    h.heights_m[2] * 1e3,
                    h.rejection
                )
            })
            .collect();
        println!("F{i} ox {ox:.3} blobs {} motion {:.4} hyps: {}", s.hypotheses.blobs.len(), s.motion.displacement_m[0], acc.join(" | "));
        let tr: Vec<String> = s
            .tracks
            .iter()
            .map(|t| {
                format!(
                    "T{}({:.3},{:.3}) h{:.3} n{}{}",
                    t.track_id,
                    t.state[0] + ox,
                    t.state[1],
                    t.state[2],
                    t.length,
                    if t.targeted { "*" } else { "" }
                )
            })
            .collect();
        println!("   tracks: {}", tr.join(" "));
    }
}
