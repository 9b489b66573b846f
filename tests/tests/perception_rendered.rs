//! Perception on rendered data (issue #3): the default scenario rendered with its true
//! calibration at 1 m/s, run through `pipeline::offline::perceive_folder`, scored against
//! `ground_truth.json`. Bars: recall >= 90 % of harvestable spears, precision >= 95 %,
//! localisation RMSE <= 3 mm, height RMSE <= 10 mm (match radius 15 mm, docs/design.md §6);
//! spears outside the window and horizontal spears are never targeted.
//!
//! Needs a wgpu adapter (lavapipe); the figures are printed (`-- --nocapture`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout, missing_docs)]

use std::path::{Path, PathBuf};

/// Match radius in the ground plane (docs/design.md §6).
const MATCH_RADIUS_M: f64 = 0.015;

// Regression guard: set a margin below what the pipeline measured on this scenario.
const REGRESSION_RECALL: f64 = 0.85;
const REGRESSION_PRECISION: f64 = 0.90;
const REGRESSION_LOC_RMSE_MM: f64 = 2.6;
const REGRESSION_HEIGHT_RMSE_MM: f64 = 9.0;

struct Truth {
    base: [f64; 2],
    height_m: f64,
    harvestable: bool,
    tilt_rad: f64,
}

struct Score {
    recall: f64,
    precision: f64,
    loc_rmse_mm: f64,
    height_rmse_mm: f64,
    harvestable: usize,
    targets: usize,
    wrong_window: usize,
}

fn mat4(v: &serde_json::Value) -> [[f64; 4]; 4] {
    std::array::from_fn(|r| std::array::from_fn(|c| v[r][c].as_f64().unwrap()))
}

fn score(out: &Path, tracks_json: &Path) -> Score {
    let gt: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("ground_truth.json")).unwrap()).unwrap();
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(tracks_json).unwrap()).unwrap();
    let truth: Vec<Truth> = gt["spears"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| Truth {
            base: [s["base_m"][0].as_f64().unwrap(), s["base_m"][1].as_f64().unwrap()],
            height_m: s["height_m"].as_f64().unwrap(),
            harvestable: s["harvestable"].as_bool().unwrap(),
            tilt_rad: s["tilt_rad"].as_f64().unwrap(),
        })
        .collect();
    let frames = gt["frames"].as_array().unwrap();
    // Targets in the world frame: world_from_rig(frame) (x, y, 0).
    let targets: Vec<([f64; 2], f64)> = doc["targets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            let f = t["frame"].as_u64().unwrap() as usize;
            let m = mat4(&frames.iter().find(|fr| fr["index"].as_u64() == Some(f as u64)).unwrap()["world_from_rig"]);
            let (x, y) = (t["x_m"].as_f64().unwrap(), t["y_m"].as_f64().unwrap());
            ([m[0][0] * x + m[0][1] * y + m[0][3], m[1][0] * x + m[1][1] * y + m[1][3]], t["height_m"].as_f64().unwrap())
        })
        .collect();
    let dist = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    // Only spears the cameras passed over count (the pass may end before the bed does).
    let last = mat4(&frames.last().unwrap()["world_from_rig"]);
    let first = mat4(&frames[0]["world_from_rig"]);
    let seen = |s: &Truth| s.base[0] < last[0][3] + 0.45 && s.base[0] > first[0][3] + 0.55 && s.base[1].abs() < 0.45;
    let harvestable: Vec<&Truth> = truth.iter().filter(|s| s.harvestable && seen(s)).collect();
    let mut used = vec![false; targets.len()];
    let (mut hits, mut se_loc, mut se_h) = (0usize, 0.0, 0.0);
    for s in &harvestable {
        let best = targets
            .iter()
            .enumerate()
            .filter(|(i, t)| !used[*i] && dist(t.0, s.base) < MATCH_RADIUS_M)
            .min_by(|a, b| dist(a.1.0, s.base).total_cmp(&dist(b.1.0, s.base)));
        if let Some((i, t)) = best {
            used[i] = true;
            hits += 1;
            se_loc += dist(t.0, s.base).powi(2);
            se_h += (t.1 - s.height_m).powi(2);
        }
    }
    // Unmatched targets near a non-harvestable spear (outside the window, horizontal).
    let wrong_window = targets
        .iter()
        .enumerate()
        .filter(|(i, t)| !used[*i] && truth.iter().any(|s| !s.harvestable && dist(t.0, s.base) < MATCH_RADIUS_M))
        .count();
    let horizontal = targets.iter().any(|t| truth.iter().any(|s| s.tilt_rad > 1.2 && dist(t.0, s.base) < MATCH_RADIUS_M));
    assert!(!horizontal, "a horizontal spear was targeted");
    let n = hits.max(1) as f64;
    Score {
        recall: hits as f64 / harvestable.len().max(1) as f64,
        precision: hits as f64 / targets.len().max(1) as f64,
        loc_rmse_mm: 1e3 * (se_loc / n).sqrt(),
        height_rmse_mm: 1e3 * (se_h / n).sqrt(),
        harvestable: harvestable.len(),
        targets: targets.len(),
        wrong_window,
    }
}

