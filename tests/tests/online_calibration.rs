//! Online extrinsic calibration on rendered images (issue #6, docs/design.md §5.1): frames of the
//! default scenario are rendered through the library API, the true calibration is
//! perturbed into the prior, and `pipeline::online_calib::calibrate_sequence` (six
//! consecutive frames; `calibrate`, one frame, against looser regression guards) is scored
//! against the renderer's true camera poses: relative rotation between cameras <= 0.1 deg, relative
//! translation <= 2 mm, camera height above the ground <= 2 mm, ground normal <= 0.1 deg,
//! final reprojection RMSE <= 0.3 px.
//!
//! The truth of "the ground" is the plane z = 0 of the rig (ground) frame, so these
//! tests render the default and the vibration scenarios on raked-flat soil (no relief, no
//! ridge): the soil keeps its full albedo texture (grain, clods, stones), spears and
//! weeds stay off the plane, and the true ground plane is exactly z = 0. On a crowned,
//! rough bed the fitted plane is the best plane through the soil in view, a few mm off
//! z = 0 by construction of the bed, not by error of the calibration.
//!
//! Needs a wgpu adapter (lavapipe); `-- --nocapture` prints the figures.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout, missing_docs)]

use std::path::PathBuf;

use glam::Affine3A;
use image::GrayImage;
use pipeline::calib::{Calibration, Camera};
use pipeline::online_calib::{self, OnlineCalibConfig, OnlineCalibError, PoseErrors};

/// Bounds on the errors against the truth.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    rotation_deg: f64,
    translation_m: f64,
    height_m: f64,
    normal_deg: f64,
    rmse_final_px: f64,
}

/// The issue's bounds, which six consecutive timesteps (18 views) with the photometric
/// refinement reach on these renders (worst, 19 x 19 patches, lavapipe on an AMD EPYC
/// host: default 0.031 deg, 0.39 mm, 0.67 mm, 0.067 deg, 0.289 px; bumpy 0.036 deg,
/// 0.42 mm, 0.44 mm, 0.042 deg, 0.273 px); one timestep does not (see `REGRESSION`).
/// The final RMSE is the figure closest to its bound: it is the alignment's accuracy on
/// the rendered texture, and the rasteriser's build moves it by a few hundredths of a
/// pixel (15 x 15 patches gave 0.275 px on one host and 0.304 px on another).
const ISSUE: Bounds = Bounds { rotation_deg: 0.1, translation_m: 0.002, height_m: 0.002, normal_deg: 0.1, rmse_final_px: 0.3 };

/// Regression guard, a margin above the worst figures measured on these renders (one
/// timestep, ~200-290 tracks): default 0.37 deg, 6.0 mm, 7.8 mm, 0.35 deg, 0.33 px; bumpy
/// 0.24 deg, 2.2 mm, 4.2 mm, 0.19 deg, 0.33 px. The errors are those of keypoints with
/// about 0.5 px error (the unit test `synthetic_noise_of_a_tenth_of_a_pixel_stays_inside_the_bounds`
/// pins the solver).
const REGRESSION: Bounds = Bounds { rotation_deg: 0.55, translation_m: 0.008, height_m: 0.012, normal_deg: 0.5, rmse_final_px: 0.4 };

/// Consecutive camera frames per calibration update (the closed loop's default,
/// `run.calibration_timesteps`).
const TIMESTEPS: usize = 6;

/// Prior error: every camera rotated by 1 degree and shifted by 10 mm (seeded directions).
const PRIOR_ANGLE_RAD: f64 = 0.017_453_292_519_943_295;
const PRIOR_SHIFT_M: f64 = 0.01;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn flat(mut sc: scenarios::Scenario) -> scenarios::Scenario {
    sc.bed.soil.relief_amplitude_m = 0.0;
    sc.bed.soil.ridge_drop_m = 0.0;
    sc
}

fn to_matrix(a: &Affine3A) -> nalgebra::Matrix4<f64> {
    let m = glam::Mat4::from(*a).to_cols_array();
    nalgebra::Matrix4::from_column_slice(&m.map(f64::from))
}

/// One rendered timestep: the grey images and the true calibration in the rig ground frame
/// (the nominal, vibration-free rig pose at that time), ground_from_camera =
/// nominal_world_from_rig⁻¹ · world_from_camera.
struct Shot {
    t_s: f64,
    images: [GrayImage; 3],
    truth: Calibration,
}

