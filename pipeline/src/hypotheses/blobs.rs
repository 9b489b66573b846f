//! Blobs of one camera's closed ground image (the threshold and closing are
//! [`super::closing`]): connected components (run-based, [`components_8`]), the split of
//! each component by bearing from the camera's ground foot, and each blob's measures.

use super::{Blob, CameraGeometry, HypothesisError};
use crate::config::HypothesisConfig;
use crate::ground::GroundGrid;
use image::GrayImage;
use nalgebra::{Matrix2, SymmetricEigen, Vector2};

/// Labels a binary image (8-connectivity) and measures its blobs: area, centroid,
/// eccentricity, TLS line, extent along the line. Blobs below `min_area_px` are dropped.
///
/// A vertical spear's toe lies on a ray from the camera's ground foot point, so toes of
/// neighbouring spears that touch in the image still differ in bearing from the foot:
/// each component is split by the bearing histogram of its pixels (seen from the foot),
/// and thinly spread bearings (a horizontal spear crossing the rays) are dropped.
///
/// # Errors
/// [`HypothesisError::Labelling`] when labelling fails.
pub fn extract_blobs(
    binary: &GrayImage,
    camera: usize,
    geometry: &CameraGeometry,
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
) -> Result<Vec<Blob>, HypothesisError> {
    let (w, h) = (binary.width() as usize, binary.height() as usize);
    if binary.as_raw().len() != w * h {
        return Err(HypothesisError::Labelling(format!("{} bytes for a {w}x{h} image", binary.as_raw().len())));
    }
    // Pixel lists per component (pixel-centre coordinates, raster order), and border flags.
    let mut pixels: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut border: Vec<bool> = Vec::new();
    for runs in components_8(binary.as_raw(), w) {
        let mut list = Vec::with_capacity(runs.iter().map(|r| (r.2 - r.1) as usize).sum());
        let mut at_border = false;
        for &(row, c0, c1) in &runs {
            at_border |= row == 0 || row as usize + 1 == h || c0 == 0 || c1 as usize == w;
            list.extend((c0..c1).map(|col| (f64::from(col) + 0.5, f64::from(row) + 0.5)));
        }
        pixels.push(list);
        border.push(at_border);
    }
    let min_area = cfg.min_blob_area_px.max(3) as usize;
    let mut blobs = Vec::new();
    for (label, px) in pixels.iter().enumerate() {
        if px.len() < min_area {
            continue;
        }
        for part in split_by_bearing(px, geometry, grid, cfg.split_gap_rad) {
            if part.len() < min_area {
                continue;
            }
            if let Some(b) = measure_blob(&part, camera, geometry, grid, cfg, border[label]) {
                blobs.push(b);
            }
        }
    }
    Ok(blobs)
}

/// The 8-connected components of the non-zero pixels of a `w`-wide row-major image,
/// each as its runs (row, first column, end column exclusive) in raster order, the
/// components ordered by their first pixel in raster order (OpenCV's and kornia's label
/// order). Run-based union-find: each row's runs are joined with the runs of the row
/// above that touch them, so the cost follows the runs, not the pixels, and no label
/// image is written (kornia's `connected_components` is the same algorithm but fills a
/// full `i32` label image, which we would then scan again; see docs/performance.md).
#[must_use]
pub fn components_8(pixels: &[u8], w: usize) -> Vec<Vec<(u32, u32, u32)>> {
    if w == 0 {
        return Vec::new();
    }
    let mut runs: Vec<(u32, u32, u32)> = Vec::new();
    let mut parent: Vec<u32> = Vec::new();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            let p = parent[x as usize];
            parent[x as usize] = parent[p as usize];
            x = p;
        }
        x
    }
    let mut prev = 0..0usize;
    for (row, line) in pixels.chunks_exact(w).enumerate() {
        let first = runs.len();
        let mut x = 0usize;
        let mut pi = prev.start;
        while x < w {
            // Skip zeros eight at a time.
            while x + 8 <= w && line[x..x + 8].iter().all(|&v| v == 0) {
                x += 8;
            }
            while x < w && line[x] == 0 {
                x += 1;
            }
            if x >= w {
                break;
            }
            let start = x;
            while x < w && line[x] != 0 {
                x += 1;
            }
            let id = runs.len() as u32;
            runs.push((row as u32, start as u32, x as u32));
            parent.push(id);
            // Runs of the row above touching [start - 1, x] (8-connectivity).
            while pi < prev.end && (runs[pi].2 as usize) < start {
                pi += 1;
            }
            let mut k = pi;
            while k < prev.end && (runs[k].1 as usize) <= x {
                let (a, b) = (find(&mut parent, id), find(&mut parent, k as u32));
                // The smaller id (the earlier run in raster order) becomes the root.
                let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                parent[hi as usize] = lo;
                k += 1;
            }
            // The last touching run may also touch the next run of this row.
            pi = k.saturating_sub(1).max(prev.start);
        }
        prev = first..runs.len();
    }
    let mut label_of_root = vec![u32::MAX; runs.len()];
    let mut out: Vec<Vec<(u32, u32, u32)>> = Vec::new();
    for (id, &run) in runs.iter().enumerate() {
        let root = find(&mut parent, id as u32) as usize;
        if label_of_root[root] == u32::MAX {
            label_of_root[root] = out.len() as u32;
            out.push(Vec::new());
        }
        out[label_of_root[root] as usize].push(run);
    }
    out
}

