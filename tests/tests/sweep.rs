//! `harvest-twin sweep` / `sweep-merge`: expansion, validation before anything runs,
//! resumption after an interruption (and a torn last line), shards merged back into the
//! whole, and gates. Runs use oracle targets on short beds (no rendering).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use scenarios::sweep::{Sweep, SweepOptions, merge, read_records, run_sweep};

fn default_scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/default.toml").canonicalize().expect("scenarios/default.toml")
}

/// A fresh folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sweep_test_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes a sweep file on the default scenario; `body` follows the header.
fn sweep_file(dir: &Path, name: &str, body: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    let text = format!("name = \"{name}\"\nbase = {:?}\nperception = \"oracle\"\n{body}", default_scenario().display().to_string());
    std::fs::write(&path, text).unwrap();
    path
}

/// Six runs: three speeds x two seeds on a 1.5 m bed.
const SMALL: &str = "seeds = [1, 2]\n[set]\n\"bed.length_m\" = 1.5\n[[vary]]\nkey = \"tractor.speed_m_per_s\"\nvalues = [0.5, 1.0, 1.5]\n";

fn opts(sweep: &Path, out: &Path) -> SweepOptions {
    SweepOptions {
        sweep: sweep.to_owned(),
        out: out.to_owned(),
        jobs: 2,
        shard: (0, 1),
        max_runs: None,
        progress: false,
        quick: false,
        force: false,
    }
}

/// The records of a folder as JSON, sorted by run, without wall-clock figures.
fn comparable(dir: &Path) -> Vec<serde_json::Value> {
    let mut recs = read_records(&dir.join("runs.jsonl"), false).unwrap();
    recs.sort_by_key(|r| r.run);
    recs.into_iter()
        .map(|r| {
            let mut v = serde_json::to_value(r).unwrap();
            let o = v.as_object_mut().unwrap();
            o.remove("wall_s");
            if let Some(rep) = o.get_mut("report").and_then(serde_json::Value::as_object_mut) {
                rep.remove("timing");
            }
            v
        })
        .collect()
}

fn keys_of(dir: &Path) -> Vec<String> {
    read_records(&dir.join("runs.jsonl"), false).unwrap().into_iter().map(|r| r.key).collect()
}