fn render(sc: &scenarios::Scenario, times_s: &[f64]) -> (Calibration, Vec<Shot>) {
    let bed = scenes::generate(&sc.bed, sc.run.seed).unwrap();
    let nominal = scenarios::io::calibration::true_calibration(sc, &bed).unwrap();
    let mounts = &bed.enclosure.rig.cameras;
    let rig_from_cameras: Vec<Affine3A> = mounts.iter().map(scenes::CameraMount::rig_from_camera).collect();
    let names: Vec<String> = mounts.iter().map(|c| c.name.clone()).collect();
    let mut renderer = render::Renderer::new(&sc.cameras, mounts.len()).unwrap();
    renderer.load_bed(&bed).unwrap();
    let shots = times_s
        .iter()
        .enumerate()
        .map(|(i, &t_s)| {
            let world_from_rig = sc.tractor.world_from_rig(t_s as f32);
            let ground_from_world = sc.tractor.nominal_world_from_rig(t_s as f32).inverse();
            let imgs =
                renderer.render(world_from_rig, &rig_from_cameras, &names, &sc.lighting, render::Outputs::RGB, 1000 + i as u64).unwrap();
            let cameras: Vec<Camera> = imgs
                .iter()
                .zip(&nominal.cameras)
                .map(|(img, cam)| {
                    let m = to_matrix(&(ground_from_world * img.world_from_camera));
                    Camera::new(cam.name.clone(), cam.width, cam.height, cam.k, cam.distortion, m).unwrap()
                })
                .collect();
            let grey: Vec<GrayImage> = imgs
                .iter()
                .map(|img| {
                    let rgb = image::RgbImage::from_raw(img.width, img.height, img.rgb.clone()).unwrap();
                    image::DynamicImage::ImageRgb8(rgb).to_luma8()
                })
                .collect();
            Shot { t_s, images: grey.try_into().unwrap(), truth: Calibration::new(cameras, pipeline::calib::Rig::default()) }
        })
        .collect();
    (nominal, shots)
}

/// The known camera-bar baseline ‖c₂ − c₀‖ of the nominal rig (m).
fn baseline_m(nominal: &Calibration) -> f64 {
    (nominal.cameras[2].centre_m() - nominal.cameras[0].centre_m()).norm()
}

fn check(label: &str, e: &PoseErrors, rmse_final_px: f64, b: Bounds) -> Vec<String> {
    let mut failed = Vec::new();
    if e.relative_rotation_deg > b.rotation_deg {
        failed.push(format!("{label}: relative rotation {:.4} deg", e.relative_rotation_deg));
    }
    if e.relative_translation_m > b.translation_m {
        failed.push(format!("{label}: relative translation {:.2} mm", e.relative_translation_m * 1e3));
    }
    if e.height_m > b.height_m {
        failed.push(format!("{label}: height {:.2} mm", e.height_m * 1e3));
    }
    if e.normal_deg > b.normal_deg {
        failed.push(format!("{label}: normal {:.4} deg", e.normal_deg));
    }
    if rmse_final_px > b.rmse_final_px {
        failed.push(format!("{label}: final RMSE {rmse_final_px:.3} px"));
    }
    failed
}

fn print(label: &str, prior: &PoseErrors, e: &PoseErrors, r: &online_calib::CalibReport) {
    println!(
        "{label}: prior rot {:.3} deg trans {:.2} mm height {:.2} mm normal {:.3} deg -> rot {:.4} deg trans {:.3} mm height {:.3} mm normal {:.4} deg; \
         features {:?} matches {:?} inliers {:?}, {} tracks, {} residuals ({} refined), RMSE {:.3} -> {:.3} px, {:.1} ms",
        prior.relative_rotation_deg,
        prior.relative_translation_m * 1e3,
        prior.height_m * 1e3,
        prior.normal_deg,
        e.relative_rotation_deg,
        e.relative_translation_m * 1e3,
        e.height_m * 1e3,
        e.normal_deg,
        r.features_per_image,
        r.matches_per_pair,
        r.inliers_per_pair,
        r.tracks,
        r.residuals,
        r.refined_observations,
        r.rmse_initial_px,
        r.rmse_final_px,
        r.time_s * 1e3
    );
}

