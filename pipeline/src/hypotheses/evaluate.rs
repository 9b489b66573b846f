//! Hypotheses from triples of blobs: the lines refit near the base ([`refine_base`]), the
//! evaluation of a triple (eqs. 4.1–4.3 and the acceptance test) and the greedy
//! suppression of overlapping hypotheses.

use super::geometry::{height_from_toe, intersect_lines, steiner_matrix, tls_line, triangulate_tip};
use super::{Blob, CameraGeometry, Hypothesis, HypothesisOutput, Rejection};
use crate::config::HypothesisConfig;
use crate::ground::GroundGrid;
use image::GrayImage;
use nalgebra::{Matrix2, Vector2, Vector3};

/// Refits each blob's line to its pixels near the hypothesis's base only (the toe's
/// ground-contact end, where a spear is straight and neighbouring toes separate) and
/// re-intersects them: a bent spear's whole-toe line misses its base by a few mm, and a
/// neighbour merged into the far part of a toe tilts the whole-toe line. The pixels used
/// lie within `base_refine_halfwidth_m` of the line through the current mean along the
/// current line's direction and between
/// `base_refine_back_m` before the current mean and `base_refine_length_m` beyond it
/// along the toe (a shorter spear standing in front, whose toe ends before this base,
/// is left out); repeated `base_refine_iterations` times. A blob with fewer than
/// `base_refine_min_px` such pixels keeps its line. `None` when disabled or when the
/// refit lines do not intersect.
#[must_use]
pub fn refine_base(blobs: [&Blob; 3], vertices: [Vector2<f64>; 3], cfg: &HypothesisConfig) -> Option<[Vector2<f64>; 3]> {
    refine_base_lines(blobs, vertices, cfg).map(|(v, _)| v)
}

/// Three 2-D points or directions, one per camera (m, or unit vectors).
pub(super) type PerCamera = [Vector2<f64>; 3];

/// [`refine_base`] with the refit lines' unit directions (oriented as the blobs'; a
/// blob that kept its line keeps its direction).
pub(super) fn refine_base_lines(blobs: [&Blob; 3], vertices: PerCamera, cfg: &HypothesisConfig) -> Option<(PerCamera, PerCamera)> {
    if !refine_enabled(cfg) {
        return None;
    }
    let mut lines: [(Vector2<f64>, Vector2<f64>); 3] = [0, 1, 2].map(|i| (blobs[i].centroid_m, blobs[i].direction));
    let mut v = vertices;
    let hw = cfg.base_refine_halfwidth_m.max(0.0);
    // extract_blobs lists a blob's pixels in raster order of the ground grid, so x never
    // increases along them; for such a list only the run whose x a corridor can reach is
    // tested below (any other list is tested whole).
    let raster_order = blobs.map(|b| b.pixels_m.windows(2).all(|w| w[0].x >= w[1].x));
    for _ in 0..cfg.base_refine_iterations {
        let mu = (v[0] + v[1] + v[2]) / 3.0;
        for ((line, b), sorted) in lines.iter_mut().zip(blobs).zip(raster_order) {
            let d = line.1;
            // The corridor runs through the current mean, not along the line: the mean
            // is the three views' consensus, a merged toe's line can be 10 mm aside.
            let p = mu;
            // The corridor's x range (d is a unit vector): s d.x + t n.x for s in
            // [-back, length] and |t| <= hw, with a micrometre to spare, so that the
            // pixels passing the test are the same, in the same order.
            let (a, z) = (-cfg.base_refine_back_m * d.x, cfg.base_refine_length_m * d.x);
            let x_hi = mu.x + a.max(z) + hw * d.y.abs() + 1e-6;
            let x_lo = mu.x + a.min(z) - hw * d.y.abs() - 1e-6;
            let (from, to) = if sorted {
                let from = b.pixels_m.partition_point(|q| q.x > x_hi);
                (from, from + b.pixels_m[from..].partition_point(|q| q.x >= x_lo))
            } else {
                (0, b.pixels_m.len())
            };
            let near: Vec<Vector2<f64>> = b.pixels_m[from..to]
                .iter()
                .filter(|q| {
                    let s = (*q - mu).dot(&d);
                    s >= -cfg.base_refine_back_m && s <= cfg.base_refine_length_m && (*q - p).perp(&d).abs() <= hw
                })
                .copied()
                .collect();
            if near.len() < cfg.base_refine_min_px.max(2) {
                continue;
            }
            if let Some((c, nd)) = tls_line(&near) {
                *line = (c, if nd.dot(&d) < 0.0 { -nd } else { nd });
            }
        }
        v = [
            intersect_lines(&lines[0].0, &lines[0].1, &lines[1].0, &lines[1].1)?,
            intersect_lines(&lines[0].0, &lines[0].1, &lines[2].0, &lines[2].1)?,
            intersect_lines(&lines[1].0, &lines[1].1, &lines[2].0, &lines[2].1)?,
        ];
    }
    Some((v, lines.map(|l| l.1)))
}

