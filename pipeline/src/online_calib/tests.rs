//! Tests of the online calibration on synthetic correspondences and images.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use super::sequence::planar_motion;
use super::*;
use crate::akaze;
use crate::calib::Distortion;
use image::GrayImage;
use nalgebra::{Point2, Vector2, Vector3};

#[test]
fn the_mean_of_noisy_calibrations_is_closer_to_the_truth_than_each() {
    let truth = Calibration::nominal(1024, 768).unwrap();
    let noisy: Vec<Calibration> = (1..=16u64).map(|seed| perturb(&truth, 0.5f64.to_radians(), 0.005, seed).unwrap()).collect();
    let single = pose_errors(&noisy[0], &truth);
    let mean = pose_errors(&mean_calibration(&noisy).unwrap(), &truth);
    // 16 independent perturbations of fixed size in random directions: about 1/4 of it.
    assert!(mean.relative_rotation_deg < 0.5 * single.relative_rotation_deg, "{single:?} -> {mean:?}");
    assert!(mean.relative_translation_m < 0.5 * single.relative_translation_m, "{single:?} -> {mean:?}");
    assert!(mean.normal_deg < 0.5 * single.normal_deg, "{single:?} -> {mean:?}");
    // The mean of one calibration is itself; of none, an error.
    let one = mean_calibration(std::slice::from_ref(&truth)).unwrap();
    for (a, b) in one.cameras.iter().zip(&truth.cameras) {
        assert!((a.rig_from_camera - b.rig_from_camera).abs().max() < 1e-12);
    }
    assert!(matches!(mean_calibration(&[]), Err(OnlineCalibError::Input(_))));
}

/// The nominal rig with a mildly distorting lens on each camera.
fn rig() -> Calibration {
    let mut c = Calibration::nominal(1024, 768).unwrap();
    for cam in &mut c.cameras {
        cam.distortion = Distortion { k1: -0.08, k2: 0.02, p1: 0.0005, p2: -0.0003, k3: 0.0 };
    }
    c
}

/// Ground points on z = 0 and "spear" points above it, projected into the three views.
fn synthetic(truth: &Calibration) -> (Correspondences, usize) {
    let mut rng = geometry::XorShift(99);
    let mut pts = Vec::new();
    for i in 0..500 {
        let x = 0.15 + rng.below(10_000) as f64 / 10_000.0 * 0.8;
        let y = -0.5 + rng.below(10_000) as f64 / 10_000.0;
        let z = if i % 10 == 0 { 0.03 + rng.below(100) as f64 / 100.0 * 0.2 } else { 0.0 };
        pts.push(Vector3::new(x, y, z));
    }
    let mut px: [Vec<Point2<f64>>; 3] = Default::default();
    let mut ids: [Vec<usize>; 3] = Default::default();
    for (c, cam) in truth.cameras.iter().enumerate() {
        for (i, p) in pts.iter().enumerate() {
            if let Some(q) = cam.project(p)
                && q.x > 5.0
                && q.y > 5.0
                && q.x < f64::from(cam.width) - 5.0
                && q.y < f64::from(cam.height) - 5.0
            {
                px[c].push(q);
                ids[c].push(i);
            }
        }
    }
    let mut matches: [Vec<(usize, usize)>; 3] = Default::default();
    for (p, &(a, b)) in PAIRS.iter().enumerate() {
        for (ia, id) in ids[a].iter().enumerate() {
            if let Some(ib) = ids[b].iter().position(|j| j == id) {
                matches[p].push((ia, ib));
            }
        }
    }
    (Correspondences { px, matches }, pts.len())
}

#[test]
fn synthetic_three_views_recover_the_true_poses_exactly() {
    let truth = rig();
    let (Correspondences { px, matches }, _) = synthetic(&truth);
    let prior = perturb(&truth, 1f64.to_radians(), 0.01, 5).unwrap();
    let before = pose_errors(&prior, &truth);
    let cfg = OnlineCalibConfig {
        baseline_m: Some((truth.cameras[2].centre_m() - truth.cameras[0].centre_m()).norm()),
        ..OnlineCalibConfig::default()
    };
    let (est, report) = calibrate_from_matches(&px, &matches, &prior, &cfg).unwrap();
    let e = pose_errors(&est, &truth);
    println!("prior {before:?}\nestimate {e:?}\n{report:?}");
    assert!(before.relative_rotation_deg > 0.5, "the prior is perturbed");
    assert!(e.relative_rotation_deg < 1e-4, "{e:?}");
    assert!(e.relative_translation_m < 1e-6, "{e:?}");
    assert!(e.height_m < 1e-6, "{e:?}");
    assert!(e.normal_deg < 1e-4, "{e:?}");
    assert!(report.rmse_final_px < 1e-3, "{report:?}");
    assert!(report.rmse_initial_px >= report.rmse_final_px);
    assert_eq!(report.views, 3);
    assert!(report.tracks > 200);
}

