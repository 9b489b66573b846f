//! AKAZE against independent truths: a rendered texture and its exactly re-rendered
//! similarity transform (rotation + sub-pixel shift, and a 1.5x zoom) for repeatability,
//! orientation and matching; the FED closed form; a single blob's centre; degenerate input.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use image::GrayImage;
use pipeline::akaze::fed::{TAU_MAX, fed_cycle_for_time, fed_step_sizes};
use pipeline::akaze::{AkazeConfig, AkazeError, Descriptor, Keypoint, MIN_IMAGE_SIDE_PX, detect_and_describe, hamming};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f32::consts::PI;

const W: u32 = 480;
const H: u32 = 360;

/// An elliptical Gaussian blob: centre (px), sigmas along its axes (px), axis angle (rad),
/// amplitude (intensity in [0, 1] units). Elongated, so that its gradients have a dominant
/// direction.
#[derive(Clone, Copy)]
struct Blob {
    x: f32,
    y: f32,
    sigma: f32,
    sigma_minor: f32,
    axis_rad: f32,
    amp: f32,
}

/// Random blobs over an area larger than the image, so that the transformed image is
/// textured everywhere too.
fn blobs(seed: u64) -> Vec<Blob> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..700)
        .map(|_| Blob {
            x: rng.random_range(-250.0..W as f32 + 250.0),
            y: rng.random_range(-250.0..H as f32 + 250.0),
            sigma: rng.random_range(3.0..8.0),
            sigma_minor: rng.random_range(1.5..3.0),
            axis_rad: rng.random_range(0.0..PI),
            amp: rng.random_range(0.15..0.45) * if rng.random_bool(0.5) { 1.0 } else { -1.0 },
        })
        .collect()
}

/// p_B = s R(theta) (p_A - c) + c + t, c the image centre (pixel centres at integers).
#[derive(Clone, Copy)]
struct Similarity {
    scale: f32,
    theta_rad: f32,
    shift_px: [f32; 2],
}

impl Similarity {
    fn centre() -> [f32; 2] {
        [(W as f32 - 1.0) / 2.0, (H as f32 - 1.0) / 2.0]
    }
    fn apply(&self, x: f32, y: f32) -> [f32; 2] {
        let [cx, cy] = Self::centre();
        let (s, c) = self.theta_rad.sin_cos();
        let (dx, dy) = (x - cx, y - cy);
        [self.scale * (c * dx - s * dy) + cx + self.shift_px[0], self.scale * (s * dx + c * dy) + cy + self.shift_px[1]]
    }
}

/// Renders the blobs after the similarity: a Gaussian stays a Gaussian, centre mapped and
/// sigma scaled, so the transformed image is exact (no resampling).
fn render(blobs: &[Blob], t: &Similarity) -> GrayImage {
    let mut acc = vec![0.5f32; (W * H) as usize];
    for b in blobs {
        let [bx, by] = t.apply(b.x, b.y);
        let (sa, sb) = (b.sigma * t.scale, b.sigma_minor * t.scale);
        let (sn, cs) = (b.axis_rad + t.theta_rad).sin_cos();
        let r = 4.0 * sa;
        let (x0, x1) = ((bx - r).floor().max(0.0) as i32, (bx + r).ceil().min(W as f32 - 1.0) as i32);
        let (y0, y1) = ((by - r).floor().max(0.0) as i32, (by + r).ceil().min(H as f32 - 1.0) as i32);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f32 - bx, y as f32 - by);
                let (u, v) = ((cs * dx + sn * dy) / sa, (-sn * dx + cs * dy) / sb);
                acc[(y as u32 * W + x as u32) as usize] += b.amp * (-0.5 * (u * u + v * v)).exp();
            }
        }
    }
    GrayImage::from_raw(W, H, acc.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect()).unwrap()
}

fn wrap_angle(a: f32) -> f32 {
    let mut d = a % (2.0 * PI);
    if d > PI {
        d -= 2.0 * PI;
    }
    if d < -PI {
        d += 2.0 * PI;
    }
    d
}

struct Figures {
    repeatability: f64,
    orientation_ok: f64,
    median_angle_err_deg: f32,
    match_correct: f64,
    matches: usize,
    considered: usize,
}

