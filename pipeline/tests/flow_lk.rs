//! LK ground motion recovers known shifts; the hand-written pyramidal LK agrees point by
//! point with kornia's `calc_optical_flow_pyr_lk` (a second implementation), rejects
//! flat windows and windows that leave the image, and its pyramid matches kornia's.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use kornia_image::{Image, ImageSize};
use kornia_imgproc::optical_flow_pyr_lk::{BorderMode, PyrLKParams, calc_optical_flow_pyr_lk};
use kornia_imgproc::pyramid::pyrdown_f32;
use pipeline::config::FlowConfig;
use pipeline::flow::lk::{LkParams, Pyramid, track};
use pipeline::flow::{FlowState, ground_motion};
use pipeline::ground::GroundGrid;
use pipeline::synthetic::value_noise;

fn grid() -> GroundGrid {
    GroundGrid::from_bounds(0.25, 0.85, -0.5, 0.5, 0.002).unwrap()
}

/// Soil-like texture of `w` x `h` px whose content moves by `+shift_px`.
fn texture_wh(w: u32, h: u32, shift_px: (f64, f64), seed: u64) -> Vec<u8> {
    let mut v = Vec::with_capacity((w * h) as usize);
    for r in 0..h {
        for c in 0..w {
            // Content moves by +shift: sample the texture at (c - sx, r - sy).
            let (x, y) = (f64::from(c) - shift_px.0, f64::from(r) - shift_px.1);
            let n = 0.6 * value_noise(x, y, 4.0, 7 + seed) + 0.4 * value_noise(x, y, 11.0, 9 + seed);
            v.push((40.0 + 170.0 * n).round() as u8);
        }
    }
    v
}

fn texture(grid: &GroundGrid, shift_px: (f64, f64)) -> Vec<u8> {
    texture_wh(grid.width_px, grid.height_px, shift_px, 0)
}

#[test]
fn lk_recovers_known_subpixel_shift() {
    let grid = grid();
    let cfg = FlowConfig::default();
    for &(sc, sr) in &[(0.37, -0.71), (-2.25, 16.4), (0.0, 5.5)] {
        let a = texture(&grid, (0.0, 0.0));
        let b = texture(&grid, (sc, sr));
        let m = ground_motion(&a, &b, &grid, [0.0, 0.0], &cfg).unwrap();
        assert!(m.measured, "{m:?}");
        // ground (dx, dy) = (-drow, -dcol) * res
        let (dc, dr) = (-m.displacement_m[1] / grid.m_per_px, -m.displacement_m[0] / grid.m_per_px);
        assert!((dc - sc).abs() < 0.05 && (dr - sr).abs() < 0.05, "shift ({sc}, {sr}) px measured ({dc:.3}, {dr:.3}) px, {m:?}");
        assert!(m.variance_m2.iter().all(|v| v.is_finite() && *v > 0.0));
    }
}

/// The initial guess (the previous U_k) lets the pyramid reach a shift beyond its range.
#[test]
fn lk_uses_the_initial_guess() {
    let grid = grid();
    let cfg = FlowConfig::default();
    let (sc, sr) = (-31.3, 42.6);
    let a = texture(&grid, (0.0, 0.0));
    let b = texture(&grid, (sc, sr));
    // pixel (dcol, drow) = (-dy, -dx) / res, so the guess in metres is (-drow, -dcol) * res.
    let guess = [-(sr - 1.5) * grid.m_per_px, -(sc + 2.0) * grid.m_per_px];
    let m = ground_motion(&a, &b, &grid, guess, &cfg).unwrap();
    assert!(m.measured, "{m:?}");
    let (dc, dr) = (-m.displacement_m[1] / grid.m_per_px, -m.displacement_m[0] / grid.m_per_px);
    assert!((dc - sc).abs() < 0.05 && (dr - sr).abs() < 0.05, "measured ({dc:.3}, {dr:.3}) px, {m:?}");
}

fn to_kornia(img: &[u8], w: usize, h: usize) -> Image<f32, 1> {
    Image::new(ImageSize { width: w, height: h }, img.iter().map(|&p| f32::from(p) / 255.0).collect()).unwrap()
}

fn kornia_params(max_level: usize, min_eig: f64) -> PyrLKParams {
    PyrLKParams {
        max_level,
        use_initial_flow: true,
        border_mode: BorderMode::Reject,
        min_eigen_threshold: min_eig as f32,
        ..PyrLKParams::default()
    }
}

fn pyramids(a: &[u8], b: &[u8], w: usize, h: usize, levels: usize) -> (Pyramid, Pyramid) {
    let (mut pa, mut pb) = (Pyramid::new(), Pyramid::new());
    pa.build(a, w, h, levels).unwrap();
    pb.build(b, w, h, levels).unwrap();
    (pa, pb)
}

