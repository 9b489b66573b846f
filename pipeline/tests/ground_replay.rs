//! [`GroundReplay`]: a run's steps kept as ground images, motion and geometry give, run
//! again with the run's configuration, the run's own hypotheses, tracks and targets bit
//! for bit; with other stage-3–5 thresholds they give what the pipeline itself does with
//! those thresholds.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use pipeline::synthetic::render;
use pipeline::{Calibration, GroundReplay, GroundStep, Pipeline, PipelineConfig, StepOutput};

/// The pipeline over the ray-cast sequence: every step's output and its ground step.
fn run(calib: &Calibration, config: &PipelineConfig) -> Vec<(StepOutput, GroundStep)> {
    let spears = common::spears();
    let mut p = Pipeline::new(calib, config.clone()).unwrap();
    // Kept steps carry the whole head ground images (the live walk reads the cue cell by cell).
    p.set_head_maps_always(true);
    (0..16u32)
        .map(|f| {
            let rig_x = common::STEP_M * f64::from(f);
            let imgs: Vec<_> = calib.cameras.iter().map(|c| render(c, rig_x, &spears)).collect();
            let refs: Vec<_> = imgs.iter().collect();
            let out = p.step(&refs, f64::from(f) / 30.0).unwrap();
            let kept = GroundStep {
                t_s: out.t_s,
                ground: out.ground.clone(),
                head_ground: out.head_ground.clone(),
                motion: out.motion,
                geometry: p.geometry().to_vec(),
            };
            (out, kept)
        })
        .collect()
}

/// What a step decided: hypotheses, associations, tracks and targets.
fn decided(s: &StepOutput) -> String {
    format!("{:?} {:?} {:?} {:?}", s.hypotheses.hypotheses, s.associations, s.tracks, s.new_targets)
}

#[test]
fn replay_with_the_runs_config_repeats_the_run_and_with_others_the_pipelines_own_result() {
    let calib = Calibration::nominal(800, 600).unwrap();
    let config = PipelineConfig::default();
    let steps = run(&calib, &config);
    assert!(steps.iter().any(|(s, _)| !s.new_targets.is_empty()), "the sequence decides targets");
    let mut replay = GroundReplay::new(config).unwrap();
    for (out, kept) in &steps {
        let again = replay.step(kept).unwrap();
        assert_eq!(decided(&again), decided(out), "frame {}", out.frame);
        assert_eq!(again.frame, out.frame);
    }
    // Other thresholds of stages 3–5: a track needs 6 associations, and the window is
    // lower. The replay gives what the pipeline run with them gives, which differs.
    let mut other = PipelineConfig::default();
    other.tracking.min_track_length = 6;
    other.decision.max_height_m = 0.23;
    let direct = run(&calib, &other);
    let mut replay = GroundReplay::new(other).unwrap();
    let mut differs = false;
    for ((out, kept), (first, _)) in direct.iter().zip(&steps) {
        let again = replay.step(kept).unwrap();
        assert_eq!(decided(&again), decided(out), "frame {}", out.frame);
        differs |= decided(&again) != decided(first);
    }
    assert!(differs, "the other thresholds change the result");
}

#[test]
fn replay_refuses_a_step_not_after_the_last_and_the_wrong_images() {
    let calib = Calibration::nominal(800, 600).unwrap();
    let steps = run(&calib, &PipelineConfig::default());
    let mut replay = GroundReplay::new(PipelineConfig::default()).unwrap();
    replay.step(&steps[1].1).unwrap();
    let err = replay.step(&steps[0].1).unwrap_err().to_string();
    assert!(err.contains("is not after"), "{err}");
    let mut short = steps[2].1.clone();
    short.ground.pop();
    let err = replay.step(&short).unwrap_err().to_string();
    assert!(err.contains("2 images"), "{err}");
}

#[test]
fn replay_with_the_head_cue_refuses_steps_kept_without_head_maps() {
    let calib = Calibration::nominal(800, 600).unwrap();
    let head = PipelineConfig::default();
    assert!(head.hypotheses.uses_head_map(), "the head cue is on by default");
    // Without set_head_maps_always the pipeline reads the cue cell by cell and keeps no map.
    let mut p = Pipeline::new(&calib, head.clone()).unwrap();
    let imgs: Vec<_> = calib.cameras.iter().map(|c| render(c, 0.0, &common::spears())).collect();
    let out = p.step(&imgs.iter().collect::<Vec<_>>(), 0.0).unwrap();
    assert!(out.head_ground.is_empty());
    let bare = GroundStep { t_s: 0.0, ground: out.ground, head_ground: Vec::new(), motion: out.motion, geometry: p.geometry().to_vec() };
    let err = GroundReplay::new(head.clone()).unwrap().step(&bare).unwrap_err().to_string();
    assert!(err.contains("toe_end_head_threshold") && err.contains("without them"), "{err}");
    // With the cue off, the same step replays.
    let mut off = head;
    off.hypotheses.toe_end_head_threshold = 1.0;
    GroundReplay::new(off).unwrap().step(&bare).unwrap();
}