fn evaluate(t: &Similarity, cfg: &AkazeConfig) -> Figures {
    let bl = blobs(20_240_531);
    let a = render(&bl, &Similarity { scale: 1.0, theta_rad: 0.0, shift_px: [0.0, 0.0] });
    let b = render(&bl, t);
    if let Ok(dir) = std::env::var("AKAZE_DEBUG") {
        a.save(format!("{dir}/a.png")).unwrap();
        b.save(format!("{dir}/b_{}.png", t.scale)).unwrap();
    }
    let (ka, da) = detect_and_describe(&a, cfg).unwrap();
    let (kb, db) = detect_and_describe(&b, cfg).unwrap();
    let margin = 30.0;
    let inside = |p: [f32; 2]| p[0] > margin && p[1] > margin && p[0] < W as f32 - margin && p[1] < H as f32 - margin;
    let dist = |p: [f32; 2], k: &Keypoint| ((p[0] - k.x_px).powi(2) + (p[1] - k.y_px).powi(2)).sqrt();
    let (mut considered, mut repeated, mut orient_ok) = (0usize, 0usize, 0usize);
    let mut angle_err_deg = Vec::new();
    for k in &ka {
        let p = t.apply(k.x_px, k.y_px);
        if !inside(p) {
            continue;
        }
        considered += 1;
        let nearest = kb.iter().min_by(|x, y| dist(p, x).total_cmp(&dist(p, y)));
        if let Some(n) = nearest.filter(|n| dist(p, n) <= 1.5) {
            repeated += 1;
            let err = wrap_angle(n.angle_rad - k.angle_rad - t.theta_rad).abs();
            angle_err_deg.push(err.to_degrees());
            if err <= 10f32.to_radians() {
                orient_ok += 1;
            }
        }
    }
    angle_err_deg.sort_by(f32::total_cmp);
    // Brute-force matching A -> B with Lowe's ratio test.
    let (mut matches, mut correct) = (0usize, 0usize);
    for (k, d) in ka.iter().zip(&da) {
        let mut best = (u32::MAX, u32::MAX, 0usize);
        for (j, e) in db.iter().enumerate() {
            let h = hamming(d, e);
            if h < best.0 {
                best = (h, best.0, j);
            } else if h < best.1 {
                best.1 = h;
            }
        }
        if (best.0 as f32) < 0.8 * best.1 as f32 {
            matches += 1;
            if dist(t.apply(k.x_px, k.y_px), &kb[best.2]) <= 2.0 {
                correct += 1;
            }
        }
    }
    let f = Figures {
        repeatability: repeated as f64 / considered.max(1) as f64,
        orientation_ok: orient_ok as f64 / repeated.max(1) as f64,
        median_angle_err_deg: angle_err_deg.get(angle_err_deg.len() / 2).copied().unwrap_or(f32::INFINITY),
        match_correct: correct as f64 / matches.max(1) as f64,
        matches,
        considered,
    };
    eprintln!(
        "keypoints A {} B {}; considered {}; repeatability {:.3}; orientation within 10 deg {:.3}, median error {:.1} deg; matches {} correct {:.3}",
        ka.len(),
        kb.len(),
        f.considered,
        f.repeatability,
        f.orientation_ok,
        f.median_angle_err_deg,
        f.matches,
        f.match_correct
    );
    f
}

/// SURF-style orientation over 42 slices is coarse and multimodal on blob texture: OpenCV
/// 4.14's AKAZE on the same image pairs (`AKAZE_DEBUG=<dir>` writes them) has 56 % (rotation)
/// and 59 % (zoom) of the re-detected keypoints within 10 deg, median error 7.6 and 7.0 deg.
/// So the median error is held to 10 deg, and at least half within 10 deg.
fn assert_orientation(f: &Figures) {
    assert!(f.median_angle_err_deg <= 10.0, "median orientation error {} deg", f.median_angle_err_deg);
    assert!(f.orientation_ok >= 0.5, "orientation within 10 deg for {}", f.orientation_ok);
}

#[test]
fn rotation_30_deg_and_subpixel_shift_keeps_keypoints_orientations_and_matches() {
    let t = Similarity { scale: 1.0, theta_rad: 30f32.to_radians(), shift_px: [0.37, -0.58] };
    let f = evaluate(&t, &AkazeConfig::default());
    assert!(f.considered >= 100, "{} keypoints to compare", f.considered);
    assert!(f.repeatability >= 0.6, "repeatability {}", f.repeatability);
    assert_orientation(&f);
    assert!(f.matches >= 60 && f.match_correct >= 0.7, "{} matches, {} correct", f.matches, f.match_correct);
}

#[test]
fn zoom_1_5x_keeps_keypoints_and_matches() {
    let t = Similarity { scale: 1.5, theta_rad: 0.0, shift_px: [0.25, 0.4] };
    let f = evaluate(&t, &AkazeConfig::default());
    assert!(f.considered >= 50, "{} keypoints to compare", f.considered);
    assert!(f.repeatability >= 0.6, "repeatability {}", f.repeatability);
    assert_orientation(&f);
    assert!(f.matches >= 30 && f.match_correct >= 0.7, "{} matches, {} correct", f.matches, f.match_correct);
}