/// Whether the base refinement of [`refine_base`] runs.
pub(super) fn refine_enabled(cfg: &HypothesisConfig) -> bool {
    cfg.base_refine_length_m > 0.0 && cfg.base_refine_iterations > 0
}

/// Evaluates the triple of blobs `idx` with triangle `vertices_m` (eqs. 4.1–4.3 and the
/// acceptance test): mean, Steiner covariance, toe lengths and heights, the tip, the
/// t-test and the first reason of rejection. `toe_directions`: the toes' lines' unit
/// directions at the base (refit, [`refine_base_lines`]); `position_only[i]`: blob i
/// gives the line but not a height (it serves two hypotheses).
#[allow(clippy::too_many_arguments)]
pub(super) fn evaluate(
    idx: [usize; 3],
    vertices_m: [Vector2<f64>; 3],
    toe_directions: [Vector2<f64>; 3],
    position_only: [bool; 3],
    out: &HypothesisOutput,
    cameras: &[CameraGeometry],
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
) -> Hypothesis {
    let mean_m = (vertices_m[0] + vertices_m[1] + vertices_m[2]) / 3.0;
    let blobs: [&Blob; 3] = [&out.blobs[idx[0]], &out.blobs[idx[1]], &out.blobs[idx[2]]];
    let mean_score = blobs.iter().map(|b| b.score).sum::<f64>() / 3.0;
    let floor = Matrix2::identity() * cfg.min_position_variance_m2.max(0.0);
    let covariance_m2 = steiner_matrix(&vertices_m) * mean_score + floor;
    let Toes { toe_lengths_m, heights_m, oriented, measured } = measure_toes(&blobs, &mean_m, position_only, cameras, cfg);
    let nm = measured.len().max(1) as f64;
    let l_bar = measured.iter().map(|m| m.0).sum::<f64>() / nm;
    let mean_h = measured.iter().map(|m| m.1).sum::<f64>() / nm;
    // The tip triangulated from the toes' far ends (see `triangulate_tip`), or the mean h_i.
    let tip = if cfg.triangulate_tip && measured.len() >= 2 { tip_of_toes(&blobs, &measured, cameras) } else { None };
    let height_m = tip.map_or(mean_h, |(t, _)| t.z.max(0.0));
    // Sample variance of the h_i (with few toes, a spread of at least the floor), over n.
    let var_h = if measured.len() > 1 { measured.iter().map(|m| (m.1 - height_m).powi(2)).sum::<f64>() / (nm - 1.0) } else { 0.0 };
    let height_variance_m2 = var_h / nm + cfg.min_height_variance_m2.max(0.0) * 3.0 / nm;
    let t = ((l_bar - cfg.typical_toe_length_m) / (cfg.toe_length_sigma_m.max(1e-9) / nm.sqrt())).abs();
    let on_blob = on_any_mask(&out.masks, grid, &mean_m);
    let height_measured = measured.len() >= cfg.min_height_toes.clamp(1, 3);
    // A position-only triple (too few toes give a height) passes the tests that need no toe.
    let rejection = if !oriented {
        Some(Rejection::Orientation)
    } else if !height_measured && !cfg.accept_position_only {
        Some(Rejection::Truncated)
    } else if height_measured
        && tip.map_or_else(
            || measured.iter().any(|m| (m.1 - height_m).abs() > cfg.max_height_spread_m),
            |(_, residual)| residual > cfg.max_height_spread_m,
        )
    {
        Some(Rejection::HeightSpread)
    } else if mean_score >= cfg.max_mean_score {
        Some(Rejection::Score)
    } else if height_measured && t >= cfg.max_t {
        Some(Rejection::ToeLength)
    } else if !on_blob {
        Some(Rejection::NotOnBlob)
    } else if covariance_m2.norm() >= cfg.max_covariance_norm_m2 {
        Some(Rejection::Covariance)
    } else {
        None
    };
    Hypothesis {
        blobs: idx,
        vertices_m,
        mean_m,
        covariance_m2,
        mean_score,
        toe_lengths_m,
        heights_m,
        height_m,
        height_variance_m2,
        height_measured,
        t,
        tip_m: tip.map(|(p, _)| p),
        toe_directions,
        rejection,
    }
}

/// The toes of a triple seen from its mean.
struct Toes {
    /// l_i per blob, m.
    toe_lengths_m: [f64; 3],
    /// h_i per blob, m.
    heights_m: [f64; 3],
    /// Every toe lies beyond the base, away from its camera's foot.
    oriented: bool,
    /// (l_i, h_i, blob) of the toes that give a height, the outlier dropped.
    measured: Vec<(f64, f64, usize)>,
}

