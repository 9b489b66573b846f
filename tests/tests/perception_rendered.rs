//! Perception on rendered data: the default scenario rendered with its true calibration
//! at 1 m/s on short beds of several seeds at 640x480, run through `pipeline::offline::perceive_folder`,
//! scored against each pass's `ground_truth.json` and pooled (docs/design.md §6.7):
//! recall and precision asserted on the lower bound of their 95 % Wilson interval,
//! localisation and height RMSE pooled over the matched spears (match radius 15 mm,
//! docs/design.md §6); spears outside the window and horizontal spears are never targeted.
//!
//! Needs a wgpu adapter (lavapipe); the figures are printed (`-- --nocapture`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout, missing_docs)]

use std::path::{Path, PathBuf};

/// Match radius in the ground plane (docs/design.md §6).
const MATCH_RADIUS_M: f64 = 0.015;

/// Bed seeds of the pooled test (none of them the seed the pipeline was tuned on, none in
/// the standard benchmark's 2..=25), their bed length (m) and the camera resolution (px,
/// 640x480: half the cost of the default 1024x768).
const SEEDS: std::ops::RangeInclusive<u64> = 31..=38;
const BED_LENGTH_M: f32 = 3.0;
const RESOLUTION_PX: (u32, u32) = (640, 480);

// Regression bars about two binomial standard deviations below the pooled figures measured
// on these seeds (recall 42/60, precision 42/44, localisation RMSE 2.27 mm, height RMSE
// 8.79 mm; with the head cue's defaults 43/60, 43/43, 2.29 mm, 7.50 mm): with the same
// spears, 36 or fewer found (six fewer) fail the recall bar, and 38 or fewer true targets
// of 44 the precision bar.
const MIN_HARVESTABLE: usize = 50;
const RECALL_CI_LO_MIN: f64 = 0.48;
const PRECISION_CI_LO_MIN: f64 = 0.75;
const LOC_RMSE_MAX_MM: f64 = 3.0;
const HEIGHT_RMSE_MAX_MM: f64 = 11.0;

/// Seeds of the purple-bed test, and its bars (set from the figures measured on them,
/// in the test's doc comment).
const PURPLE_SEEDS: std::ops::RangeInclusive<u64> = 41..=43;
const PURPLE_MIN_HITS: usize = 10;
const PURPLE_HEIGHT_RMSE_MAX_MM: f64 = 8.0;

struct Truth {
    base: [f64; 2],
    height_m: f64,
    harvestable: bool,
    tilt_rad: f64,
}

/// One pass's counts and squared errors, to pool.
#[derive(Debug, Default, Clone, Copy)]
struct Score {
    hits: usize,
    harvestable: usize,
    targets: usize,
    wrong_window: usize,
    se_loc_m2: f64,
    se_height_m2: f64,
}

impl Score {
    fn add(&mut self, o: &Score) {
        self.hits += o.hits;
        self.harvestable += o.harvestable;
        self.targets += o.targets;
        self.wrong_window += o.wrong_window;
        self.se_loc_m2 += o.se_loc_m2;
        self.se_height_m2 += o.se_height_m2;
    }

    fn loc_rmse_mm(&self) -> f64 {
        1e3 * (self.se_loc_m2 / self.hits.max(1) as f64).sqrt()
    }

    fn height_rmse_mm(&self) -> f64 {
        1e3 * (self.se_height_m2 / self.hits.max(1) as f64).sqrt()
    }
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
    Score { hits, harvestable: harvestable.len(), targets: targets.len(), wrong_window, se_loc_m2: se_loc, se_height_m2: se_h }
}

/// Renders the default scenario on a `BED_LENGTH_M` bed of `seed`, perceives it and scores it.
fn render_perceive_score(seed: u64) -> Score {
    render_perceive_scores(seed, |_| {}, &[pipeline::PipelineConfig::default()])[0]
}