/// Point by point against kornia, for sub-pixel shifts and shifts only the pyramid
/// reaches (no initial guess), on two textures.
#[test]
fn lk_matches_kornia_point_by_point() {
    let (w, h) = (500usize, 300usize);
    let levels = 3;
    let min_eig = FlowConfig::default().min_eigen_threshold;
    // Points whose windows, before and after every shift, fit every level (level 3 is
    // 63 x 38 px, where the window centre must stay in [10, 52) x [10, 27)).
    let mut pts = Vec::new();
    for y in (92..=192).step_by(20) {
        for x in (104..=392).step_by(32) {
            pts.push([x as f32 + 0.3, y as f32 - 0.45]);
        }
    }
    let shifts = [(0.37, -0.71), (3.3, -2.6), (-12.4, 7.8), (15.2, 14.1), (-20.5, -6.25), (0.0, 0.0)];
    let mut compared = 0usize;
    for seed in [0u64, 5] {
        let a = texture_wh(w as u32, h as u32, (0.0, 0.0), seed);
        let ka = to_kornia(&a, w, h);
        for &(sx, sy) in &shifts {
            let b = texture_wh(w as u32, h as u32, (sx, sy), seed);
            let kb = to_kornia(&b, w, h);
            let kr = calc_optical_flow_pyr_lk(&ka, &kb, &pts, Some(&pts), &kornia_params(levels, min_eig)).unwrap();
            let (pa, pb) = pyramids(&a, &b, w, h, levels);
            let ours = track(&pa, &pb, &pts, &pts, &LkParams { min_eigen_threshold: min_eig, ..LkParams::default() }).unwrap();
            let mut both = 0usize;
            let mut status_differs = 0usize;
            for (i, (o, (k, &s))) in ours.iter().zip(kr.next_pts.iter().zip(&kr.status)).enumerate() {
                match (o, s) {
                    (Some(o), 1) => {
                        both += 1;
                        let (ex, ey) = (o[0] - k[0], o[1] - k[1]);
                        assert!(
                            ex.abs() < 0.02 && ey.abs() < 0.02,
                            "seed {seed} shift ({sx}, {sy}) point {i} {:?}: ours {o:?} kornia {k:?}",
                            pts[i]
                        );
                        // and near the truth
                        let (tx, ty) = (o[0] - pts[i][0] - sx as f32, o[1] - pts[i][1] - sy as f32);
                        assert!(tx.abs() < 0.25 && ty.abs() < 0.25, "seed {seed} shift ({sx}, {sy}) point {i}: ours {o:?}");
                    }
                    (None, 0) => {}
                    _ => status_differs += 1,
                }
            }
            // Nearly every point is tracked by both; rejections agree but for rare
            // borderline cases.
            assert!(both * 10 >= pts.len() * 9, "seed {seed} shift ({sx}, {sy}): both track {both} of {}", pts.len());
            assert!(status_differs <= 2, "seed {seed} shift ({sx}, {sy}): {status_differs} status differ");
            compared += both;
        }
    }
    assert!(compared >= 600, "{compared}");
}

/// The pyramid levels equal kornia's float `pyrdown_f32` to the u8 rounding that
/// accumulates by half a level per level.
#[test]
fn pyramid_matches_kornia_pyrdown() {
    for (w, h) in [(500usize, 300usize), (123, 77)] {
        let a = texture_wh(w as u32, h as u32, (0.0, 0.0), 3);
        let mut p = Pyramid::new();
        p.build(&a, w, h, 3).unwrap();
        let mut k = to_kornia(&a, w, h);
        for l in 1..=3 {
            let size = ImageSize { width: k.width().div_ceil(2), height: k.height().div_ceil(2) };
            let mut d = Image::<f32, 1>::from_size_val(size, 0.0).unwrap();
            pyrdown_f32(&k, &mut d).unwrap();
            let (lw, lh, ours) = p.level(l).unwrap();
            assert_eq!((lw, lh), (size.width, size.height));
            let worst = ours.iter().zip(d.as_slice()).map(|(&o, &r)| (f32::from(o) - 255.0 * r).abs()).fold(0.0f32, f32::max);
            assert!(worst <= 0.5 * l as f32 + 1e-3, "{w}x{h} level {l}: worst {worst}");
            k = d;
        }
    }
}

