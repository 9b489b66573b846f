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
        t: 0.0,
        tip_m: None,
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
