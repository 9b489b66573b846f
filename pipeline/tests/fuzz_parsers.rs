//! Property tests of the pipeline's file readers: the calibration file
//! (`Calibration::from_toml_str`, `Calibration::load`), `pipeline.toml`
//! (`offline::load_config`) and `times.csv` (`offline::read_times`), on arbitrary
//! bytes and on mutations of valid files (a number replaced by NaN, an infinity, a huge
//! or a negative value; a line deleted; the file truncated; a table duplicated; a byte
//! flipped). Each call must return; an error must name the file; an accepted file must
//! hold only finite numbers and, for the calibration, write back to the same values.
//! Seeds are fixed, so a failure repeats run to run.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use pipeline::calib::{Calibration, Camera, FloatStyle, Rig};
use pipeline::offline::{OfflineError, load_config, read_times};
use pipeline::{CalibError, PipelineConfig};
use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, RngSeed};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod mutate;
use mutate::{mutated, mutation};

/// Cases per property: each property here takes about a second per 1,000 cases.
const CASES: u32 = 1500;

fn config(seed: u64) -> ProptestConfig {
    ProptestConfig { cases: CASES, failure_persistence: None, rng_seed: RngSeed::Fixed(seed), ..ProptestConfig::default() }
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pipeline-fuzz-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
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

/// The files of `fuzz/seeds/<target>/` (the cargo-fuzz targets' seed corpus).
fn fuzz_seeds(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds").join(target);
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    out.sort();
    assert!(!out.is_empty(), "no seed in {}", dir.display());
    out
}

#[test]
fn the_fuzz_seed_files_are_accepted() {
    // The fuzz targets start from these; a seed the reader refuses would leave the
    // fuzzer exploring error paths only.
    for p in fuzz_seeds("calibration") {
        let c = Calibration::load(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.cameras.len(), 3, "{}", p.display());
        check_accepted_calibration(&c, &p.display().to_string());
    }
    for p in fuzz_seeds("pipeline_config") {
        let cfg = load_config(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_ne!(cfg, PipelineConfig::default(), "{}", p.display());
    }
    for p in fuzz_seeds("times_csv") {
        assert!(!read_times(&p).unwrap_or_else(|e| panic!("{e}")).is_empty(), "{}", p.display());
    }
}

// ---------------------------------------------------------------- calibration

/// The valid calibration files: `harvest-twin render`'s (rig table, plain numbers) and
/// `harvest-twin calibrate`'s spelling (Debug numbers), at two resolutions.
fn calibration_seeds() -> Vec<String> {
    let mut out = Vec::new();
    for (w, h) in [(2048, 1536), (640, 480)] {
        let mut c = Calibration::nominal(w, h).unwrap();
        c.rig = Rig::from_f32(0.8, 0.9);
        out.push(c.to_toml(&["true calibration", "fuzz seed"]));
        out.push(c.to_toml_with(&[], FloatStyle::Debug));
    }
    out
}

/// What every calibration accepted from a file must satisfy: finite values, each camera
/// accepted again by `Camera::new`, and the writer's text in either spelling reads back
/// to equal values.
fn check_accepted_calibration(c: &Calibration, input: &str) {
    for cam in &c.cameras {
        let d = cam.distortion;
        let values: Vec<f64> = cam.k.iter().chain(cam.rig_from_camera.iter()).copied().chain([d.k1, d.k2, d.p1, d.p2, d.k3]).collect();
        assert!(values.iter().all(|v| v.is_finite()), "non-finite value accepted in camera {}: {input}", cam.name);
        let again = Camera::new(cam.name.clone(), cam.width, cam.height, cam.k, cam.distortion, cam.rig_from_camera);
        assert!(again.is_ok(), "camera {} accepted from the file but refused by Camera::new: {again:?}", cam.name);
    }
    for v in [c.rig.bar_height_m, c.rig.baseline_m].into_iter().flatten() {
        assert!(v.is_finite() && v > 0.0, "[rig] value {v} accepted: {input}");
    }
    for style in [FloatStyle::Plain, FloatStyle::Debug] {
        let written = c.to_toml_with(&["round trip"], style);
        match Calibration::from_toml_str(&written) {
            Ok(back) => assert_eq!(&back, c, "{style:?} round trip differs:\n{written}"),
            Err(e) => panic!("{style:?}: the written calibration does not read back ({e}):\n{written}"),
        }
    }
}

#[test]
fn the_calibration_seeds_are_accepted() {
    for s in calibration_seeds() {
        let c = Calibration::from_toml_str(&s).unwrap();
        assert_eq!(c.cameras.len(), 3);
        check_accepted_calibration(&c, &s);
    }
}

#[test]
fn a_non_finite_or_non_positive_rig_value_is_refused() {
    // Regression: `[rig]` values were taken as written, NaN included (and a NaN then
    // wrote as `NaN`, which is not TOML).
    let base = Calibration::nominal(640, 480).unwrap().to_toml_string();
    for key in ["bar_height_m", "baseline_m"] {
        for value in ["nan", "inf", "-inf", "0", "-0.9"] {
            let text = format!("[rig]\n{key} = {value}\n\n{base}");
            match Calibration::from_toml_str(&text) {
                Err(e @ CalibError::Parse { .. }) => assert!(e.to_string().contains(key), "{key} = {value}: {e}"),
                other => panic!("{key} = {value}: {other:?}"),
            }
        }
    }
}

#[test]
fn a_huge_integral_value_reads_back_from_the_plain_spelling() {
    // Regression: `FloatStyle::Plain` spelt -1e300 as a 301-digit integer, which TOML
    // refuses (integer overflow), so a calibration it accepted did not read back.
    let mut c = Calibration::nominal(640, 480).unwrap();
    for (i, v) in [-1e300, 1e300, 9.3e18, -9.3e18, f64::MAX].into_iter().enumerate() {
        c.cameras[i % 3].distortion.k1 = v;
        let text = c.to_toml_with(&[], FloatStyle::Plain);
        match Calibration::from_toml_str(&text) {
            Ok(back) => assert_eq!(back.cameras[i % 3].distortion.k1.to_bits(), v.to_bits(), "{v}:\n{text}"),
            // A camera that refuses the value is fine too; a file that does not parse is not.
            Err(e) => assert!(!matches!(e, CalibError::Parse { .. }), "{v}: {e}\n{text}"),
        }
    }
}

proptest! {
    #![proptest_config(config(1))]

    #[test]
    fn calibration_on_arbitrary_text_returns(text in "\\PC{0,400}") {
        match Calibration::from_toml_str(&text) {
            Ok(c) => check_accepted_calibration(&c, &text),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn calibration_on_mutated_files_returns_a_typed_error_or_a_valid_calibration(
        seed in 0..4usize,
        ms in prop::collection::vec(mutation(), 1..4),
    ) {
        let text = String::from_utf8_lossy(&mutated(calibration_seeds()[seed].as_bytes(), &ms)).into_owned();
        match Calibration::from_toml_str(&text) {
            Ok(c) => check_accepted_calibration(&c, &text),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn calibration_load_names_the_file_in_every_error(
        seed in 0..4usize,
        ms in prop::collection::vec(mutation(), 1..3),
    ) {
        let bytes = mutated(calibration_seeds()[seed].as_bytes(), &ms);
        let path = tmp_dir("calib").join("calibration.toml");
        std::fs::write(&path, &bytes).unwrap();
        match Calibration::load(&path) {
            Ok(c) => check_accepted_calibration(&c, &String::from_utf8_lossy(&bytes)),
            Err(e) => prop_assert!(e.to_string().contains(&path.display().to_string()), "{e}"),
        }
    }
}

// ---------------------------------------------------------------- pipeline.toml

/// The valid `pipeline.toml`: every key of the default configuration, as the `toml`
/// writer spells it, and a short file of a few tuned keys.
fn config_seeds() -> Vec<String> {
    let full = toml::to_string(&PipelineConfig::default()).unwrap();
    let short = "[probability]\ngamma = 1.2\nplant_reference_rgb = [60, 150, 40]\n\n[ground]\nx_min_m = 0.3\nm_per_px = 0.002\n\n[decision]\nmin_height_m = 0.18\ndecide_on_exit = true\n".to_owned();
    vec![full, short]
}

/// An accepted configuration holds no NaN or infinity.
fn check_accepted_config(cfg: &PipelineConfig, input: &[u8]) {
    let v = toml::Value::try_from(cfg).unwrap();
    let mut bad = Vec::new();
    non_finite(&v, "", &mut bad);
    assert!(bad.is_empty(), "accepted non-finite values {bad:?} from:\n{}", String::from_utf8_lossy(input));
}

fn check_config_file(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap();
    match load_config(path) {
        Ok(cfg) => check_accepted_config(&cfg, bytes),
        Err(e @ (OfflineError::Config { .. } | OfflineError::Io { .. })) => {
            assert!(e.to_string().contains(&path.display().to_string()), "{e}");
        }
        Err(e) => panic!("unexpected error kind for a config file: {e:?}"),
    }
}

#[test]
fn the_config_seeds_are_accepted() {
    let path = tmp_dir("config-seed").join("pipeline.toml");
    for s in config_seeds() {
        std::fs::write(&path, &s).unwrap();
        let cfg = load_config(&path).unwrap();
        check_accepted_config(&cfg, s.as_bytes());
    }
}

proptest! {
    #![proptest_config(config(2))]

    #[test]
    fn load_config_on_arbitrary_bytes_returns(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        check_config_file(&tmp_dir("config-bytes").join("pipeline.toml"), &bytes);
    }

    #[test]
    fn load_config_on_mutated_files_returns_a_typed_error_or_a_finite_config(
        seed in 0..2usize,
        ms in prop::collection::vec(mutation(), 1..4),
    ) {
        let bytes = mutated(config_seeds()[seed].as_bytes(), &ms);
        check_config_file(&tmp_dir("config-mutated").join("pipeline.toml"), &bytes);
    }
}

// ---------------------------------------------------------------- times.csv

/// `times.csv` as `harvest-twin render` writes it: a header, then `index,t_s` rows.
fn times_text(rows: &[(u64, f64)], header: bool) -> String {
    let mut s = if header { "index,t_s\n".to_owned() } else { String::new() };
    for (i, t) in rows {
        s.push_str(&format!("{i},{t}\n"));
    }
    s
}

fn check_times_file(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap();
    match read_times(path) {
        Ok(times) => assert!(times.values().all(|t| t.is_finite()), "non-finite time accepted: {times:?}"),
        Err(e @ OfflineError::Io { .. }) => assert!(e.to_string().contains(&path.display().to_string()), "{e}"),
        Err(e) => panic!("unexpected error kind for times.csv: {e:?}"),
    }
}

fn time_rows() -> impl Strategy<Value = Vec<(u64, f64)>> {
    prop::collection::vec((any::<u64>(), prop::num::f64::NORMAL | prop::num::f64::ZERO | prop::num::f64::SUBNORMAL), 0..40)
}

proptest! {
    #![proptest_config(config(3))]

    #[test]
    fn read_times_reads_back_what_was_written(rows in time_rows(), header in any::<bool>()) {
        let path = tmp_dir("times-valid").join("times.csv");
        std::fs::write(&path, times_text(&rows, header)).unwrap();
        // The model: one entry per index, a later row replacing an earlier one.
        let want: BTreeMap<u64, f64> = rows.iter().copied().collect();
        let got = read_times(&path).unwrap();
        prop_assert_eq!(got.len(), want.len());
        for (i, t) in &want {
            prop_assert_eq!(got.get(i).map(|v| v.to_bits()), Some(t.to_bits()), "index {}", i);
        }
    }

    #[test]
    fn read_times_on_arbitrary_bytes_returns(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        check_times_file(&tmp_dir("times-bytes").join("times.csv"), &bytes);
    }

    #[test]
    fn read_times_on_mutated_files_returns_a_typed_error_or_finite_times(
        rows in time_rows(),
        ms in prop::collection::vec(mutation(), 1..4),
    ) {
        let bytes = mutated(times_text(&rows, true).as_bytes(), &ms);
        check_times_file(&tmp_dir("times-mutated").join("times.csv"), &bytes);
    }
}