/// Toe length and height of each blob of a triple with mean `mean_m`; the toes that give
/// a height (untruncated, not `position_only`), less one whose height disagrees with the
/// other two (merged with a neighbour's, or its tip hidden) when those agree.
fn measure_toes(
    blobs: &[&Blob; 3],
    mean_m: &Vector2<f64>,
    position_only: [bool; 3],
    cameras: &[CameraGeometry],
    cfg: &HypothesisConfig,
) -> Toes {
    let mean_m = *mean_m;
    let mut toe_lengths_m = [0.0; 3];
    let mut heights_m = [0.0; 3];
    let mut oriented = true;
    let mut measured: Vec<(f64, f64, usize)> = Vec::new();
    for (i, b) in blobs.iter().enumerate() {
        let geo = &cameras[b.camera];
        let from_base = b.centroid_m - mean_m;
        // The toe lies beyond the base, away from the camera foot.
        if from_base.dot(&(mean_m - geo.foot_m)) <= 0.0 {
            oriented = false;
        }
        toe_lengths_m[i] =
            if cfg.toe_length_from_extent { (b.centroid_m + b.direction * b.extent_m.1 - mean_m).norm() } else { 2.0 * from_base.norm() };
        heights_m[i] = height_from_toe(toe_lengths_m[i], (mean_m - geo.foot_m).norm(), geo.height_m);
        // A toe cut by the grid border still gives a line through the base, not a length.
        if !b.truncated && !position_only[i] {
            measured.push((toe_lengths_m[i], heights_m[i], i));
        }
    }
    // A toe whose height disagrees with the others (merged with a neighbour's, or its
    // tip hidden) is dropped when the remaining ones agree.
    if measured.len() == 3 {
        let mean = measured.iter().map(|m| m.1).sum::<f64>() / 3.0;
        if measured.iter().any(|m| (m.1 - mean).abs() > cfg.max_height_spread_m)
            && let Some((worst, _)) = measured.iter().enumerate().max_by(|a, b| (a.1.1 - mean).abs().total_cmp(&(b.1.1 - mean).abs()))
        {
            measured.remove(worst);
        }
    }
    Toes { toe_lengths_m, heights_m, oriented, measured }
}

/// The tip triangulated from the rays through the measured toes' far ends
/// ([`triangulate_tip`]): (tip, largest distance from a ray).
fn tip_of_toes(blobs: &[&Blob; 3], measured: &[(f64, f64, usize)], cameras: &[CameraGeometry]) -> Option<(Vector3<f64>, f64)> {
    let rays: Vec<(Vector3<f64>, Vector3<f64>)> = measured
        .iter()
        .map(|m| {
            let b = blobs[m.2];
            let geo = &cameras[b.camera];
            let end = b.centroid_m + b.direction * b.extent_m.1;
            (Vector3::new(geo.foot_m.x, geo.foot_m.y, geo.height_m), Vector3::new(end.x, end.y, 0.0))
        })
        .collect();
    triangulate_tip(&rays)
}

/// mu_h ∈ I_b: the cell under the point, or one of its 8 neighbours (the base lies on
/// the toes' near ends, within a pixel), is set in any camera's mask.
fn on_any_mask(masks: &[GrayImage], grid: &GroundGrid, p: &Vector2<f64>) -> bool {
    let (c, r) = grid.pixel_from_ground(p);
    let (c, r) = (c.floor(), r.floor());
    for dr in -1..=1 {
        for dc in -1..=1 {
            let (cc, rr) = (c + f64::from(dc), r + f64::from(dr));
            if cc < 0.0 || rr < 0.0 || cc >= f64::from(grid.width_px) || rr >= f64::from(grid.height_px) {
                continue;
            }
            let (x, y) = (cc as u32, rr as u32);
            if masks.iter().any(|m| m.get_pixel_checked(x, y).is_some_and(|v| v.0[0] > 0)) {
                return true;
            }
        }
    }
    false
}

/// Greedy suppression: best (lowest mean score plus triangle size) first; a hypothesis
/// may share at most `max_shared_blobs` of its blobs with better ones (toes of two
/// spears on nearly one ray from a camera merge into one blob there), and means closer
/// than `min_separation_m` are one spear.
pub(super) fn suppress(hyps: &mut [Hypothesis], cfg: &HypothesisConfig) {
    let mut order: Vec<usize> = (0..hyps.len()).filter(|&i| hyps[i].accepted()).collect();
    let key = |h: &Hypothesis| h.mean_score + h.covariance_m2.trace().sqrt() / cfg.max_triangle_side_m.max(1e-9);
    order.sort_by(|&a, &b| key(&hyps[a]).total_cmp(&key(&hyps[b])));
    let mut used: Vec<usize> = Vec::new();
    let mut kept: Vec<Vector2<f64>> = Vec::new();
    for i in order {
        let h = &hyps[i];
        let shared = h.blobs.iter().filter(|b| used.contains(b)).count();
        let clash = shared > cfg.max_shared_blobs.min(2) || kept.iter().any(|k| (k - h.mean_m).norm() < cfg.min_separation_m);
        if clash {
            hyps[i].rejection = Some(Rejection::Suppressed);
        } else {
            used.extend_from_slice(&hyps[i].blobs);
            kept.push(hyps[i].mean_m);
        }
    }
}