/// Keypoint noise of σ = 0.1 px (sum of 12 uniforms) and half the matches of each pair:
/// the estimate stays inside the bounds. The errors grow faster than the noise:
/// at σ = 0.5 px the same test measures 0.30 deg, 2.1 mm, 5.2 mm, 0.23 deg, which is the
/// size of the errors on rendered soil (one timestep, ~250 tracks).
#[test]
fn synthetic_noise_of_a_tenth_of_a_pixel_stays_inside_the_bounds() {
    let truth = rig();
    let (Correspondences { mut px, mut matches }, _) = synthetic(&truth);
    let mut rng = geometry::XorShift(1234);
    let sigma = 0.1;
    let mut gauss = || (0..12).map(|_| rng.below(1_000_001) as f64 / 1e6).sum::<f64>() - 6.0;
    for view in &mut px {
        for q in view.iter_mut() {
            q.x += sigma * gauss();
            q.y += sigma * gauss();
        }
    }
    for (p, m) in matches.iter_mut().enumerate() {
        let keep = m.len() / 2;
        m.truncate(keep.max(if p == 2 { 60 } else { 120 }).min(m.len()));
    }
    let prior = perturb(&truth, 1f64.to_radians(), 0.01, 5).unwrap();
    let cfg = OnlineCalibConfig {
        baseline_m: Some((truth.cameras[2].centre_m() - truth.cameras[0].centre_m()).norm()),
        ..OnlineCalibConfig::default()
    };
    let (est, report) = calibrate_from_matches(&px, &matches, &prior, &cfg).unwrap();
    let e = pose_errors(&est, &truth);
    println!("noisy estimate {e:?}\n{report:?}");
    assert!(e.relative_rotation_deg < 0.1, "{e:?}");
    assert!(e.relative_translation_m < 0.002, "{e:?}");
    assert!(e.height_m < 0.002, "{e:?}");
    assert!(e.normal_deg < 0.1, "{e:?}");
    assert!(report.rmse_final_px < 0.2, "{report:?}");
}

#[test]
fn too_few_matches_is_a_typed_error() {
    let truth = rig();
    let (Correspondences { px, mut matches }, _) = synthetic(&truth);
    matches[1].truncate(5);
    let err = calibrate_from_matches(&px, &matches, &truth, &OnlineCalibConfig::default()).unwrap_err();
    assert!(matches!(err, OnlineCalibError::TooFewMatches { a: 1, b: 2, .. }), "{err}");
}

#[test]
fn blank_images_are_a_typed_error() {
    let truth = rig();
    let img = GrayImage::from_pixel(1024, 768, image::Luma([90]));
    let err = calibrate([&img, &img, &img], &truth, &OnlineCalibConfig::default()).unwrap_err();
    assert!(matches!(err, OnlineCalibError::BlankImage { camera: 0, .. }), "{err}");
}

#[test]
fn a_sequence_needs_a_timestep_and_reports_the_first_blank_camera() {
    let truth = rig();
    let err = calibrate_sequence(&[], &truth, &OnlineCalibConfig::default()).unwrap_err();
    assert!(matches!(err, OnlineCalibError::Input(_)), "{err}");
    let blank = GrayImage::from_pixel(1024, 768, image::Luma([90]));
    let err = calibrate_sequence(&[[&blank, &blank, &blank], [&blank, &blank, &blank]], &truth, &OnlineCalibConfig::default()).unwrap_err();
    assert!(matches!(err, OnlineCalibError::BlankImage { camera: 0, .. }), "{err}");
}

/// Ground points moved by a known yaw and shift, a fifth of them (spears, mismatches)
/// moved elsewhere: the planar motion is the known one.
#[test]
fn planar_motion_recovers_the_ground_motion_despite_outliers() {
    let (yaw, shift) = (0.004f64, Vector2::new(-0.0333, 0.0008));
    let (s, c) = yaw.sin_cos();
    let mut from = Vec::new();
    let mut to = Vec::new();
    for i in 0..200 {
        let p = Vector2::new(-0.3 + 0.003 * f64::from(i), 0.2 * (f64::from(i) * 0.7).sin());
        let q = Vector2::new(c * p.x - s * p.y, s * p.x + c * p.y) + shift;
        from.push(p);
        to.push(if i % 5 == 0 { q + Vector2::new(0.02 + 0.001 * f64::from(i % 7), -0.015) } else { q });
    }
    let m = planar_motion(&from, &to).unwrap();
    let got_yaw = m.r[(1, 0)].atan2(m.r[(0, 0)]);
    assert!((got_yaw - yaw).abs() < 1e-9, "{got_yaw}");
    assert!((m.t.xy() - shift).norm() < 1e-9 && m.t.z == 0.0, "{}", m.t);
    assert!(planar_motion(&from[..7], &to[..7]).is_none());
}

