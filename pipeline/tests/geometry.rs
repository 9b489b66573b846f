//! Stage-3 geometry against closed forms: ideal toes drawn from known cameras, the
//! Steiner ellipse of an equilateral triangle, and the height formula's round trip.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use image::{GrayImage, Luma};
use nalgebra::Vector2;
use pipeline::Calibration;
use pipeline::config::{GroundConfig, HypothesisConfig};
use pipeline::ground::GroundGrid;
use pipeline::hypotheses::{
    CameraGeometry, find_hypotheses, find_hypotheses_with_heads, height_from_toe, intersect_lines, steiner_matrix, toe_from_height,
};

/// Draws the ideal toe of a vertical segment (base, height) seen from `cam`: a strip of
/// `width_m` from the base along the direction away from the camera foot.
fn draw_toe(img: &mut GrayImage, grid: &GroundGrid, cam: &CameraGeometry, base: Vector2<f64>, height_m: f64, width_m: f64) {
    let u = (base - cam.foot_m).normalize();
    let n = Vector2::new(-u.y, u.x);
    let l = toe_from_height(height_m, (base - cam.foot_m).norm(), cam.height_m).unwrap();
    for row in 0..grid.height_px {
        for col in 0..grid.width_px {
            let p = grid.ground_from_pixel(f64::from(col) + 0.5, f64::from(row) + 0.5) - base;
            let (s, t) = (p.dot(&u), p.dot(&n));
            if s >= 0.0 && s <= l && t.abs() <= width_m / 2.0 {
                img.put_pixel(col, row, Luma([255]));
            }
        }
    }
}

