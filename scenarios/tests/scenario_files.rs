//! Scenario files: every shipped one loads; bad input names the file and the key.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::{Path, PathBuf};

use scenarios::{Scenario, ScenarioError};

fn parse(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml(text, Path::new("test.toml"))
}

/// The scenario names the README's "Shipped scenarios:" paragraph lists in backticks.
fn readme_scenarios() -> std::collections::BTreeSet<String> {
    let readme = std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../README.md")).unwrap();
    let start = readme.find("Shipped scenarios:").expect("README lists the shipped scenarios");
    let para = &readme[start..readme[start..].find("\n\n").map_or(readme.len(), |e| start + e)];
    // Each name is a backticked word followed by its description in parentheses.
    let parts: Vec<&str> = para.split('`').collect();
    parts
        .iter()
        .enumerate()
        .skip(1)
        .step_by(2)
        .filter(|(i, _)| parts.get(i + 1).is_some_and(|next| next.starts_with(" (")))
        .map(|(_, w)| (*w).to_owned())
        .collect()
}

/// Every scenario file in scenarios/ loads, and they are exactly the README's shipped
/// scenarios (plus the dataset configuration).
#[test]
fn every_shipped_scenario_loads() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut loaded = std::collections::BTreeSet::new();
    let mut datasets = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        let name = p.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        if !name.ends_with(".toml") || name == "Cargo.toml" {
            continue;
        }
        if name.starts_with("dataset") {
            // Dataset configurations wrap a scenario in `[scene]`.
            let d = scenarios::dataset::DatasetConfig::load(&p).unwrap_or_else(|e| panic!("{e:#}"));
            assert!(d.samples > 0, "{}", p.display());
            datasets += 1;
        } else {
            let s = Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
            assert!(s.frame_count() > 1, "{}", p.display());
            assert_eq!(s.name, name.trim_end_matches(".toml"), "{}: its name", p.display());
            loaded.insert(s.name);
        }
    }
    assert_eq!(datasets, 1, "scenarios/dataset.toml");
    let listed = readme_scenarios();
    assert_eq!(listed.len(), 9, "README: {listed:?}");
    assert_eq!(loaded, listed, "scenario files vs the README's shipped scenarios");
}

#[test]
fn unknown_key_is_named_by_its_dotted_path() {
    let e = parse("[bed.soil]\nclod_density = 3.0\n").unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("test.toml") && msg.contains("bed.soil") && msg.contains("clod_density"), "{msg}");
    let e = parse("[camera]\nwidth = 3\n").unwrap_err().to_string();
    assert!(e.contains("camera"), "{e}");
}

#[test]
fn negative_size_is_named() {
    let msg = parse("[bed]\nlength_m = -2.0\n").unwrap_err().to_string();
    assert!(msg.contains("bed.length_m") && msg.contains("-2"), "{msg}");
}

#[test]
fn zero_resolution_is_named() {
    let msg = parse("[cameras]\nwidth = 0\n").unwrap_err().to_string();
    assert!(msg.contains("cameras.width"), "{msg}");
}

#[test]
fn wrong_type_is_named() {
    let msg = parse("[tractor]\nspeed_m_per_s = \"fast\"\n").unwrap_err().to_string();
    assert!(msg.contains("tractor.speed_m_per_s"), "{msg}");
}

#[test]
fn missing_file_is_named() {
    let msg = Scenario::load(Path::new("/nonexistent/none.toml")).unwrap_err().to_string();
    assert!(msg.contains("/nonexistent/none.toml"), "{msg}");
}

#[test]
fn default_pass_covers_the_bed() {
    let s = Scenario::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("default.toml")).unwrap();
    // The rig starts 1 m before the bed; the viewed region must pass its far end.
    let end_x = s.tractor.start_x_m + s.tractor.speed_m_per_s * s.duration_s();
    assert!(end_x + 0.25 >= s.bed.length_m, "pass ends at {end_x} m");
    assert_eq!(s.frame_count(), (s.duration_s() * 30.0).floor() as usize + 1);
}

