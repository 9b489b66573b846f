//! The closed loop (issue #5): renderer → perception pipeline → robot → physics, scored
//! against the bed's ground truth. Needs a wgpu adapter (lavapipe).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout, missing_docs)]

use std::path::PathBuf;

use scenarios::Scenario;
use scenarios::closed_loop::{Perception, simulate, simulate_full};
use scenarios::run::run;
use sim::outcome::Fate;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scenario(name: &str, length_m: f32) -> Scenario {
    let mut sc = Scenario::load(&root().join("scenarios").join(format!("{name}.toml"))).expect("scenario");
    sc.bed.length_m = length_m;
    sc
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("closed-loop-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Bed seeds of the pooled closed-loop test (not the seed the pipeline was tuned on, not in
/// the standard benchmark's 2..=25), their bed length (m) and the camera resolution (px):
/// 640x480 costs half of the default 1024x768 and, measured on seeds 41 and 42, harvests
/// and detects the same spears.
const POOLED_SEEDS: std::ops::RangeInclusive<u64> = 41..=48;
const POOLED_BED_LENGTH_M: f32 = 3.0;
const POOLED_RESOLUTION_PX: (u32, u32) = (640, 480);

// Regression bars a binomial margin below the pooled figures measured on these seeds
// (harvested 38/52, collateral damage 4/76, recall 39/52, precision 39/43; the oracle
// harvests 43/52 of the same beds). With the same spears, 33 or fewer harvested (five
// fewer) fail, as do 9 or more collateral hits, 33 or fewer found, or 35 or fewer true
// targets of 43.
const SUCCESS_CI_LO_MIN: f64 = 0.5;
const COLLATERAL_CI_HI_MAX: f64 = 0.2;
const RECALL_CI_LO_MIN: f64 = 0.5;
const PRECISION_CI_LO_MIN: f64 = 0.7;

/// Bar on the recall pooled over the short passes of every shipped scenario (lower bound
/// of its 95 % interval; measured: 9 of 9 found, interval 0.70-1): two spears missed fail.
const SCENARIOS_RECALL_CI_LO_MIN: f64 = 0.55;

/// Counts of one closed-loop run, to pool.
#[derive(Debug, Default)]
struct Pooled {
    harvested: usize,
    harvestable: usize,
    oracle_harvested: usize,
    collateral_damaged: usize,
    non_target: usize,
    matched: usize,
    targets: usize,
}

/// One 3 m pass of the default scenario at 640x480 with the pipeline in the loop: its perception
/// scores agree with a re-match of perception.json against the bed generated again from the
/// scenario; on the same bed the oracle harvests at least as many; the pipeline harvests
/// nothing it did not target; report.html links only files that exist.
fn pipeline_run(seed: u64, pooled: &mut Pooled) {
    let mut sc = scenario("default", POOLED_BED_LENGTH_M);
    sc.run.seed = seed;
    (sc.cameras.width, sc.cameras.height) = POOLED_RESOLUTION_PX;
    sc.run.pipeline_latency_s = Some(0.03);
    let out = tmp(&format!("default-{seed}"));
    let r = run(&sc, Perception::Pipeline, &out, false).expect("closed loop");
    println!(
        "seed {seed}: harvested {}/{}, collateral {}/{}, recall {}/{}, precision {}/{}, RTF {:.2}",
        r.harvest.harvested,
        r.harvest.harvestable,
        r.harvest.collateral.damaged,
        r.harvest.collateral.non_target,
        r.perception.matched,
        r.perception.harvestable,
        r.perception.matched,
        r.perception.targets,
        r.timing.real_time_factor
    );
    assert!(r.perception.frames > 60, "seed {seed}: {} frames", r.perception.frames);
    assert_eq!(r.perception.frames_failed, 0, "seed {seed}");

    // Independent re-scoring: the bed again from (params, seed), the targets from
    // perception.json, matched by brute force within 15 mm.
    let bed = scenes::generate(&sc.bed, sc.run.seed).expect("bed");
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("perception.json")).unwrap()).unwrap();
    let targets: Vec<[f64; 2]> =
        doc["targets"].as_array().unwrap().iter().map(|t| [t["xy_m"][0].as_f64().unwrap(), t["xy_m"][1].as_f64().unwrap()]).collect();
    let harvestable: Vec<&scenes::Spear> = bed.spears.iter().filter(|s| s.harvestable).collect();
    assert_eq!(harvestable.len(), r.perception.harvestable, "seed {seed}");
    assert_eq!(targets.len(), r.perception.targets, "seed {seed}");
    let near = |s: &scenes::Spear, t: &[f64; 2]| (f64::from(s.base_m.x) - t[0]).hypot(f64::from(s.base_m.y) - t[1]) < 0.015;
    let found = harvestable.iter().filter(|s| targets.iter().any(|t| near(s, t))).count();
    let true_targets = targets.iter().filter(|t| harvestable.iter().any(|s| near(s, t))).count();
    // The one-to-one matching of the report finds no more than the brute force (which may
    // count one target for two spears of a crown).
    assert!(r.perception.matched <= found && r.perception.matched <= true_targets, "seed {seed}: {:?}", r.perception);
    assert!(found - r.perception.matched <= 1, "seed {seed}: brute force {found}, report {}", r.perception.matched);

    // The failure analysis accounts for every miss and every false target, and agrees
    // with brute-force distances on the regenerated bed.
    let f = r.perception.failures.as_ref().expect("perception.failures of a pipeline run");
    assert_eq!(f.missed_by_stage.values().sum::<usize>(), r.perception.harvestable - r.perception.matched, "seed {seed}: {f:?}");
    assert_eq!(f.false_by_kind.values().sum::<usize>(), r.perception.targets - r.perception.matched, "seed {seed}: {f:?}");
    let dist = |s: &scenes::Spear, t: &[f64; 2]| (f64::from(s.base_m.x) - t[0]).hypot(f64::from(s.base_m.y) - t[1]);
    for m in &f.missed {
        let s = &bed.spears[m.spear];
        assert!(s.harvestable, "seed {seed}: {m:?}");
        if m.lost_at == "matching" {
            assert!(targets.iter().any(|t| dist(s, t) < 0.015), "seed {seed}: {m:?} has no target within 15 mm");
        }
        // A spear well inside the bed passes under the ground grid (the rig starts 1 m
        // before the bed and drives past its end).
        if f64::from(s.base_m.y).abs() < 0.2 && s.base_m.x < sc.bed.length_m - 0.3 {
            assert_ne!(m.lost_at, "never_in_view", "seed {seed}: {m:?}");
        }
    }
    for ft in &f.false_targets {
        let t = &targets[ft.target];
        let nearest = bed.spears.iter().map(|s| dist(s, t)).fold(f64::INFINITY, f64::min);
        match ft.kind {
            "phantom" => assert!(nearest >= 0.04, "seed {seed}: {ft:?}"),
            "offset" => assert!((0.015..0.04).contains(&nearest), "seed {seed}: {ft:?}"),
            "unharvestable" => assert!(bed.spears.iter().any(|s| !s.harvestable && dist(s, t) < 0.015), "seed {seed}: {ft:?}"),
            "duplicate" => assert!(harvestable.iter().any(|s| dist(s, t) < 0.015), "seed {seed}: {ft:?}"),
            k => panic!("seed {seed}: unknown kind {k}"),
        }
    }

    // Same bed, ground-truth targets.
    let (o, _) = simulate(&sc, Perception::Oracle, false).expect("oracle");
    assert_eq!(o.fates.len(), r.fates.len());
    assert!(o.fates.iter().zip(&r.fates).all(|(a, b)| a.id == b.id && a.base_m == b.base_m), "seed {seed}: not the same bed");
    for f in r.fates.iter().filter(|f| f.harvestable && f.fate == Fate::InTray) {
        assert!(f.targeted, "seed {seed}: spear {} is in a tray without a target", f.id);
    }

    // The report page and everything it links.
    let html = std::fs::read_to_string(out.join("report.html")).expect("report.html");
    let links: Vec<&str> = html.split("src=\"").skip(1).filter_map(|s| s.split('"').next()).collect();
    assert!(links.len() >= 4, "{links:?}");
    for l in &links {
        assert!(out.join(l).is_file(), "report.html links {l}, which is missing");
    }
    assert!(html.contains("economic bar"));
    let _ = std::fs::remove_dir_all(&out);

    pooled.harvested += r.harvest.harvested;
    pooled.harvestable += r.harvest.harvestable;
    pooled.oracle_harvested += o.harvest.harvested;
    pooled.collateral_damaged += r.harvest.collateral.damaged;
    pooled.non_target += r.harvest.collateral.non_target;
    pooled.matched += r.perception.matched;
    pooled.targets += r.perception.targets;
}

