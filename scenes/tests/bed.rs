//! Bed generation against its parameters: statistics within sampling tolerance,
//! determinism, ground truth consistency and parameter validation.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use glam::{DVec3, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scenes::{BedParams, Heightfield, SceneError, SoilParams, generate};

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

/// Where `origin + t·dir` first meets the soil mesh, in units of `dir`: every
/// triangle of every cell under the ray's footprint is intersected analytically
/// (Möller–Trumbore, f64) and the smallest t in [0, `max_t`] wins. The mesh splits
/// each cell along its (0,0)-(1,1) diagonal, as the renderer draws it.
fn first_hit_on_mesh(hf: &Heightfield, origin: Vec3, dir: Vec3, max_t: f32) -> Option<f64> {
    let (o, d, max_t) = (origin.as_dvec3(), dir.as_dvec3(), f64::from(max_t));
    let end = o + d * max_t;
    let s = f64::from(hf.spacing_m);
    let (ox, oy) = (f64::from(hf.origin_m.x), f64::from(hf.origin_m.y));
    let cell = |g: f64, n: usize| (g.floor().max(0.0) as usize).min(n - 2);
    let (i0, i1) = (cell((o.x.min(end.x) - ox) / s, hf.nx), cell((o.x.max(end.x) - ox) / s, hf.nx));
    let (j0, j1) = (cell((o.y.min(end.y) - oy) / s, hf.ny), cell((o.y.max(end.y) - oy) / s, hf.ny));
    let node = |i: usize, j: usize| DVec3::new(ox + i as f64 * s, oy + j as f64 * s, f64::from(hf.node(i, j)));
    let mut first: Option<f64> = None;
    for j in j0..=j1 {
        for i in i0..=i1 {
            let (p00, p10, p01, p11) = (node(i, j), node(i + 1, j), node(i, j + 1), node(i + 1, j + 1));
            for tri in [[p00, p10, p11], [p00, p11, p01]] {
                if let Some(t) = ray_triangle(o, d, tri).filter(|&t| t <= max_t) {
                    first = Some(first.map_or(t, |f| f.min(t)));
                }
            }
        }
    }
    first
}

/// Möller–Trumbore: t >= 0 where the ray meets the triangle (edges included).
fn ray_triangle(o: DVec3, d: DVec3, [a, b, c]: [DVec3; 3]) -> Option<f64> {
    const EDGE: f64 = 1e-9;
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-18 {
        return None;
    }
    let s = o - a;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let t = e2.dot(q) / det;
    (u >= -EDGE && v >= -EDGE && u + v <= 1.0 + EDGE && t >= 0.0).then_some(t)
}

#[test]
fn raycast_hits_the_interpolated_surface() {
    // A rough bed (the relief of scenarios/bumpy.toml): ridges and clods a grazing ray
    // can clip.
    let soil = SoilParams { relief_amplitude_m: 0.01, ridge_drop_m: 0.02, clods_per_m2: 100.0, ..SoilParams::default() };
    let bed = generate(&BedParams { soil, ..BedParams::default() }, 5).unwrap();
    let hf = &bed.soil;
    let mut rays = Vec::new();
    // Steep rays, as the cameras look at the bed.
    let o = Vec3::new(1.0, 0.1, 0.8);
    for k in 0..50 {
        rays.push((o, Vec3::new(0.3 + 0.01 * k as f32, -0.2 + 0.008 * k as f32, -0.8), 10.0));
    }
    // Grazing rays: a few millimetres above the soil, dropping 2-80 mm per metre,
    // for up to 1.5 m and never leaving the grid.
    let (lo, hi) = hf.extent_m();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let grazing = 600;
    for _ in 0..grazing {
        let (x, y) = (rng.random_range(lo.x + 0.1..hi.x - 0.1), rng.random_range(lo.y + 0.1..hi.y - 0.1));
        let o = Vec3::new(x, y, hf.height_at(x, y) + rng.random_range(0.0005..0.02));
        let heading = rng.random_range(0.0..std::f32::consts::TAU);
        let d = Vec3::new(heading.cos(), heading.sin(), -rng.random_range(0.002..0.08));
        let exit = |p: f32, v: f32, lo: f32, hi: f32| if v > 0.0 { (hi - 1e-3 - p) / v } else { (lo + 1e-3 - p) / v };
        let max_t = exit(x, d.x, lo.x, hi.x).min(exit(y, d.y, lo.y, hi.y)).min(1.5);
        rays.push((o, d, max_t));
    }
    let (mut hits, mut grazing_hits, mut worst) = (0, 0, 0.0f64);
    let mut wrong = Vec::new();
    for (k, &(o, d, max_t)) in rays.iter().enumerate() {
        let truth = first_hit_on_mesh(hf, o, d, max_t);
        let got = hf.raycast(o, d, max_t);
        match (truth, got) {
            (None, None) => {}
            (Some(t_true), Some(t)) => {
                let p = o + d * t;
                assert!((p.z - hf.height_at(p.x, p.y)).abs() < 1e-5, "ray {k}: hit {p} is not on the surface");
                let err_m = (f64::from(t) - t_true).abs() * f64::from(d.length());
                worst = worst.max(err_m);
                if err_m > 1e-5 {
                    wrong.push((k, t_true, Some(t)));
                }
                hits += 1;
                grazing_hits += usize::from(k >= 50);
            }
            _ => wrong.push((k, truth.unwrap_or(f64::NAN), got)),
        }
    }
    assert!(
        wrong.is_empty(),
        "{} of {} rays miss the first crossing of the mesh by more than 0.01 mm (ray, t of the first triangle hit, raycast's t): {:?}",
        wrong.len(),
        rays.len(),
        &wrong[..wrong.len().min(8)]
    );
    // Most grazing rays do reach the soil, so the comparison is not vacuous.
    assert!(hits >= 50 + grazing / 2 && grazing_hits >= grazing / 2, "only {grazing_hits} of {grazing} grazing rays hit the soil");
    eprintln!("{hits} hits ({grazing_hits} grazing) agree with the triangle mesh; worst {:.2e} m", worst);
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
