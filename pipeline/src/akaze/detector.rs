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

use super::scale_space::{Level, Plane};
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

/// A response maximum of one level (level pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Candidate {
    pub x: usize,
    pub y: usize,
    /// The response L_det at (x, y).
    pub value: f32,
    /// Sub-pixel offset of the quadratic fit; None when unstable (the candidate still
    /// suppresses weaker neighbours, as in OpenCV, but is not reported).
    pub offset: Option<(f32, f32)>,
}

/// Marks of candidates on a w x h grid: index + 1 into a candidate list, 0 for none.
/// Allocated zeroed, so only the pages around candidates are ever touched.
struct Marks {
    w: usize,
    h: usize,
    idx: Vec<u32>,
}

impl Marks {
    fn new(w: usize, h: usize) -> Self {
        Self { w, h, idx: vec![0; w * h] }
    }

    /// The first mark (raster order) within distance `r` of (x, y), if any.
    fn find_neighbour(&self, x: usize, y: usize, r: usize) -> Option<usize> {
        let (x0, x1) = (x.saturating_sub(r), (x + r).min(self.w.saturating_sub(1)));
        let (y0, y1) = (y.saturating_sub(r), (y + r).min(self.h.saturating_sub(1)));
        let r2 = (r * r) as isize;
        for yy in y0..=y1 {
            for xx in x0..=x1 {
                let m = self.idx[yy * self.w + xx];
                if m != 0 {
                    let (ddx, ddy) = (xx as isize - x as isize, yy as isize - y as isize);
                    if ddx * ddx + ddy * ddy <= r2 {
                        return Some(m as usize - 1);
                    }
                }
            }
        }
        None
    }
}

/// Candidates of one level (determinant `det`): above `threshold`, strictly greater than
/// their 8 neighbours, at least `border` px from the edges; of two within `radius` px
/// (sigma_size), the weaker is dropped, scanning in raster order as OpenCV.
pub(crate) fn level_maxima(det: &Plane, border: usize, radius: usize, threshold: f32) -> Vec<Candidate> {
    let (w, h) = (det.w, det.h);
    let b = border;
    if 2 * b >= w || 2 * b >= h || b == 0 {
        return Vec::new();
    }
    let d = &det.data;
    let raw: Vec<(usize, usize, f32)> = (b..h - b)
        .into_par_iter()
        .with_min_len(8)
        .flat_map_iter(|y| {
            (b..w - b).filter_map(move |x| {
                let i = y * w + x;
                let v = d[i];
                if !v.is_finite() || v <= threshold {
                    return None;
                }
                let neighbours = [i - w - 1, i - w, i - w + 1, i - 1, i + 1, i + w - 1, i + w, i + w + 1];
                if neighbours.iter().any(|&j| d[j] >= v) { None } else { Some((x, y, v)) }
            })
        })
        .collect();
    let mut marks = Marks::new(w, h);
    let mut kept: Vec<Option<Candidate>> = Vec::with_capacity(raw.len());
    for (x, y, value) in raw {
        if let Some(j) = marks.find_neighbour(x, y, radius) {
            let Some(old) = kept[j] else { continue };
            if value > old.value {
                marks.idx[old.y * w + old.x] = 0;
                kept[j] = None;
            } else {
                continue;
            }
        }
        kept.push(Some(Candidate { x, y, value, offset: quadratic_offset(d, w, y * w + x) }));
        marks.idx[y * w + x] = kept.len() as u32;
    }
    kept.into_iter().flatten().collect()
}

/// Cross-level suppression: a candidate removes a weaker one on the finer level below it
/// within its own size projected onto that level, then (second sweep, coarse to fine) on
/// the coarser level above it within that level's size. Returns the survivors per level.
fn suppress_across_levels(levels: &[Level]) -> Vec<Vec<Option<Candidate>>> {
    let mut alive: Vec<Vec<Option<Candidate>>> = levels.iter().map(|l| l.candidates.iter().copied().map(Some).collect()).collect();
    let mut marks: Vec<Marks> = levels
        .iter()
        .map(|l| {
            let mut m = Marks::new(l.lt.w, l.lt.h);
            for (k, c) in l.candidates.iter().enumerate() {
                m.idx[c.y * l.lt.w + c.x] = k as u32 + 1;
            }
            m
        })
        .collect();
    let mut suppress = |from: usize, to: usize, project: &dyn Fn(usize) -> usize, radius: usize| {
        let (tw, th) = (marks[to].w, marks[to].h);
        for k in 0..alive[from].len() {
            let Some(c) = alive[from][k] else { continue };
            let (px, py) = (project(c.x).min(tw - 1), project(c.y).min(th - 1));
            if let Some(j) = marks[to].find_neighbour(px, py, radius)
                && let Some(other) = alive[to][j]
                && c.value > other.value
            {
                alive[to][j] = None;
                marks[to].idx[other.y * tw + other.x] = 0;
            }
        }
    };
    for i in 1..levels.len() {
        let ratio = (levels[i].ratio / levels[i - 1].ratio) as usize;
        suppress(i, i - 1, &|v| v * ratio, levels[i].sigma_size * ratio);
    }
    for i in (0..levels.len().saturating_sub(1)).rev() {
        let ratio = (levels[i + 1].ratio / levels[i].ratio) as usize;
        suppress(i, i + 1, &|v| v / ratio, levels[i + 1].sigma_size);
    }
    alive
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

/// All keypoints of the evolution, in input-image pixels.
pub(crate) fn detect(levels: &[Level]) -> Vec<RawKeypoint> {
    let mut out = Vec::new();
    for (li, (level, alive)) in levels.iter().zip(suppress_across_levels(levels)).enumerate() {
        let r = level.ratio;
        for c in alive.into_iter().flatten() {
            let Some((ox, oy)) = c.offset else { continue };
            out.push(RawKeypoint {
                level: li,
                // Level pixel centres sit at ratio·x + (ratio - 1)/2 in input pixels.
                x_px: (c.x as f32 + ox) * r + 0.5 * (r - 1.0),
                y_px: (c.y as f32 + oy) * r + 0.5 * (r - 1.0),
                // Diameter, as OpenCV: 2 · sigma_i · derivative factor.
                size_px: 2.0 * level.sigma_px * super::scale_space::DERIVATIVE_FACTOR,
                response: c.value,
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
