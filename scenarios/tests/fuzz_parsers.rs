//! Property tests of the scenario crate's file readers: scenario files
//! (`Scenario::from_toml`, `Scenario::load`), sweep files (`Sweep::load`,
//! `Sweep::load_subset`) and dataset configurations (`DatasetConfig::load`), on arbitrary
//! text and on mutations of the shipped files (a number replaced by NaN, an infinity, a
//! huge or a negative value; a line deleted; the file truncated; a table duplicated; a
//! byte flipped). Each call must return; an error must name the file; an accepted file
//! must validate again and hold only finite numbers. Seeds are fixed, so a failure
//! repeats run to run. The mutations are those of `pipeline/tests/fuzz_parsers.rs`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config as ProptestConfig, RngSeed};
use scenarios::Scenario;
use scenarios::dataset::DatasetConfig;
use scenarios::sweep::Sweep;
use std::path::{Path, PathBuf};

#[path = "../../pipeline/tests/mutate/mod.rs"]
mod mutate;
use mutate::{mutated, mutation};

fn config(cases: u32, seed: u64) -> ProptestConfig {
    ProptestConfig { cases, failure_persistence: None, rng_seed: RngSeed::Fixed(seed), ..ProptestConfig::default() }
}

/// Floats of a TOML value that are not finite, by dotted path.
fn non_finite(v: &toml::Value, path: &str, out: &mut Vec<String>) {
    match v {
        toml::Value::Float(f) if !f.is_finite() => out.push(format!("{path} = {f}")),
        toml::Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| non_finite(x, &format!("{path}[{i}]"), out)),
        toml::Value::Table(t) => t.iter().for_each(|(k, x)| non_finite(x, &format!("{path}.{k}"), out)),
        _ => {}
    }
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The `.toml` files of a folder of the repository, sorted, as (file name, text).
fn shipped(folder: &str) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = std::fs::read_dir(repo().join(folder))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read_to_string(&p).unwrap()))
        .collect();
    out.sort();
    out.retain(|(n, _)| n != "Cargo.toml");
    out
}

/// The shipped scenario files other than the dataset configuration.
fn scenario_seeds() -> Vec<(String, String)> {
    shipped("scenarios").into_iter().filter(|(n, _)| n != "dataset.toml").collect()
}

/// A fresh folder with the layout the shipped sweeps expect: `sweeps/` beside a copy of
/// `scenarios/`.
fn sweep_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("scenarios-fuzz-{name}-{}", std::process::id()));
    std::fs::create_dir_all(d.join("sweeps")).unwrap();
    std::fs::create_dir_all(d.join("scenarios")).unwrap();
    for (n, text) in shipped("scenarios") {
        std::fs::write(d.join("scenarios").join(n), text).unwrap();
    }
    d
}