/// The pipeline in the loop on eight 3 m beds of the default scenario at 640x480, pooled: at least 50
/// harvestable spears; harvest success and perception recall and precision whose 95 %
/// interval's lower bound clears the bar, collateral damage whose upper bound stays under
/// its bar, and the oracle harvesting at least as many on the same beds.
#[test]
fn pipeline_in_the_loop_harvests_the_default_bed_and_is_scored_against_ground_truth() {
    let mut p = Pooled::default();
    for seed in POOLED_SEEDS {
        pipeline_run(seed, &mut p);
    }
    let success = scenarios::stats::wilson95(p.harvested, p.harvestable);
    let collateral = scenarios::stats::wilson95(p.collateral_damaged, p.non_target);
    let recall = scenarios::stats::wilson95(p.matched, p.harvestable);
    let precision = scenarios::stats::wilson95(p.matched, p.targets);
    println!("pooled: {p:?}; success CI {success:?}, collateral CI {collateral:?}, recall CI {recall:?}, precision CI {precision:?}");
    assert!(p.harvestable >= 50, "{} harvestable spears", p.harvestable);
    assert!(success[0] >= SUCCESS_CI_LO_MIN, "success {}/{}: CI {success:?}", p.harvested, p.harvestable);
    assert!(collateral[1] <= COLLATERAL_CI_HI_MAX, "collateral {}/{}: CI {collateral:?}", p.collateral_damaged, p.non_target);
    assert!(recall[0] >= RECALL_CI_LO_MIN, "recall {}/{}: CI {recall:?}", p.matched, p.harvestable);
    assert!(precision[0] >= PRECISION_CI_LO_MIN, "precision {}/{}: CI {precision:?}", p.matched, p.targets);
    assert!(p.oracle_harvested >= p.harvested, "oracle {} < pipeline {}", p.oracle_harvested, p.harvested);
}