#[test]
fn flat_window_is_rejected_by_the_eigenvalue_test() {
    let (w, h) = (300usize, 200usize);
    // Left half flat grey, right half textured.
    let tex = texture_wh(w as u32, h as u32, (0.0, 0.0), 1);
    let mk = |shift: f64| {
        let t = texture_wh(w as u32, h as u32, (shift, 0.0), 1);
        (0..w * h).map(|i| if i % w < w / 2 { 128 } else { t[i] }).collect::<Vec<u8>>()
    };
    let (a, b) = (mk(0.0), mk(0.6));
    assert_ne!(tex, a);
    let pts = [[60.0f32, 100.0], [230.0, 100.0]];
    let (pa, pb) = pyramids(&a, &b, w, h, 2);
    let params = LkParams { min_eigen_threshold: 1e-6, ..LkParams::default() };
    let ours = track(&pa, &pb, &pts, &pts, &params).unwrap();
    assert_eq!(ours[0], None, "flat window tracked: {ours:?}");
    let q = ours[1].expect("textured window tracked");
    assert!((q[0] - 230.6).abs() < 0.1 && (q[1] - 100.0).abs() < 0.1, "{q:?}");
    // kornia agrees.
    let kr = calc_optical_flow_pyr_lk(&to_kornia(&a, w, h), &to_kornia(&b, w, h), &pts, Some(&pts), &kornia_params(2, 1e-6)).unwrap();
    assert_eq!(kr.status, vec![0, 1]);
    // A whole flat image: nothing tracked, and ground_motion falls back unmeasured.
    let grid = grid();
    let flat = vec![90u8; (grid.width_px * grid.height_px) as usize];
    let m = ground_motion(&flat, &flat, &grid, [0.001, -0.002], &FlowConfig::default()).unwrap();
    assert!(!m.measured && m.tracked_points == 0 && m.displacement_m == [0.001, -0.002], "{m:?}");
}

#[test]
fn windows_leaving_the_image_are_rejected() {
    let (w, h) = (500usize, 300usize);
    let a = texture_wh(w as u32, h as u32, (0.0, 0.0), 2);
    let b = texture_wh(w as u32, h as u32, (1.5, -0.5), 2);
    let (pa, pb) = pyramids(&a, &b, w, h, 3);
    let params = LkParams { min_eigen_threshold: 1e-6, ..LkParams::default() };
    let pts = [
        [5.0f32, 150.0],   // window leaves the left edge at level 0
        [496.0, 150.0],    // right edge
        [250.0, 4.0],      // top
        [250.0, 291.0],    // bottom
        [40.0, 150.0],     // fits level 0 but not level 3 (x = 5 there)
        [-30.0, 150.0],    // outside
        [f32::NAN, 150.0], // not a position
        [250.0, f32::INFINITY],
        [250.0, 150.0], // guess leaves the image: below
        [250.0, 150.0], // interior, tracked
    ];
    let mut init = pts;
    init[8] = [250.0, 600.0];
    let ours = track(&pa, &pb, &pts, &init, &params).unwrap();
    for (i, o) in ours.iter().enumerate().take(9) {
        assert_eq!(*o, None, "point {i} {:?} tracked to {o:?}", pts[i]);
    }
    let q = ours[9].expect("interior point tracked");
    assert!(q.iter().all(|v| v.is_finite()) && (q[0] - 251.5).abs() < 0.1 && (q[1] - 149.5).abs() < 0.1, "{q:?}");
    // A level that does not fit the window at all: nothing is tracked, nothing panics.
    let (ps, pn) = pyramids(&a[..40 * 30], &b[..40 * 30], 40, 30, 3);
    let small = track(&ps, &pn, &[[20.0, 15.0]], &[[20.0, 15.0]], &params).unwrap();
    assert_eq!(small, vec![None]);
}

#[test]
fn mismatched_inputs_are_errors() {
    let grid = grid();
    let cfg = FlowConfig::default();
    let a = texture(&grid, (0.0, 0.0));
    assert!(ground_motion(&a, &a[1..], &grid, [0.0, 0.0], &cfg).is_err());
    let (pa, _) = pyramids(&a, &a, grid.width_px as usize, grid.height_px as usize, 3);
    let (pb, _) = pyramids(&a, &a, grid.width_px as usize, grid.height_px as usize, 2);
    assert!(track(&pa, &pb, &[[250.0, 150.0]], &[[250.0, 150.0]], &LkParams::default()).is_err());
    assert!(track(&pa, &pa, &[[250.0, 150.0]], &[], &LkParams::default()).is_err());
    assert!(Pyramid::new().build(&a, 7, 7, 3).is_err());
}

/// Reusing the previous step's next pyramid gives exactly the stateless result.
#[test]
fn flow_state_reuse_equals_stateless() {
    let grid = grid();
    let cfg = FlowConfig::default();
    let imgs: Vec<Vec<u8>> = [(0.0, 0.0), (0.8, 3.1), (1.7, 6.0), (1.7, 6.0)].iter().map(|&s| texture(&grid, s)).collect();
    let mut state = FlowState::new();
    let mut guess = [0.0, 0.0];
    for pair in imgs.windows(2).chain(std::iter::once(&imgs[..2])) {
        let s = state.ground_motion(&pair[0], &pair[1], &grid, guess, &cfg).unwrap();
        let f = ground_motion(&pair[0], &pair[1], &grid, guess, &cfg).unwrap();
        assert_eq!(s, f);
        assert!(s.measured);
        guess = s.displacement_m;
    }
}
