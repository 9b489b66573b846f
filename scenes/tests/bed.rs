//! Bed generation against its parameters: statistics within sampling tolerance,
//! determinism, ground truth consistency and parameter validation.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use scenes::{BedParams, SceneError, generate};

fn long_bed() -> BedParams {
    BedParams { length_m: 60.0, ..BedParams::default() }
}

#[test]
fn crown_spacing_matches_parameters() {
    let p = long_bed();
    let bed = generate(&p, 7).unwrap();
    let expected = 0.5 * (p.spears.crown_spacing_min_m + p.spears.crown_spacing_max_m);
    let st = bed.stats();
    // ~200 spacings uniform on [0.25, 0.35]: sd of the mean ~ 0.029/sqrt(200) = 2 mm.
    assert!((st.mean_crown_spacing_m - expected).abs() < 0.008, "mean spacing {} vs {}", st.mean_crown_spacing_m, expected);
    for w in bed.crowns_m.windows(2) {
        let d = w[1].x - w[0].x;
        assert!(d >= p.spears.crown_spacing_min_m - 1e-5 && d <= p.spears.crown_spacing_max_m + 1e-5, "spacing {d}");
    }
}

#[test]
fn height_distribution_and_harvestable_fraction_match_parameters() {
    let p = long_bed();
    let bed = generate(&p, 11).unwrap();
    let sp = &p.spears;
    let n = bed.spears.len() as f32;
    assert!(n > 250.0, "only {n} spears");
    let upright: Vec<_> = bed.spears.iter().filter(|s| s.tilt_rad < 12.5f32.to_radians()).collect();
    let fu = upright.len() as f32 / n;
    let expected_upright = 1.0 - sp.leaning_fraction - sp.fallen_fraction;
    assert!((fu - expected_upright).abs() < 0.05, "upright fraction {fu} vs {expected_upright}");
    // Heights of upright spears: a mixture of the harvest window (ready_fraction) and
    // the uniform [min, max] range; the expected share inside the window follows.
    let in_window = |h: f32| h > sp.harvest_min_m && h < sp.harvest_max_m;
    let w_share = (sp.harvest_max_m - sp.harvest_min_m) / (sp.height_max_m - sp.height_min_m);
    let expected_in_window = sp.ready_fraction + (1.0 - sp.ready_fraction) * w_share;
    let got = upright.iter().filter(|s| in_window(s.height_m)).count() as f32 / upright.len() as f32;
    // Curvature shortens some heights slightly, hence the one-sided slack.
    assert!((got - expected_in_window).abs() < 0.07, "in-window share {got} vs {expected_in_window}");
    let expected_harvestable = expected_upright * expected_in_window;
    let fh = bed.stats().harvestable as f32 / n;
    assert!((fh - expected_harvestable).abs() < 0.07, "harvestable fraction {fh} vs {expected_harvestable}");
    let fallen = bed.spears.iter().filter(|s| s.tilt_rad > 80f32.to_radians()).count() as f32 / n;
    assert!((fallen - sp.fallen_fraction).abs() < 0.025, "fallen fraction {fallen}");
    for s in &bed.spears {
        assert!(s.diameter_m >= sp.diameter_min_m && s.diameter_m <= sp.diameter_max_m);
        // Curvature can lift a tilted tip by a few millimetres beyond the drawn height.
        assert!(s.height_m <= sp.height_max_m + 0.01, "height {}", s.height_m);
    }
}

#[test]
fn ground_truth_is_consistent() {
    let bed = generate(&BedParams::default(), 3).unwrap();
    for (i, s) in bed.spears.iter().enumerate() {
        assert_eq!(s.id as usize, i + 1);
        assert!((s.point_at(1.0) - s.tip_m).length() < 1e-6);
        assert!((s.tip_m.z - s.base_m.z - s.height_m).abs() < 1e-6);
        let tilt = (s.tip_m - s.base_m).normalize().z.acos();
        assert!((tilt - s.tilt_rad).abs() < 1e-4);
        let upright = s.tilt_rad <= bed.params.spears.upright_tolerance_rad;
        assert_eq!(s.harvestable, upright && s.height_m > 0.20 && s.height_m < 0.25);
        if s.tilt_rad < 1.0 {
            // Upright spears stand on the soil surface.
            assert!((s.base_m.z - bed.soil.height_at(s.base_m.x, s.base_m.y)).abs() < 1e-6);
        }
        assert_eq!(bed.spear(s.id), Some(s));
    }
}

#[test]
fn generation_is_deterministic_and_seed_dependent() {
    let p = BedParams { weeds: scenes::WeedParams { per_m2: 5.0, stubs_per_m2: 3.0, ..Default::default() }, ..Default::default() };
    let a = generate(&p, 42).unwrap();
    let b = generate(&p, 42).unwrap();
    assert_eq!(a, b);
    let c = generate(&p, 43).unwrap();
    assert_ne!(a.spears, c.spears);
    assert!(!a.weeds.is_empty() && !a.stubs.is_empty());
    assert!(a.weeds.iter().all(|w| w.id >= scenes::WEED_ID_BASE));
}

#[test]
fn raycast_hits_the_interpolated_surface() {
    let bed = generate(&BedParams::default(), 5).unwrap();
    let o = glam::Vec3::new(1.0, 0.1, 0.8);
    for k in 0..50 {
        let d = glam::Vec3::new(0.3 + 0.01 * k as f32, -0.2 + 0.008 * k as f32, -0.8);
        let t = bed.soil.raycast(o, d, 10.0).unwrap();
        let p = o + d * t;
        assert!((p.z - bed.soil.height_at(p.x, p.y)).abs() < 1e-5);
    }
}

#[test]
fn invalid_parameters_name_their_key() {
    let p = BedParams { length_m: -1.0, ..BedParams::default() };
    let e = generate(&p, 0).unwrap_err();
    assert!(matches!(&e, SceneError::OutOfRange { key, .. } if key == "bed.length_m"), "{e}");
    let mut p = BedParams::default();
    p.spears.crown_spacing_max_m = 0.1;
    let e = generate(&p, 0).unwrap_err();
    assert!(e.to_string().contains("bed.spears.crown_spacing_max_m"), "{e}");
    let mut p = BedParams::default();
    p.soil.albedo_rgb[1] = f32::NAN;
    assert!(generate(&p, 0).unwrap_err().to_string().contains("bed.soil.albedo_rgb[1]"));
}