fn without_timing(r: &scenarios::closed_loop::Report) -> serde_json::Value {
    let mut v = serde_json::to_value(r).unwrap();
    v.as_object_mut().unwrap().remove("timing");
    v
}

/// Same scenario and seed, fixed latency: the same report (bar the wall-clock block)
/// and the same events.
#[test]
fn the_same_seed_gives_the_same_closed_loop_report() {
    let mut sc = scenario("default", 1.5);
    sc.run.pipeline_latency_s = Some(0.02);
    let a = simulate_full(&sc, Perception::Pipeline, false).expect("run a");
    let b = simulate_full(&sc, Perception::Pipeline, false).expect("run b");
    assert!(a.report.perception.frames > 0);
    assert_eq!(without_timing(&a.report), without_timing(&b.report));
    assert_eq!(a.outcome.events, b.outcome.events);
    assert_eq!(a.log.targets, b.log.targets);
    // The wall-time split accounts for the run: its parts inside the run add up to
    // wall_s (`other` is the remainder, so they cannot exceed it), the render part is the
    // sum of the per-frame render times, and every camera has a pass time on lavapipe.
    for r in [&a, &b] {
        let t = &r.report.timing;
        let inside: f64 = t.breakdown_s.iter().filter(|(k, _)| !matches!(k.as_str(), "scoring" | "report_writing")).map(|(_, v)| v).sum();
        assert!((inside - t.wall_s).abs() < 0.02 * t.wall_s + 0.05, "parts {inside} s vs wall {} s: {:?}", t.wall_s, t.breakdown_s);
        assert!(t.breakdown_s["other"] < 0.1 * t.wall_s, "{:?}", t.breakdown_s);
        let render_s: f64 = r.log.render_ms.iter().sum::<f64>() * 1e-3;
        assert!((t.breakdown_s["render"] - render_s).abs() < 1e-6, "{} vs {render_s}", t.breakdown_s["render"]);
        assert!(t.breakdown_s["render"] > 0.0 && t.breakdown_s["pipeline"] > 0.0 && t.breakdown_s["physics"] > 0.0);
        if t.adapter.as_deref().is_some_and(|a| a.contains("llvmpipe") && a.contains("Vulkan")) {
            for name in ["cam0", "cam1", "cam2"] {
                assert!(t.render_ms_median_by_part.contains_key(&format!("camera_pass.{name}")), "{:?}", t.render_ms_median_by_part);
            }
        }
    }
}

