//! Golden images: the default bed from the three cameras, compared with stored
//! references under one tolerance. A missing reference fails the test; with
//! `HARVEST_TWIN_BLESS=1` set the references are (re)written instead of compared. On
//! failure `<name>.actual.png` and `<name>.difference.png` are written next to the
//! reference.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::path::PathBuf;

use render::{CameraParams, Outputs};

/// One tolerance for every golden image: a pixel "differs" when any channel is more
/// than 24 levels off; at most 0.5 % of the pixels may differ, and the mean absolute
/// difference must stay below 1.5 levels (absorbs llvmpipe version differences).
const PIXEL_LEVELS: u8 = 24;
const MAX_DIFFERING_FRACTION: f64 = 0.005;
const MAX_MEAN_ABS: f64 = 1.5;

#[test]
fn default_bed_matches_golden_images() {
    let p = CameraParams { width: 320, height: 240, ..CameraParams::default() };
    let r = common::render_default(&p, 1.2, Outputs::RGB, 2);
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let bless = std::env::var_os("HARVEST_TWIN_BLESS").is_some();
    let mut failures = Vec::new();
    let mut missing = Vec::new();
    for img in &r.images {
        let path = dir.join(format!("default_{}.png", img.name));
        let actual = image::RgbImage::from_raw(img.width, img.height, img.rgb.clone()).unwrap();
        if bless {
            actual.save(&path).unwrap();
            eprintln!("HARVEST_TWIN_BLESS is set: wrote reference {}", path.display());
            continue;
        }
        if !path.exists() {
            missing.push(path.display().to_string());
            continue;
        }
        let reference = image::open(&path).unwrap().to_rgb8();
        assert_eq!(reference.dimensions(), actual.dimensions(), "{}", path.display());
        let mut differing = 0usize;
        let mut sum = 0u64;
        let mut diff = image::RgbImage::new(img.width, img.height);
        for ((a, b), d) in actual.pixels().zip(reference.pixels()).zip(diff.pixels_mut()) {
            let dd: Vec<u8> = (0..3).map(|c| a[c].abs_diff(b[c])).collect();
            sum += dd.iter().map(|&x| u64::from(x)).sum::<u64>();
            if dd.iter().any(|&x| x > PIXEL_LEVELS) {
                differing += 1;
            }
            *d = image::Rgb([dd[0].saturating_mul(8), dd[1].saturating_mul(8), dd[2].saturating_mul(8)]);
        }
        let n = f64::from(img.width * img.height);
        let frac = differing as f64 / n;
        let mean = sum as f64 / (3.0 * n);
        if frac > MAX_DIFFERING_FRACTION || mean > MAX_MEAN_ABS {
            actual.save(path.with_extension("actual.png")).unwrap();
            diff.save(path.with_extension("difference.png")).unwrap();
            failures.push(format!("{}: {:.3} % pixels differ, mean |diff| {mean:.2}", path.display(), 100.0 * frac));
        }
    }
    assert!(
        missing.is_empty(),
        "golden reference images missing: {}\nrender and write them with `HARVEST_TWIN_BLESS=1 cargo test -p render --test golden`, then review them",
        missing.join(", ")
    );
    assert!(failures.is_empty(), "golden images differ (set HARVEST_TWIN_BLESS=1 to accept):\n{}", failures.join("\n"));
}
