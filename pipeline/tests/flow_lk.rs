//! LK ground motion recovers a known sub-pixel shift of a smooth texture.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use pipeline::config::FlowConfig;
use pipeline::flow::ground_motion;
use pipeline::ground::GroundGrid;
use pipeline::synthetic::value_noise;

fn texture(grid: &GroundGrid, shift_px: (f64, f64)) -> Vec<u8> {
    let (w, h) = (grid.width_px, grid.height_px);
    let mut v = Vec::with_capacity((w * h) as usize);
    for r in 0..h {
        for c in 0..w {
            // Content moves by +shift: sample the texture at (c - sx, r - sy).
            let (x, y) = (f64::from(c) - shift_px.0, f64::from(r) - shift_px.1);
            let n = 0.6 * value_noise(x, y, 4.0, 7) + 0.4 * value_noise(x, y, 11.0, 9);
            v.push((40.0 + 170.0 * n).round() as u8);
        }
    }
    v
}

#[test]
fn lk_recovers_known_subpixel_shift() {
    let grid = GroundGrid::from_bounds(0.25, 0.85, -0.5, 0.5, 0.002).unwrap();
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