/// Calibrates every shot from `prior_of(shot)` and returns the bound violations.
fn run(label: &str, nominal: &Calibration, shots: &[Shot], prior_of: impl Fn(usize, &Shot) -> Calibration, bounds: Bounds) -> Vec<String> {
    let cfg = OnlineCalibConfig { baseline_m: Some(baseline_m(nominal)), ..OnlineCalibConfig::default() };
    let mut failed = Vec::new();
    for (i, shot) in shots.iter().enumerate() {
        let prior = prior_of(i, shot);
        let before = online_calib::pose_errors(&prior, &shot.truth);
        let [a, b, c] = &shot.images;
        let (est, report) = online_calib::calibrate([a, b, c], &prior, &cfg).unwrap();
        let e = online_calib::pose_errors(&est, &shot.truth);
        let name = format!("{label} t = {:.2} s", shot.t_s);
        print(&name, &before, &e, &report);
        assert_eq!(report.views, 3);
        assert!(report.rmse_final_px <= report.rmse_initial_px, "{name}: {report:?}");
        assert!(e.height_m < before.height_m && e.normal_deg < before.normal_deg, "{name}: no better than the prior");
        failed.extend(check(&name, &e, report.rmse_final_px, bounds));
    }
    failed
}

fn default_shots() -> (Calibration, Vec<Shot>) {
    let sc = flat(scenarios::Scenario::load(&root().join("scenarios/default.toml")).unwrap());
    render(&sc, &[0.6, 1.4, 2.2])
}

/// The prior of shot i: the truth with every camera rotated by 1 deg and shifted by 10 mm.
fn perturbed(i: usize, shot: &Shot) -> Calibration {
    online_calib::perturb(&shot.truth, PRIOR_ANGLE_RAD, PRIOR_SHIFT_M, 11 + 2 * i as u64).unwrap()
}

fn bumpy_shots() -> (Calibration, Vec<Shot>) {
    let sc = flat(scenarios::Scenario::load(&root().join("scenarios/bumpy.toml")).unwrap());
    render(&sc, &[0.55, 0.63, 0.72])
}

/// Default scenario, flat soil, three timesteps, perturbed priors: regression guard.
#[test]
fn calibration_from_rendered_soil_regression() {
    let (nominal, shots) = default_shots();
    let failed = run("default", &nominal, &shots, perturbed, REGRESSION);
    assert!(failed.is_empty(), "{failed:#?}");
}

/// Vibration scenario (pitch 1.2 deg, roll 0.9 deg, heave 8 mm), flat soil: from the
/// nominal calibration as the prior, the estimate follows the true, perturbed poses
/// (regression guard).
#[test]
fn calibration_follows_the_vibrating_rig_regression() {
    let (nominal, shots) = bumpy_shots();
    let failed = run("bumpy", &nominal, &shots, |_, _| nominal.clone(), REGRESSION);
    assert!(failed.is_empty(), "{failed:#?}");
}

/// Calibrates every window of `timesteps` consecutive shots (`shots` holds the windows
/// one after the other) from `prior_of(window, last shot)` with
/// `online_calib::calibrate_sequence`, scored against the last shot's truth.
fn run_sequences(
    label: &str,
    nominal: &Calibration,
    shots: &[Shot],
    timesteps: usize,
    prior_of: impl Fn(usize, &Shot) -> Calibration,
    bounds: Bounds,
) -> Vec<String> {
    let cfg = OnlineCalibConfig { baseline_m: Some(baseline_m(nominal)), ..OnlineCalibConfig::default() };
    let mut failed = Vec::new();
    for (w, window) in shots.chunks(timesteps).enumerate() {
        let last = window.last().unwrap();
        let prior = prior_of(w, last);
        let before = online_calib::pose_errors(&prior, &last.truth);
        let frames: Vec<[&GrayImage; 3]> = window.iter().map(|s| [&s.images[0], &s.images[1], &s.images[2]]).collect();
        let (est, report) = online_calib::calibrate_sequence(&frames, &prior, &cfg).unwrap();
        let e = online_calib::pose_errors(&est, &last.truth);
        let name = format!("{label} {timesteps} timesteps to t = {:.3} s", last.t_s);
        print(&name, &before, &e, &report);
        assert_eq!((report.views, report.timesteps), (3 * timesteps, timesteps));
        assert!(report.rmse_final_px <= report.rmse_initial_px, "{name}: {report:?}");
        failed.extend(check(&name, &e, report.rmse_final_px, bounds));
    }
    failed
}

/// `timesteps` consecutive camera frames starting at each of `starts_s`.
fn sequence_times(sc: &scenarios::Scenario, starts_s: &[f64], timesteps: usize) -> Vec<f64> {
    let dt = 1.0 / f64::from(sc.run.camera_rate_hz);
    starts_s.iter().flat_map(|t0| (0..timesteps).map(move |k| t0 + dt * k as f64)).collect()
}

/// Bed seeds of the windowed tests: one window of `TIMESTEPS` frames on each bed.
const WINDOW_SEEDS: [u64; 3] = [1, 2, 3];