fn tmp_file(name: &str, file: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("scenarios-fuzz-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(file)
}

fn assert_finite<T: serde::Serialize>(value: &T, input: &[u8]) {
    let v = toml::Value::try_from(value).unwrap();
    let mut bad = Vec::new();
    non_finite(&v, "", &mut bad);
    assert!(bad.is_empty(), "accepted non-finite values {bad:?} from:\n{}", String::from_utf8_lossy(input));
}

// ---------------------------------------------------------------- scenario

fn check_scenario_text(text: &str) {
    let path = Path::new("fuzz/scenario.toml");
    match Scenario::from_toml(text, path) {
        Ok(s) => {
            assert_eq!(s.validate(), Ok(()), "accepted scenario fails validation:\n{text}");
            assert_finite(&s, text.as_bytes());
        }
        Err(e) => assert!(e.to_string().contains("fuzz/scenario.toml"), "error without the file name: {e}"),
    }
}

#[test]
fn the_shipped_scenarios_are_accepted() {
    let seeds = scenario_seeds();
    assert!(seeds.len() >= 5, "{seeds:?}");
    for (name, text) in seeds {
        let s = Scenario::from_toml(&text, Path::new(&name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_finite(&s, text.as_bytes());
    }
}

proptest! {
    #![proptest_config(config(2000, 21))]

    #[test]
    fn scenario_on_arbitrary_text_returns(text in "\\PC{0,400}") {
        check_scenario_text(&text);
    }

    #[test]
    fn scenario_on_mutated_files_returns_a_named_error_or_a_valid_scenario(
        seed in any::<Index>(),
        ms in prop::collection::vec(mutation(), 1..4),
    ) {
        let seeds = scenario_seeds();
        let (_, text) = &seeds[seed.index(seeds.len())];
        check_scenario_text(&String::from_utf8_lossy(&mutated(text.as_bytes(), &ms)));
    }

    #[test]
    fn scenario_load_on_mutated_bytes_names_the_file(
        seed in any::<Index>(),
        ms in prop::collection::vec(mutation(), 1..3),
    ) {
        let seeds = scenario_seeds();
        let (name, text) = &seeds[seed.index(seeds.len())];
        let path = tmp_file("scenario-load", name);
        let bytes = mutated(text.as_bytes(), &ms);
        std::fs::write(&path, &bytes).unwrap();
        match Scenario::load(&path) {
            Ok(s) => {
                prop_assert_eq!(s.validate(), Ok(()));
                assert_finite(&s, &bytes);
            }
            Err(e) => prop_assert!(e.to_string().contains(&path.display().to_string()), "{}", e),
        }
    }
}

// ---------------------------------------------------------------- sweep

fn check_sweep(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap();
    for quick in [false, true] {
        match Sweep::load_subset(path, quick) {
            Ok(sweep) => {
                assert!(!sweep.runs.is_empty(), "a loaded sweep has no run:\n{}", String::from_utf8_lossy(bytes));
                for run in &sweep.runs {
                    assert_eq!(run.scenario.validate(), Ok(()), "run {}", run.key);
                }
                assert_finite(&sweep.runs[0].scenario, bytes);
            }
            Err(e) => {
                let msg = format!("{e:#}");
                assert!(msg.contains(&path.display().to_string()), "error without the file name: {msg}");
            }
        }
    }
}

#[test]
fn the_shipped_sweeps_load() {
    let dir = sweep_dir("sweep-seeds");
    let seeds = shipped("sweeps");
    assert!(seeds.len() >= 3, "{seeds:?}");
    for (name, text) in seeds {
        let path = dir.join("sweeps").join(&name);
        std::fs::write(&path, &text).unwrap();
        if text.lines().any(|l| l.starts_with("tuning_seeds")) {
            // A tune file (`harvest-twin tune`).
            let tune = scenarios::sweep::tune::Tune::load(&path).unwrap_or_else(|e| panic!("{name}: {e:#}"));
            assert!(!tune.points.is_empty());
            continue;
        }
        let sweep = Sweep::load(&path).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        assert!(!sweep.runs.is_empty());
    }
}

#[test]
fn regression_a_range_with_too_many_steps_is_refused() {
    // Found by `sweep_on_mutated_files_returns_a_named_error_or_valid_runs`: the count of
    // 2e300 steps overflowed `usize` (a panic with overflow checks; without them, an axis
    // of no value and a sweep of no run).
    let dir = sweep_dir("sweep-overflow");
    let path = dir.join("sweeps").join("overflow.toml");
    let text = "base = \"../scenarios/default.toml\"\n\n[[vary]]\nkey = \"tractor.speed_m_per_s\"\nrange = [0.5, 1e300]\nstep = 0.5\n";
    std::fs::write(&path, text).unwrap();
    let err = Sweep::load(&path).expect_err("a range of 2e300 steps is refused");
    assert!(format!("{err:#}").contains("step"), "{err:#}");
}

proptest! {
    #![proptest_config(config(600, 22))]

    #[test]
    fn sweep_on_arbitrary_text_returns(text in "\\PC{0,300}") {
        let dir = sweep_dir("sweep-text");
        check_sweep(&dir.join("sweeps").join("fuzz.toml"), text.as_bytes());
    }

    #[test]
    fn sweep_on_mutated_files_returns_a_named_error_or_valid_runs(
        seed in any::<Index>(),
        ms in prop::collection::vec(mutation(), 1..4),
    ) {
        let seeds = shipped("sweeps");
        let (name, text) = &seeds[seed.index(seeds.len())];
        let dir = sweep_dir("sweep-mutated");
        check_sweep(&dir.join("sweeps").join(name), &mutated(text.as_bytes(), &ms));
    }
}

// ---------------------------------------------------------------- dataset

fn check_dataset(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap();
    match DatasetConfig::load(path) {
        Ok(cfg) => {
            assert_eq!(cfg.validate(), Ok(()), "accepted config fails validation");
            assert_finite(&cfg, bytes);
        }
        Err(e) => {
            let msg = format!("{e:#}");
            assert!(msg.contains(&path.display().to_string()), "error without the file name: {msg}");
        }
    }
}

#[test]
fn the_shipped_dataset_config_is_accepted() {
    let path = repo().join("scenarios/dataset.toml");
    let cfg = DatasetConfig::load(&path).unwrap();
    assert_finite(&cfg, b"scenarios/dataset.toml");
}

proptest! {
    #![proptest_config(config(2000, 23))]

    #[test]
    fn dataset_on_arbitrary_bytes_returns(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        check_dataset(&tmp_file("dataset-bytes", "dataset.toml"), &bytes);
    }

    #[test]
    fn dataset_on_mutated_files_returns_a_named_error_or_a_valid_config(ms in prop::collection::vec(mutation(), 1..4)) {
        let text = std::fs::read_to_string(repo().join("scenarios/dataset.toml")).unwrap();
        check_dataset(&tmp_file("dataset-mutated", "dataset.toml"), &mutated(text.as_bytes(), &ms));
    }
}
