//! Criterion benchmark of one online calibration update (pipeline::online_calib, three
//! views) at 1024x768 and 2048x1536: the whole update (`calibrate`: CLAHE, AKAZE, guided
//! matching, essential matrices, tracks, bundle adjustment, scale, ground plane) and its
//! two halves (`correspondences`; `calibrate_from_matches`, the geometry from step 3 on).
//!
//! `cargo bench -p pipeline --bench bench_online_calib`
//!
//! Input: the nominal rig (`Calibration::nominal`) looking at a textured ground plane: a
//! seeded raster of dark and bright soil grains (1 mm texels, 2–8 mm grains) on z = 0,
//! ray-cast into each camera with bilinear sampling; the prior is the truth perturbed by
//! 1 deg and 10 mm per camera. With `CALIB_BENCH_FRAME=<dir>` and
//! `CALIB_BENCH_PRIOR=<calibration.toml>` the three images `<dir>/cam{0,1,2}.png` (e.g. a
//! frame of `harvest-twin render`) and that prior are used instead, at their own size.
//!
//! Then six consecutive timesteps (the closed loop's default) at 1024x768, the rig 33 mm
//! further along x at each: `calibrate_sequence`, one rig adjustment over 18 views.
//!
//! Measured on 2 cores, quiet machine (two runs): 1024x768 calibrate 392–434 ms
//! (correspondences 335–428 ms, calibrate_from_matches 14.5 ms; 2000 features per image,
//! 688 tracks); 2048x1536 calibrate 1.18–1.32 s (calibrate_from_matches 16–17 ms); six
//! timesteps at 1024x768 3.1 s (about 1.5 s of it CLAHE + AKAZE of the 18 images, 0.3 s
//! the photometric refinement, the rest the two rig adjustments of ~6200 tracks).
//!
//! After the AKAZE, refinement and rig-adjustment speed-ups (docs/performance.md), on a
//! busier day, the old and the new binary run back to back twice: calibrate 1024x768
//! 573/479 ms -> 398/395 ms, 2048x1536 1.48/1.78 s -> 1.35/1.38 s, six timesteps
//! 5.73/6.24 s -> 3.85/3.65 s. Of a new six-timestep update (one run, 4.3 s): CLAHE +
//! AKAZE 2.2 s, matching and tracks 0.3 s, photometric refinement 1.15 s, the six rig
//! adjustments 0.64 s (2.17 s before).
//! CLAHE + AKAZE is the cost: with the calibration's settings (threshold 0.0002, 2000
//! keypoints) one 1024x768 image takes ~200 ms of one core (scale space ~120 ms, extrema
//! ~18 ms, orientation and description ~65 ms; bench_akaze's default 200 keypoints cost
//! less to describe). The
//! geometry of one timestep, what the thesis's 0.053 s measured, is within the 50 ms goal,
//! the whole update is not.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use image::GrayImage;
use nalgebra::Vector3;
use pipeline::calib::Calibration;
use pipeline::online_calib::{self, OnlineCalibConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// Ground texture extent (m) and resolution (texels per metre).
const GROUND_X_M: [f64; 2] = [-0.3, 1.5];
const GROUND_Y_M: [f64; 2] = [-1.0, 1.0];
const TEXELS_PER_M: f64 = 1000.0;
const GRAINS_PER_M2: f64 = 6000.0;

struct Ground {
    w: usize,
    h: usize,
    texels: Vec<f32>,
}

impl Ground {
    fn new() -> Self {
        let w = ((GROUND_X_M[1] - GROUND_X_M[0]) * TEXELS_PER_M) as usize;
        let h = ((GROUND_Y_M[1] - GROUND_Y_M[0]) * TEXELS_PER_M) as usize;
        let mut texels = vec![0.4f32; w * h];
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = (GRAINS_PER_M2 * (GROUND_X_M[1] - GROUND_X_M[0]) * (GROUND_Y_M[1] - GROUND_Y_M[0])) as usize;
        for _ in 0..n {
            let (cx, cy) = (rng.random_range(0.0..w as f64), rng.random_range(0.0..h as f64));
            let s = rng.random_range(1.0..4.0) * TEXELS_PER_M / 1000.0;
            let amp = rng.random_range(0.1..0.35) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let r = 3.0 * s;
            let (x0, x1) = ((cx - r).max(0.0) as usize, ((cx + r) as usize).min(w - 1));
            let (y0, y1) = ((cy - r).max(0.0) as usize, ((cy + r) as usize).min(h - 1));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                    texels[y * w + x] += (amp * (-(dx * dx + dy * dy) / (2.0 * s * s)).exp()) as f32;
                }
            }
        }
        Self { w, h, texels }
    }

    fn sample(&self, x_m: f64, y_m: f64) -> f32 {
        let u = (x_m - GROUND_X_M[0]) * TEXELS_PER_M;
        let v = (y_m - GROUND_Y_M[0]) * TEXELS_PER_M;
        if u < 0.0 || v < 0.0 || u >= (self.w - 1) as f64 || v >= (self.h - 1) as f64 {
            return 0.4;
        }
        let (i, j) = (u as usize, v as usize);
        let (fu, fv) = ((u - i as f64) as f32, (v - j as f64) as f32);
        let t = |a: usize, b: usize| self.texels[b * self.w + a];
        (t(i, j) * (1.0 - fu) + t(i + 1, j) * fu) * (1.0 - fv) + (t(i, j + 1) * (1.0 - fu) + t(i + 1, j + 1) * fu) * fv
    }
}