/// One calibration window of `TIMESTEPS` consecutive frames per bed seed of
/// `WINDOW_SEEDS`, starting at the matching time of `starts_s` (windows on different beds,
/// and at different times, so that no two share a frame).
fn windows(name: &str, starts_s: [f64; 3]) -> (Calibration, Vec<Shot>) {
    let mut nominal = None;
    let mut shots = Vec::new();
    for (seed, t0) in WINDOW_SEEDS.into_iter().zip(starts_s) {
        let mut sc = flat(scenarios::Scenario::load(&root().join(format!("scenarios/{name}.toml"))).unwrap());
        sc.run.seed = seed;
        let (n, s) = render(&sc, &sequence_times(&sc, &[t0], TIMESTEPS));
        // The rig, and so the nominal calibration, is the same on every bed.
        assert!(nominal.as_ref().is_none_or(|m| *m == n), "{name}: the nominal rig differs between beds");
        nominal = Some(n);
        shots.extend(s);
    }
    (nominal.unwrap(), shots)
}

/// Calibration windows of the default scenario on three beds.
fn default_sequences() -> (Calibration, Vec<Shot>) {
    windows("default", [0.6, 1.4, 2.2])
}

/// Calibration windows of the vibration scenario on three beds, at three phases of the
/// motion (each window spans 0.17 s).
fn bumpy_sequences() -> (Calibration, Vec<Shot>) {
    windows("bumpy", [0.55, 0.8, 1.05])
}

/// Six consecutive timesteps (18 views) in one rig adjustment, default scenario on three
/// beds, priors 1 deg / 10 mm off: the issue's bounds on the relative poses, the heights, the ground
/// normals and the final RMSE.
#[test]
fn calibration_from_rendered_soil_meets_the_issue_bounds() {
    let (nominal, shots) = default_sequences();
    let failed = run_sequences("default", &nominal, &shots, TIMESTEPS, perturbed, ISSUE);
    assert!(failed.is_empty(), "{failed:#?}");
}

/// Vibration scenario (pitch 1.2 deg, roll 0.9 deg, heave 8 mm), flat soil, three beds,
/// six consecutive timesteps from the nominal calibration as the prior: the estimate follows
/// the last timestep's true, perturbed poses within the issue's bounds.
#[test]
fn calibration_follows_the_vibrating_rig_within_the_issue_bounds() {
    let (nominal, shots) = bumpy_sequences();
    let failed = run_sequences("bumpy", &nominal, &shots, TIMESTEPS, |_, _| nominal.clone(), ISSUE);
    assert!(failed.is_empty(), "{failed:#?}");
}

/// Degenerate input: images of a scene with no texture in view give a typed error (the
/// caller keeps its previous calibration).
#[test]
fn blank_rendered_images_are_a_typed_error() {
    let sc = scenarios::Scenario::load(&root().join("scenarios/default.toml")).unwrap();
    let bed = scenes::generate(&sc.bed, sc.run.seed).unwrap();
    let nominal = scenarios::io::calibration::true_calibration(&sc, &bed).unwrap();
    let blank = GrayImage::from_pixel(sc.cameras.width, sc.cameras.height, image::Luma([60]));
    let err = online_calib::calibrate([&blank, &blank, &blank], &nominal, &OnlineCalibConfig::default()).unwrap_err();
    assert!(matches!(err, OnlineCalibError::BlankImage { camera: 0, .. }), "{err}");
}

