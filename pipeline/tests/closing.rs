//! The threshold-and-close stage against imageproc's `grayscale_close` (a second
//! implementation) on random images, element lengths and angles, including elements
//! longer than the image and images a single pixel wide.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use image::GrayImage;
use imageproc::morphology::grayscale_close;
use pipeline::hypotheses::{LineElement, threshold_and_close};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn reference(ground: &GrayImage, threshold: f64, element: &LineElement) -> GrayImage {
    let t = (threshold.clamp(0.0, 1.0) * 255.0).round().max(1.0) as u8;
    let mut bin = ground.clone();
    for p in bin.iter_mut() {
        *p = if *p >= t { 255 } else { 0 };
    }
    grayscale_close(&bin, &element.to_mask())
}

/// Blobs and speckle: runs of bright pixels along random directions over noise.
fn random_image(rng: &mut ChaCha8Rng, w: u32, h: u32) -> GrayImage {
    let mut img = GrayImage::from_fn(w, h, |_, _| image::Luma([rng.random_range(0..120)]));
    for _ in 0..(w * h / 40).max(1) {
        let (x, y) = (rng.random_range(0..w), rng.random_range(0..h));
        let a: f64 = rng.random_range(0.0..std::f64::consts::PI);
        for s in 0..rng.random_range(1..12) {
            let (px, py) = (f64::from(x) + f64::from(s) * a.cos(), f64::from(y) + f64::from(s) * a.sin());
            if px >= 0.0 && py >= 0.0 && (px as u32) < w && (py as u32) < h && rng.random_bool(0.8) {
                img.put_pixel(px as u32, py as u32, image::Luma([rng.random_range(100..=255)]));
            }
        }
    }
    img
}

#[test]
fn closing_equals_imageproc_on_random_images() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut differing = 0;
    for case in 0..120 {
        let (w, h) = match case % 6 {
            0 => (1, rng.random_range(1..40)),
            1 => (rng.random_range(1..40), 1),
            // Wide enough for the 64-pixel blocks of the interior and their remainder.
            2 => (rng.random_range(130..700), rng.random_range(2..60)),
            _ => (rng.random_range(2..160), rng.random_range(2..120)),
        };
        let len = match case % 10 {
            0 | 5 => rng.random_range(30..80),
            // Reaching past a 64-pixel word of the packed rows.
            8 => rng.random_range(130..=255),
            _ => rng.random_range(1..20),
        };
        let angle = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let threshold = rng.random_range(0.3..0.7);
        let img = random_image(&mut rng, w, h);
        let e = LineElement::new(len, angle);
        let ours = threshold_and_close(&img, threshold, &e);
        let theirs = reference(&img, threshold, &e);
        assert_eq!(ours.dimensions(), theirs.dimensions());
        if ours != theirs {
            differing += 1;
            let bad = ours.pixels().zip(theirs.pixels()).filter(|(a, b)| a != b).count();
            eprintln!("case {case}: {w}x{h}, length {len}, angle {angle:.3}: {bad} pixels differ");
        }
    }
    assert_eq!(differing, 0, "{differing} of 120 cases differ from imageproc");
}

#[test]
fn closing_bridges_a_gap_along_the_line_only() {
    // Two bright segments along the element's direction with a 3 px gap: closed by a
    // 9 px element along them, not by one across them.
    let mut img = GrayImage::new(40, 40);
    for x in (5..15).chain(18..28) {
        img.put_pixel(x, 20, image::Luma([255]));
    }
    let along = threshold_and_close(&img, 0.5, &LineElement::new(9, 0.0));
    assert!((15..18).all(|x| along.get_pixel(x, 20).0[0] == 255));
    let across = threshold_and_close(&img, 0.5, &LineElement::new(9, std::f64::consts::FRAC_PI_2));
    assert!((15..18).all(|x| across.get_pixel(x, 20).0[0] == 0));
    // The element's offsets are those of the drawn line: 9 pixels, centred.
    let e = LineElement::new(9, 0.0);
    assert_eq!(e.offsets, (-4..=4).map(|dx| (dx, 0)).collect::<Vec<_>>());
}

/// The run-based labelling against kornia's `connected_components` (8-connectivity):
/// the same components with the same numbering, on random speckle and blob images.
#[test]
fn components_equal_kornia_labels() {
    use kornia_image::{Image, ImageSize};
    use pipeline::hypotheses::components_8;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for case in 0..150 {
        let (w, h) = match case % 5 {
            0 => (1, rng.random_range(1..30)),
            1 => (rng.random_range(1..30), 1),
            _ => (rng.random_range(2..120), rng.random_range(2..90)),
        };
        let density = rng.random_range(0.05..0.7);
        let px: Vec<u8> = (0..w * h).map(|_| if rng.random_bool(density) { 255 } else { 0 }).collect();
        let size = ImageSize { width: w, height: h };
        let src = Image::<u8, 1>::new(size, px.clone()).unwrap();
        let mut labels = Image::<i32, 1>::from_size_val(size, 0).unwrap();
        let n = kornia_imgproc::connected_components::connected_components(
            &src,
            &mut labels,
            kornia_imgproc::connected_components::Connectivity::Eight,
        )
        .unwrap();
        let ours = components_8(&px, w);
        // kornia counts the background as label 0.
        assert_eq!(ours.len() as i32, n - 1, "case {case}: {w}x{h}, density {density:.2}");
        let mut mine = vec![0i32; w * h];
        for (k, runs) in ours.iter().enumerate() {
            for &(row, c0, c1) in runs {
                for c in c0..c1 {
                    mine[row as usize * w + c as usize] = k as i32 + 1;
                }
            }
        }
        assert_eq!(mine, labels.as_slice(), "case {case}: {w}x{h}");
    }
}