#[test]
fn bad_online_calibration_settings_are_named() {
    for (text, key) in [
        ("[run]\ncalibration = \"online\"\ncalibration_window = 0\n", "run.calibration_window"),
        ("[run]\ncalibration = \"online\"\ncalibration_rate_hz = 0.0\n", "run.calibration_rate_hz"),
        ("[run]\ncalibration = \"online\"\ncalibration_error_m = 0.5\n", "run.calibration_error_m"),
    ] {
        let msg = parse(text).unwrap_err().to_string();
        assert!(msg.contains("test.toml") && msg.contains(key), "{key}: {msg}");
    }
    let ok = parse("[run]\ncalibration = \"online\"\ncalibration_window = 3\n").unwrap();
    assert_eq!(ok.run.calibration_window, 3);
}

/// Values that used to be accepted silently, or to panic inside a dependency once the
/// run had started: each is refused at load with the file, the key and its range.
#[test]
fn out_of_range_physics_oracle_robot_tractor_and_gate_values_are_refused_at_load() {
    let cases = [
        ("[physics]\nlength_unit_m = -1.0\n", "physics.length_unit_m", "[0.01, 10] m"),
        ("[physics]\nlength_unit_m = nan\n", "physics.length_unit_m", "[0.01, 10] m"),
        ("[physics]\nrate_hz = 0.0\n", "physics.rate_hz", "[100, 20000] Hz"),
        ("[physics]\nrate_hz = 1e9\n", "physics.rate_hz", "[100, 20000] Hz"),
        ("[physics]\nsolver_iterations = 0\n", "physics.solver_iterations", "1..=64"),
        ("[oracle]\nlatency_s = -5.0\n", "oracle.latency_s", "[0, 10] s"),
        ("[oracle]\nposition_noise_m = inf\n", "oracle.position_noise_m", "[0, 0.1] m"),
        ("[oracle]\ncut_height_m = 0.0\n", "oracle.cut_height_m", "(0, 0.1] m"),
        ("[tractor]\nstart_x_m = 1e6\n", "tractor.start_x_m", "bed.length_m"),
        ("[tractor]\nstart_x_m = 5.0\n", "tractor.start_x_m", "bed.length_m"),
        ("[robot.swing]\ncutting_speed_m_per_s = -2.5\n", "robot.swing.cutting_speed_m_per_s", "> 0"),
        ("[robot.limits]\nmax_speed_m_per_s = nan\n", "robot.limits.max_speed_m_per_s", "> 0"),
        ("[gate]\nsuccess_rate_min = nan\n", "gate.success_rate_min", "[0, 1]"),
        ("[gate]\nrecall_min = 1.5\n", "gate.recall_min", "[0, 1]"),
        ("[gate]\nlocalisation_rmse_mm_max = -1.0\n", "gate.localisation_rmse_mm_max", ">= 0"),
    ];
    for (text, key, range) in cases {
        let msg = match parse(text) {
            Err(e @ ScenarioError::Value { .. }) => e.to_string(),
            other => panic!("{key}: expected a value error, got {other:?}"),
        };
        assert!(msg.contains("test.toml") && msg.contains(key) && msg.contains(range), "{key}: {msg}");
    }
    // The bounds themselves are accepted (a start just before the bed's end included).
    for text in [
        "[physics]\nlength_unit_m = 0.01\nrate_hz = 100.0\nsolver_iterations = 64\n",
        "[oracle]\nlatency_s = 10.0\nposition_noise_m = 0.0\n",
        "[tractor]\nstart_x_m = 4.9\n",
        "[gate]\nsuccess_rate_min = 1.0\nthroughput_spears_per_s_min = 5.0\n",
    ] {
        parse(text).unwrap_or_else(|e| panic!("{text}: {e}"));
    }
}