#[test]
fn clahe_equalises_a_low_contrast_ramp() {
    // A ramp over 40 grey levels: CLAHE must stretch it and keep its order.
    let img = GrayImage::from_fn(128, 128, |x, _| image::Luma([100 + (x * 40 / 128) as u8]));
    let out = clahe(&img, 40.0, 1).unwrap();
    let row: Vec<u8> = (0..128).map(|x| out.get_pixel(x, 64).0[0]).collect();
    assert!(row.windows(2).all(|w| w[0] <= w[1]), "{row:?}");
    assert!(row[127] - row[0] > 200, "{row:?}");
}

#[test]
fn the_ground_prediction_maps_a_ground_point_onto_its_projection() {
    let c = rig();
    for &(x, y) in &[(0.5, 0.0), (0.4, -0.2), (0.7, 0.25)] {
        let p = Vector3::new(x, y, 0.0);
        let (qa, qb) = (c.cameras[0].project(&p).unwrap(), c.cameras[2].project(&p).unwrap());
        let pred = predict_via_ground(&c.cameras[0], &c.cameras[2], &qa).unwrap();
        assert!((pred - qb).norm() < 1e-6, "{pred} vs {qb}");
    }
    // A ray above the horizon meets no ground.
    assert_eq!(predict_via_ground(&c.cameras[0], &c.cameras[2], &Point2::new(512.0, -5000.0)), None);
}

#[test]
fn guided_matching_searches_only_near_the_prediction() {
    // Two features in a, each with an identical twin in b: one near its predicted
    // position, one far away. Brute force finds every query ambiguous; the guide finds
    // the near twin only.
    let mut a = vec![[0u8; akaze::DESCRIPTOR_BYTES]; 2];
    a[0][0] = 0xff;
    a[1][7] = 0xff;
    let b = vec![a[0], a[1], a[0], a[1]];
    assert!(match_descriptors(&a, &b, 0.8).is_empty());
    let a_px = [Point2::new(100.0, 100.0), Point2::new(300.0, 200.0)];
    let b_px = [Point2::new(110.0, 95.0), Point2::new(600.0, 400.0), Point2::new(700.0, 50.0), Point2::new(290.0, 210.0)];
    // The prior's prediction: a shift of (+12, -4) px from a to b and back.
    let a_in_b: Vec<Option<Point2<f64>>> = a_px.iter().map(|p| Some(Point2::new(p.x + 12.0, p.y - 4.0))).collect();
    let b_in_a: Vec<Option<Point2<f64>>> = b_px.iter().map(|p| Some(Point2::new(p.x - 12.0, p.y + 4.0))).collect();
    let guide = Guide { a_in_b: &a_in_b, b_in_a: &b_in_a, a_px: &a_px, b_px: &b_px, radius_px: 30.0 };
    assert_eq!(match_guided(&a, &b, &guide, 0.8, 120), vec![(0, 0), (1, 3)]);
    // A radius that does not reach the twins finds nothing; no prediction, nothing.
    let tight = Guide { radius_px: 2.0, ..guide };
    assert!(match_guided(&a, &b, &tight, 0.8, 120).is_empty());
    let none = vec![None; 2];
    let blind = Guide { a_in_b: &none, ..guide };
    assert!(match_guided(&a, &b, &blind, 0.8, 120).is_empty());
}

#[test]
fn matching_keeps_only_mutual_unambiguous_pairs() {
    let mut a = vec![[0u8; akaze::DESCRIPTOR_BYTES]; 3];
    a[1][0] = 0xff;
    a[2][5] = 0xff;
    let mut b = a.clone();
    b[0][10] = 0x01; // one bit from a[0]
    let m = match_descriptors(&a, &b, 0.8);
    assert_eq!(m, vec![(0, 0), (1, 1), (2, 2)]);
    // A duplicate in b makes a[2] ambiguous: the ratio test drops it.
    b.push(b[2]);
    let m = match_descriptors(&a, &b, 0.8);
    assert_eq!(m, vec![(0, 0), (1, 1)]);
}
