//! Property tests of the per-timestep pipeline (`Pipeline::step`) on adversarial
//! images: constant colours (black, white, pure green, the plant and soil reference
//! colours), uniform noise, extreme values (a 0/255 checkerboard, one saturated pixel),
//! tiny sizes (1x1, 2x3, 7x5, one row, one column), images of different sizes per
//! camera and sizes that do not match the calibration, and bad time stamps. A step must
//! return; it either refuses with a typed error or gives output with finite numbers,
//! targets inside the ground region and no track targeted twice. Seeds are fixed, so
//! a failure repeats run to run.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use image::{Rgb, RgbImage};
use pipeline::ground::GroundError;
use pipeline::{Calibration, Pipeline, PipelineConfig, PipelineError, StepOutput};
use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, RngSeed};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeSet;

/// Cases per property; a case builds a pipeline (warp maps of the 1 mm grid) and runs a
/// few steps, about 0.3 s in the dev profile (about 25 s for the file on two cores).
const CASES: u32 = 40;

fn config(seed: u64) -> ProptestConfig {
    ProptestConfig { cases: CASES, failure_persistence: None, rng_seed: RngSeed::Fixed(seed), ..ProptestConfig::default() }
}

/// Calibrated resolutions: the tiny ones and two small ordinary ones.
const SIZES: [(u32, u32); 9] = [(1, 1), (2, 3), (7, 5), (64, 1), (1, 48), (3, 2), (16, 12), (64, 48), (160, 120)];

/// What an image holds.
#[derive(Debug, Clone)]
enum Content {
    /// One colour everywhere.
    Constant([u8; 3]),
    /// Uniform noise in every channel.
    Noise(u64),
    /// A checkerboard of black and white pixels.
    Checker,
    /// Black with one white pixel.
    OnePixel(u32, u32),
    /// Soil with a bright green column: a spear-like stripe.
    Stripe(u32),
}

/// The named colours: black, white, pure green, the plant and soil references.
fn named_colours() -> Vec<[u8; 3]> {
    let p = pipeline::config::ProbabilityConfig::default();
    vec![[0, 0, 0], [255, 255, 255], [0, 255, 0], p.plant_reference_rgb, p.soil_reference_rgb]
}

fn content() -> impl Strategy<Value = Content> {
    prop_oneof![
        prop::sample::select(named_colours()).prop_map(Content::Constant),
        any::<[u8; 3]>().prop_map(Content::Constant),
        any::<u64>().prop_map(Content::Noise),
        Just(Content::Checker),
        (any::<u32>(), any::<u32>()).prop_map(|(x, y)| Content::OnePixel(x, y)),
        any::<u32>().prop_map(Content::Stripe),
    ]
}

fn image(w: u32, h: u32, c: &Content) -> RgbImage {
    match c {
        Content::Constant(rgb) => RgbImage::from_pixel(w, h, Rgb(*rgb)),
        Content::Noise(seed) => {
            let mut rng = ChaCha8Rng::seed_from_u64(*seed);
            RgbImage::from_fn(w, h, |_, _| Rgb([rng.random(), rng.random(), rng.random()]))
        }
        Content::Checker => RgbImage::from_fn(w, h, |x, y| if (x + y) % 2 == 0 { Rgb([0, 0, 0]) } else { Rgb([255, 255, 255]) }),
        Content::OnePixel(x, y) => {
            let mut img = RgbImage::new(w, h);
            img.put_pixel(x % w, y % h, Rgb([255, 255, 255]));
            img
        }
        Content::Stripe(x) => {
            let soil = pipeline::config::ProbabilityConfig::default().soil_reference_rgb;
            RgbImage::from_fn(w, h, |px, _| if px == x % w { Rgb([40, 220, 30]) } else { Rgb(soil) })
        }
    }
}

/// The checks on an accepted step: finite numbers, targets inside the ground region,
/// no track targeted twice over the run (`targeted` holds the ids so far).
fn check_output(out: &StepOutput, p: &Pipeline, targeted: &mut BTreeSet<u64>) {
    let g = p.grid();
    let (x0, x1, y0, y1) = (g.x_min_m(), g.x_max_m, g.y_min_m(), g.y_max_m);
    for t in &out.new_targets {
        let v = [t.x_m, t.y_m, t.height_m, t.t_s, t.cut_point_m[0], t.cut_point_m[1], t.cut_point_m[2]];
        assert!(v.iter().all(|v| v.is_finite()), "non-finite target {t:?}");
        assert!((x0..=x1).contains(&t.x_m) && (y0..=y1).contains(&t.y_m), "target outside x [{x0}, {x1}] y [{y0}, {y1}]: {t:?}");
        assert!(targeted.insert(t.track_id), "track {} targeted twice", t.track_id);
    }
    for t in &out.tracks {
        let r = &t.record;
        assert!(r.state.iter().chain(r.covariance.iter().flatten()).all(|v| v.is_finite()), "non-finite track {r:?}");
    }
    for h in out.hypotheses.hypotheses.iter().filter(|h| h.accepted()) {
        assert!(h.mean_m.iter().all(|v| v.is_finite()) && h.height_m.is_finite(), "non-finite accepted hypothesis {h:?}");
    }
    let m = &out.motion;
    assert!(m.displacement_m.iter().chain(&m.variance_m2).all(|v| v.is_finite()), "non-finite motion {m:?}");
    assert_eq!(out.ground.len(), 3);
    for gi in &out.ground {
        assert_eq!(gi.dimensions(), (g.width_px, g.height_px));
    }
}