/// Renders the default scenario, changed by `edit`, on a `BED_LENGTH_M` bed of `seed`
/// once, and perceives and scores it with each of `configs`.
fn render_perceive_scores(seed: u64, edit: impl Fn(&mut scenarios::Scenario), configs: &[pipeline::PipelineConfig]) -> Vec<Score> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = std::env::temp_dir().join(format!("perception-rendered-{}-{seed}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut sc = scenarios::Scenario::load(&root.join("scenarios/default.toml")).unwrap();
    sc.bed.length_m = BED_LENGTH_M;
    sc.run.seed = seed;
    (sc.cameras.width, sc.cameras.height) = RESOLUTION_PX;
    edit(&mut sc);
    scenarios::render_pass::run(&scenarios::render_pass::RenderPass { scenario: &sc, out: &out, frames: None, progress: false }).unwrap();
    let scores = configs
        .iter()
        .enumerate()
        .map(|(k, config)| {
            let mut opts = pipeline::offline::PerceiveOptions::new(out.join("frames"), out.join("calibration.toml"), out.join(format!("perceive{k}")));
            opts.overlay_every = 0;
            opts.progress = false;
            opts.config = config.clone();
            let report = pipeline::offline::perceive_folder(&opts).unwrap();
            assert!(report.failures.is_empty(), "seed {seed}: {:?}", report.failures);
            let s = score(&out, &report.tracks_path);
            println!(
                "seed {seed}, configuration {k}: {} of {} harvestable spears found, {} targets, {} on non-harvestable spears, height RMSE {:.2} mm; median {:.1} ms per timestep",
                s.hits,
                s.harvestable,
                s.targets,
                s.wrong_window,
                s.height_rmse_mm(),
                report.tracks.timing_ms.per_timestep_median
            );
            s
        })
        .collect();
    let _ = std::fs::remove_dir_all(&out);
    scores
}

/// Pooled over eight 3 m beds: at least 50 harvestable spears, recall and precision whose
/// 95 % interval's lower bound clears the bar, pooled RMSEs under theirs. The beds are
/// rendered and perceived two at a time (the test has its binary to itself).
#[test]
fn default_scenario_pooled_over_seeds_holds_its_regression_bars() {
    let seeds: Vec<u64> = SEEDS.collect();
    let halves: Vec<Score> = std::thread::scope(|scope| {
        let workers: Vec<_> = seeds
            .chunks(seeds.len().div_ceil(2))
            .map(|chunk| {
                scope.spawn(move || {
                    let mut s = Score::default();
                    for &seed in chunk {
                        s.add(&render_perceive_score(seed));
                    }
                    s
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().unwrap()).collect()
    });
    let mut pooled = Score::default();
    for h in &halves {
        pooled.add(h);
    }
    let recall = scenarios::stats::wilson95(pooled.hits, pooled.harvestable);
    let precision = scenarios::stats::wilson95(pooled.hits, pooled.targets);
    println!(
        "pooled: recall {}/{} (95 % CI {:.3}-{:.3}), precision {}/{} (95 % CI {:.3}-{:.3}), localisation RMSE {:.2} mm, height RMSE {:.2} mm, {} targets on non-harvestable spears",
        pooled.hits,
        pooled.harvestable,
        recall[0],
        recall[1],
        pooled.hits,
        pooled.targets,
        precision[0],
        precision[1],
        pooled.loc_rmse_mm(),
        pooled.height_rmse_mm(),
        pooled.wrong_window
    );
    assert!(pooled.harvestable >= MIN_HARVESTABLE, "{} harvestable spears", pooled.harvestable);
    assert!(recall[0] >= RECALL_CI_LO_MIN, "recall {}/{}: CI {recall:?}", pooled.hits, pooled.harvestable);
    assert!(precision[0] >= PRECISION_CI_LO_MIN, "precision {}/{}: CI {precision:?}", pooled.hits, pooled.targets);
    assert!(pooled.loc_rmse_mm() <= LOC_RMSE_MAX_MM, "localisation RMSE {:.2} mm", pooled.loc_rmse_mm());
    assert!(pooled.height_rmse_mm() <= HEIGHT_RMSE_MAX_MM, "height RMSE {:.2} mm", pooled.height_rmse_mm());
}

/// A bed where every spear has the purple tint (strength 0.3–1 at its tip and base),
/// rendered once and perceived with the toe-end walk's head cue (the default) and
/// without it: the heads score 0 on the probability map, so without the cue the toes
/// end below them and the heights come out short. Pooled over three 3 m beds, against
/// the beds' true heights. Measured: with the cue 14 of 17 harvestable spears found,
/// height RMSE 3.73 mm; without it 13 found, 10.64 mm (one spear 18 mm short, and one
/// target on a spear too tall for the window). The bars: at least 10 found, at most
/// 8 mm with the cue, and the cue's RMSE at most two thirds of the walk's without it.
#[test]
fn purple_tipped_spears_get_their_heights_from_the_head_cue() {
    let on = pipeline::PipelineConfig::default();
    assert!(on.hypotheses.uses_head_map(), "the head cue is on by default");
    let mut off = on.clone();
    off.hypotheses.toe_end_head_threshold = 1.0;
    let (mut with, mut without) = (Score::default(), Score::default());
    for seed in PURPLE_SEEDS {
        let s = render_perceive_scores(seed, |sc| sc.bed.spears.purple_fraction = 1.0, &[on.clone(), off.clone()]);
        with.add(&s[0]);
        without.add(&s[1]);
    }
    println!(
        "purple beds: with the head cue {} of {} found, {} on non-harvestable spears, height RMSE {:.2} mm; without {} found, {} on non-harvestable, {:.2} mm",
        with.hits,
        with.harvestable,
        with.wrong_window,
        with.height_rmse_mm(),
        without.hits,
        without.wrong_window,
        without.height_rmse_mm()
    );
    assert!(with.hits >= PURPLE_MIN_HITS, "{} purple spears found", with.hits);
    assert!(with.height_rmse_mm() <= PURPLE_HEIGHT_RMSE_MAX_MM, "height RMSE {:.2} mm with the head cue", with.height_rmse_mm());
    assert!(
        without.height_rmse_mm() >= 1.5 * with.height_rmse_mm(),
        "without the cue {:.2} mm, with it {:.2} mm",
        without.height_rmse_mm(),
        with.height_rmse_mm()
    );
}
