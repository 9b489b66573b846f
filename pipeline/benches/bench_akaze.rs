//! Criterion benchmark of AKAZE detection + description (pipeline::akaze) at 1024x768 and
//! 2048x1536, default configuration (200 strongest keypoints).
//!
//! `CARGO_TARGET_DIR=/work/target-akaze cargo bench -p pipeline --bench bench_akaze`
//! The input is a texture of random elliptical Gaussian blobs (seeded; clods of 2–8 mm on
//! 1.0 m x 0.75 m of ground, the same scene at both resolutions), or, with `AKAZE_BENCH_IMAGE=<png>`, that image
//! resized to each resolution (e.g. a rendered camera image after CLAHE, as written by
//! `benches/akaze_compare.py`). `benches/akaze_compare.py` times OpenCV on the same kind of input.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use image::GrayImage;
use pipeline::akaze::{AkazeConfig, detect_and_describe};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// Width of the imaged ground (m) at every resolution.
const SCENE_WIDTH_M: f64 = 1.0;
/// Blobs on the scene.
const BLOBS: usize = 3000;

fn input(width: u32, height: u32) -> GrayImage {
    if let Ok(path) = std::env::var("AKAZE_BENCH_IMAGE") {
        let img = image::open(&path).unwrap_or_else(|e| panic!("{path}: {e}")).to_luma8();
        return image::imageops::resize(&img, width, height, image::imageops::FilterType::Triangle);
    }
    let px_per_m = f64::from(width) / SCENE_WIDTH_M;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut acc = vec![0.45f64; (width * height) as usize];
    for _ in 0..BLOBS {
        let (cx, cy) = (rng.random_range(0.0..SCENE_WIDTH_M) * px_per_m, rng.random_range(0.0..0.75 * SCENE_WIDTH_M) * px_per_m);
        let (sa, sb) = (rng.random_range(0.003..0.008) * px_per_m, rng.random_range(0.002..0.004) * px_per_m);
        let (sn, cs) = rng.random_range(0.0..std::f64::consts::PI).sin_cos();
        let amp = rng.random_range(0.1..0.35) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let r = 4.0 * sa;
        let (x0, x1) = ((cx - r).max(0.0) as u32, ((cx + r) as u32).min(width - 1));
        let (y0, y1) = ((cy - r).max(0.0) as u32, ((cy + r) as u32).min(height - 1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (f64::from(x) - cx, f64::from(y) - cy);
                let (u, v) = ((cs * dx + sn * dy) / sa, (-sn * dx + cs * dy) / sb);
                acc[(y * width + x) as usize] += amp * (-0.5 * (u * u + v * v)).exp();
            }
        }
    }
    GrayImage::from_raw(width, height, acc.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0) as u8).collect()).unwrap()
}

fn bench_akaze(c: &mut Criterion) {
    let cfg = AkazeConfig::default();
    let mut group = c.benchmark_group("akaze");
    group.sample_size(10);
    for (w, h) in [(1024u32, 768u32), (2048, 1536)] {
        let img = input(w, h);
        let (kps, _) = detect_and_describe(&img, &cfg).unwrap();
        eprintln!("{w}x{h}: {} keypoints (of at most {})", kps.len(), cfg.max_keypoints);
        group.bench_function(format!("detect_and_describe_{w}x{h}"), |b| b.iter(|| black_box(detect_and_describe(&img, &cfg).unwrap())));
    }
    group.finish();
}

criterion_group!(benches, bench_akaze);
criterion_main!(benches);
