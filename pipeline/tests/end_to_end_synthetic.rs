//! The whole pipeline on a ray-cast sequence (1 m/s, 30 Hz): targets exactly the spears
//! in the harvest window, localised within 3 mm and measured within 10 mm.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use pipeline::synthetic::render;
use pipeline::{Calibration, Pipeline, PipelineConfig};

#[test]
fn synthetic_sequence_targets_the_harvestable_spears() {
    let calib = Calibration::nominal(800, 600).unwrap();
    let spears = common::spears();
    let mut p = Pipeline::new(&calib, PipelineConfig::default()).unwrap();
    let mut targets = Vec::new();
    for f in 0..20u32 {
        let rig_x = common::STEP_M * f64::from(f);
        let imgs: Vec<_> = calib.cameras.iter().map(|c| render(c, rig_x, &spears)).collect();
        let refs: Vec<_> = imgs.iter().collect();
        let out = p.step(&refs, f64::from(f) / 30.0).unwrap();
        if f > 0 {
            assert!(out.motion.measured, "frame {f}: {:?}", out.motion);
            assert!((out.motion.displacement_m[0] + common::STEP_M).abs() < 5e-4, "{:?}", out.motion);
        }
        for t in &out.new_targets {
            targets.push((t.x_m + rig_x, t.y_m, t.height_m, t.cut_point_m));
        }
        assert!(out.timings.total_ms > 0.0);
    }
    let truth = common::harvestable();
    assert_eq!(targets.len(), truth.len(), "targets {targets:?}");
    for s in &truth {
        let t = targets
            .iter()
            .find(|t| ((t.0 - s.base_m[0]).powi(2) + (t.1 - s.base_m[1]).powi(2)).sqrt() < 0.015)
            .unwrap_or_else(|| panic!("no target for {s:?} in {targets:?}"));
        let err_mm = ((t.0 - s.base_m[0]).powi(2) + (t.1 - s.base_m[1]).powi(2)).sqrt() * 1e3;
        assert!(err_mm < 3.0, "{s:?}: localisation {err_mm:.2} mm");
        assert!((t.2 - s.height_m).abs() < 0.010, "{s:?}: height {}", t.2);
        assert!((t.3[2] - 0.02).abs() < 1e-12);
    }
}
