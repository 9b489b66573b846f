//! Stage 4: Kalman steps against hand-computed values, gating, validity and pruning.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop, missing_docs)]

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use pipeline::config::{GroundConfig, TrackingConfig};
use pipeline::flow::GroundMotion;
use pipeline::ground::GroundGrid;
use pipeline::hypotheses::Hypothesis;
use pipeline::tracking::{Tracker, predict, update};

fn hyp(x: f64, y: f64, h: f64, var_xy: f64, var_h: f64) -> Hypothesis {
    Hypothesis {
        blobs: [0, 1, 2],
        vertices_m: [Vector2::new(x, y); 3],
        mean_m: Vector2::new(x, y),
        covariance_m2: Matrix2::identity() * var_xy,
        mean_score: 0.1,
        toe_lengths_m: [0.2; 3],
        heights_m: [h; 3],
        height_m: h,
        height_variance_m2: var_h,
        height_measured: true,
        t: 0.0,
        tip_m: None,
        toe_directions: [Vector2::x(); 3],
        rejection: None,
    }
}

fn motion(du: f64, dv: f64, var: f64) -> GroundMotion {
    GroundMotion { displacement_m: [du, dv], variance_m2: [var, var], tracked_points: 10, seeded_points: 10, measured: true }
}

#[test]
fn predict_and_update_match_hand_computation() {
    let x0 = adskalman::StateAndCovariance::new(Vector3::new(0.5, 0.1, 0.22), Matrix3::from_diagonal_element(1e-4));
    let p = predict(&x0, &motion(-0.033, 0.0, 1e-6), 4e-6);
    // X + U, P + Q.
    assert!((p.state() - Vector3::new(0.467, 0.1, 0.22)).norm() < 1e-15);
    let pd = [1.01e-4, 1.01e-4, 1.04e-4];
    for i in 0..3 {
        assert!((p.covariance()[(i, i)] - pd[i]).abs() < 1e-18);
    }
    let z = Vector3::new(0.468, 0.099, 0.23);
    let r = Matrix3::from_diagonal_element(1e-4);
    let u = update(&p, &z, &r).unwrap();
    // Diagonal P and R: per axis gain k = P / (P + R), x = x- + k (z - x-), P = P R / (P + R).
    let k: Vec<f64> = pd.iter().map(|v| v / (v + 1e-4)).collect();
    let expect = [0.467 + k[0] * 0.001, 0.1 - k[1] * 0.001, 0.22 + k[2] * 0.01];
    for i in 0..3 {
        assert!((u.state()[i] - expect[i]).abs() < 1e-12, "state {i}: {} vs {}", u.state()[i], expect[i]);
        let pv = pd[i] * 1e-4 / (pd[i] + 1e-4);
        assert!((u.covariance()[(i, i)] - pv).abs() < 1e-15, "cov {i}");
    }
}

#[test]
fn tracker_associates_validates_and_prunes() {
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let cfg = TrackingConfig::default();
    let mut tr = Tracker::new();
    let m0 = motion(0.0, 0.0, 1e-6);
    let d = tr.step(&[hyp(0.6, 0.0, 0.22, 1e-6, 2.5e-5)], &m0, &grid, &cfg).unwrap();
    assert_eq!(d.created.len(), 1);
    // The spear moves -33 mm per step; the flow says so; detections follow.
    let m = motion(-0.033, 0.0, 1e-6);
    for k in 1..=2 {
        let x = 0.6 - 0.033 * f64::from(k);
        let d = tr.step(&[hyp(x + 0.0005, 0.0003, 0.225, 1e-6, 2.5e-5)], &m, &grid, &cfg).unwrap();
        assert_eq!(d.associations.len(), 1, "step {k}: {d:?}");
        assert!(d.created.is_empty());
    }
    assert_eq!(tr.tracks.len(), 1);
    assert!(tr.tracks[0].valid, "valid after m_h = 3 detections");
    assert_eq!(tr.tracks[0].length, 3);
    // A detection 5 cm away is outside the gate: a new track.
    let d = tr.step(&[hyp(0.6 - 0.099 + 0.05, 0.0, 0.22, 1e-6, 2.5e-5)], &m, &grid, &cfg).unwrap();
    assert!(d.associations.is_empty());
    assert_eq!(d.created.len(), 1);
    // Without detections the covariances grow by Q until the tentative track is pruned.
    let mut pruned = Vec::new();
    for _ in 0..200 {
        let d = tr.step(&[], &m, &grid, &cfg).unwrap();
        pruned.extend(d.pruned);
        pruned.extend(d.forgotten);
    }
    assert!(pruned.len() >= 2);
    assert!(tr.tracks.is_empty(), "all tracks left the view or were pruned: {:?}", tr.tracks);
}

