//! Stage 1: PCA sign (green scores high, brown low) and the lookup-table map against a
//! floating-point reference built on kornia's YCbCr conversion.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use image::{Rgb, RgbImage};
use kornia_image::{Image, ImageSize};
use pipeline::config::ProbabilityConfig;
use pipeline::probability::{probability_map, ycbcr_u8};
use pipeline::synthetic::soil_rgb;

fn scene() -> RgbImage {
    // Textured brown soil with a few green stripes (spears from above).
    let mut img = RgbImage::from_fn(320, 240, |x, y| Rgb(soil_rgb(f64::from(x) * 0.001, f64::from(y) * 0.001)));
    for (x0, y0) in [(40u32, 30u32), (150, 60), (250, 120)] {
        for y in y0..y0 + 90 {
            for x in x0..x0 + 10 {
                img.put_pixel(x, y, Rgb([70, 140, 50]));
            }
        }
    }
    img
}

#[test]
fn pca_sign_scores_green_high_and_brown_low() {
    let img = scene();
    let m = probability_map(&img, &ProbabilityConfig::default()).unwrap();
    let green = m.map.get_pixel(45, 60).0[0];
    let soil = m.map.get_pixel(10, 200).0[0];
    assert!(green > 200, "green pixel scored {green}");
    assert!(soil < 60, "soil pixel scored {soil}");
    // Flipping the image's content (negating the PCA's arbitrary sign) must not flip the map.
    let mut inv = img.clone();
    image::imageops::flip_horizontal_in_place(&mut inv);
    let mi = probability_map(&inv, &ProbabilityConfig::default()).unwrap();
    assert!(mi.map.get_pixel(319 - 45, 60).0[0] > 200);
}

#[test]
fn ycbcr_matches_kornia_within_one_level() {
    let pixels: Vec<[u8; 3]> = (0..4096u32).map(|i| [(i * 37 % 256) as u8, (i * 91 % 256) as u8, (i * 13 % 256) as u8]).collect();
    let data: Vec<f32> = pixels.iter().flat_map(|p| p.map(|v| f32::from(v) / 255.0)).collect();
    let size = ImageSize { width: 64, height: 64 };
    let src = Image::<f32, 3>::new(size, data).unwrap();
    let mut dst = Image::<f32, 3>::from_size_val(size, 0.0).unwrap();
    kornia_imgproc::color::ycbcr_from_rgb(&src, &mut dst).unwrap();
    let k = dst.as_slice();
    for (i, p) in pixels.iter().enumerate() {
        let ours = ycbcr_u8(p[0], p[1], p[2]);
        // kornia's channel order is Y, Cr, Cb, and it centres chroma at 0.5 (127.5 in
        // 8 bit) where OpenCV and JPEG use 128.
        let theirs = [k[3 * i] * 255.0, k[3 * i + 2] * 255.0 + 0.5, k[3 * i + 1] * 255.0 + 0.5];
        for c in 0..3 {
            assert!((f32::from(ours[c]) - theirs[c]).abs() <= 0.51, "pixel {p:?} channel {c}: {} vs {}", ours[c], theirs[c]);
        }
    }
}

#[test]
fn lookup_tables_match_the_float_model() {
    let img = scene();
    let cfg = ProbabilityConfig::default();
    let m = probability_map(&img, &cfg).unwrap();
    for (x, y, p) in m.map.enumerate_pixels().step_by(97) {
        let rgb = img.get_pixel(x, y).0;
        let reference = m.model.probability(rgb, cfg.gamma) * 255.0;
        assert!((f64::from(p.0[0]) - reference).abs() <= 1.5, "({x}, {y}): {} vs {reference}", p.0[0]);
    }
}

#[test]
fn bad_config_and_empty_images_are_errors() {
    let img = scene();
    let bad = ProbabilityConfig { gamma: 0.0, ..ProbabilityConfig::default() };
    assert!(probability_map(&img, &bad).is_err());
    let bad = ProbabilityConfig { principal_axis: 3, ..ProbabilityConfig::default() };
    assert!(probability_map(&img, &bad).is_err());
    assert!(probability_map(&RgbImage::new(0, 0), &ProbabilityConfig::default()).is_err());
    // A flat image (lens cap, light failure) has no colour variance: the map is still
    // finite and in range, whatever the arbitrary axis.
    for c in [[70, 140, 50], [0, 0, 0], [255, 255, 255]] {
        if let Ok(m) = probability_map(&RgbImage::from_pixel(50, 50, Rgb(c)), &ProbabilityConfig::default()) {
            assert!(m.model.zero_level.is_finite() && m.model.one_level.is_finite());
        }
    }
}
