//! The replay of a closed-loop run's ground steps (`closed_loop::replay`) and
//! `harvest-twin tune` on it: a replay with the run's configuration repeats the run's
//! targets, a replay with other thresholds gives what a closed loop run with those
//! thresholds gives, and a tune chooses on its tuning seeds and writes its outputs.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::{Path, PathBuf};

use scenarios::Scenario;
use scenarios::closed_loop::replay::KeptRun;
use scenarios::sweep::tune::{TuneOptions, run_tune};

fn default_scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/default.toml").canonicalize().expect("scenarios/default.toml")
}

/// The default scenario on a `length_m` bed with seed `seed` and a fixed latency.
fn short(length_m: f32, seed: u64) -> Scenario {
    let mut s = Scenario::load(&default_scenario()).unwrap();
    s.bed.length_m = length_m;
    s.run.seed = seed;
    s.run.pipeline_latency_s = Some(0.02);
    s
}

fn targets_of(s: &Scenario) -> Vec<[f64; 3]> {
    let r = scenarios::closed_loop::simulate_full(s, scenarios::closed_loop::Perception::Pipeline, false).unwrap();
    r.log.targets.iter().map(|t| [t.xy_m[0], t.xy_m[1], t.height_m]).collect()
}

#[test]
fn a_replay_repeats_its_run_and_with_other_thresholds_gives_that_runs_targets() {
    let mut s = short(1.5, 3);
    // The run's own walk reads no head maps; its kept steps carry them for the replay below.
    s.pipeline.hypotheses.toe_end_head_threshold = 1.0;
    let kept = KeptRun::new(&s, false).unwrap();
    assert!(kept.targets.len() >= 2, "a 1.5 m bed gives targets: {}", kept.targets.len());
    kept.check().unwrap();
    // Other thresholds of stages 3-5: the closed loop run with them is the independent truth.
    let mut other = s.clone();
    other.pipeline.tracking.min_track_length = 5;
    other.pipeline.decision.max_height_m = 0.23;
    other.pipeline.hypotheses.max_shared_blobs = 2;
    other.pipeline.hypotheses.toe_end_threshold = 1.0;
    other.pipeline.hypotheses.toe_end_head_threshold = 0.5;
    let direct = targets_of(&other);
    let replayed: Vec<[f64; 3]> =
        kept.replay(&other.pipeline).unwrap().targets.iter().map(|t| [t.xy_m[0], t.xy_m[1], t.height_m]).collect();
    assert_eq!(replayed, direct);
    let own: Vec<[f64; 3]> = kept.targets.iter().map(|t| [t.xy_m[0], t.xy_m[1], t.height_m]).collect();
    assert_ne!(replayed, own, "the thresholds change the targets");
    // A section acting before the ground images cannot be replayed.
    let mut gamma = s.pipeline.clone();
    gamma.probability.gamma = 2.0;
    let e = kept.replay(&gamma).unwrap_err().to_string();
    assert!(e.contains("[pipeline.hypotheses]"), "{e}");
}

#[test]
fn tune_chooses_on_the_tuning_seeds_and_writes_the_chosen_configuration() {
    let dir = std::env::temp_dir().join(format!("tune_test_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("t.toml");
    std::fs::write(
        &file,
        format!(
            "name = \"t\"\nbase = {:?}\ntuning_seeds = [3]\nheld_out_seeds = [4]\nmin_precision = 0.0\n[set]\n\"bed.length_m\" = 1.5\n\"run.pipeline_latency_s\" = 0.02\n[[vary]]\nkey = \"pipeline.tracking.min_track_length\"\nvalues = [3, 40]\n",
            default_scenario().display().to_string()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let r = run_tune(&TuneOptions { tune: file, out: out.clone(), jobs: 2, progress: false, force: false }).unwrap();
    // 40 associations are more steps than a spear is in view: no targets, recall 0.
    assert_eq!(r.points[1].tuning.targets, 0);
    assert!(r.points[0].tuning.matched > 0);
    assert_eq!(r.chosen, 0, "{}", r.chosen_because);
    // The base configuration (min_track_length 3) is point 0, and its held-out figures
    // are the closed loop's own on seed 4.
    assert_eq!(r.base.tuning, r.points[0].tuning);
    let own = KeptRun::new(&short(1.5, 4), false).unwrap().perception;
    assert_eq!(
        (r.base.held_out.matched, r.base.held_out.targets, r.base.held_out.harvestable),
        (own.matched, own.targets, own.harvestable)
    );
    let tuned: pipeline::PipelineConfig = toml::from_str(&std::fs::read_to_string(out.join("tuned.toml")).unwrap()).unwrap();
    assert_eq!(tuned.tracking.min_track_length, 3);
    for f in ["tune.json", "tune.md", "recall_precision.svg"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