/// Every shipped scenario loads and runs a short pass in the closed loop.
#[test]
fn every_shipped_scenario_runs_a_short_closed_loop_pass() {
    let names = ["default", "in_lab", "on_farm", "night", "bumpy", "fast", "dense", "online_calibration"];
    // Harvestable spears found, and harvestable spears, over all scenarios.
    let mut pooled = (0usize, 0usize);
    for name in names {
        let mut sc = scenario(name, 0.8);
        sc.run.pipeline_latency_s = Some(0.02);
        // At the pooled tests' resolution, except the online calibration, which works on
        // the shipped 1024x768 (at 640x480 its estimate is coarser and the one harvestable
        // spear of this pass is missed).
        if name != "online_calibration" {
            (sc.cameras.width, sc.cameras.height) = POOLED_RESOLUTION_PX;
        }
        let (r, outcome) = simulate(&sc, Perception::Pipeline, false).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        println!(
            "{name}: {} spears, success {:.2}, recall {:.2}, {} frames, RTF {:.2}",
            r.spears.total, r.harvest.success_rate, r.perception.recall, r.perception.frames, r.timing.real_time_factor
        );
        assert_eq!(r.scenario, name);
        assert_eq!(r.perception.frames_failed, 0, "{name}");
        // Every scenario's perception sees: on these short passes (one to three harvestable
        // spears each) at least one harvestable spear is found wherever there are two, and
        // at most one target is false. A scenario whose images go dark or whose motion
        // breaks the tracking fails here.
        let p = &r.perception;
        assert!(p.harvestable < 2 || p.matched >= 1, "{name}: {} of {} harvestable spears found", p.matched, p.harvestable);
        assert!(p.targets - p.matched <= 1, "{name}: {} false targets of {}", p.targets - p.matched, p.targets);
        pooled.0 += p.matched;
        pooled.1 += p.harvestable;
        // The loss breakdown names one cause for every harvestable spear not harvested,
        // and the fates carry the same causes.
        let losses = &r.harvest.losses;
        assert_eq!(losses.total(), r.harvest.harvestable - r.harvest.harvested, "{name}: {losses:?}");
        let mut from_fates = scenarios::losses::Losses::default();
        for f in &r.fates {
            assert_eq!(f.loss.is_some(), f.harvestable && (f.fate != Fate::InTray || f.damaged), "{name}: spear {} {f:?}", f.id);
            if let Some(l) = f.loss {
                from_fates.add(l);
            }
            if f.loss == Some(scenarios::losses::Loss::NotDetected) {
                assert!(!f.targeted && !f.detected, "{name}: spear {} lost as not detected: {f:?}", f.id);
            }
        }
        assert_eq!(&from_fates, losses, "{name}");
        // The collateral counts reproduce the collateral damage rate.
        let c = &r.harvest.collateral;
        let rate = if c.non_target == 0 { 0.0 } else { c.damaged as f64 / c.non_target as f64 };
        assert!((rate - r.harvest.collateral_damage_rate).abs() < 1e-12, "{name}: {c:?}");
        assert_eq!(c.hits.len(), c.damaged);
        // The calibration the pipeline ran with is reported; an online one with its updates
        // (at 2 Hz over the run) and its errors against the true mounts.
        let c = &r.calibration;
        if sc.run.calibration == scenarios::scenario::CalibrationSource::Online {
            assert_eq!(c.source, "online");
            assert!(c.updates.len() as f64 >= (outcome.sim_s * sc.run.calibration_rate_hz).floor(), "{name}: {:?}", c.updates);
            let (a, b) = (c.error_initial.unwrap(), c.error_final.unwrap());
            // The prior is the configured perturbation of every camera.
            assert!(a.relative_rotation_deg > 0.5 * sc.run.calibration_error_rad.to_degrees(), "{name}: {a:?}");
            assert!(
                b.relative_rotation_deg < a.relative_rotation_deg && b.relative_translation_m < a.relative_translation_m,
                "{name}: {a:?} -> {b:?}"
            );
        } else {
            assert_eq!((c.source.as_str(), c.updates.len(), c.error_final), ("true", 0, None), "{name}");
        }
        // One frame per camera period over the simulated time.
        let expected = (outcome.sim_s * f64::from(sc.run.camera_rate_hz)).floor() as u64;
        assert!(r.perception.frames.abs_diff(expected) <= 1, "{name}: {} frames for {} s", r.perception.frames, outcome.sim_s);
    }
    // Pooled over the eight scenarios, perception finds most harvestable spears.
    let ci = scenarios::stats::wilson95(pooled.0, pooled.1);
    println!("pooled over the scenarios: {} of {} found, 95 % CI {ci:?}", pooled.0, pooled.1);
    assert!(pooled.1 >= 8 && ci[0] >= SCENARIOS_RECALL_CI_LO_MIN, "{} of {} found: CI {ci:?}", pooled.0, pooled.1);
    // The scenario files differ where they say they do.
    assert_eq!(scenario("fast", 1.0).tractor.speed_m_per_s, 2.0);
    assert!(scenario("bumpy", 1.0).tractor.vibration.pitch_amplitude_rad > 0.0);
    assert!(scenario("on_farm", 1.0).bed.weeds.per_m2 > 0.0);
    assert!(scenario("dense", 1.0).bed.spears.crown_spacing_max_m < scenario("default", 1.0).bed.spears.crown_spacing_min_m);
    assert_eq!(scenario("night", 1.0).lighting.mode, render::LightingMode::CoverOff);
}