/// The ground seen by each camera of `calib` (pinhole: the nominal rig has no distortion).
fn views(calib: &Calibration, ground: &Ground) -> Vec<GrayImage> {
    calib
        .cameras
        .iter()
        .map(|cam| {
            let k_inv = cam.k.try_inverse().unwrap();
            let r = cam.rig_from_camera.fixed_view::<3, 3>(0, 0).into_owned();
            let c = cam.centre_m();
            GrayImage::from_fn(cam.width, cam.height, |x, y| {
                let d = r * (k_inv * Vector3::new(f64::from(x), f64::from(y), 1.0));
                let v = if d.z < -1e-9 {
                    let p = c + d * (-c.z / d.z);
                    ground.sample(p.x, p.y)
                } else {
                    0.4
                };
                image::Luma([(v.clamp(0.0, 1.0) * 255.0) as u8])
            })
        })
        .collect()
}

fn inputs(width: u32, height: u32) -> (Vec<GrayImage>, Calibration) {
    let truth = Calibration::nominal(width, height).unwrap();
    let prior = online_calib::perturb(&truth, 1f64.to_radians(), 0.01, 3).unwrap();
    (views(&truth, &Ground::new()), prior)
}

fn bench_online_calib(c: &mut Criterion) {
    let mut cases: Vec<(String, Vec<GrayImage>, Calibration)> = Vec::new();
    if let (Ok(dir), Ok(prior)) = (std::env::var("CALIB_BENCH_FRAME"), std::env::var("CALIB_BENCH_PRIOR")) {
        let imgs = (0..3).map(|i| image::open(format!("{dir}/cam{i}.png")).unwrap().to_luma8()).collect::<Vec<_>>();
        let prior = Calibration::from_file(std::path::Path::new(&prior)).unwrap();
        cases.push((format!("{}x{}_rendered", imgs[0].width(), imgs[0].height()), imgs, prior));
    } else {
        for (w, h) in [(1024u32, 768u32), (2048, 1536)] {
            let (imgs, prior) = inputs(w, h);
            cases.push((format!("{w}x{h}"), imgs, prior));
        }
    }
    let mut group = c.benchmark_group("online_calib");
    group.sample_size(10);
    for (name, imgs, prior) in &cases {
        let cfg = OnlineCalibConfig {
            baseline_m: Some((prior.cameras[2].centre_m() - prior.cameras[0].centre_m()).norm()),
            ..OnlineCalibConfig::default()
        };
        let refs = [&imgs[0], &imgs[1], &imgs[2]];
        let (_, report) = online_calib::calibrate(refs, prior, &cfg).unwrap();
        eprintln!(
            "{name}: features {:?}, matches {:?}, {} tracks, {} residuals, RMSE {:.3} -> {:.3} px",
            report.features_per_image,
            report.matches_per_pair,
            report.tracks,
            report.residuals,
            report.rmse_initial_px,
            report.rmse_final_px
        );
        let corr = online_calib::correspondences(refs, prior, &cfg).unwrap();
        group.bench_function(format!("calibrate_{name}"), |b| b.iter(|| black_box(online_calib::calibrate(refs, prior, &cfg).unwrap())));
        group.bench_function(format!("correspondences_{name}"), |b| {
            b.iter(|| black_box(online_calib::correspondences(refs, prior, &cfg).unwrap()));
        });
        group.bench_function(format!("calibrate_from_matches_{name}"), |b| {
            b.iter(|| black_box(online_calib::calibrate_from_matches(&corr.px, &corr.matches, prior, &cfg).unwrap()));
        });
    }
    // Six consecutive timesteps (the closed loop's default): the rig 33 mm further along x
    // at each (1 m/s at 30 Hz), one rig adjustment over the 18 views.
    let truth = Calibration::nominal(1024, 768).unwrap();
    let prior = online_calib::perturb(&truth, 1f64.to_radians(), 0.01, 3).unwrap();
    let ground = Ground::new();
    let frames: Vec<Vec<GrayImage>> = (0..6)
        .map(|k| {
            let mut moved = truth.clone();
            for cam in &mut moved.cameras {
                cam.rig_from_camera[(0, 3)] += 0.033 * f64::from(k);
            }
            views(&moved, &ground)
        })
        .collect();
    let refs: Vec<[&GrayImage; 3]> = frames.iter().map(|f| [&f[0], &f[1], &f[2]]).collect();
    let cfg = OnlineCalibConfig {
        baseline_m: Some((prior.cameras[2].centre_m() - prior.cameras[0].centre_m()).norm()),
        ..OnlineCalibConfig::default()
    };
    let (_, report) = online_calib::calibrate_sequence(&refs, &prior, &cfg).unwrap();
    eprintln!(
        "1024x768, 6 timesteps: {} views, {} tracks, {} residuals, RMSE {:.3} -> {:.3} px",
        report.views, report.tracks, report.residuals, report.rmse_initial_px, report.rmse_final_px
    );
    group.bench_function("calibrate_sequence_6_timesteps_1024x768", |b| {
        b.iter(|| black_box(online_calib::calibrate_sequence(&refs, &prior, &cfg).unwrap()));
    });
    group.finish();
}

criterion_group!(benches, bench_online_calib);
criterion_main!(benches);
