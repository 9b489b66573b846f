//! Step 2 of Algorithm 1: Hamming matching of AKAZE descriptors, brute force
//! ([`match_descriptors`]) or guided by a predicted position ([`match_guided`]): between
//! the cameras of a timestep through the prior's ground prediction ([`predict_via_ground`]),
//! and of one camera between timesteps through the median image flow.

use super::detection::Features;
use super::views::ground_point;
use super::{OnlineCalibConfig, PAIRS};
use crate::akaze::{self, Descriptor};
use crate::calib::{Calibration, Camera};
use nalgebra::{Point2, Vector2};

/// The upper median of `v` ([`crate::stats::upper_median`]), `None` when empty.
fn upper_median(mut v: Vec<f64>) -> Option<f64> {
    crate::stats::upper_median(&mut v)
}

/// Brute-force Hamming matches from `a` to `b` passing the ratio test and the cross-check
/// (b's best match in `a` is the same feature).
#[must_use]
pub fn match_descriptors(a: &[Descriptor], b: &[Descriptor], ratio: f32) -> Vec<(usize, usize)> {
    let best_two = |q: &Descriptor, set: &[Descriptor]| {
        let (mut i1, mut d1, mut d2) = (usize::MAX, u32::MAX, u32::MAX);
        for (i, d) in set.iter().enumerate() {
            let h = akaze::hamming(q, d);
            if h < d1 {
                (d2, d1, i1) = (d1, h, i);
            } else if h < d2 {
                d2 = h;
            }
        }
        (i1, d1, d2)
    };
    let back: Vec<usize> = b.iter().map(|q| best_two(q, a).0).collect();
    a.iter()
        .enumerate()
        .filter_map(|(i, q)| {
            let (j, d1, d2) = best_two(q, b);
            let passes = j != usize::MAX && (d2 == u32::MAX || (d1 as f32) < ratio * d2 as f32);
            (passes && back[j] == i).then_some((i, j))
        })
        .collect()
}

/// Where the prior expects the feature at pixel `q` of camera `from` in camera `to`: its
/// ray meets the nominal ground z = 0 and is projected (the scene is mostly ground).
#[must_use]
pub fn predict_via_ground(from: &Camera, to: &Camera, q: &Point2<f64>) -> Option<Point2<f64>> {
    let p = ground_point(from, q)?;
    to.project(&p).filter(|x| x.x >= 0.0 && x.y >= 0.0 && x.x < f64::from(to.width) && x.y < f64::from(to.height))
}

/// Predicted positions for guided matching: `a_in_b[i]` is where feature i of view a is
/// expected in view b, `b_in_a[j]` the converse; `a_px`, `b_px` the features' positions.
#[derive(Debug, Clone, Copy)]
pub struct Guide<'a> {
    /// Predictions of a's features in b (px).
    pub a_in_b: &'a [Option<Point2<f64>>],
    /// Predictions of b's features in a (px).
    pub b_in_a: &'a [Option<Point2<f64>>],
    /// a's feature positions (px).
    pub a_px: &'a [Point2<f64>],
    /// b's feature positions (px).
    pub b_px: &'a [Point2<f64>],
    /// Search radius (px).
    pub radius_px: f64,
}

/// Features bucketed on a grid of `cell_px` cells for radius queries.
struct Buckets {
    cell_px: f64,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<usize>>,
}

impl Buckets {
    fn new(px: &[Point2<f64>], cell_px: f64) -> Self {
        let max_x = px.iter().map(|p| p.x).fold(0.0, f64::max);
        let max_y = px.iter().map(|p| p.y).fold(0.0, f64::max);
        let cols = (max_x / cell_px) as usize + 1;
        let rows = (max_y / cell_px) as usize + 1;
        let mut cells = vec![Vec::new(); cols * rows];
        for (i, p) in px.iter().enumerate() {
            if p.x >= 0.0 && p.y >= 0.0 {
                cells[(p.y / cell_px) as usize * cols + (p.x / cell_px) as usize].push(i);
            }
        }
        Self { cell_px, cols, rows, cells }
    }

    /// Indices of the features within `radius` of `q`.
    fn near<'s>(&'s self, px: &'s [Point2<f64>], q: Point2<f64>, radius: f64) -> impl Iterator<Item = usize> + 's {
        let lo = |v: f64| ((v - radius) / self.cell_px).floor().max(0.0) as usize;
        let (c0, r0) = (lo(q.x), lo(q.y));
        let c1 = (((q.x + radius) / self.cell_px).floor().max(0.0) as usize).min(self.cols - 1);
        let r1 = (((q.y + radius) / self.cell_px).floor().max(0.0) as usize).min(self.rows - 1);
        (r0..=r1)
            .flat_map(move |r| (c0..=c1).map(move |c| r * self.cols + c))
            .filter(|&k| k < self.cells.len())
            .flat_map(move |k| self.cells[k].iter().copied())
            .filter(move |&j| (px[j] - q).norm_squared() <= radius * radius)
    }
}