/// `run --record`: the MCAP file reads back with the `mcap` crate: one message per frame
/// on every topic, Foxglove schemas, time stamps at the frames' times, the robot in the
/// transforms, and the pipeline's targets on their topic by the end.
#[test]
fn a_recorded_closed_loop_reads_back_with_foxglove_schemas() {
    let mut sc = scenario("default", 1.0);
    sc.cameras.width = 320;
    sc.cameras.height = 240;
    sc.run.pipeline_latency_s = Some(0.02);
    let out = tmp("record");
    std::fs::create_dir_all(&out).unwrap();
    let path = out.join("run.mcap");
    let r = scenarios::closed_loop::simulate_recorded(&sc, Perception::Pipeline, false, Some(&path)).expect("recorded run");
    let frames = r.report.perception.frames as usize;
    assert!(frames > 30);
    let bytes = std::fs::read(&path).expect("run.mcap");
    let mut topics: std::collections::BTreeMap<String, (String, Vec<u64>)> = std::collections::BTreeMap::new();
    let mut last_targets = 0;
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("message");
        let schema = m.channel.schema.as_ref().expect("schema");
        assert_eq!((schema.encoding.as_str(), m.channel.message_encoding.as_str()), ("jsonschema", "json"));
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("json");
        if schema.name == "foxglove.FrameTransforms" {
            let children: Vec<&str> = v["transforms"].as_array().unwrap().iter().map(|t| t["child_frame_id"].as_str().unwrap()).collect();
            assert_eq!(children, ["rig", "cam0", "cam1", "cam2", "robot_platform"]);
        }
        if schema.name == "foxglove.CompressedImage" {
            use base64::Engine;
            assert_eq!(v["format"], "jpeg");
            let data = base64::engine::general_purpose::STANDARD.decode(v["data"].as_str().unwrap()).unwrap();
            let img = image::load_from_memory_with_format(&data, image::ImageFormat::Jpeg).expect("a JPEG image");
            assert_eq!((img.width(), img.height()), (320, 240));
        }
        if m.channel.topic == "/perception/targets" {
            last_targets = v["entities"][0]["cylinders"].as_array().unwrap().len();
        }
        topics.entry(m.channel.topic.clone()).or_insert((schema.name.clone(), Vec::new())).1.push(m.log_time);
    }
    let want = [
        ("/cam0/calibration", "foxglove.CameraCalibration"),
        ("/cam0/image", "foxglove.CompressedImage"),
        ("/cam1/calibration", "foxglove.CameraCalibration"),
        ("/cam1/image", "foxglove.CompressedImage"),
        ("/cam2/calibration", "foxglove.CameraCalibration"),
        ("/cam2/image", "foxglove.CompressedImage"),
        ("/ground_truth/spears", "foxglove.SceneUpdate"),
        ("/perception/targets", "foxglove.SceneUpdate"),
        ("/perception/tracks", "foxglove.SceneUpdate"),
        ("/tf", "foxglove.FrameTransforms"),
    ];
    let got: Vec<(&str, &str)> = topics.iter().map(|(t, (s, _))| (t.as_str(), s.as_str())).collect();
    assert_eq!(got, want);
    // One message per frame on every topic, at the frame times: increasing, one camera
    // period apart to within a physics step.
    let period_ns = 1e9 / f64::from(sc.run.camera_rate_hz);
    for (topic, (_, times)) in &topics {
        assert_eq!(times.len(), frames, "{topic}");
        for w in times.windows(2) {
            let dt = w[1] as f64 - w[0] as f64;
            assert!((dt - period_ns).abs() <= 1.0e6 + 1.0, "{topic}: frames {dt} ns apart");
        }
    }
    assert_eq!(last_targets, r.report.perception.targets);
    let _ = std::fs::remove_dir_all(&out);
}
