//! Step 4 of Algorithm 1 and the bookkeeping of the adjustment: tracks are the connected
//! components of the matches over all views, triangulated by DLT and gated; their
//! reprojection RMSE, outlier removal and ground plane.

use super::OnlineCalibConfig;
use super::geometry::{self, CamFromWorld, PlaneFit};
use crate::calib::Camera;
use nalgebra::{Vector2, Vector3};

/// Pixel-scaled squared error of one observation (px²): the normalised residual times fx, fy.
pub(super) fn sq_err_px(cam: &Camera, pose: &CamFromWorld, p: &Vector3<f64>, x: &Vector2<f64>) -> Option<f64> {
    geometry::residual(pose, p, x).map(|r| (r.x * cam.k[(0, 0)]).powi(2) + (r.y * cam.k[(1, 1)]).powi(2))
}

/// Matches between two views: (view a, view b, feature index pairs).
pub(super) type MatchEdge<'a> = (usize, usize, &'a [(usize, usize)]);

/// A 3D point and its observations (view, undistorted normalised coordinates).
pub(super) struct Track {
    pub(super) point: Vector3<f64>,
    pub(super) obs: Vec<(usize, Vector2<f64>)>,
}

pub(super) fn rmse_px(cams: &[Camera], poses: &[CamFromWorld], tracks: &[Track]) -> (f64, usize) {
    let (mut se, mut n) = (0.0, 0usize);
    for t in tracks {
        for (c, x) in &t.obs {
            if let Some(e) = sq_err_px(&cams[*c], &poses[*c], &t.point, x) {
                se += e;
                n += 1;
            }
        }
    }
    ((se / n.max(1) as f64).sqrt(), n)
}

/// Drops the observations reprojecting beyond `limit_px` (`cams[view]` scales the error to
/// pixels), then the tracks left with fewer than two.
pub(super) fn drop_outliers(tracks: &mut Vec<Track>, cams: &[Camera], poses: &[CamFromWorld], limit_px: f64) {
    let limit_sq = limit_px * limit_px;
    for t in tracks.iter_mut() {
        let point = t.point;
        t.obs.retain(|(v, x)| sq_err_px(&cams[*v], &poses[*v], &point, x).is_some_and(|e| e <= limit_sq));
    }
    tracks.retain(|t| t.obs.len() >= 2);
}

/// Tracks: the connected components of the matches `edges` (view a, view b, index pairs)
/// over the features `norm` of every view (normalised coordinates), keeping the components
/// with at most one feature per view and at least two views, triangulated by DLT with the
/// views' `poses` and kept when every observation reprojects within `gate_px`
/// (`cams[view]` scales the error to pixels).
pub(super) fn build_tracks(
    norm: &[Vec<Vector2<f64>>],
    edges: &[MatchEdge<'_>],
    cams: &[Camera],
    poses: &[CamFromWorld],
    gate_px: f64,
) -> Vec<Track> {
    let mut offset = Vec::with_capacity(norm.len() + 1);
    offset.push(0usize);
    for v in norm {
        offset.push(offset[offset.len() - 1] + v.len());
    }
    let total = offset[norm.len()];
    let mut parent: Vec<usize> = (0..total).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for &(a, b, pairs) in edges {
        for &(i, j) in pairs {
            let (ra, rb) = (find(&mut parent, offset[a] + i), find(&mut parent, offset[b] + j));
            parent[ra] = rb;
        }
    }
    let mut members: std::collections::BTreeMap<usize, Vec<usize>> = std::collections::BTreeMap::new();
    for n in 0..total {
        let r = find(&mut parent, n);
        members.entry(r).or_default().push(n);
    }
    let view_of = |n: usize| offset.partition_point(|&o| o <= n) - 1;
    let gate_sq = gate_px * gate_px;
    let mut tracks = Vec::new();
    let mut seen = vec![false; norm.len()];
    for nodes in members.values() {
        if nodes.len() < 2 {
            continue;
        }
        seen.iter_mut().for_each(|s| *s = false);
        if nodes.iter().any(|&n| std::mem::replace(&mut seen[view_of(n)], true)) {
            continue; // two features of one view: an inconsistent track
        }
        let obs: Vec<(usize, Vector2<f64>)> = nodes.iter().map(|&n| (view_of(n), norm[view_of(n)][n - offset[view_of(n)]])).collect();
        let Some(point) = geometry::triangulate(poses, &obs) else { continue };
        let ok = obs.iter().all(|(v, x)| sq_err_px(&cams[*v], &poses[*v], &point, x).is_some_and(|e| e < gate_sq));
        if ok {
            tracks.push(Track { point, obs });
        }
    }
    tracks
}

/// The ground plane (RANSAC, then least squares) through the tracks' points.
pub(super) fn tracks_plane(tracks: &[Track], cfg: &OnlineCalibConfig) -> Option<PlaneFit> {
    let points: Vec<Vector3<f64>> = tracks.iter().map(|t| t.point).collect();
    geometry::fit_ground_plane(&points, cfg.plane_inlier_m, cfg.plane_iterations, cfg.seed)
}