/// `run.calibration = "online"` in the closed loop's perception source: the pipeline
/// starts from the perturbed prior, updates at 10 Hz replace its calibration, and the
/// calibration it ends with is closer to the renderer's truth than the prior it started
/// from.
#[test]
fn online_calibration_in_the_closed_loop_replaces_the_pipelines_calibration() {
    use sim::oracle::TargetSource;
    let mut sc = flat(scenarios::Scenario::load(&root().join("scenarios/default.toml")).unwrap());
    sc.run.calibration = scenarios::scenario::CalibrationSource::Online;
    sc.run.calibration_rate_hz = 10.0;
    let bed = scenes::generate(&sc.bed, sc.run.seed).unwrap();
    let truth = scenarios::io::calibration::true_calibration(&sc, &bed).unwrap();
    let mut source = scenarios::closed_loop::PipelineTargets::new(&sc, &bed, Vec::new()).unwrap();
    let start = source.online_calibration().unwrap().current().clone();
    let before = online_calib::pose_errors(&start, &truth);
    let rig_path = sc.tractor.initial_path();
    for frame in 0..7u32 {
        let t_s = 0.6 + f64::from(frame) / f64::from(sc.run.camera_rate_hz);
        let view = sim::world::WorldView {
            t_s,
            world_from_rig: sc.tractor.world_from_rig(t_s as f32),
            pieces: Vec::new(),
            spears: &[],
            platform_rig_m: glam::DVec3::ZERO,
            rig_path: &rig_path,
        };
        source.observe(&view).unwrap();
    }
    let online = source.online_calibration().unwrap();
    println!("{:#?}", online.updates);
    assert_eq!(online.updates.iter().map(|u| u.frame).collect::<Vec<_>>(), vec![0, 3, 6]);
    // The first update has only its own frame, the second frames 0..=3, the third the six
    // frames 1..=6.
    assert_eq!(online.updates.iter().map(|u| u.views).collect::<Vec<_>>(), vec![Some(3), Some(12), Some(18)], "{:?}", online.updates);
    assert!(online.updates.iter().all(|u| u.error.is_none()), "{:?}", online.updates);
    let after = online_calib::pose_errors(online.current(), &truth);
    println!("start {before:?}\nend {after:?}");
    // report.json's summary says the same.
    let summary = online.summary();
    assert_eq!((summary.source.as_str(), summary.updates.len()), ("online", 3));
    assert_eq!((summary.error_initial, summary.error_final), (Some(before), Some(after)));
    assert!(after.relative_rotation_deg < 0.5 * before.relative_rotation_deg, "{before:?} -> {after:?}");
    assert!(after.relative_translation_m < 0.5 * before.relative_translation_m, "{before:?} -> {after:?}");
    assert!(after.normal_deg < 0.5 * before.normal_deg, "{before:?} -> {after:?}");
}

/// The pooled check behind `scenarios/tests/calibrate_cli`'s bars, run by hand (`cargo
/// test -p e2e-tests --test online_calibration -- --ignored --nocapture`, ~2 min): 40
/// two-timestep windows of the default scenario as rendered (rough, crowned beds 1-20,
/// frames at 0 s and 1.2 s), priors 1 deg / 10 mm off. Every window's relative
/// rotation and translation end below half the prior's, its ground normal below 0.75x
/// (on a rough bed the best plane through the soil in view is not z = 0, so the normal
/// keeps a floor); it prints the pooled means, the figures to compare before and after
/// a change to the renderer or the calibration.
#[test]
#[ignore = "pooled measurement, ~2 min; run by hand"]
fn two_timestep_calibration_pooled_over_rough_beds() {
    let mut sums = [0.0; 4];
    let mut worst = [0.0f64; 3];
    let mut windows = 0;
    for seed in 1..=20u64 {
        let mut sc = scenarios::Scenario::load(&root().join("scenarios/default.toml")).unwrap();
        sc.run.seed = seed;
        let dt = 1.0 / f64::from(sc.run.camera_rate_hz);
        for t0 in [0.0, 1.2] {
            let (nominal, shots) = render(&sc, &[t0, t0 + dt]);
            let cfg = OnlineCalibConfig { baseline_m: Some(baseline_m(&nominal)), ..OnlineCalibConfig::default() };
            let last = shots.last().unwrap();
            let prior = online_calib::perturb(&last.truth, PRIOR_ANGLE_RAD, PRIOR_SHIFT_M, 3 + seed).unwrap();
            let before = online_calib::pose_errors(&prior, &last.truth);
            let frames: Vec<[&GrayImage; 3]> = shots.iter().map(|s| [&s.images[0], &s.images[1], &s.images[2]]).collect();
            let (est, report) = online_calib::calibrate_sequence(&frames, &prior, &cfg).unwrap();
            let e = online_calib::pose_errors(&est, &last.truth);
            print(&format!("bed {seed} from t = {t0:.1} s"), &before, &e, &report);
            let ratios = [
                e.relative_rotation_deg / before.relative_rotation_deg,
                e.relative_translation_m / before.relative_translation_m,
                e.normal_deg / before.normal_deg,
            ];
            for (w, r) in worst.iter_mut().zip(ratios) {
                *w = w.max(r);
            }
            for (s, v) in sums.iter_mut().zip([e.relative_rotation_deg, e.relative_translation_m * 1e3, e.height_m * 1e3, e.normal_deg]) {
                *s += v;
            }
            windows += 1;
        }
    }
    let n = f64::from(windows);
    println!(
        "{windows} windows: mean rotation {:.4} deg, translation {:.3} mm, height {:.3} mm, normal {:.4} deg; worst after/prior: rotation {:.3}, translation {:.3}, normal {:.3}",
        sums[0] / n,
        sums[1] / n,
        sums[2] / n,
        sums[3] / n,
        worst[0],
        worst[1],
        worst[2]
    );
    assert!(worst[0] < 0.5 && worst[1] < 0.5 && worst[2] < 0.75, "{worst:?}");
}
