//! Single-thread timings of the colour map and warps (a probe for tuning).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
use pipeline::Calibration;
use pipeline::config::PipelineConfig;
use pipeline::ground::{GroundGrid, GroundWarpMap};
use pipeline::probability::ColourModel;
use pipeline::synthetic::{SyntheticSpear, render};
use std::time::Instant;

fn main() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let calib = Calibration::nominal(2048, 1536).unwrap();
    let cfg = PipelineConfig::default();
    let sp = [SyntheticSpear { base_m: [0.5, 0.0], height_m: 0.22, diameter_m: 0.012, taper: 0.75 }];
    let grid = GroundGrid::new(&cfg.ground).unwrap();
    for cam in &calib.cameras {
        let img = render(cam, 0.0, &sp);
        let wm = GroundWarpMap::new(cam, &grid).unwrap();
        let fm = GroundWarpMap::new_full_image(cam, &grid).unwrap();
        let model = ColourModel::fit(&img, wm.crop, &cfg.probability).unwrap();
        let span_px: u64 = wm.row_spans.iter().map(|s| u64::from(s.1.saturating_sub(s.0))).sum();
        let mut buf = vec![0u8; (wm.crop.2 * wm.crop.3) as usize];
        let mut out = vec![0u8; (grid.width_px * grid.height_px) as usize];
        pool.install(|| {
            let t = Instant::now();
            for _ in 0..5 { model.map_crop_spans(&img, wm.crop, &wm.row_spans, &mut buf).unwrap(); }
            let a = t.elapsed().as_secs_f64() * 200.0;
            let t = Instant::now();
            for _ in 0..5 { wm.warp_into(&buf, &mut out).unwrap(); }
            let b = t.elapsed().as_secs_f64() * 200.0;
            let t = Instant::now();
            for _ in 0..5 { fm.warp_rgb_with(img.as_raw(), |c| c[1], &mut out).unwrap(); }
            let c = t.elapsed().as_secs_f64() * 200.0;
            let t = Instant::now();
            for _ in 0..5 { fm.warp_rgb_with(img.as_raw(), |c| model.probability_u8(c[0], c[1], c[2]), &mut out).unwrap(); }
            let d = t.elapsed().as_secs_f64() * 200.0;
            println!("{}: crop {:?} span px {span_px} ({:.1} ns/px) map_spans {a:.2} ms, warp_u8 {b:.2} ms, fused_green {c:.2} ms, fused_prob {d:.2} ms", cam.name, wm.crop, a * 1e6 / span_px as f64);
        });
    }
}
