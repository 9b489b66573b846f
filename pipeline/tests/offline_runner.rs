//! The offline runner: tracks.json in the documented format, overlays, and a missing
//! image reported by name while the other frames' results are kept.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use pipeline::Calibration;
use pipeline::offline::{PerceiveOptions, perceive_folder};
use pipeline::synthetic::render;
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pipeline-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn perceive_folder_writes_tracks_and_overlays_and_survives_a_missing_image() {
    let dir = tmp("offline");
    let frames = dir.join("frames");
    let calib = Calibration::nominal(640, 480).unwrap();
    let calib_path = dir.join("calibration.toml");
    std::fs::write(&calib_path, calib.to_toml_string()).unwrap();
    let spears = common::spears();
    let n = 16u32;
    for f in 0..n {
        let fd = frames.join(format!("{f:06}"));
        std::fs::create_dir_all(&fd).unwrap();
        for (i, c) in calib.cameras.iter().enumerate() {
            if f == 5 && i == 1 {
                continue; // missing image
            }
            render(c, common::STEP_M * f64::from(f), &spears).save(fd.join(format!("cam{i}.png"))).unwrap();
        }
    }
    let out = dir.join("out");
    let mut opts = PerceiveOptions::new(frames.clone(), calib_path, out.clone());
    opts.overlay_every = 8;
    opts.progress = false;
    let report = perceive_folder(&opts).unwrap();
    assert_eq!(report.frames_total, n as usize);
    assert_eq!(report.frames_ok, n as usize - 1);
    assert_eq!(report.failures.len(), 1);
    assert_eq!(report.failures[0].0, 5);
    assert!(report.failures[0].1.contains("000005/cam1.png"), "{}", report.failures[0].1);

    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("tracks.json")).unwrap()).unwrap();
    let keys: Vec<&String> = doc.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["targets", "timing_ms", "tracks"]);
    for t in doc["targets"].as_array().unwrap() {
        for k in ["track_id", "frame", "t_s", "x_m", "y_m", "height_m", "cut_point_m"] {
            assert!(t.get(k).is_some(), "target lacks {k}: {t}");
        }
        assert_eq!(t["cut_point_m"].as_array().unwrap().len(), 3);
    }
    let tracks = doc["tracks"].as_array().unwrap();
    assert!(!tracks.is_empty());
    for t in tracks {
        assert_eq!(t["state"].as_array().unwrap().len(), 3);
        assert_eq!(t["covariance"].as_array().unwrap().len(), 3);
        assert!(t["length"].as_u64().unwrap() >= 3);
    }
    let timing = &doc["timing_ms"];
    assert!(timing["per_timestep_median"].as_f64().unwrap() > 0.0);
    assert!(timing["per_stage_median"]["hypotheses"].as_f64().is_some());
    // Despite the missing frame, one target per harvestable spear within 15 mm of its base
    // (world x = the target's rig-frame x + the rig's travel at its frame), none elsewhere:
    // not on the short or the tall spear, not on the soil.
    let world: Vec<(f64, f64)> = doc["targets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["x_m"].as_f64().unwrap() + common::STEP_M * t["frame"].as_f64().unwrap(), t["y_m"].as_f64().unwrap()))
        .collect();
    let near = |t: &(f64, f64), s: &pipeline::synthetic::SyntheticSpear| (t.0 - s.base_m[0]).hypot(t.1 - s.base_m[1]) < 0.015;
    let harvestable = common::harvestable();
    assert_eq!(harvestable.len(), 2);
    for s in &harvestable {
        assert_eq!(world.iter().filter(|t| near(t, s)).count(), 1, "harvestable spear {s:?}: targets {world:?}");
    }
    for t in &world {
        assert!(harvestable.iter().any(|s| near(t, s)), "target at {t:?} is on no harvestable spear (spears {spears:?})");
    }
    assert!(out.join("overlays/000000.png").exists() && out.join("overlays/000008.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_calibration_and_empty_folder_are_errors() {
    let dir = tmp("errors");
    let opts = PerceiveOptions::new(dir.clone(), dir.join("none.toml"), dir.join("out"));
    let e = perceive_folder(&opts).unwrap_err().to_string();
    assert!(e.contains("none.toml"), "{e}");
    let calib_path = dir.join("calibration.toml");
    std::fs::write(&calib_path, Calibration::nominal(640, 480).unwrap().to_toml_string()).unwrap();
    let opts = PerceiveOptions::new(dir.clone(), calib_path, dir.join("out"));
    assert!(perceive_folder(&opts).unwrap_err().to_string().contains("no frame folders"));
    let _ = std::fs::remove_dir_all(&dir);
}