/// Guided Hamming matching: each feature is compared only with the other view's features
/// within [`Guide::radius_px`] of its predicted position; the best passes the ratio test
/// against the second best in that radius (or, alone there, `max_hamming_bits`), and
/// the match is kept when it is mutual (the same pair wins in both directions).
#[must_use]
pub fn match_guided(a: &[Descriptor], b: &[Descriptor], guide: &Guide<'_>, ratio: f32, max_hamming_bits: u32) -> Vec<(usize, usize)> {
    let radius = guide.radius_px;
    let best = |q: &Descriptor, pred: Option<Point2<f64>>, set: &[Descriptor], px: &[Point2<f64>], buckets: &Buckets| {
        let pred = pred?;
        let (mut i1, mut d1, mut d2) = (usize::MAX, u32::MAX, u32::MAX);
        for j in buckets.near(px, pred, radius) {
            let h = akaze::hamming(q, &set[j]);
            if h < d1 {
                (d2, d1, i1) = (d1, h, j);
            } else if h < d2 {
                d2 = h;
            }
        }
        let passes = i1 != usize::MAX && d1 <= max_hamming_bits && (d2 == u32::MAX || (d1 as f32) < ratio * d2 as f32);
        passes.then_some(i1)
    };
    let cell = radius.max(8.0);
    let (ba, bb) = (Buckets::new(guide.a_px, cell), Buckets::new(guide.b_px, cell));
    let back: Vec<Option<usize>> =
        b.iter().enumerate().map(|(j, q)| best(q, guide.b_in_a.get(j).copied().flatten(), a, guide.a_px, &ba)).collect();
    a.iter()
        .enumerate()
        .filter_map(|(i, q)| {
            let j = best(q, guide.a_in_b.get(i).copied().flatten(), b, guide.b_px, &bb)?;
            (back[j] == Some(i)).then_some((i, j))
        })
        .collect()
}

/// Step 2 for one timestep: the matches of each of [`PAIRS`], guided by the prior's ground
/// prediction or brute force.
pub(super) fn spatial_matches(feats: &[Features; 3], prior: &Calibration, cfg: &OnlineCalibConfig) -> [Vec<(usize, usize)>; 3] {
    PAIRS.map(|(a, b)| match cfg.guide_radius_px {
        Some(radius_px) => {
            let (ca, cb) = (&prior.cameras[a], &prior.cameras[b]);
            let ab: Vec<Option<Point2<f64>>> = feats[a].px.iter().map(|q| predict_via_ground(ca, cb, q)).collect();
            let ba: Vec<Option<Point2<f64>>> = feats[b].px.iter().map(|q| predict_via_ground(cb, ca, q)).collect();
            let guide = Guide { a_in_b: &ab, b_in_a: &ba, a_px: &feats[a].px, b_px: &feats[b].px, radius_px };
            match_guided(&feats[a].desc, &feats[b].desc, &guide, cfg.ratio, cfg.max_hamming_bits)
        }
        None => match_descriptors(&feats[a].desc, &feats[b].desc, cfg.ratio),
    })
}

/// Matches of one camera's features between consecutive timesteps: brute force among
/// the strongest 300 of each, the median image flow of those matches, then guided matching
/// of every feature around its position moved by that flow (within
/// [`OnlineCalibConfig::guide_radius_px`], 40 px when brute force is configured).
pub(super) fn temporal_matches(a: &Features, b: &Features, cfg: &OnlineCalibConfig) -> Vec<(usize, usize)> {
    let (na, nb) = (a.px.len().min(300), b.px.len().min(300));
    let coarse = match_descriptors(&a.desc[..na], &b.desc[..nb], cfg.ratio);
    if coarse.is_empty() {
        return Vec::new();
    }
    let dx: Vec<f64> = coarse.iter().map(|&(i, j)| b.px[j].x - a.px[i].x).collect();
    let dy: Vec<f64> = coarse.iter().map(|&(i, j)| b.px[j].y - a.px[i].y).collect();
    let (Some(fx), Some(fy)) = (upper_median(dx), upper_median(dy)) else { return Vec::new() };
    let flow = Vector2::new(fx, fy);
    let ab: Vec<Option<Point2<f64>>> = a.px.iter().map(|p| Some(p + flow)).collect();
    let ba: Vec<Option<Point2<f64>>> = b.px.iter().map(|p| Some(p - flow)).collect();
    let guide = Guide { a_in_b: &ab, b_in_a: &ba, a_px: &a.px, b_px: &b.px, radius_px: cfg.guide_radius_px.unwrap_or(40.0) };
    match_guided(&a.desc, &b.desc, &guide, cfg.ratio, cfg.max_hamming_bits)
}
