//! Runs the pipeline on a ray-cast synthetic sequence and prints what it finds.
//! `cargo run -p pipeline --example synthetic_run -- [width] [frames]`
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use pipeline::synthetic::{SyntheticSpear, render};
use pipeline::{Calibration, Pipeline, PipelineConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let width: u32 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1024);
    let frames: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let calib = Calibration::nominal(width, width * 3 / 4).unwrap();
    let spears = vec![
        SyntheticSpear { base_m: [0.75, 0.05], height_m: 0.22, diameter_m: 0.012, taper: 0.75 },
        SyntheticSpear { base_m: [0.95, -0.25], height_m: 0.23, diameter_m: 0.015, taper: 0.75 },
        SyntheticSpear { base_m: [1.05, 0.30], height_m: 0.12, diameter_m: 0.010, taper: 0.75 },
        SyntheticSpear { base_m: [0.85, 0.35], height_m: 0.30, diameter_m: 0.016, taper: 0.75 },
    ];
    let mut cfg = PipelineConfig::default();
    cfg.hypotheses.toe_length_from_extent = std::env::var("EXTENT").is_ok();
    let mut p = Pipeline::new(&calib, cfg).unwrap();
    for f in 0..frames {
        let rig_x = 0.033 * f as f64;
        let imgs: Vec<_> = calib.cameras.iter().map(|c| render(c, rig_x, &spears)).collect();
        if f == 0 {
            let g = pipeline::ground::GroundGrid::from_bounds(0.25, 0.85, -0.5, 0.5, 0.002).unwrap();
            let wm = pipeline::ground::GroundWarpMap::new_full_image(&calib.cameras[1], &g).unwrap();
            let raw = imgs[1].as_raw();
            let mut buf = vec![0u8; (g.width_px * g.height_px) as usize];
            wm.warp_with(|j| u32::from(raw[3 * j + 1]), &mut buf);
            image::GrayImage::from_raw(g.width_px, g.height_px, buf).unwrap().save("/tmp/flow1.png").unwrap();
            for (i, im) in imgs.iter().enumerate() {
                im.save(format!("/tmp/syn_cam{i}.png")).unwrap();
            }
        }
        let refs: Vec<_> = imgs.iter().collect();
        let out = p.step(&refs, f as f64 / 30.0).unwrap();
        let acc: Vec<_> = out.hypotheses.accepted().collect();
        println!(
            "frame {f} rig_x {rig_x:.3} blobs {} hyps {} accepted {} motion {:?} {:?} tracks {} targets {} t {:.1} ms {:?}",
            out.hypotheses.blobs.len(),
            out.hypotheses.hypotheses.len(),
            acc.len(),
            out.motion.displacement_m,
            (out.motion.tracked_points, out.motion.measured, out.motion.variance_m2),
            out.tracks.len(),
            out.new_targets.len(),
            out.timings.total_ms,
            out.timings.named().map(|x| (x.0, (x.1 * 10.0).round() / 10.0))
        );
        for h in &out.hypotheses.hypotheses {
            println!(
                "   hyp world ({:.4}, {:.4}) h {:.4} toes {:?} heights {:?} S {:.2} t {:.2} rej {:?}",
                h.mean_m.x + rig_x,
                h.mean_m.y,
                h.height_m,
                h.toe_lengths_m.map(|v| (v * 1000.0).round()),
                h.heights_m.map(|v| (v * 1000.0).round()),
                h.mean_score,
                h.t,
                h.rejection
            );
        }
        for b in &out.hypotheses.blobs {
            println!(
                "   blob cam{} area {} c ({:.3},{:.3}) e {:.3} trunc {} ext {:?}",
                b.camera,
                b.area_px,
                b.centroid_m.x + rig_x,
                b.centroid_m.y,
                b.eccentricity,
                b.truncated,
                b.extent_m
            );
        }
        for t in &out.new_targets {
            println!("   TARGET {} world ({:.4}, {:.4}) h {:.4}", t.track_id, t.x_m + rig_x, t.y_m, t.height_m);
        }
        if f == frames / 2 {
            let img = pipeline::overlay::compose_overlay(&out, p.grid(), p.cameras(), &refs, &[]);
            img.save("/tmp/syn_overlay.png").unwrap();
        }
    }
}

#[allow(dead_code)]
fn dump_flow() {}