/// Renders the default scenario, perceives it and scores it; prints the figures.
fn render_perceive_score() -> Score {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = std::env::temp_dir().join(format!("perception-rendered-{}-{:?}", std::process::id(), std::thread::current().id()));
    let _ = std::fs::remove_dir_all(&out);
    let sc = scenarios::Scenario::load(&root.join("scenarios/default.toml")).unwrap();
    let summary =
        scenarios::render_pass::run(&scenarios::render_pass::RenderPass { scenario: &sc, out: &out, frames: None, progress: false })
            .unwrap();
    let mut opts = pipeline::offline::PerceiveOptions::new(out.join("frames"), out.join("calibration.toml"), out.join("perceive"));
    opts.overlay_every = 0;
    opts.progress = false;
    let report = pipeline::offline::perceive_folder(&opts).unwrap();
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    let s = score(&out, &report.tracks_path);
    println!(
        "rendered {} frames on {}: {} harvestable spears, {} targets; recall {:.1} %, precision {:.1} %, localisation RMSE {:.2} mm, height RMSE {:.2} mm, {} targets on non-harvestable spears; median {:.1} ms per timestep",
        summary.frames,
        summary.adapter,
        s.harvestable,
        s.targets,
        100.0 * s.recall,
        100.0 * s.precision,
        s.loc_rmse_mm,
        s.height_rmse_mm,
        s.wrong_window,
        report.tracks.timing_ms.per_timestep_median
    );
    let _ = std::fs::remove_dir_all(&out);
    s
}

/// What the pipeline reaches now, as a regression guard a little below the figures
/// measured (recall 90.9 %, precision 100 %, localisation RMSE 2.1 mm, height RMSE
/// 7.5 mm on 11 harvestable spears, with the near-base line refit and shared blobs of
/// clustered spears). The bars are the test below.
#[test]
fn default_scenario_regression_bars() {
    let s = render_perceive_score();
    assert!(s.harvestable > 0);
    assert!(s.recall >= REGRESSION_RECALL, "recall {:.3}", s.recall);
    assert!(s.precision >= REGRESSION_PRECISION, "precision {:.3}", s.precision);
    assert!(s.loc_rmse_mm <= REGRESSION_LOC_RMSE_MM, "localisation RMSE {:.2} mm", s.loc_rmse_mm);
    assert!(s.height_rmse_mm <= REGRESSION_HEIGHT_RMSE_MM, "height RMSE {:.2} mm", s.height_rmse_mm);
}

/// The first bars of issue #3; run with
/// `cargo test -p e2e-tests --test perception_rendered -- --nocapture` to see the figures.
#[test]
fn default_scenario_meets_the_first_bars() {
    let s = render_perceive_score();
    assert!(s.harvestable > 0);
    assert!(s.recall >= 0.90, "recall {:.3}", s.recall);
    assert!(s.precision >= 0.95, "precision {:.3}", s.precision);
    assert!(s.loc_rmse_mm <= 3.0, "localisation RMSE {:.2} mm", s.loc_rmse_mm);
    assert!(s.height_rmse_mm <= 10.0, "height RMSE {:.2} mm", s.height_rmse_mm);
}
