//! `harvest-twin run scenarios/default.toml --perception oracle`: the robot alone, with
//! ground-truth targets, over the default bed at 1 m/s (issue #4).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

use std::path::Path;

use scenarios::Scenario;
use scenarios::closed_loop::{Perception, Report, simulate};
use scenarios::run::run;

fn default_scenario() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/default.toml");
    Scenario::load(&path).expect("scenarios/default.toml")
}

fn without_wall_time(mut r: Report) -> Report {
    r.timing.wall_s = 0.0;
    r.timing.real_time_factor = 0.0;
    // Where the wall time went: the same parts, other seconds.
    for v in r.timing.breakdown_s.values_mut() {
        *v = 0.0;
    }
    r
}

#[test]
fn the_run_command_writes_the_report_the_events_and_the_plot() {
    let sc = default_scenario();
    assert_eq!(sc.tractor.speed_m_per_s, 1.0);
    let out = std::env::temp_dir().join(format!("oracle_default_{}", std::process::id()));
    let report = run(&sc, Perception::Oracle, &out, false).expect("run");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report.json")).expect("json");
    let keys = |v: &serde_json::Value| -> Vec<String> {
        let mut k: Vec<String> = v.as_object().expect("object").keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(
        keys(&json),
        [
            "calibration",
            "economic_bar_cleared",
            "fates",
            "faults",
            "gates_failed",
            "harvest",
            "perception",
            "scenario",
            "seed",
            "spears",
            "targets_source",
            "timing"
        ]
    );
    assert_eq!(keys(&json["spears"]), ["harvestable", "total"]);
    // The oracle needs no cameras, so no calibration.
    assert_eq!(json["calibration"]["source"], "none");
    assert_eq!(
        keys(&json["harvest"]),
        [
            "bed_m_per_hour",
            "collateral",
            "collateral_damage_ci95",
            "collateral_damage_rate",
            "cut_height_error_mm_rmse",
            "harvestable",
            "harvested",
            "harvested_damage_ci95",
            "harvested_damage_rate",
            "in_tray",
            "in_tray_damaged",
            "losses",
            "mean_cycle_time_s",
            "mean_speed_m_per_s",
            "missed",
            "optimum",
            "over_bed_s",
            "robots",
            "scheduler_efficiency",
            "spears_per_hour",
            "success_ci95",
            "success_rate",
            "throughput_spears_per_s"
        ]
    );
    // At constant speed the mean speed is the scenario's, and the pace follows from it:
    // a 5 m bed in 5 s at 1 m/s.
    let h = &report.harvest;
    assert!((h.mean_speed_m_per_s - 1.0).abs() < 1e-9 && (h.over_bed_s - 5.0).abs() < 1e-9, "{h:?}");
    assert!((h.bed_m_per_hour - 3600.0).abs() < 1e-6 && (h.spears_per_hour - h.harvested as f64 * 720.0).abs() < 1e-6);
    // One robot, which cut every harvested spear.
    assert_eq!((h.robots.count, h.robots.harvested_by_robot.clone(), h.robots.swings_refused_for_clearance), (1, vec![h.harvested], 0));
    let profile = std::fs::read_to_string(out.join("speed_profile.csv")).expect("speed_profile.csv");
    assert!(profile.starts_with("t_s,rig_x_m,speed_m_per_s\n") && profile.lines().count() == 3, "{profile}");
    // Every rate's interval holds the rate, and the losses add up to the missed spears.
    for (rate, ci) in [("success_rate", "success_ci95"), ("collateral_damage_rate", "collateral_damage_ci95")] {
        let (v, lo, hi) =
            (json["harvest"][rate].as_f64().unwrap(), json["harvest"][ci][0].as_f64().unwrap(), json["harvest"][ci][1].as_f64().unwrap());
        assert!(lo <= v && v <= hi, "{rate} {v} outside {ci} [{lo}, {hi}]");
    }
    assert_eq!(report.harvest.losses.total(), report.harvest.missed);
    // Not searched unless asked for.
    assert!(json["harvest"]["optimum"].is_null() && json["harvest"]["scheduler_efficiency"].is_null());
    for k in ["real_time_factor", "sim_s", "wall_s"] {
        assert!(json["timing"].get(k).is_some(), "timing.{k}");
    }
    for k in ["recall", "precision", "localisation_rmse_mm", "height_rmse_mm", "false_tracks", "latency_ms_median", "latency_ms_p99"] {
        assert!(json["perception"].get(k).is_some(), "perception.{k}");
    }
    assert_eq!(json["perception"]["source"], "oracle");
    assert_eq!(json["targets_source"], "oracle");
    assert_eq!(json["fates"].as_array().expect("fates").len(), report.spears.total);
    let events = std::fs::read_to_string(out.join("events.jsonl")).expect("events.jsonl");
    let cuts = events.lines().filter(|l| l.contains(r#""event":"cut""#)).count();
    assert!(cuts >= report.harvest.harvested, "{cuts} cut events for {} harvested", report.harvest.harvested);
    for line in events.lines() {
        serde_json::from_str::<serde_json::Value>(line).expect("one JSON object per line");
    }
    let svg = std::fs::read_to_string(out.join("success_along_bed.svg")).expect("plot");
    assert!(svg.starts_with("<svg") && svg.contains("success"));
    let _ = std::fs::remove_dir_all(&out);

    // The harvest itself: success and collateral damage (issue #4), and the cut height
    // against the planned 2 cm.
    assert!(report.harvest.success_rate >= 0.9, "{report:?}");
    assert!(report.harvest.collateral_damage_rate <= 0.05, "{report:?}");
    assert!(report.harvest.cut_height_error_mm_rmse < 5.0, "{report:?}");
    assert!(report.harvest.harvested_damage_rate <= 0.05, "{report:?}");
}

/// `run.optimum`: no scheduler harvests more than the offline optimum says any cut order
/// could cut, and the reported efficiency is the ratio of the two; pooled over short
/// beds at 2 m/s, where the robot cannot cut every crown.
#[test]
fn the_offline_optimum_bounds_the_harvest() {
    let (mut harvested, mut cuttable, mut harvestable) = (0, 0, 0);
    for seed in [61, 62, 63] {
        let mut sc = default_scenario();
        sc.bed.length_m = 2.5;
        sc.tractor.speed_m_per_s = 2.0;
        sc.run.seed = seed;
        sc.run.optimum = true;
        let (r, _) = simulate(&sc, Perception::Oracle, false).expect("run");
        let o = r.harvest.optimum.as_ref().expect("searched");
        assert_eq!(o.method, sim::cut_order::OptimumMethod::Exact, "seed {seed}: {o:?}");
        assert!(o.harvestable_cuttable <= r.spears.harvestable, "seed {seed}: {o:?}");
        assert!(r.harvest.harvested <= o.harvestable_cuttable, "seed {seed}: harvested {} > optimum {o:?}", r.harvest.harvested);
        let eff = r.harvest.scheduler_efficiency.expect("efficiency");
        let expected = if o.harvestable_cuttable == 0 { 1.0 } else { r.harvest.harvested as f64 / o.harvestable_cuttable as f64 };
        assert!((eff - expected).abs() < 1e-12, "seed {seed}: {eff} vs {expected}");
        harvested += r.harvest.harvested;
        cuttable += o.harvestable_cuttable;
        harvestable += r.spears.harvestable;
    }
    println!("optimum over three 2.5 m beds at 2 m/s: {cuttable} of {harvestable} cuttable, {harvested} harvested");
    // At 2 m/s the crowns are denser than one robot's cycle: the optimum itself leaves
    // spears (the bound is not simply every harvestable spear).
    assert!(cuttable < harvestable, "{cuttable} of {harvestable}");
}

#[test]
fn the_same_seed_gives_the_same_report() {
    let sc = default_scenario();
    let (a, oa) = simulate(&sc, Perception::Oracle, false).expect("run");
    let (b, ob) = simulate(&sc, Perception::Oracle, false).expect("run");
    assert_eq!(without_wall_time(a), without_wall_time(b));
    assert_eq!(oa.events, ob.events);
}

#[test]
fn a_gate_the_run_misses_is_reported() {
    let mut sc = default_scenario();
    sc.bed.length_m = 1.5;
    // A throughput no robot reaches, and a success bar the oracle clears.
    sc.gate = scenarios::gate::Gate { throughput_spears_per_s_min: Some(1000.0), success_rate_min: Some(0.5), ..Default::default() };
    let (report, _) = simulate(&sc, Perception::Oracle, false).expect("run");
    assert_eq!(report.gates_failed.len(), 1, "{:?}", report.gates_failed);
    assert!(report.gates_failed[0].contains("throughput_spears_per_s_min"), "{:?}", report.gates_failed);
}

#[test]
fn run_duration_stops_the_run_at_that_simulated_time() {
    let mut sc = default_scenario();
    sc.run.duration_s = Some(2.0);
    let (report, outcome) = simulate(&sc, Perception::Oracle, false).expect("run");
    assert!((report.timing.sim_s - 2.0).abs() <= 1.5e-3, "{} s", report.timing.sim_s);
    assert!(outcome.events.iter().all(|e| sim::runner::event_time(e) <= 2.0 + 1e-9));
    // Spears the harvester has not reached yet are still standing.
    assert!(outcome.spears.iter().filter(|s| s.x_m > 2.0).all(|s| s.fate == sim::outcome::Fate::Standing));
}

/// The oracle's `[oracle] position_noise_m` is a Gaussian error of that standard deviation
/// in x and in y: pooled over five 3 m beds, the report's localisation mean square error
/// grows from the noiseless oracle's (the lean of the cut point off the base) by 2σ², the
/// closed form for two independent axes; and at σ = 4 mm a target lands outside the 15 mm
/// match radius with probability exp(-15²/(2·4²)) ≈ 0.001, so the recall stays near 1.
#[test]
fn oracle_position_noise_has_the_configured_standard_deviation() {
    const SIGMA_M: f64 = 0.004;
    let (mut mse0, mut mse, mut compared, mut matched, mut harvestable) = (0.0, 0.0, 0usize, 0usize, 0usize);
    for seed in 51..=55 {
        let mut sc = default_scenario();
        sc.bed.length_m = 3.0;
        sc.run.seed = seed;
        let (clean, _) = simulate(&sc, Perception::Oracle, false).expect("oracle");
        sc.oracle.position_noise_m = SIGMA_M;
        let (noisy, _) = simulate(&sc, Perception::Oracle, false).expect("noisy oracle");
        let p0 = &clean.perception;
        let p = &noisy.perception;
        assert_eq!(p0.matched, p0.harvestable, "seed {seed}: the noiseless oracle targets every harvestable spear");
        assert_eq!(p.targets, p.harvestable, "seed {seed}: one target per harvestable spear");
        // The same spears matched in both runs carry the lean offset; only they are compared.
        if p.matched == p0.matched {
            mse0 += (p0.localisation_rmse_mm.unwrap() * 1e-3).powi(2) * p0.matched as f64;
            mse += (p.localisation_rmse_mm.unwrap() * 1e-3).powi(2) * p.matched as f64;
            compared += p.matched;
        }
        matched += p.matched;
        harvestable += p.harvestable;
    }
    assert!(compared >= 25, "{compared} spears compared of {harvestable} harvestable");
    let n = compared as f64;
    let sigma = ((mse - mse0) / (2.0 * n)).max(0.0).sqrt();
    println!(
        "oracle noise: σ {:.3} mm estimated for {:.1} mm over {compared} spears; {matched}/{harvestable} matched",
        sigma * 1e3,
        SIGMA_M * 1e3
    );
    assert!((sigma / SIGMA_M - 1.0).abs() < 0.2, "estimated σ {:.2} mm for {:.2} mm configured", sigma * 1e3, SIGMA_M * 1e3);
    assert!(matched + 1 >= harvestable, "{matched} of {harvestable} matched within 15 mm at σ = 4 mm");
}