/// A pipeline for the nominal rig at `w` x `h`, or the typed error that refuses it.
fn pipeline_for(w: u32, h: u32) -> Option<Pipeline> {
    let calib = match Calibration::nominal(w, h) {
        Ok(c) => c,
        Err(e) => {
            assert!(!e.to_string().is_empty());
            return None;
        }
    };
    match Pipeline::new(&calib, PipelineConfig::default()) {
        Ok(p) => Some(p),
        Err(e) => {
            assert!(matches!(e, PipelineError::Ground(_)), "{w}x{h}: unexpected error {e:?}");
            None
        }
    }
}

#[test]
fn the_pipeline_builds_and_steps_for_ordinary_sizes() {
    // The strategies below are only worth something if ordinary sizes are not refused:
    // the nominal rig at 64x48 and above builds, and a step on noise runs.
    for &(w, h) in &SIZES {
        let built = pipeline_for(w, h).is_some();
        eprintln!("{w}x{h}: {}", if built { "built" } else { "refused with a typed error" });
    }
    for &(w, h) in &SIZES[7..] {
        let mut p = pipeline_for(w, h).unwrap_or_else(|| panic!("{w}x{h} refused"));
        let imgs: Vec<RgbImage> = (0..3).map(|i| image(w, h, &Content::Noise(i))).collect();
        let refs: Vec<&RgbImage> = imgs.iter().collect();
        let out = p.step(&refs, 0.0).unwrap();
        check_output(&out, &p, &mut BTreeSet::new());
    }
}

proptest! {
    #![proptest_config(config(11))]

    #[test]
    fn steps_on_adversarial_images_return_an_error_or_sane_output(
        size in prop::sample::select(SIZES.to_vec()),
        contents in prop::collection::vec(prop::collection::vec(content(), 3), 1..4),
    ) {
        let (w, h) = size;
        let Some(mut p) = pipeline_for(w, h) else { return Ok(()) };
        let mut targeted = BTreeSet::new();
        for (k, frame) in contents.iter().enumerate() {
            let imgs: Vec<RgbImage> = frame.iter().map(|c| image(w, h, c)).collect();
            let refs: Vec<&RgbImage> = imgs.iter().collect();
            match p.step(&refs, k as f64 / 30.0) {
                Ok(out) => check_output(&out, &p, &mut targeted),
                Err(e) => prop_assert!(
                    matches!(e, PipelineError::Probability { .. } | PipelineError::Flow(_) | PipelineError::Hypotheses(_)),
                    "{}x{}: {:?}", w, h, e
                ),
            }
        }
    }

}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES / 2, ..config(12) })]

    #[test]
    fn images_of_the_wrong_size_are_refused_by_name(
        size in prop::sample::select(SIZES[6..].to_vec()),
        sizes in prop::collection::vec(prop_oneof![prop::sample::select(SIZES.to_vec()), (1..200u32, 1..200u32)], 3),
        c in content(),
    ) {
        let (w, h) = size;
        let Some(mut p) = pipeline_for(w, h) else { return Ok(()) };
        let imgs: Vec<RgbImage> = sizes.iter().map(|&(iw, ih)| image(iw, ih, &c)).collect();
        let refs: Vec<&RgbImage> = imgs.iter().collect();
        let first_wrong = sizes.iter().position(|&s| s != size);
        match (p.step(&refs, 0.0), first_wrong) {
            (Err(PipelineError::Ground(GroundError::ImageSize { camera, got_w, got_h, .. })), Some(i)) => {
                prop_assert_eq!(camera, format!("cam{i}"));
                prop_assert_eq!((got_w, got_h), sizes[i]);
            }
            (Ok(out), None) => check_output(&out, &p, &mut BTreeSet::new()),
            (r, i) => prop_assert!(false, "sizes {:?} for {:?} (first wrong {:?}): {:?}", sizes, size, i, r.map(|o| o.frame)),
        }
    }

}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES / 3, ..config(13) })]

    #[test]
    fn image_counts_and_time_stamps_are_checked(
        n in 0..6usize,
        t0 in prop::num::f64::ANY,
        t1 in prop::num::f64::ANY,
    ) {
        let (w, h) = (64, 48);
        let mut p = pipeline_for(w, h).unwrap();
        let img = image(w, h, &Content::Noise(7));
        let refs: Vec<&RgbImage> = vec![&img; n];
        let first = p.step(&refs, t0);
        match &first {
            // The time stamp is checked first, then the image count.
            Err(PipelineError::Time { .. }) => prop_assert!(!t0.is_finite()),
            Err(PipelineError::ImageCount { got, want: 3 }) => prop_assert!(n != 3 && *got == n && t0.is_finite()),
            Ok(out) => {
                prop_assert!(n == 3 && t0.is_finite());
                check_output(out, &p, &mut BTreeSet::new());
                let three = [&img, &img, &img];
                match p.step(&three, t1) {
                    Err(PipelineError::Time { .. }) => prop_assert!(!(t1.is_finite() && t1 > t0)),
                    Ok(_) => prop_assert!(t1.is_finite() && t1 > t0),
                    Err(e) => prop_assert!(false, "{:?}", e),
                }
            }
            Err(e) => prop_assert!(false, "{:?}", e),
        }
    }
}