/// Splits a component's pixels by their bearing from the camera foot: a histogram in
/// bins of `bin_rad`; bins holding fewer than a fifth of the fullest bin's pixels (and
/// at least [`MIN_TOE_BIN_PX`]) are not toe (a horizontal spear or a leaf crossing the
/// rays spreads thinly over many bins) and their pixels are dropped; each run of the
/// remaining bins is one toe.
fn split_by_bearing(px: &[(f64, f64)], geometry: &CameraGeometry, grid: &GroundGrid, bin_rad: f64) -> Vec<Vec<(f64, f64)>> {
    if bin_rad.is_nan() || bin_rad <= 0.0 || px.len() < 2 {
        return vec![px.to_vec()];
    }
    let bearing = |p: &(f64, f64)| {
        let g = grid.ground_from_pixel(p.0, p.1) - geometry.foot_m;
        g.y.atan2(g.x)
    };
    let tagged: Vec<(f64, (f64, f64))> = px.iter().map(|p| (bearing(p), *p)).collect();
    let lo = tagged.iter().map(|t| t.0).fold(f64::INFINITY, f64::min);
    let hi = tagged.iter().map(|t| t.0).fold(f64::NEG_INFINITY, f64::max);
    let nbins = (((hi - lo) / bin_rad).floor() as usize + 1).min(100_000);
    let bin_of = |b: f64| (((b - lo) / bin_rad).floor() as usize).min(nbins - 1);
    let mut counts = vec![0usize; nbins];
    for t in &tagged {
        counts[bin_of(t.0)] += 1;
    }
    let peak = counts.iter().copied().max().unwrap_or(0);
    let keep_min = (peak / 5).max(MIN_TOE_BIN_PX);
    // Run id per bin (usize::MAX: dropped).
    let mut run_of = vec![usize::MAX; nbins];
    let mut runs = 0usize;
    let mut in_run = false;
    for (i, &c) in counts.iter().enumerate() {
        if c >= keep_min {
            if !in_run {
                runs += 1;
                in_run = true;
            }
            run_of[i] = runs - 1;
        } else {
            in_run = false;
        }
    }
    let mut parts = vec![Vec::new(); runs];
    for (b, p) in tagged {
        let r = run_of[bin_of(b)];
        if let Some(part) = parts.get_mut(r) {
            part.push(p);
        }
    }
    parts
}

/// Fewest pixels a bearing bin of a toe holds (see `split_by_bearing`).
const MIN_TOE_BIN_PX: usize = 8;

