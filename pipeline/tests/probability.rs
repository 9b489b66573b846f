//! Stage 1: PCA sign (green scores high, brown low) and the lookup-table map against a
//! floating-point reference built on kornia's YCbCr conversion.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use image::{Rgb, RgbImage};
use kornia_image::{Image, ImageSize};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use pipeline::config::ProbabilityConfig;
use pipeline::probability::{ColourModel, ProbabilityError, gamma_ycbcr, probability_map, ycbcr_image, ycbcr_planes, ycbcr_u8};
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

/// The raw principal axis of `img`'s colour sample as the eigen solver returns it, before
/// any sign orientation, and whether that raw axis scores the plant reference below the
/// median colour (so that the model must flip it). Written out here from the stage's
/// definition (strided sample, gamma-corrected YCbCr, covariance, axes by variance).
fn raw_axis_needs_flip(img: &RgbImage, cfg: &ProbabilityConfig) -> (Vector3<f64>, bool) {
    let mut colours = Vec::new();
    for y in (0..img.height()).step_by(cfg.pca_sample_stride_px) {
        for x in (0..img.width()).step_by(cfg.pca_sample_stride_px) {
            colours.push(gamma_ycbcr(img.get_pixel(x, y).0, cfg.gamma));
        }
    }
    let n = colours.len() as f64;
    let mean = colours.iter().sum::<Vector3<f64>>() / n;
    let cov = colours.iter().fold(Matrix3::zeros(), |acc, c| acc + (c - mean) * (c - mean).transpose()) / n;
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let axis: Vector3<f64> = eig.eigenvectors.column(order[cfg.principal_axis]).into_owned();
    let mut proj: Vec<f64> = colours.iter().map(|c| axis.dot(c)).collect();
    proj.sort_by(f64::total_cmp);
    let median = proj[proj.len() / 2];
    (axis, axis.dot(&gamma_ycbcr(cfg.plant_reference_rgb, cfg.gamma)) < median)
}

/// Soil with green stripes of `green` at a soil texture offset: scenes whose colour sample
/// differs enough for the eigen solver to return either sign of the principal axis.
fn striped(offset_m: f64, green: [u8; 3], stripes: u32) -> RgbImage {
    let mut img = RgbImage::from_fn(320, 240, |x, y| Rgb(soil_rgb(offset_m + f64::from(x) * 0.001, f64::from(y) * 0.001)));
    for k in 0..stripes {
        let (x0, y0) = (20 + 60 * k, 30 + 25 * (k % 3));
        for y in y0..y0 + 90 {
            for x in x0..x0 + 10 {
                img.put_pixel(x, y, Rgb(green));
            }
        }
    }
    img
}

