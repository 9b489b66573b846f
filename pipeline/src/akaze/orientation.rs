//! Dominant orientation (BMVC 2013 §4.3, after SURF: Bay et al., ECCV 2006), as OpenCV's
//! `Compute_Main_Orientation`.
//!
//! The first derivatives L_x, L_y of the keypoint's level are sampled on the 109 grid points
//! (i, j)·sigma_size with i² + j² < 36 (a disc of radius 6 sigma_size), weighted by a
//! Gaussian of sigma 2.5 grid steps. The gradient angles fall into 42 slices of 2π/42; a
//! window of 7 slices (π/3) slides around the circle and the largest vector sum of the
//! weighted gradients in a window gives the orientation. The window sum is linear, so it
//! is taken over per-slice sums.

use super::scale_space::Level;
use std::f32::consts::TAU;

/// Radius of the sampled disc in sigma_size steps (i² + j² < 6²).
const RADIUS_STEPS: i32 = 6;
/// Sigma of the Gaussian weight, in sigma_size steps (SURF's 2.5 s).
const WEIGHT_SIGMA_STEPS: f32 = 2.5;
/// Angular slices of the circle (0.15 rad each).
const SLICES: usize = 42;
/// Slices per window: 7 · 2π/42 = π/3, SURF's 60° window.
const WINDOW_SLICES: usize = 7;

/// The Gaussian weight of a grid point by its squared distance i² + j² (< 36) from the
/// centre, computed once instead of per sample and keypoint (the same expression, so the
/// same values).
static WEIGHTS: std::sync::LazyLock<[f32; (RADIUS_STEPS * RADIUS_STEPS) as usize]> = std::sync::LazyLock::new(|| {
    let s2 = 2.0 * WEIGHT_SIGMA_STEPS * WEIGHT_SIGMA_STEPS;
    let norm = 1.0 / (std::f32::consts::PI * s2);
    std::array::from_fn(|d2| norm * (-(d2 as f32) / s2).exp())
});

/// The dominant orientation (rad, in [0, 2π), image axes: x right, y down) of a keypoint at
/// (x_px, y_px) input pixels on `level`. 0 where the disc has no gradient.
pub(crate) fn main_orientation(level: &Level, x_px: f32, y_px: f32) -> f32 {
    let scale = level.sigma_size as isize;
    let x0 = (x_px / level.ratio).round() as isize;
    let y0 = (y_px / level.ratio).round() as isize;
    let mut sx = [0.0f32; SLICES];
    let mut sy = [0.0f32; SLICES];
    let weights = &*WEIGHTS;
    for i in -RADIUS_STEPS..=RADIUS_STEPS {
        for j in -RADIUS_STEPS..=RADIUS_STEPS {
            if i * i + j * j >= RADIUS_STEPS * RADIUS_STEPS {
                continue;
            }
            let wgt = weights[(i * i + j * j) as usize];
            let (x, y) = (x0 + j as isize * scale, y0 + i as isize * scale);
            let gx = wgt * level.lx.at_clamped(x, y);
            let gy = wgt * level.ly.at_clamped(x, y);
            let mut a = gy.atan2(gx);
            if a < 0.0 {
                a += TAU;
            }
            let mut slice = (a / (TAU / SLICES as f32)) as usize;
            if slice >= SLICES {
                slice = 0;
            }
            sx[slice] += gx;
            sy[slice] += gy;
        }
    }
    let (mut best, mut bx, mut by) = (-1.0f32, 0.0f32, 0.0f32);
    for start in 0..SLICES {
        let (mut wx, mut wy) = (0.0f32, 0.0f32);
        for k in 0..WINDOW_SLICES {
            wx += sx[(start + k) % SLICES];
            wy += sy[(start + k) % SLICES];
        }
        let n = wx * wx + wy * wy;
        if n > best {
            (best, bx, by) = (n, wx, wy);
        }
    }
    if best <= 0.0 {
        return 0.0;
    }
    let a = by.atan2(bx);
    if a < 0.0 { a + TAU } else { a }
}