#[test]
fn fed_steps_follow_the_closed_form_and_sum_to_the_cycle_time() {
    for n in [1usize, 2, 3, 5, 8, 13] {
        let tau = fed_step_sizes(n, TAU_MAX, 1.0);
        for (i, t) in tau.iter().enumerate() {
            let c = (std::f64::consts::PI * (2 * i + 1) as f64 / (4 * n + 2) as f64).cos();
            let closed = f64::from(TAU_MAX) / (2.0 * c * c);
            assert!((f64::from(*t) - closed).abs() < 1e-6 * closed, "n={n} i={i}: {t} vs {closed}");
        }
        // theta_n = tau_max (n² + n) / 3 (BMVC 2013 §3).
        let sum: f64 = tau.iter().map(|&t| f64::from(t)).sum();
        let theta = f64::from(TAU_MAX) * (n * n + n) as f64 / 3.0;
        assert!((sum - theta).abs() < 1e-5 * theta, "n={n}: {sum} vs {theta}");
    }
    // A cycle for a given time: fewest steps with theta_n >= T, shrunk to end at T exactly.
    for time in [0.53f32, 2.1, 8.5, 33.0] {
        let tau = fed_cycle_for_time(time, TAU_MAX);
        let n = tau.len();
        assert!(TAU_MAX * (n * n + n) as f32 / 3.0 >= time && TAU_MAX * ((n - 1) * (n - 1) + n - 1) as f32 / 3.0 < time);
        assert!((tau.iter().sum::<f32>() - time).abs() < 1e-4 * time);
    }
    assert!(fed_cycle_for_time(0.0, TAU_MAX).is_empty());
}

#[test]
fn a_single_blob_is_found_at_its_subpixel_centre() {
    let bl = [Blob { x: 100.3, y: 80.6, sigma: 4.0, sigma_minor: 4.0, axis_rad: 0.0, amp: 0.4 }];
    let t = Similarity { scale: 1.0, theta_rad: 0.0, shift_px: [0.0, 0.0] };
    let img = render(&bl, &t);
    let (k, d) = detect_and_describe(&img, &AkazeConfig::default()).unwrap();
    assert_eq!(k.len(), d.len());
    let best = k.first().unwrap();
    let err = ((best.x_px - 100.3).powi(2) + (best.y_px - 80.6).powi(2)).sqrt();
    assert!(err < 0.25, "strongest keypoint at ({}, {}), {err} px from the centre", best.x_px, best.y_px);
}

#[test]
fn blank_and_tiny_images_give_no_keypoints_or_a_typed_error() {
    for v in [0u8, 128, 255] {
        let img = GrayImage::from_pixel(320, 240, image::Luma([v]));
        let (k, d): (Vec<Keypoint>, Vec<Descriptor>) = detect_and_describe(&img, &AkazeConfig::default()).unwrap();
        assert!(k.is_empty() && d.is_empty(), "{} keypoints on a uniform {v} image", k.len());
    }
    for (w, h) in [(0, 0), (MIN_IMAGE_SIDE_PX - 1, 200), (200, 10)] {
        let img = GrayImage::new(w, h);
        let err = detect_and_describe(&img, &AkazeConfig::default()).unwrap_err();
        assert_eq!(err, AkazeError::ImageTooSmall { width_px: w, height_px: h, min_px: MIN_IMAGE_SIDE_PX });
    }
    // The smallest accepted image, with structure, runs and stays finite.
    let img = GrayImage::from_fn(MIN_IMAGE_SIDE_PX, MIN_IMAGE_SIDE_PX, |x, y| image::Luma([((x * 37 + y * 91) % 256) as u8]));
    let (k, _) = detect_and_describe(&img, &AkazeConfig::default()).unwrap();
    assert!(k.iter().all(|k| k.x_px.is_finite() && k.y_px.is_finite() && k.angle_rad.is_finite() && k.response.is_finite()));
}

#[test]
fn max_keypoints_keeps_the_strongest() {
    let bl = blobs(7);
    let img = render(&bl, &Similarity { scale: 1.0, theta_rad: 0.0, shift_px: [0.0, 0.0] });
    let (all, _) = detect_and_describe(&img, &AkazeConfig { max_keypoints: 0, ..AkazeConfig::default() }).unwrap();
    let (top, desc) = detect_and_describe(&img, &AkazeConfig { max_keypoints: 25, ..AkazeConfig::default() }).unwrap();
    assert!(all.len() > 25);
    assert_eq!((top.len(), desc.len()), (25, 25));
    assert_eq!(&all[..25], &top[..]);
    assert!(all.windows(2).all(|w| w[0].response >= w[1].response));
    assert!(all.iter().all(|k| k.response > 0.001));
}

#[test]
fn results_are_identical_for_one_and_two_threads() {
    let img = render(&blobs(3), &Similarity { scale: 1.0, theta_rad: 0.2, shift_px: [0.0, 0.0] });
    let cfg = AkazeConfig { max_keypoints: 0, ..AkazeConfig::default() };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| detect_and_describe(&img, &cfg).unwrap())
    };
    let (k1, d1) = run(1);
    let (k2, d2) = run(2);
    assert!(!k1.is_empty());
    assert_eq!(k1.len(), k2.len());
    for (a, b) in k1.iter().zip(&k2) {
        assert_eq!(
            (a.x_px.to_bits(), a.y_px.to_bits(), a.angle_rad.to_bits(), a.response.to_bits()),
            (b.x_px.to_bits(), b.y_px.to_bits(), b.angle_rad.to_bits(), b.response.to_bits())
        );
    }
    assert_eq!(d1, d2);
}