#[test]
fn an_interrupted_sweep_resumes_to_the_same_runs_as_an_uninterrupted_one() {
    let dir = scratch("resume");
    let sweep = sweep_file(&dir, "small", SMALL);
    let whole = dir.join("whole");
    let s = run_sweep(&opts(&sweep, &whole)).unwrap();
    assert_eq!((s.planned, s.done, s.skipped, s.failed), (6, 6, 0, 0));
    assert!(s.gate_failures.is_empty(), "{:?}", s.gate_failures);
    assert!((s.bed_m - 6.0 * 1.5).abs() < 1e-6, "{}", s.bed_m);

    let part = dir.join("part");
    let s = run_sweep(&SweepOptions { max_runs: Some(2), ..opts(&sweep, &part) }).unwrap();
    assert_eq!((s.done, s.skipped), (2, 0));
    assert_eq!(keys_of(&part).len(), 2);
    // A crash mid-append leaves a torn last line: a prefix of a record, no newline.
    let full = std::fs::read_to_string(whole.join("runs.jsonl")).unwrap();
    let torn = &full.lines().nth(3).unwrap()[..40];
    let mut text = std::fs::read_to_string(part.join("runs.jsonl")).unwrap();
    text.push_str(torn);
    std::fs::write(part.join("runs.jsonl"), text).unwrap();

    let s = run_sweep(&opts(&sweep, &part)).unwrap();
    assert_eq!((s.done, s.skipped, s.failed), (4, 2, 0));
    let text = std::fs::read_to_string(part.join("runs.jsonl")).unwrap();
    assert!(text.ends_with('\n'), "{text}");
    assert_eq!(text.lines().count(), 6, "the torn line is gone, every run once");
    assert!(text.lines().all(|l| serde_json::from_str::<serde_json::Value>(l).is_ok()), "{text}");
    let keys = keys_of(&part);
    let unique: BTreeSet<&String> = keys.iter().collect();
    assert_eq!(unique.len(), keys.len(), "duplicate keys: {keys:?}");
    assert_eq!(comparable(&part), comparable(&whole));
    // A third invocation has nothing to do and rewrites the same outputs.
    let s = run_sweep(&opts(&sweep, &part)).unwrap();
    assert_eq!((s.done, s.skipped), (0, 6));
    let csv = std::fs::read_to_string(part.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), 7, "{csv}");
    for f in ["report.html", "sweep.json", "pareto_success_damage.svg", "harvest_success_rate_vs_tractor_speed_m_per_s.svg"] {
        assert!(part.join(f).is_file(), "{f}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn merged_shards_equal_the_unsharded_sweep() {
    let dir = scratch("shards");
    let sweep = sweep_file(&dir, "small", SMALL);
    let whole = dir.join("whole");
    run_sweep(&opts(&sweep, &whole)).unwrap();
    let shards: Vec<PathBuf> = (0..2).map(|k| dir.join(format!("shard-{k}"))).collect();
    for (k, d) in shards.iter().enumerate() {
        let s = run_sweep(&SweepOptions { shard: (k, 2), jobs: 1, ..opts(&sweep, d) }).unwrap();
        assert_eq!(s.done, 3);
        let runs: Vec<usize> = read_records(&d.join("runs.jsonl"), false).unwrap().iter().map(|r| r.run).collect();
        assert!(runs.iter().all(|r| r % 2 == k), "shard {k}: {runs:?}");
    }
    let merged = dir.join("merged");
    // A shard given twice: its duplicates are dropped.
    let m = merge(&merged, &[shards[0].clone(), shards[1].clone(), shards[0].clone()]).unwrap();
    assert_eq!((m.planned, m.recorded, m.duplicates), (6, 6, 3));
    assert_eq!(comparable(&merged), comparable(&whole));
    let runs: Vec<usize> = read_records(&merged.join("runs.jsonl"), false).unwrap().iter().map(|r| r.run).collect();
    assert_eq!(runs, (0..6).collect::<Vec<_>>(), "sorted by run index");
    assert!(merged.join("report.html").is_file() && merged.join("summary.csv").is_file());

    // Another sweep is refused: by merge, and by a run into a folder holding this one.
    let other = sweep_file(&dir, "other", &SMALL.replace("1.5]", "2.0]"));
    let odir = dir.join("other");
    run_sweep(&SweepOptions { max_runs: Some(1), ..opts(&other, &odir) }).unwrap();
    let e = merge(&dir.join("bad"), &[shards[0].clone(), odir.clone()]).unwrap_err().to_string();
    assert!(e.contains("another sweep"), "{e}");
    let e = run_sweep(&opts(&other, &whole)).unwrap_err().to_string();
    assert!(e.contains("another sweep") && e.contains("sweep.json"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_unknown_or_invalid_key_is_named_before_anything_runs() {
    let dir = scratch("badkey");
    let cases = [
        ("vary_unknown", "[[vary]]\nkey = \"tractor.sped_m_per_s\"\nvalues = [0.5]\n", "tractor.sped_m_per_s"),
        ("set_unknown", "[set]\n\"bed.lenght_m\" = 2.0\n", "bed.lenght_m"),
        ("vary_range", "[[vary]]\nkey = \"tractor.speed_m_per_s\"\nvalues = [1.0, -1.0]\n", "tractor.speed_m_per_s"),
        ("file_key", "sedes = [1]\n", "sedes"),
        ("vary_shape", "[[vary]]\nkey = \"tractor.speed_m_per_s\"\nrange = [0.5, 1.0]\n", "tractor.speed_m_per_s"),
    ];
    for (name, body, key) in cases {
        let sweep = sweep_file(&dir, name, body);
        let out = dir.join(name).join("out");
        let e = format!("{:#}", run_sweep(&opts(&sweep, &out)).unwrap_err());
        assert!(e.contains(&format!("{name}.toml")) && e.contains(key), "{name}: {e}");
        assert!(!out.join("runs.jsonl").exists() && !out.exists(), "{name}: nothing may run");
    }
    // An unknown perception source names the key.
    let sweep = dir.join("perc.toml");
    std::fs::write(&sweep, format!("base = {:?}\nperception = \"crystal_ball\"\n", default_scenario().display().to_string())).unwrap();
    let e = run_sweep(&opts(&sweep, &dir.join("perc"))).unwrap_err().to_string();
    assert!(e.contains("perception") && e.contains("crystal_ball") && e.contains("oracle"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_gate_that_cannot_be_met_fails_every_run() {
    let dir = scratch("gate");
    // A bound no rate can reach is a mistake, refused before anything runs.
    let body = format!("gate_on = \"run\"\n{SMALL}[gate]\nsuccess_rate_min = 1.01\n");
    let e = run_sweep(&opts(&sweep_file(&dir, "impossible", &body), &dir.join("impossible"))).unwrap_err().to_string();
    assert!(e.contains("impossible.toml") && e.contains("gate.success_rate_min") && e.contains("[0, 1]"), "{e}");
    assert!(!dir.join("impossible").join("runs.jsonl").exists());
    // A valid bound that no run meets: a thousand spears a second.
    let body = format!("gate_on = \"run\"\n{SMALL}[gate]\nthroughput_spears_per_s_min = 1000.0\ncollateral_damage_rate_max = 1.0\n");
    let sweep = sweep_file(&dir, "gated", &body);
    let out = dir.join("out");
    let s = run_sweep(&opts(&sweep, &out)).unwrap();
    assert_eq!(s.done, 6);
    assert_eq!(s.gate_failures.len(), 6, "{:?}", s.gate_failures);
    assert!(s.gate_failures.iter().all(|f| f.message.contains("throughput_spears_per_s_min") && !f.pooled), "{:?}", s.gate_failures);
    let runs: BTreeSet<usize> = s.gate_failures.iter().map(|f| f.run).collect();
    assert_eq!(runs, (0..6).collect());
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("throughput_spears_per_s_min") && html.contains("6 failed a gate"), "report names the failures");
    // A gate every oracle run clears.
    let sweep = sweep_file(&dir, "easy", &format!("{SMALL}[gate]\ncollateral_damage_rate_max = 1.0\n"));
    assert!(run_sweep(&opts(&sweep, &dir.join("easy"))).unwrap().gate_failures.is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// With the default `gate_on = "pooled"` the gate is checked once per parameter point on
/// its pooled figures: a bound between the points' pooled success rates fails exactly
/// the points below it, whatever single runs scored.
#[test]
fn a_pooled_gate_fails_the_points_whose_pooled_figures_miss_it() {
    let dir = scratch("pooled_gate");
    let sweep = sweep_file(&dir, "pooled", &format!("{SMALL}[gate]\ncollateral_damage_rate_max = 1.0\n"));
    let out = dir.join("out");
    let s = run_sweep(&opts(&sweep, &out)).unwrap();
    assert!(s.gate_failures.is_empty(), "{:?}", s.gate_failures);
    let points: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string(out.join("points.json")).unwrap()).unwrap();
    assert_eq!(points.len(), 3);
    let rates: Vec<f64> = points.iter().map(|p| p["harvest"]["success_rate"].as_f64().unwrap()).collect();
    let (lo, hi) = rates.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
    assert!(hi > lo, "the speeds must differ in pooled success: {rates:?}");
    let bound = 0.5 * (lo + hi);
    let sweep = sweep_file(&dir, "pooled2", &format!("{SMALL}[gate]\nsuccess_rate_min = {bound}\n"));
    let s = run_sweep(&opts(&sweep, &dir.join("out2"))).unwrap();
    let failed: BTreeSet<String> = s.gate_failures.iter().map(|f| f.key.clone()).collect();
    let expected: BTreeSet<String> = points
        .iter()
        .filter(|p| p["harvest"]["success_rate"].as_f64().unwrap() < bound)
        .map(|p| p["key"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(failed, expected);
    assert!(s.gate_failures.iter().all(|f| f.pooled && f.message.contains("pooled over 2 seeds")), "{:?}", s.gate_failures);
    // A bound on the interval's lower end: the Wilson lower bound of n of n spears is
    // n / (n + 3.84), below 0.999 for any bed this short, so every point fails it.
    let sweep = sweep_file(&dir, "pooled3", &format!("{SMALL}[gate]\nsuccess_rate_ci_lo_min = 0.999\n"));
    let s = run_sweep(&opts(&sweep, &dir.join("out3"))).unwrap();
    assert_eq!(s.gate_failures.len(), 3, "{:?}", s.gate_failures);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// points.json pools every point's seeds: its counts, rates, intervals and loss
/// breakdown equal those recomputed here from each run's spear fates in runs.jsonl.
#[test]
fn pooled_points_equal_the_figures_recomputed_from_the_runs() {
    let dir = scratch("points");
    let body = SMALL.replace("seeds = [1, 2]", "seeds = { count = 3, first = 2 }");
    let sweep = sweep_file(&dir, "points", &body);
    let out = dir.join("out");
    let s = run_sweep(&opts(&sweep, &out)).unwrap();
    assert_eq!(s.done, 9);
    let recs = read_records(&out.join("runs.jsonl"), false).unwrap();
    assert_eq!(recs.iter().map(|r| r.seed).collect::<BTreeSet<_>>(), [2, 3, 4].into_iter().collect());
    let points: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string(out.join("points.json")).unwrap()).unwrap();
    assert_eq!(points.len(), 3);
    for p in &points {
        let speed = &p["params"]["tractor.speed_m_per_s"];
        let runs: Vec<&serde_json::Value> =
            recs.iter().filter(|r| &r.params["tractor.speed_m_per_s"] == speed).map(|r| r.report.as_ref().unwrap()).collect();
        assert_eq!(runs.len(), 3);
        assert_eq!(p["seeds"], 3);
        let fates: Vec<&serde_json::Value> = runs.iter().flat_map(|r| r["fates"].as_array().unwrap()).collect();
        let harvestable = fates.iter().filter(|f| f["harvestable"] == true).count();
        let harvested = fates.iter().filter(|f| f["harvestable"] == true && f["fate"] == "in_tray" && f["damaged"] == false).count();
        let non_target: Vec<&&serde_json::Value> = fates.iter().filter(|f| f["targeted"] == false).collect();
        let hit = non_target.iter().filter(|f| f["collateral_contact"] == true || f["fate"] != "standing" || f["damaged"] == true).count();
        let detected = fates.iter().filter(|f| f["harvestable"] == true && f["detected"] == true).count();
        let h = &p["harvest"];
        assert_eq!((h["harvestable"].as_u64(), h["harvested"].as_u64()), (Some(harvestable as u64), Some(harvested as u64)));
        assert_eq!((h["non_target"].as_u64(), h["collateral_damaged"].as_u64()), (Some(non_target.len() as u64), Some(hit as u64)));
        assert!((h["success_rate"].as_f64().unwrap() - harvested as f64 / harvestable as f64).abs() < 1e-12);
        let ci = scenarios::stats::wilson95(harvested, harvestable);
        // JSON keeps the interval to the last digit or so (serde_json's float parsing).
        let got: Vec<f64> = h["success_ci95"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert!((got[0] - ci[0]).abs() < 1e-12 && (got[1] - ci[1]).abs() < 1e-12, "{got:?} vs {ci:?}");
        assert_eq!(p["perception"]["matched"].as_u64(), Some(detected as u64));
        // The losses: each fate's cause, summed over the seeds.
        for (key, n) in h["losses"].as_object().unwrap() {
            let count = fates.iter().filter(|f| f["loss"] == key.as_str()).count();
            assert_eq!(n.as_u64(), Some(count as u64), "{key} at {speed}");
        }
        assert_eq!(harvestable - harvested, h["losses"].as_object().unwrap().values().map(|v| v.as_u64().unwrap() as usize).sum::<usize>());
    }
    let csv = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in ["params.tractor.speed_m_per_s", "harvest.success_ci95.lo", "harvest.losses.deadline_passed", "perception.recall"] {
        assert!(header.split(',').any(|c| c == col), "points.csv lacks {col}: {header}");
    }
    assert_eq!(csv.lines().count(), 4);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn expansion_is_the_grid_product_with_closed_form_ranges_and_seeded_samples() {
    let dir = scratch("expand");
    let body = |seed: u64| {
        format!(
            "seed = {seed}\nseeds = [3, 4]\n\
             [[vary]]\nkey = \"lighting.mode\"\nvalues = [\"enclosure\", \"cover_off\"]\n\
             [[vary]]\nkey = \"tractor.speed_m_per_s\"\nrange = [0.5, 2.5]\nstep = 0.5\n\
             [[vary]]\nkey = \"lighting.led_intensity\"\nrange = [0.25, 1.75]\nsamples = 3\n\
             [[vary]]\nkey = \"pipeline.tracking.min_track_length\"\nrange = [2, 4]\nstep = 1\n"
        )
    };
    let s = Sweep::load(&sweep_file(&dir, "grid", &body(7))).unwrap();
    assert_eq!(s.runs.len(), 2 * 5 * 3 * 3 * 2);
    assert_eq!(s.varied, ["lighting.mode", "tractor.speed_m_per_s", "lighting.led_intensity", "pipeline.tracking.min_track_length"]);
    let speeds: Vec<f32> = (0..5).map(|i| 0.5 + 0.5 * i as f32).collect();
    let samples = |s: &Sweep| -> Vec<f32> {
        let mut v: Vec<f32> = Vec::new();
        for r in &s.runs {
            if !v.contains(&r.scenario.lighting.led_intensity) {
                v.push(r.scenario.lighting.led_intensity);
            }
        }
        v
    };
    let drawn = samples(&s);
    assert_eq!(drawn.len(), 3);
    assert!(drawn.iter().all(|&x| (0.25..1.75).contains(&x)), "{drawn:?}");
    for (i, r) in s.runs.iter().enumerate() {
        // The first axis varies slowest, the seeds fastest.
        let (seed_i, rest) = (i % 2, i / 2);
        let (track_i, rest) = (rest % 3, rest / 3);
        let (led_i, rest) = (rest % 3, rest / 3);
        let (speed_i, mode_i) = (rest % 5, rest / 5);
        assert_eq!(r.index, i);
        assert_eq!(r.seed, [3, 4][seed_i]);
        assert_eq!(r.scenario.run.seed, r.seed);
        assert_eq!(serde_json::to_value(r.scenario.lighting.mode).unwrap(), ["enclosure", "cover_off"][mode_i]);
        assert_eq!(r.scenario.tractor.speed_m_per_s, speeds[speed_i]);
        assert_eq!(r.scenario.lighting.led_intensity, drawn[led_i]);
        assert_eq!(r.scenario.pipeline.tracking.min_track_length, 2 + track_i as u32, "range values retried as integers");
    }
    // Random samples are a function of the sweep's seed.
    assert_eq!(samples(&Sweep::load(&sweep_file(&dir, "again", &body(7))).unwrap()), drawn);
    assert_ne!(samples(&Sweep::load(&sweep_file(&dir, "other", &body(8))).unwrap()), drawn);

    // A range's end is included within 1e-9 steps: 0.1 * 3 is 0.30000000000000004.
    let v = scenarios::sweep::Vary { key: "k".into(), values: None, range: Some([0.0, 0.3]), step: Some(0.1), samples: None };
    let got: Vec<f64> = v.values(1, 0).unwrap().iter().map(|x| x.as_float().unwrap()).collect();
    assert_eq!(got, [0.0, 0.1, 0.2, 0.1 * 3.0]);
    let v = scenarios::sweep::Vary { range: Some([0.0, 1.0]), step: Some(0.3), ..v };
    assert_eq!(v.values(1, 0).unwrap().len(), 4, "0, 0.3, 0.6, 0.9: the end is no step");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_shipped_sweep_expands_and_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../sweeps");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&p).unwrap();
            if text.lines().any(|l| l.starts_with("tuning_seeds")) {
                // A tune file (`harvest-twin tune`), which `sweep` refuses saying so.
                let t = scenarios::sweep::tune::Tune::load(&p).unwrap_or_else(|e| panic!("{e:#}"));
                assert!(!t.points.is_empty() && !t.held_out_seeds.is_empty(), "{}", p.display());
                let e = format!("{:#}", Sweep::load(&p).unwrap_err());
                assert!(e.contains("harvest-twin tune"), "{e}");
            } else {
                let s = Sweep::load(&p).unwrap_or_else(|e| panic!("{e:#}"));
                assert!(!s.runs.is_empty(), "{}", p.display());
            }
            names.push(p.file_stem().unwrap().to_string_lossy().into_owned());
        }
    }
    names.sort();
    assert_eq!(
        names,
        ["adaptive", "capacity", "capacity_pipeline", "ci", "failures", "faults", "lighting", "scheduler", "speed", "thresholds", "tune"]
    );
    let ci = Sweep::load(&dir.join("ci.toml")).unwrap();
    assert!(ci.perception().is_ok() && !ci.file.gate.is_empty());
    let speed = Sweep::load(&dir.join("speed.toml")).unwrap();
    let speeds: Vec<f32> = speed.runs.iter().map(|r| r.scenario.tractor.speed_m_per_s).collect();
    assert_eq!(speeds, [0.5, 0.5, 1.0, 1.0, 1.5, 1.5, 2.0, 2.0, 2.5, 2.5]);
    // docs/perception.md's runs: seeds 2-9 (never seed 1, the defaults' bed) at 1 and 2 m/s.
    let failures = Sweep::load(&dir.join("failures.toml")).unwrap();
    let runs: Vec<(f32, u64)> = failures.runs.iter().map(|r| (r.scenario.tractor.speed_m_per_s, r.seed)).collect();
    let expected: Vec<(f32, u64)> = [1.0, 2.0].into_iter().flat_map(|v| (2..=9).map(move |s| (v, s))).collect();
    assert_eq!(runs, expected);
    // docs/capacity.md's runs: both schedulers at 1 and 2 m/s on seeds 30-45, each
    // searching the offline optimum.
    let scheduler = Sweep::load(&dir.join("scheduler.toml")).unwrap();
    assert_eq!(scheduler.runs.len(), 2 * 2 * 16);
    assert!(scheduler.runs.iter().all(|r| r.scenario.run.optimum && (30..=45).contains(&r.seed)));
    let kinds: std::collections::BTreeSet<String> = scheduler.runs.iter().map(|r| format!("{:?}", r.scenario.robot.scheduler)).collect();
    assert_eq!(kinds.into_iter().collect::<Vec<_>>(), ["Edf", "Lookahead"]);
    // docs/capacity.md's adaptive-speed runs: both speed controls from three speeds on
    // seeds 30-45 (not those the adaptive defaults were set on).
    let adaptive = Sweep::load(&dir.join("adaptive.toml")).unwrap();
    assert_eq!(adaptive.runs.len(), 2 * 3 * 16);
    assert!(adaptive.runs.iter().all(|r| (30..=45).contains(&r.seed)));
    assert_eq!(adaptive.runs.iter().filter(|r| r.scenario.tractor.speed_control == scenes::SpeedControl::Adaptive).count(), 3 * 16);
    // docs/capacity.md's design study: 1-3 robots x (5 constant speeds and the adaptive
    // control) on 17 seeds never used to set a default, oracle; its leading designs
    // with the pipeline on some of those seeds. The tractor axis's inline tables set
    // one key each and keep the base scenario's others.
    let capacity = Sweep::load(&dir.join("capacity.toml")).unwrap();
    assert_eq!(capacity.runs.len(), 3 * 7 * 2 * 17);
    let adaptive: Vec<_> = capacity.runs.iter().filter(|r| r.scenario.tractor.speed_control == scenes::SpeedControl::Adaptive).collect();
    assert_eq!(adaptive.len(), 2 * 3 * 2 * 17);
    assert!(adaptive.iter().all(|r| r.scenario.tractor.speed_m_per_s == 1.0 && r.scenario.tractor.speed_max_m_per_s == 2.5));
    let mut speeds: Vec<f32> = capacity.runs.iter().map(|r| r.scenario.tractor.speed_m_per_s).collect();
    speeds.sort_by(f32::total_cmp);
    speeds.dedup();
    assert_eq!(speeds, [0.5, 1.0, 1.5, 2.0, 2.5]);
    assert!(capacity.runs.iter().all(|r| (50..=66).contains(&r.seed)));
    let counts: std::collections::BTreeSet<usize> = capacity.runs.iter().map(|r| r.scenario.robot.count).collect();
    assert_eq!(counts.into_iter().collect::<Vec<_>>(), [1, 2, 3]);
    assert!(scenarios::sweep::capacity::is_design_study(&capacity.plan().varied));
    let pipeline = Sweep::load(&dir.join("capacity_pipeline.toml")).unwrap();
    assert!(pipeline.perception().is_ok() && pipeline.runs.iter().all(|r| (50..=66).contains(&r.seed)));
    // Its nested inline table merges into [robot] and [robot.swing].
    let touches: Vec<(usize, usize)> =
        pipeline.runs.iter().map(|r| (r.scenario.robot.count, r.scenario.robot.swing.max_predicted_contacts)).collect();
    assert_eq!(touches, [[(1, 0); 17], [(3, 0); 17], [(3, 1); 17]].concat());
    assert!(pipeline.runs.iter().all(|r| r.scenario.robot.swing.cut_height_m == sim::robot_params::SwingParams::default().cut_height_m));
}