#[test]
fn ideal_toes_give_base_within_1mm_and_height_within_3mm() {
    let calib = Calibration::nominal(2048, 1536).unwrap();
    let cams: Vec<CameraGeometry> = calib.cameras.iter().map(|c| CameraGeometry { foot_m: c.foot_m(), height_m: c.centre_m().z }).collect();
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let cfg = HypothesisConfig::default();
    for &(bx, by, h) in &[(0.45, 0.02, 0.22), (0.38, -0.17, 0.24), (0.52, 0.21, 0.15), (0.33, 0.0, 0.30)] {
        let base = Vector2::new(bx, by);
        let mut ground = Vec::new();
        for cam in &cams {
            let mut img = GrayImage::new(grid.width_px, grid.height_px);
            draw_toe(&mut img, &grid, cam, base, h, 0.012);
            ground.push(img);
        }
        let out = find_hypotheses(&ground, &cams, &grid, &cfg).unwrap();
        let acc: Vec<_> = out.accepted().collect();
        assert_eq!(acc.len(), 1, "spear at ({bx}, {by}) h {h}: {:#?}", out.hypotheses);
        let hyp = acc[0];
        let err_mm = (hyp.mean_m - base).norm() * 1e3;
        assert!(err_mm < 1.0, "base error {err_mm:.3} mm for ({bx}, {by})");
        let herr_mm = (hyp.height_m - h).abs() * 1e3;
        assert!(herr_mm < 3.0, "height error {herr_mm:.3} mm for h {h} (per camera {:?})", hyp.heights_m);
        assert!(hyp.covariance_m2.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn steiner_ellipse_of_equilateral_triangle_is_its_circumcircle() {
    let r = 0.004;
    let v: [Vector2<f64>; 3] = std::array::from_fn(|k| {
        let a = 0.3 + f64::from(u8::try_from(k).unwrap()) * std::f64::consts::TAU / 3.0;
        Vector2::new(0.5 + r * a.cos(), -0.1 + r * a.sin())
    });
    let m = steiner_matrix(&v);
    let eig = m.symmetric_eigenvalues();
    // Both semi-axes equal the circumradius: 2C = r^2 I.
    for e in eig.iter() {
        assert!((e.sqrt() - r).abs() < 1e-12, "semi-axis {} vs circumradius {r}", e.sqrt());
    }
    assert!(m[(0, 1)].abs() < 1e-15);
    // The vertices lie on the ellipse (x - mu)^T (2C)^-1 (x - mu) = 1.
    let mu = (v[0] + v[1] + v[2]) / 3.0;
    let inv = m.try_inverse().unwrap();
    for p in &v {
        let d = p - mu;
        assert!(((d.transpose() * inv * d)[(0, 0)] - 1.0).abs() < 1e-9);
    }
}

#[test]
fn steiner_ellipse_passes_through_vertices_of_any_triangle() {
    let v = [Vector2::new(0.0, 0.0), Vector2::new(0.01, 0.001), Vector2::new(0.003, 0.006)];
    let m = steiner_matrix(&v);
    let mu = (v[0] + v[1] + v[2]) / 3.0;
    let inv = m.try_inverse().unwrap();
    for p in &v {
        let d = p - mu;
        assert!(((d.transpose() * inv * d)[(0, 0)] - 1.0).abs() < 1e-9);
    }
}

#[test]
fn height_formula_round_trip() {
    for &z in &[0.6, 0.8, 1.2] {
        for &d in &[0.2, 0.55, 0.9] {
            for &h in &[0.01, 0.1, 0.22, 0.35] {
                let l = toe_from_height(h, d, z).unwrap();
                // Independent: similar triangles, tip ray from (0, z) through (d, h) meets z = 0 at d + l.
                let ground_hit = d * z / (z - h);
                assert!((ground_hit - d - l).abs() < 1e-12);
                assert!((height_from_toe(l, d, z) - h).abs() < 1e-12);
            }
        }
    }
    assert!(toe_from_height(0.9, 0.5, 0.8).is_none());
    assert_eq!(height_from_toe(0.1, -0.2, 0.8), 0.0);
}

#[test]
fn parallel_lines_do_not_intersect() {
    let p = Vector2::new(0.0, 0.0);
    let d = Vector2::new(1.0, 0.0);
    assert!(intersect_lines(&p, &d, &Vector2::new(0.0, 1.0), &d).is_none());
    let x = intersect_lines(&p, &d, &Vector2::new(0.3, 1.0), &Vector2::new(0.0, 1.0)).unwrap();
    assert!((x - Vector2::new(0.3, 0.0)).norm() < 1e-12);
}

#[test]
fn touching_toes_of_neighbouring_spears_split_by_bearing() {
    use pipeline::hypotheses::extract_blobs;
    let calib = Calibration::nominal(2048, 1536).unwrap();
    let cam = CameraGeometry { foot_m: calib.cameras[1].foot_m(), height_m: calib.cameras[1].centre_m().z };
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let cfg = HypothesisConfig::default();
    let mut img = GrayImage::new(grid.width_px, grid.height_px);
    // Two spears 13 mm apart across the bed: their 12 mm toes touch.
    draw_toe(&mut img, &grid, &cam, Vector2::new(0.45, 0.0), 0.22, 0.012);
    draw_toe(&mut img, &grid, &cam, Vector2::new(0.45, 0.013), 0.22, 0.012);
    // A horizontal spear lying across both toes.
    for row in 0..grid.height_px {
        for col in 0..grid.width_px {
            let p = grid.ground_from_pixel(f64::from(col) + 0.5, f64::from(row) + 0.5);
            if (p.x - 0.55).abs() < 0.006 && (p.y - 0.006).abs() < 0.08 {
                img.put_pixel(col, row, Luma([255]));
            }
        }
    }
    let blobs = extract_blobs(&img, 1, &cam, &grid, &cfg).unwrap();
    assert_eq!(blobs.len(), 2, "{blobs:#?}");
    for (b, y) in blobs.iter().zip([0.0, 0.013]) {
        // The line of each toe passes within 1 mm of its own base.
        let base = Vector2::new(0.45, y);
        let off = (base - b.centroid_m).perp(&b.direction).abs();
        assert!(off < 0.001, "toe line misses base ({:.4}, {y}) by {off:.4} m", 0.45);
    }
}

#[test]
fn triangulated_tip_of_a_leaning_spear_is_exact() {
    use nalgebra::Vector3;
    use pipeline::hypotheses::triangulate_tip;
    let calib = Calibration::nominal(2048, 1536).unwrap();
    // A 0.24 m spear leaning 7 degrees towards the cameras and sideways.
    let tip = Vector3::new(0.5 - 0.024, 0.08 + 0.014, 0.24);
    let rays: Vec<(Vector3<f64>, Vector3<f64>)> = calib
        .cameras
        .iter()
        .map(|c| {
            let o = c.centre_m();
            // Where the ray from the camera centre through the tip meets the ground.
            let s = o.z / (o.z - tip.z);
            (o, o + (tip - o) * s)
        })
        .collect();
    let (t, residual) = triangulate_tip(&rays).unwrap();
    assert!((t - tip).norm() < 1e-9 && residual < 1e-9, "{t:?} residual {residual}");
    // The vertical-spear formula on the same toes is biased.
    let base = Vector2::new(0.5, 0.08);
    let mean_h: f64 = rays
        .iter()
        .map(|(o, e)| {
            let foot = Vector2::new(o.x, o.y);
            height_from_toe((Vector2::new(e.x, e.y) - base).norm(), (base - foot).norm(), o.z)
        })
        .sum::<f64>()
        / 3.0;
    assert!((mean_h - tip.z).abs() > 0.005, "mean h_i {mean_h}");
    // Parallel rays have no tip.
    let o = Vector3::new(0.0, 0.0, 0.8);
    assert!(triangulate_tip(&[(o, Vector3::new(0.5, 0.0, 0.0)), (o + Vector3::new(0.0, 0.1, 0.0), Vector3::new(0.5, 0.1, 0.0))]).is_none());
}

/// Draws the toe of a spear bent sideways: the strip's centre line leaves the base along
/// the ray from the camera foot and curves off it by `bend_m` at the far end
/// (quadratically, as a constant-curvature stem projects).
fn draw_bent_toe(img: &mut GrayImage, grid: &GroundGrid, cam: &CameraGeometry, base: Vector2<f64>, length_m: f64, bend_m: f64) {
    let u = (base - cam.foot_m).normalize();
    let n = Vector2::new(-u.y, u.x);
    for row in 0..grid.height_px {
        for col in 0..grid.width_px {
            let p = grid.ground_from_pixel(f64::from(col) + 0.5, f64::from(row) + 0.5) - base;
            let (s, t) = (p.dot(&u), p.dot(&n));
            if s >= 0.0 && s <= length_m && (t - bend_m * (s / length_m).powi(2)).abs() <= 0.006 {
                img.put_pixel(col, row, Luma([255]));
            }
        }
    }
}

#[test]
fn near_base_refit_finds_the_base_of_bent_toes() {
    let calib = Calibration::nominal(1024, 768).unwrap();
    let cams: Vec<CameraGeometry> = calib.cameras.iter().map(|c| CameraGeometry { foot_m: c.foot_m(), height_m: c.centre_m().z }).collect();
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let base = Vector2::new(0.42, -0.05);
    let ground: Vec<GrayImage> = cams
        .iter()
        .zip([0.02, 0.02, 0.02])
        .map(|(cam, bend)| {
            let mut img = GrayImage::new(grid.width_px, grid.height_px);
            draw_bent_toe(&mut img, &grid, cam, base, 0.2, bend);
            img
        })
        .collect();
    let error = |cfg: &HypothesisConfig| {
        let out = find_hypotheses(&ground, &cams, &grid, cfg).unwrap();
        out.hypotheses.iter().map(|h| (h.mean_m - base).norm()).fold(f64::INFINITY, f64::min)
    };
    let whole = error(&HypothesisConfig { base_refine_length_m: 0.0, max_triangle_side_m: 0.04, ..HypothesisConfig::default() });
    let refit = error(&HypothesisConfig::default());
    assert!(whole > 0.002, "whole-toe lines {whole} m off");
    assert!(refit < 0.001, "refit {refit} m off (whole-toe {whole} m)");
}

/// Draws the part of a vertical segment's ideal toe (as [`draw_toe`]) between the images
/// of heights `from_m` and `to_m`, at probability `value`.
#[allow(clippy::too_many_arguments)]
fn draw_toe_part(
    img: &mut GrayImage,
    grid: &GroundGrid,
    cam: &CameraGeometry,
    base: Vector2<f64>,
    (from_m, to_m): (f64, f64),
    width_m: f64,
    value: u8,
) {
    let u = (base - cam.foot_m).normalize();
    let n = Vector2::new(-u.y, u.x);
    let d = (base - cam.foot_m).norm();
    let (l0, l1) = (toe_from_height(from_m, d, cam.height_m).unwrap(), toe_from_height(to_m, d, cam.height_m).unwrap());
    for row in 0..grid.height_px {
        for col in 0..grid.width_px {
            let p = grid.ground_from_pixel(f64::from(col) + 0.5, f64::from(row) + 0.5) - base;
            let (s, t) = (p.dot(&u), p.dot(&n));
            if s >= l0 && s <= l1 && t.abs() <= width_m / 2.0 {
                img.put_pixel(col, row, Luma([value]));
            }
        }
    }
}

/// A spear whose top 60 mm (a purple head) scores 0.2, below the 0.3 blob threshold: the
/// thresholded toe ends at the image of 0.18 m, the hysteresis at 0.1 follows it to the
/// tip's image (0.24 m), and a gap wider than `toe_end_max_gap_m` stops it there.
#[test]
fn the_toe_end_hysteresis_follows_a_dim_head_to_the_tip() {
    let calib = Calibration::nominal(2048, 1536).unwrap();
    let cams: Vec<CameraGeometry> = calib.cameras.iter().map(|c| CameraGeometry { foot_m: c.foot_m(), height_m: c.centre_m().z }).collect();
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let base = Vector2::new(0.45, 0.02);
    let draw = |head_from_m: f64| -> Vec<GrayImage> {
        cams.iter()
            .map(|cam| {
                let mut img = GrayImage::new(grid.width_px, grid.height_px);
                draw_toe_part(&mut img, &grid, cam, base, (0.0, 0.18), 0.012, 255);
                draw_toe_part(&mut img, &grid, cam, base, (head_from_m, 0.24), 0.008, 51);
                img
            })
            .collect()
    };
    let height = |ground: &[GrayImage], cfg: &HypothesisConfig| {
        let out = find_hypotheses(ground, &cams, &grid, cfg).unwrap();
        let h: Vec<_> = out.accepted().collect();
        assert_eq!(h.len(), 1, "{:?}", out.hypotheses.iter().map(|h| h.rejection).collect::<Vec<_>>());
        assert!((h[0].mean_m - base).norm() < 1e-3);
        h[0].height_m
    };
    let dim_head = draw(0.18);
    // Off (at or above the blob threshold): the toe is the thresholded blob.
    let off = HypothesisConfig { toe_end_threshold: 1.0, ..HypothesisConfig::default() };
    let thresholded = height(&dim_head, &off);
    assert!((thresholded - 0.18).abs() < 0.003, "{thresholded}");
    let on = HypothesisConfig::default();
    assert!(on.toe_end_threshold < 0.2, "on by default, below the head's 0.2");
    let followed = height(&dim_head, &on);
    assert!((followed - 0.24).abs() < 0.003, "{followed}");
    // A 20 mm gap in height (about 30 mm of toe) before the head: not bridged.
    let gapped = height(&draw(0.20), &on);
    assert!((gapped - 0.18).abs() < 0.003, "{gapped}");
}

/// A strongly tinted head scores 0 on the probability map and high on the head map: the
/// walk on the probability alone ends the toe at the stem's image (0.18 m), with the head
/// cue it follows the head map to the tip's image (0.24 m); a head-map strip beyond a gap
/// wider than `toe_end_max_gap_m` is not followed, and head maps are not read with the cue
/// off.
#[test]
fn the_toe_end_walk_follows_a_head_seen_on_the_head_map_only() {
    let calib = Calibration::nominal(2048, 1536).unwrap();
    let cams: Vec<CameraGeometry> = calib.cameras.iter().map(|c| CameraGeometry { foot_m: c.foot_m(), height_m: c.centre_m().z }).collect();
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let base = Vector2::new(0.52, -0.04);
    let maps = |head_from_m: f64| -> (Vec<GrayImage>, Vec<GrayImage>) {
        cams.iter()
            .map(|cam| {
                let mut prob = GrayImage::new(grid.width_px, grid.height_px);
                draw_toe_part(&mut prob, &grid, cam, base, (0.0, 0.18), 0.012, 255);
                let mut head = GrayImage::new(grid.width_px, grid.height_px);
                draw_toe_part(&mut head, &grid, cam, base, (head_from_m, 0.24), 0.008, 200);
                (prob, head)
            })
            .unzip()
    };
    let height = |ground: &[GrayImage], heads: &[GrayImage], cfg: &HypothesisConfig| {
        let out = find_hypotheses_with_heads(ground, heads, &cams, &grid, cfg).unwrap();
        let h: Vec<_> = out.accepted().collect();
        assert_eq!(h.len(), 1, "{:?}", out.hypotheses.iter().map(|h| h.rejection).collect::<Vec<_>>());
        assert!((h[0].mean_m - base).norm() < 1e-3);
        h[0].height_m
    };
    let (prob, head) = maps(0.18);
    let on = HypothesisConfig { toe_end_head_threshold: 0.5, ..HypothesisConfig::default() };
    let off = HypothesisConfig { toe_end_head_threshold: 1.0, ..on.clone() };
    let stem = height(&prob, &[], &on);
    assert!((stem - 0.18).abs() < 0.003, "no head maps: {stem}");
    let ignored = height(&prob, &head, &off);
    assert!((ignored - 0.18).abs() < 0.003, "cue off: {ignored}");
    let followed = height(&prob, &head, &on);
    assert!((followed - 0.24).abs() < 0.003, "{followed}");
    // The head map below the threshold (200 < 0.8 x 255) is not on.
    let high = HypothesisConfig { toe_end_head_threshold: 0.8, ..on.clone() };
    assert!((height(&prob, &head, &high) - 0.18).abs() < 0.003);
    // A 20 mm gap in height before the head: not bridged.
    let (prob, head) = maps(0.20);
    let gapped = height(&prob, &head, &on);
    assert!((gapped - 0.18).abs() < 0.003, "{gapped}");
    // Head images of the wrong count are refused.
    let e = find_hypotheses_with_heads(&prob, &head[..2], &cams, &grid, &on).unwrap_err();
    assert!(e.to_string().contains("2 head images"), "{e}");
}

/// Two spears of a crown 30 mm apart, nearly on one ray from camera 1: their toes merge
/// there into one blob, whose far end is the taller one's tip. With
/// `shared_toe_max_offset_m` that far end gives its height to the taller spear only
/// (its toe line passes through it); with the default, to neither.
#[test]
fn a_blob_merged_from_two_toes_gives_its_height_to_the_spear_whose_line_reaches_its_far_end() {
    let calib = Calibration::nominal(1024, 768).unwrap();
    let cams: Vec<CameraGeometry> = calib.cameras.iter().map(|c| CameraGeometry { foot_m: c.foot_m(), height_m: c.centre_m().z }).collect();
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let a = Vector2::new(0.42, 0.03);
    let u = (a - cams[1].foot_m).normalize();
    let (c, s) = (10f64.to_radians().cos(), 10f64.to_radians().sin());
    let b = a + 0.03 * Vector2::new(c * u.x - s * u.y, s * u.x + c * u.y);
    let (ha, hb) = (0.21, 0.24);
    // The setting: merged in camera 1 only (toes 12 mm wide side by side at under 12 mm
    // apart there, farther apart in the others).
    let lateral = |cam: &CameraGeometry| (b - a).perp(&(a - cam.foot_m).normalize()).abs();
    assert!(lateral(&cams[1]) < 0.008, "{}", lateral(&cams[1]));
    assert!(lateral(&cams[0]) > 0.016 && lateral(&cams[2]) > 0.016, "{} {}", lateral(&cams[0]), lateral(&cams[2]));
    let ground: Vec<GrayImage> = cams
        .iter()
        .map(|cam| {
            let mut img = GrayImage::new(grid.width_px, grid.height_px);
            draw_toe(&mut img, &grid, cam, a, ha, 0.012);
            draw_toe(&mut img, &grid, cam, b, hb, 0.012);
            img
        })
        .collect();
    // Which toes gave the height shows in its variance: the floor
    // `min_height_variance_m2` times 3 / (toes), plus their heights' spread (~0 here).
    let floor = HypothesisConfig::default().min_height_variance_m2;
    let found = |cfg: &HypothesisConfig, at: Vector2<f64>| {
        let out = find_hypotheses(&ground, &cams, &grid, cfg).unwrap();
        assert_eq!(out.blobs.iter().filter(|bl| bl.camera == 1).count(), 1, "camera 1's toes merge");
        let h = out.accepted().find(|h| (h.mean_m - at).norm() < 0.004).expect("found");
        (h.height_m, h.height_variance_m2 / floor)
    };
    // Without the rule the shared blob gives neither spear a height: two toes each.
    let off = HypothesisConfig::default();
    for (at, truth) in [(a, ha), (b, hb)] {
        let (h, toes_var) = found(&off, at);
        assert!((h - truth).abs() < 0.003, "{h:.4} m, true {truth}");
        assert!(toes_var > 1.4, "two toes: {toes_var:.2} floors");
    }
    let rule = HypothesisConfig { shared_toe_max_offset_m: 0.003, ..off };
    let (h, toes_var) = found(&rule, b);
    assert!((h - hb).abs() < 0.003, "taller spear {h:.4} m, true {hb}");
    assert!(toes_var < 1.1, "the taller spear's height rests on three toes: {toes_var:.2} floors");
    // The shorter spear's line misses the far end by the toes' spacing: it does not get it.
    let (h, toes_var) = found(&rule, a);
    assert!((h - ha).abs() < 0.003 && toes_var > 1.4, "shorter spear {h:.4} m ({toes_var:.2} floors), true {ha}");
}
