//! Keypoints: maxima of the scale-normalised Hessian determinant (BMVC 2013 §4.2).
//!
//! As OpenCV's `Find_Scale_Space_Extrema` and `Do_Subpixel_Refinement`:
//! 1. per level, a candidate is above the threshold and strictly greater than its 8
//!    neighbours; of two candidates closer than the level's sigma_size, the weaker is dropped;
//! 2. across levels, a candidate suppresses a weaker one on the previous (finer) level within
//!    its own size projected onto that level, then, in the other direction, on the next level;
//! 3. the position is refined by the maximum of the 2D quadratic fitted to the 3x3
//!    neighbourhood (Newton step from finite differences); a step beyond 1 px rejects it.
//!
//! Deliberate difference: the same-level neighbour search is a centred disc (OpenCV's loop
//! bounds leave out the last row and column of the square it filters with a disc).

use super::scale_space::Level;
use rayon::prelude::*;

/// A detected keypoint before orientation, in input-image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RawKeypoint {
    pub level: usize,
    pub x_px: f32,
    pub y_px: f32,
    pub size_px: f32,
    pub response: f32,
    pub octave: u32,
}

/// The first marked pixel of `mask` (w x h) within distance `r` of (x, y), if any.
fn find_neighbour(mask: &[bool], w: usize, h: usize, x: usize, y: usize, r: usize) -> Option<usize> {
    let (x0, x1) = (x.saturating_sub(r), (x + r).min(w.saturating_sub(1)));
    let (y0, y1) = (y.saturating_sub(r), (y + r).min(h.saturating_sub(1)));
    let r2 = (r * r) as isize;
    for yy in y0..=y1 {
        for xx in x0..=x1 {
            let idx = yy * w + xx;
            if mask[idx] {
                let (ddx, ddy) = (xx as isize - x as isize, yy as isize - y as isize);
                if ddx * ddx + ddy * ddy <= r2 {
                    return Some(idx);
                }
            }
        }
    }
    None
}

/// Candidates of one level: thresholded 8-neighbour maxima, thinned within sigma_size.
fn level_maxima(level: &Level, threshold: f32) -> Vec<bool> {
    let (w, h) = (level.ldet.w, level.ldet.h);
    let d = &level.ldet.data;
    let mut mask = vec![false; w * h];
    let b = level.border;
    if b + 1 >= h || b + 1 >= w || 2 * b >= w || 2 * b >= h {
        return mask;
    }
    for y in b..h - b {
        for x in b..w - b {
            let i = y * w + x;
            let v = d[i];
            if !v.is_finite() || v <= threshold {
                continue;
            }
            let neighbours = [i - w - 1, i - w, i - w + 1, i - 1, i + 1, i + w - 1, i + w, i + w + 1];
            if neighbours.iter().any(|&j| d[j] >= v) {
                continue;
            }
            if let Some(j) = find_neighbour(&mask, w, h, x, y, level.sigma_size) {
                if v > d[j] {
                    mask[j] = false;
                } else {
                    continue;
                }
            }
            mask[i] = true;
        }
    }
    mask
}

/// The keypoint masks of all levels after same-level and cross-level suppression.
fn scale_space_maxima(levels: &[Level], threshold: f32) -> Vec<Vec<bool>> {
    let mut masks: Vec<Vec<bool>> = levels.par_iter().map(|l| level_maxima(l, threshold)).collect();
    // A keypoint suppresses weaker ones on the finer level below it.
    for i in 1..levels.len() {
        let (lo, hi) = masks.split_at_mut(i);
        let (prev_mask, mask) = (&mut lo[i - 1], &hi[0]);
        let (cur, prev) = (&levels[i], &levels[i - 1]);
        let ratio = (cur.ratio / prev.ratio) as usize;
        let radius = cur.sigma_size * ratio;
        let (w, pw, ph) = (cur.ldet.w, prev.ldet.w, prev.ldet.h);
        for (j, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
            let (x, y) = (j % w, j / w);
            let (px, py) = ((x * ratio).min(pw - 1), (y * ratio).min(ph - 1));
            if let Some(k) = find_neighbour(prev_mask, pw, ph, px, py, radius)
                && cur.ldet.data[j] > prev.ldet.data[k]
            {
                prev_mask[k] = false;
            }
        }
    }
    // And on the coarser level above it.
    for i in (0..levels.len().saturating_sub(1)).rev() {
        let (lo, hi) = masks.split_at_mut(i + 1);
        let (mask, next_mask) = (&lo[i], &mut hi[0]);
        let (cur, next) = (&levels[i], &levels[i + 1]);
        let ratio = (next.ratio / cur.ratio) as usize;
        let radius = next.sigma_size;
        let (w, nw, nh) = (cur.ldet.w, next.ldet.w, next.ldet.h);
        for (j, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
            let (x, y) = (j % w, j / w);
            let (nx, ny) = ((x / ratio).min(nw - 1), (y / ratio).min(nh - 1));
            if let Some(k) = find_neighbour(next_mask, nw, nh, nx, ny, radius)
                && cur.ldet.data[j] > next.ldet.data[k]
            {
                next_mask[k] = false;
            }
        }
    }
    masks
}