/// Moments, eccentricity, TLS line, extent and score of one blob's pixels.
fn measure_blob(
    px: &[(f64, f64)],
    camera: usize,
    geometry: &CameraGeometry,
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
    truncated: bool,
) -> Option<Blob> {
    let cnt = px.len() as f64;
    let (cx, cy) = px.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (cx, cy) = (cx / cnt, cy / cnt);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in px {
        let (dx, dy) = (p.0 - cx, p.1 - cy);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    // Second central moments, plus 1/12 for the pixel's own extent.
    let cov = Matrix2::new(sxx / cnt + 1.0 / 12.0, sxy / cnt, sxy / cnt, syy / cnt + 1.0 / 12.0);
    let eig = SymmetricEigen::new(cov);
    let (i_max, i_min) = if eig.eigenvalues[0] >= eig.eigenvalues[1] { (0, 1) } else { (1, 0) };
    let (l1, l2) = (eig.eigenvalues[i_max].max(0.0), eig.eigenvalues[i_min].max(0.0));
    if l1 <= 0.0 || !l1.is_finite() {
        return None;
    }
    let ecc = (1.0 - l2 / l1).max(0.0).sqrt();
    if ecc < cfg.min_eccentricity {
        return None;
    }
    let v = eig.eigenvectors.column(i_max);
    let centroid_m = grid.ground_from_pixel(cx, cy);
    // Pixel (dcol, drow) -> ground (dx, dy) = (-drow, -dcol).
    let direction = Vector2::new(-v[1], -v[0]).try_normalize(1e-12)?;
    let direction = if direction.dot(&(centroid_m - geometry.foot_m)) < 0.0 { -direction } else { direction };
    let res = grid.m_per_px;
    let mut extent_m = (0.0f64, 0.0f64);
    for p in px {
        let s = (grid.ground_from_pixel(p.0, p.1) - centroid_m).dot(&direction);
        // Half a pixel for the pixel's own extent.
        if s < 0.0 {
            extent_m.0 = extent_m.0.max(-s + 0.5 * res);
        } else {
            extent_m.1 = extent_m.1.max(s + 0.5 * res);
        }
    }
    let score = (1.0 - (ecc + cnt / cfg.typical_blob_area_px.max(1.0)) / 2.0).abs();
    Some(Blob {
        camera,
        area_px: u32::try_from(px.len()).unwrap_or(u32::MAX),
        centroid_m,
        eccentricity: ecc,
        direction,
        extent_m,
        truncated,
        score,
        pixels_m: px.iter().map(|p| grid.ground_from_pixel(p.0, p.1)).collect(),
    })
}

/// How far (m) a blob's toe goes on beyond its far end on the camera's probability
/// ground image `ground` (and its head cue `head(col, row)`, when given), and whether it runs into
/// the grid's border: the hysteresis of `toe_end_threshold` (see
/// [`HypothesisConfig::toe_end_threshold`]). Steps of one grid pixel along the blob's
/// line from its far end; a step is on when a pixel of the corridor across the line
/// (half width `toe_end_halfwidth_m`) has a probability of at least `toe_end_threshold`
/// or a head value of at least `toe_end_head_threshold`; the walk stops after a run of
/// off steps longer than `toe_end_max_gap_m`, or at `toe_end_max_m`. `(0, false)` when
/// both cues are off (the probability's threshold at or above `probability_threshold`,
/// no head map or its threshold at 1).
///
/// Hand-written: a 1-D walk along one line per blob; imageproc's hysteresis is Canny's
/// (gradient magnitudes over the whole image), not a line's continuation.
#[must_use]
pub fn toe_end_extension(
    blob: &Blob,
    ground: &GrayImage,
    head: Option<&dyn Fn(u32, u32) -> u8>,
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
) -> (f64, bool) {
    let to_u8 = |t: f64| (t * 255.0).ceil().clamp(0.0, 255.0) as u8;
    let on = (cfg.toe_end_threshold < cfg.probability_threshold).then(|| to_u8(cfg.toe_end_threshold));
    let head = head.filter(|_| cfg.uses_head_map()).map(|h| (h, to_u8(cfg.toe_end_head_threshold)));
    if on.is_none() && head.is_none() {
        return (0.0, false);
    }
    let res = grid.m_per_px;
    let d = blob.direction;
    let n = Vector2::new(-d.y, d.x);
    let end = blob.centroid_m + d * blob.extent_m.1;
    let across = (cfg.toe_end_halfwidth_m / res).round() as i32;
    let steps = (cfg.toe_end_max_m / res).round() as i32;
    let max_gap = (cfg.toe_end_max_gap_m / res).round() as i32;
    let (mut last_on, mut gap) = (0, 0);
    for k in 1..=steps {
        let mut hit = false;
        for t in -across..=across {
            let q = end + d * (f64::from(k) * res) + n * (f64::from(t) * res);
            let (c, r) = grid.pixel_from_ground(&q);
            if c < 0.0 || r < 0.0 || c >= f64::from(ground.width()) || r >= f64::from(ground.height()) {
                // The toe reaches the border while it is still on: its end is not seen.
                return (f64::from(last_on) * res, gap == 0);
            }
            // Once the step is on, the rest of the corridor is only checked for the border
            // (the head cue is a colour conversion a cell).
            if !hit {
                let (x, y) = (c as u32, r as u32);
                hit = on.is_some_and(|on| ground.get_pixel(x, y).0[0] >= on) || head.is_some_and(|(h, on)| h(x, y) >= on);
            }
        }
        if hit {
            last_on = k;
            gap = 0;
        } else {
            gap += 1;
            if gap > max_gap {
                break;
            }
        }
    }
    (f64::from(last_on) * res, false)
}

/// Direction (image angle, rad) of the toes of a camera at the region's centre: the
/// orientation of its line structuring element.
#[must_use]
pub fn toe_angle_px(geometry: &CameraGeometry, grid: &GroundGrid) -> f64 {
    let centre = grid.ground_from_pixel(f64::from(grid.width_px) / 2.0, f64::from(grid.height_px) / 2.0);
    let d = centre - geometry.foot_m;
    // Ground (dx, dy) -> pixel (dcol, drow) = (-dy, -dx).
    (-d.x).atan2(-d.y)
}