#[test]
fn valid_tracks_are_predicted_forward_after_leaving_the_view() {
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let cfg = TrackingConfig { max_position_sigma_m: 1.0, ..TrackingConfig::default() };
    let mut tr = Tracker::new();
    let m = motion(-0.033, 0.0, 1e-8);
    for k in 0..3 {
        let x = 0.30 - 0.033 * f64::from(k);
        tr.step(&[hyp(x, 0.1, 0.22, 1e-6, 2.5e-5)], &m, &grid, &cfg).unwrap();
    }
    // Now at x = 0.234 < x_min = 0.25: out of view but valid.
    for k in 0..10 {
        tr.step(&[], &m, &grid, &cfg).unwrap();
        let t = &tr.tracks[0];
        assert!(!t.in_view);
        let expect = 0.234 - 0.033 * f64::from(k + 1);
        assert!((t.position_m().x - expect).abs() < 1e-3, "{} vs {expect}", t.position_m().x);
    }
}

/// Position-only detections move the position and leave the height; a track of them
/// alone is valid but never decided; one measured detection gives it its height.
#[test]
fn position_only_detections_leave_the_height_and_a_track_needs_one_that_measures_it() {
    use pipeline::config::DecisionConfig;
    use pipeline::decision::decide;
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let cfg = TrackingConfig::default();
    let mut tr = Tracker::new();
    let still = motion(0.0, 0.0, 1e-8);
    let blind = |x: f64| Hypothesis { height_measured: false, height_m: 0.5, ..hyp(x, 0.0, 0.5, 4e-6, 1e-5) };
    for (k, x) in [0.5, 0.501, 0.502].into_iter().enumerate() {
        tr.step(&[blind(x)], &still, &grid, &cfg).unwrap();
        assert_eq!(tr.tracks.len(), 1);
        assert_eq!(tr.tracks[0].length, k as u32 + 1);
    }
    let t = &tr.tracks[0];
    assert!(t.valid && t.height_updates == 0);
    assert!((t.position_m().x - 0.501).abs() < 1e-3, "the position follows: {}", t.position_m().x);
    assert!(t.height_m().abs() < 1e-6, "no height from position-only detections: {}", t.height_m());
    let window = DecisionConfig::default();
    assert!(decide(&mut tr, 3, 0.1, &window).is_empty());
    tr.step(&[hyp(0.502, 0.0, 0.22, 4e-6, 1e-5)], &still, &grid, &cfg).unwrap();
    assert_eq!(tr.tracks[0].height_updates, 1);
    assert!((tr.tracks[0].height_m() - 0.22).abs() < 1e-6, "one measurement sets the height: {}", tr.tracks[0].height_m());
    assert_eq!(decide(&mut tr, 4, 0.13, &window).len(), 1);
}

/// The decision with the height's uncertainty: a track 3 mm inside the upper edge with
/// σ_l = 3 mm waits at k = 2 while in view and is decided on leaving it; at k = 0 it is
/// decided at once. A track leaning 30 degrees is not a target at a 20-degree limit.
#[test]
fn edge_tracks_wait_for_certainty_and_leaning_tracks_are_not_targets() {
    use pipeline::config::DecisionConfig;
    use pipeline::decision::decide;
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let cfg = TrackingConfig { min_track_length: 1, ..TrackingConfig::default() };
    let still = motion(0.0, 0.0, 1e-8);
    let edge = hyp(0.5, 0.0, 0.247, 4e-6, 9e-6);
    let mut thesis = Tracker::new();
    thesis.step(std::slice::from_ref(&edge), &still, &grid, &cfg).unwrap();
    assert_eq!(decide(&mut thesis, 0, 0.0, &DecisionConfig::default()).len(), 1);
    let careful = DecisionConfig { edge_sigma_k: 2.0, ..DecisionConfig::default() };
    let mut tr = Tracker::new();
    tr.step(&[edge], &still, &grid, &cfg).unwrap();
    assert!((tr.tracks[0].height_sigma_m() - 3e-3).abs() < 1e-4);
    assert!(decide(&mut tr, 0, 0.0, &careful).is_empty(), "straddles the edge at 2 sigma");
    // Out of view behind the region: decided on the point estimate.
    tr.step(&[], &motion(-0.3, 0.0, 1e-8), &grid, &cfg).unwrap();
    assert!(!tr.tracks[0].in_view);
    assert_eq!(decide(&mut tr, 1, 0.03, &careful).len(), 1);
    // Lean: tip 0.127 m aside at 0.22 m height is 30 degrees.
    let leaning = Hypothesis { tip_m: Some(Vector3::new(0.627, 0.0, 0.22)), ..hyp(0.5, 0.0, 0.22, 4e-6, 1e-5) };
    let mut tr = Tracker::new();
    tr.step(&[leaning], &still, &grid, &cfg).unwrap();
    assert!((tr.tracks[0].tilt_rad().unwrap().to_degrees() - 30.0).abs() < 0.1);
    let upright = DecisionConfig { max_tilt_rad: 20f64.to_radians(), ..DecisionConfig::default() };
    assert!(decide(&mut tr, 0, 0.0, &upright).is_empty());
    let no_limit = DecisionConfig { max_tilt_rad: std::f64::consts::FRAC_PI_2, ..DecisionConfig::default() };
    assert_eq!(decide(&mut tr, 0, 0.0, &no_limit).len(), 1);
}