/// Sub-pixel offset of the maximum of the quadratic through the 3x3 neighbourhood of `i`:
/// the Newton step -H⁻¹ ∇ with central differences. None when it leaves the pixel's
/// neighbourhood (|offset| > 1 px), i.e. the fit is not a stable maximum there.
pub(crate) fn quadratic_offset(d: &[f32], w: usize, i: usize) -> Option<(f32, f32)> {
    let c = d[i];
    let gx = 0.5 * (d[i + 1] - d[i - 1]);
    let gy = 0.5 * (d[i + w] - d[i - w]);
    let hxx = d[i + 1] + d[i - 1] - 2.0 * c;
    let hyy = d[i + w] + d[i - w] - 2.0 * c;
    let hxy = 0.25 * (d[i + w + 1] + d[i - w - 1] - d[i - w + 1] - d[i + w - 1]);
    let det = hxx * hyy - hxy * hxy;
    let (ox, oy) = if det.abs() > f32::EPSILON * (hxx.abs() + hyy.abs()).powi(2) {
        ((-hyy * gx + hxy * gy) / det, (hxy * gx - hxx * gy) / det)
    } else {
        (0.0, 0.0)
    };
    (ox.abs() <= 1.0 && oy.abs() <= 1.0 && ox.is_finite() && oy.is_finite()).then_some((ox, oy))
}

/// All keypoints of the evolution above `threshold`, in input-image pixels.
pub(crate) fn detect(levels: &[Level], threshold: f32) -> Vec<RawKeypoint> {
    let masks = scale_space_maxima(levels, threshold);
    let mut out = Vec::new();
    for (li, (level, mask)) in levels.iter().zip(&masks).enumerate() {
        let w = level.ldet.w;
        let r = level.ratio;
        for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
            let Some((ox, oy)) = quadratic_offset(&level.ldet.data, w, i) else { continue };
            let (x, y) = ((i % w) as f32, (i / w) as f32);
            out.push(RawKeypoint {
                level: li,
                // Level pixel centres sit at ratio·x + (ratio - 1)/2 in input pixels.
                x_px: (x + ox) * r + 0.5 * (r - 1.0),
                y_px: (y + oy) * r + 0.5 * (r - 1.0),
                // Diameter, as OpenCV: 2 · sigma_i · derivative factor.
                size_px: 2.0 * level.sigma_px * super::scale_space::DERIVATIVE_FACTOR,
                response: level.ldet.data[i],
                octave: level.octave,
            });
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn quadratic_offset_recovers_the_peak_of_a_sampled_quadratic() {
        // f(x, y) = -(x - 0.3)² - 2 (y + 0.2)² + 0.5 (x - 0.3)(y + 0.2) sampled on a 3x3 grid.
        let f = |x: f32, y: f32| -(x - 0.3).powi(2) - 2.0 * (y + 0.2).powi(2) + 0.5 * (x - 0.3) * (y + 0.2);
        let mut d = vec![0.0f32; 9];
        for y in 0..3 {
            for x in 0..3 {
                d[y * 3 + x] = f(x as f32 - 1.0, y as f32 - 1.0);
            }
        }
        let (ox, oy) = quadratic_offset(&d, 3, 4).unwrap();
        assert!((ox - 0.3).abs() < 1e-5 && (oy + 0.2).abs() < 1e-5, "{ox} {oy}");
    }
}