#[test]
fn pca_sign_scores_green_high_and_brown_low() {
    let cfg = ProbabilityConfig::default();
    let img = scene();
    let m = probability_map(&img, &cfg).unwrap();
    let green = m.map.get_pixel(45, 60).0[0];
    let soil = m.map.get_pixel(10, 200).0[0];
    assert!(green > 200, "green pixel scored {green}");
    assert!(soil < 60, "soil pixel scored {soil}");
    // Scenes whose raw principal axis comes out with either sign: the map must score
    // green high and soil low in both cases, and the model's axis is the raw one oriented.
    let (mut flipped, mut kept) = (0, 0);
    for (i, green) in [[70u8, 140, 50], [60, 150, 40], [85, 135, 60], [50, 120, 45]].into_iter().enumerate() {
        for stripes in 2..=5 {
            let offset = 0.37 * (i as f64) + 0.11 * f64::from(stripes);
            let img = striped(offset, green, stripes);
            let (raw, flip) = raw_axis_needs_flip(&img, &cfg);
            let m = probability_map(&img, &cfg).unwrap();
            let axis = Vector3::from(m.model.axis);
            let expected = if flip { -raw } else { raw };
            assert!((axis - expected).norm() < 1e-9, "green {green:?}, {stripes} stripes: axis {axis} vs raw {raw} (flip {flip})");
            let g = m.map.get_pixel(25, 75).0[0];
            let s = m.map.get_pixel(319, 239).0[0];
            assert!(g >= s + 60 && s < 60, "green {green:?}, {stripes} stripes (raw axis flipped: {flip}): green {g}, soil {s}");
            if flip { flipped += 1 } else { kept += 1 }
        }
    }
    assert!(flipped > 0 && kept > 0, "the scenes must exercise both signs of the raw axis: {flipped} flipped, {kept} kept");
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
fn block_conversions_equal_the_per_pixel_one() {
    // Widths below, at and off the 16-pixel block, and every 8-bit value in each channel.
    for (w, h) in [(1, 3), (15, 2), (16, 4), (17, 5), (61, 7), (256, 3)] {
        let img = RgbImage::from_fn(w, h, |x, y| {
            let i = y * w + x;
            Rgb([(i * 37 % 256) as u8, (i * 91 % 256 + y) as u8, (i * 13 % 256) as u8])
        });
        assert_block_conversions_are_per_pixel(&img);
    }
}

/// The interleaved and the planar conversion of `img` against [`ycbcr_u8`] pixel by pixel.
fn assert_block_conversions_are_per_pixel(img: &RgbImage) {
    let mut inter = Vec::new();
    ycbcr_image(img, &mut inter);
    let mut planes: [Vec<u8>; 3] = Default::default();
    ycbcr_planes(img.as_raw(), &mut planes);
    for (i, p) in img.pixels().enumerate() {
        let want = ycbcr_u8(p[0], p[1], p[2]);
        assert_eq!(&inter[3 * i..3 * i + 3], &want, "{}x{} pixel {i} {p:?} interleaved", img.width(), img.height());
        assert_eq!([planes[0][i], planes[1][i], planes[2][i]], want, "{}x{} pixel {i} {p:?} planar", img.width(), img.height());
    }
}

#[test]
fn block_conversions_equal_the_per_pixel_one_at_the_extremes() {
    // Every combination of 0, 1, 127, 128, 254, 255 and a lattice of 17 steps in the three
    // channels, where the chroma saturates (Cb of pure blue rounds to 256) and the
    // rounding halves matter, in a row 2 px off the 16-pixel block.
    let levels: Vec<u8> = [0u8, 1, 127, 128, 254, 255].into_iter().chain((0..=255).step_by(17)).collect();
    let mut px = Vec::new();
    for &r in &levels {
        for &g in &levels {
            for &b in &levels {
                px.extend([r, g, b]);
            }
        }
    }
    let n = px.len() / 3;
    let w = 16 * 9 + 2;
    let h = n.div_ceil(w);
    px.resize(3 * w * h, 255);
    let img = RgbImage::from_raw(w as u32, h as u32, px).unwrap();
    assert_block_conversions_are_per_pixel(&img);
    assert_eq!(ycbcr_u8(0, 0, 255)[1], 255, "Cb of pure blue saturates");
}

#[test]
fn span_map_equals_the_per_pixel_map() {
    let img = scene();
    let cfg = ProbabilityConfig::default();
    let crop = (3, 5, img.width() - 7, img.height() - 9);
    let model = ColourModel::fit(&img, crop, &cfg).unwrap();
    let mut full = vec![0u8; (crop.2 * crop.3) as usize];
    model.map_crop(&img, crop, &mut full).unwrap();
    // Spans of every length, some empty, some the whole row.
    let spans: Vec<(u32, u32)> = (0..crop.3).map(|r| ((r * 7) % crop.2, ((r * 7) % crop.2 + r * 13).min(crop.2))).collect();
    let mut part = vec![0u8; full.len()];
    model.map_crop_spans(&img, crop, &spans, &mut part).unwrap();
    for (r, &(s0, s1)) in spans.iter().enumerate() {
        let row = r * crop.2 as usize;
        assert_eq!(&part[row + s0 as usize..row + s1 as usize], &full[row + s0 as usize..row + s1 as usize], "row {r}");
        assert!(part[row..row + s0 as usize].iter().chain(&part[row + s1 as usize..row + crop.2 as usize]).all(|&v| v == 0));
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
    for bad in [
        ProbabilityConfig { gamma: 0.0, ..ProbabilityConfig::default() },
        ProbabilityConfig { gamma: f64::NAN, ..ProbabilityConfig::default() },
        ProbabilityConfig { principal_axis: 3, ..ProbabilityConfig::default() },
        ProbabilityConfig { pca_sample_stride_px: 0, ..ProbabilityConfig::default() },
    ] {
        let e = probability_map(&img, &bad).unwrap_err();
        assert!(matches!(e, ProbabilityError::BadConfig(_)), "{bad:?}: {e}");
    }
    let e = probability_map(&RgbImage::new(0, 0), &ProbabilityConfig::default()).unwrap_err();
    assert!(matches!(e, ProbabilityError::Empty { width: 0, height: 0 }), "{e}");
    // A flat image (lens cap, light failure) has no colour variance: the map is still
    // finite and in range whatever the arbitrary axis. Every pixel is the median colour,
    // which maps to 0, except when the flat colour is the plant reference itself: then the
    // soil reference is the zero level and every pixel scores 1.
    let cfg = ProbabilityConfig::default();
    for c in [[70, 140, 50], [0, 0, 0], [255, 255, 255], [110, 85, 60]] {
        let m = probability_map(&RgbImage::from_pixel(50, 50, Rgb(c)), &cfg).unwrap_or_else(|e| panic!("flat image of {c:?}: {e}"));
        assert!(m.model.zero_level.is_finite() && m.model.one_level.is_finite(), "{c:?}");
        let expected = if c == cfg.plant_reference_rgb { 255 } else { 0 };
        assert!(m.map.pixels().all(|p| p.0[0] == expected), "flat {c:?}: pixels other than {expected}");
        assert_eq!(m.map.dimensions(), (50, 50));
    }
}

/// The head map of `fit_with_head`: the third principal axis written out independently
/// (as [`raw_axis_needs_flip`] does for the plant axis), with the median at 0 and the head
/// reference at 1; on a scene of soil, green stripes and purple-grey heads, the heads score
/// near 1, the soil near 0 and the stems low, and the plant model is `fit`'s.
#[test]
fn the_head_map_separates_tinted_heads_from_soil_and_stems() {
    let cfg = ProbabilityConfig::default();
    let mut img = scene();
    let head = cfg.head_reference_rgb;
    for (x0, y0) in [(40u32, 10u32), (150, 40), (250, 100)] {
        for y in y0..y0 + 20 {
            for x in x0..x0 + 10 {
                img.put_pixel(x, y, Rgb(head));
            }
        }
    }
    let crop = (0, 0, img.width(), img.height());
    let (plant, head_model) = ColourModel::fit_with_head(&img, crop, &cfg).unwrap();
    let head_model = head_model.expect("the head reference stands apart from the soil");
    // The plant model is fit's, table for table.
    let alone = ColourModel::fit(&img, crop, &cfg).unwrap();
    let map_of = |m: &ColourModel| {
        let mut out = image::GrayImage::new(img.width(), img.height());
        m.map_crop(&img, crop, &mut out).unwrap();
        out
    };
    assert_eq!(map_of(&plant), map_of(&alone));
    // The third axis, from the stage's definition.
    let third = ProbabilityConfig { principal_axis: 2, plant_reference_rgb: head, ..cfg.clone() };
    let (axis, _) = raw_axis_needs_flip(&img, &third);
    let got = Vector3::from(head_model.axis);
    assert!((got.dot(&axis).abs() - 1.0).abs() < 1e-9, "{got:?} against {axis:?}");
    let score = |rgb: [u8; 3]| head_model.probability(rgb, cfg.gamma);
    assert!((score(head) - 1.0).abs() < 1e-9);
    assert!(score([70, 140, 50]) < 0.2, "a green stem is not a head: {}", score([70, 140, 50]));
    // Soil: median at 0, its bulk well below the walk's threshold.
    let mut soil: Vec<f64> = (0..img.height())
        .step_by(3)
        .flat_map(|y| (0..img.width()).step_by(3).map(move |x| (x, y)))
        .map(|(x, y)| soil_rgb(f64::from(x) * 0.001, f64::from(y) * 0.001))
        .map(score)
        .collect();
    soil.sort_by(f64::total_cmp);
    let q95 = soil[soil.len() * 95 / 100];
    assert!(soil[soil.len() / 2] < 0.05 && q95 < 0.4, "soil median {} 95 % {q95}", soil[soil.len() / 2]);
    // The lookup tables follow the float model to within a level.
    let map = map_of(&head_model);
    for (x, y) in [(45u32, 15u32), (155, 45), (5, 5), (45, 60)] {
        let want = (score(img.get_pixel(x, y).0) * 255.0).round();
        assert!((f64::from(map.get_pixel(x, y).0[0]) - want).abs() <= 1.0, "({x}, {y})");
    }
}
