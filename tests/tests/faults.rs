//! Faults in the loop: each fault of `scenarios/faults.toml` alone, in a short closed
//! loop (rendered cameras, the pipeline, the robot). The fault must act on exactly the
//! frames its window covers (counted against the frame times), and the pipeline must
//! degrade without emitting a non-finite target, a target outside the bed or a
//! duplicate. Needs a wgpu adapter (lavapipe).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout, missing_docs)]

use std::path::PathBuf;

use scenarios::Scenario;
use scenarios::closed_loop::faults::Only;
use scenarios::closed_loop::{Perception, simulate_full};

/// The window every windowed fault is moved to, s, and the short bed, m.
const FROM_S: f64 = 0.8;
const TO_S: f64 = 1.3;
const BED_LENGTH_M: f32 = 1.2;

fn scenario(only: Only) -> Scenario {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut sc = Scenario::load(&root.join("scenarios/faults.toml")).expect("scenarios/faults.toml");
    sc.bed.length_m = BED_LENGTH_M;
    (sc.cameras.width, sc.cameras.height) = (640, 480);
    sc.run.seed = 61;
    // Past the fault window by 0.3 s: what the checks need, at a third of the pass's cost.
    sc.run.duration_s = Some((TO_S + 0.3) as f32);
    let f = &mut sc.faults;
    f.only = only;
    for w in [&mut f.dropout, &mut f.frozen] {
        (w.from_s, w.to_s) = (FROM_S, TO_S);
    }
    for e in [&mut f.dark, &mut f.overexposed] {
        (e.from_s, e.to_s) = (FROM_S, TO_S);
    }
    f.led.at_s = Some(FROM_S);
    f.drift.from_s = FROM_S;
    sc.validate().unwrap();
    sc
}

#[test]
fn each_fault_acts_on_its_frames_and_the_pipeline_emits_only_sane_targets() {
    let kinds = [Only::Dropout, Only::Frozen, Only::Dark, Only::Overexposed, Only::Dirt, Only::Jitter, Only::Led, Only::Drift];
    let mut problems = Vec::new();
    for only in kinds {
        let sc = scenario(only);
        let r = simulate_full(&sc, Perception::Pipeline, false).unwrap();
        let f = &r.report.faults;
        let period = 1.0 / f64::from(sc.run.camera_rate_hz);
        let frames = r.log.frames;
        // Frame k is taken at k periods (to the physics step): those in [FROM_S, TO_S).
        let in_window = (0..frames).filter(|k| (FROM_S..TO_S).contains(&(*k as f64 * period))).count() as u64;
        let from_on = (0..frames).filter(|k| *k as f64 * period >= FROM_S).count() as u64;
        let near = |got: u64, want: u64| got.abs_diff(want) <= 1;
        let (name, counted, want) = match only {
            Only::Dropout => ("frames_without_image", f.frames_without_image, in_window),
            Only::Frozen => ("frames_frozen", f.frames_frozen, in_window),
            Only::Dark => ("frames_dark", f.frames_dark, in_window),
            Only::Overexposed => ("frames_overexposed", f.frames_overexposed, in_window),
            Only::Dirt => ("frames_dirty", f.frames_dirty, frames),
            Only::Jitter => ("frames_jittered", f.frames_jittered, frames),
            Only::Led => ("frames_led_failed", f.frames_led_failed, from_on),
            Only::Drift | Only::All | Only::None => ("-", 0, 0),
        };
        println!(
            "{only:?}: {frames} frames, {name} {counted} (expected {want}), steps {}, targets {}, harvested {} of {}, faults {f:?}",
            r.log.step_ms.len(),
            r.log.targets.len(),
            r.report.harvest.harvested,
            r.report.harvest.harvestable
        );
        if only == Only::Drift {
            // The last frame's rotation: rate x (its time - from_s), to a frame period.
            let want = sc.faults.drift.rate_rad_per_s * ((frames - 1) as f64 * period - FROM_S);
            if (f.drift_max_rad - want).abs() > sc.faults.drift.rate_rad_per_s * 2.0 * period {
                problems.push(format!("drift: {} rad, expected {want}", f.drift_max_rad));
            }
        } else if !near(counted, want) || counted == 0 {
            problems.push(format!("{only:?}: {name} = {counted}, expected {want}"));
        }
        if only == Only::Jitter && !(f.jitter_max_abs_s > 0.0 && f.jitter_max_abs_s < 6.0 * sc.faults.jitter.sd_s) {
            problems.push(format!("jitter: largest error {} s for sd {}", f.jitter_max_abs_s, sc.faults.jitter.sd_s));
        }
        if only == Only::Dropout && r.log.step_ms.len() as u64 + f.frames_without_image + f.pipeline_errors != frames {
            problems.push(format!("dropout: {} steps + {} dropped != {frames} frames", r.log.step_ms.len(), f.frames_without_image));
        }
        if f.active != [format!("{only:?}").to_lowercase()] {
            problems.push(format!("{only:?}: active faults {:?}", f.active));
        }
        if f.targets_non_finite + f.targets_outside_bed + f.targets_duplicate > 0 {
            problems.push(format!("{only:?}: the pipeline emitted bad targets: {f:?}"));
        }
        // What the robot got is sane: finite, on the bed, no two at one place.
        for (i, t) in r.log.targets.iter().enumerate() {
            let on_bed = (-0.05..=f64::from(BED_LENGTH_M) + 0.05).contains(&t.xy_m[0]) && t.xy_m[1].abs() <= 0.55;
            if !(t.xy_m.iter().all(|v| v.is_finite()) && t.height_m.is_finite() && on_bed) {
                problems.push(format!("{only:?}: target {t:?}"));
            }
            if r.log.targets[..i].iter().any(|o| o.track_id == t.track_id) {
                problems.push(format!("{only:?}: track {} targeted twice", t.track_id));
            }
        }
        if !r.report.harvest.success_rate.is_finite() || !r.report.perception.recall.is_finite() {
            problems.push(format!("{only:?}: non-finite scores"));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// `only = "none"` and `severity = 0` turn every fault off: the run is the one without
/// a `[faults]` section, bit for bit (fixed latency), and no fault is counted.
#[test]
fn faults_off_is_the_run_without_faults() {
    let mut off = scenario(Only::None);
    off.bed.length_m = 1.0;
    let mut zero = scenario(Only::All);
    zero.bed.length_m = 1.0;
    zero.faults.severity = 0.0;
    let mut plain = off.clone();
    plain.faults = scenarios::closed_loop::faults::Faults::default();
    let a = simulate_full(&plain, Perception::Pipeline, false).unwrap();
    for sc in [&off, &zero] {
        let b = simulate_full(sc, Perception::Pipeline, false).unwrap();
        assert_eq!(b.report.faults.active, Vec::<String>::new());
        assert_eq!(serde_json::to_value(&b.report.harvest).unwrap(), serde_json::to_value(&a.report.harvest).unwrap());
        assert_eq!(b.log.targets, a.log.targets);
    }
}
