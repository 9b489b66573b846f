//! Stage 3, hypothesis generation (thesis §4.1.2.3, Algorithm 2 lines 13–18).
//!
//! Per camera: threshold the ground image, close it with a line structuring element
//! oriented along that camera's toe direction, label connected components, and measure
//! each blob (area A, centroid c, eccentricity e, total-least-squares line). A hypothesis
//! is a triple of blobs from the three different cameras whose lines intersect pairwise
//! in a triangle a, b, c:
//! - mean mu_h = (a + b + c) / 3 (eq. 4.1);
//! - covariance Sigma_h = S_mean * 2C, C = (1/3) sum (v - mu)(v - mu)^T: the Steiner
//!   circumellipse {x : (x - mu)^T (2C)^-1 (x - mu) = 1} as a covariance in m^2
//!   (DESIGN.md §5.2 resolution of eq. 4.2, plus a floor for exact intersections);
//! - blob score S = |1 - (e + A / mu_A) / 2|;
//! - toe lengths l_i = 2 ||mu_h - c_i|| (eq. 4.3; by default the distance from mu_h to
//!   the toe's far end instead, see `toe_length_from_extent`) and heights
//!   h_i = l_i z_i / (d_i + l_i)
//!   (the geometry eq. 4.4 garbles; DESIGN.md §5.2), height = mean h_i;
//! - accepted when mean S < max, t < max, mu_h on a blob pixel and ||Sigma_h||_F < max;
//!   added here: at least `min_height_toes` untruncated toes whose heights agree within
//!   `max_height_spread_m`.
//!
//! Deliberate differences from the thesis: blobs are split by their pixels' bearing
//! from the camera's ground foot (toes are rays from it; see [`extract_blobs`]); blobs keep their camera (per-camera ground
//! images, not only their sum), so triples are formed across cameras only; a toe must
//! point away from its camera's ground foot point; blobs cut by the grid border are
//! used for the position only (their length is wrong); each triple's lines are refit to
//! the toes' near-base parts only and re-intersected before it is evaluated
//! ([`refine_base`]: a bent spear's whole-toe line misses its base, a neighbour merged
//! into a toe tilts it); overlapping accepted hypotheses are resolved
//! greedily (best first; a blob serves one hypothesis, or with `max_shared_blobs` a
//! blob merged from two spears' toes in one view serves both).

use crate::config::HypothesisConfig;
use crate::ground::GroundGrid;
use image::{GrayImage, Luma};
use imageproc::morphology::{Mask, grayscale_close};
use kornia_image::{Image, ImageSize};
use nalgebra::{Matrix2, Matrix3, SymmetricEigen, Vector2, Vector3};

/// Hypothesis-stage errors.
#[derive(Debug, thiserror::Error)]
pub enum HypothesisError {
    /// The images do not match the grid or the camera count is not three.
    #[error("hypotheses: {0}")]
    BadInput(String),
    /// Connected-component labelling failed.
    #[error("connected components: {0}")]
    Labelling(String),
}

/// One connected component of one camera's thresholded, closed ground image.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Camera index (0..3).
    pub camera: usize,
    /// Area A (px).
    pub area_px: u32,
    /// Centroid c (m, rig ground frame).
    pub centroid_m: Vector2<f64>,
    /// Eccentricity e in [0, 1) of the blob's second-moment ellipse.
    pub eccentricity: f64,
    /// Unit direction of the total-least-squares line through the centroid (m frame),
    /// oriented away from the camera's ground foot point.
    pub direction: Vector2<f64>,
    /// Extent along `direction` from the centroid: (towards the foot, away) in m (>= 0).
    pub extent_m: (f64, f64),
    /// Touches the grid border (toe cut off).
    pub truncated: bool,
    /// Blob score S = |1 - (e + A / mu_A) / 2| (lower is better).
    pub score: f64,
    /// The blob's pixel centres (m, rig ground frame), for the line refits near a
    /// hypothesis's base (see [`refine_base`]).
    pub pixels_m: Vec<Vector2<f64>>,
}

/// Why a hypothesis was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Rejection {
    /// Mean blob score too high.
    Score,
    /// Toe-length t-test failed.
    ToeLength,
    /// mu_h not on a blob pixel.
    NotOnBlob,
    /// Covariance norm too large.
    Covariance,
    /// A toe points towards its camera or lies behind mu_h.
    Orientation,
    /// Too few toes inside the grid (the others are cut by its border) for a height.
    Truncated,
    /// The toes' heights disagree.
    HeightSpread,
    /// Lost to a better overlapping hypothesis.
    Suppressed,
}

/// A triple of blobs and its estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Hypothesis {
    /// Indices into [`HypothesisOutput::blobs`], one per camera (camera order).
    pub blobs: [usize; 3],
    /// Pairwise intersections (lines 0-1, 0-2, 1-2), m.
    pub vertices_m: [Vector2<f64>; 3],
    /// mu_h (eq. 4.1), m.
    pub mean_m: Vector2<f64>,
    /// Sigma_h, m^2.
    pub covariance_m2: Matrix2<f64>,
    /// Mean blob score.
    pub mean_score: f64,
    /// Toe lengths l_i (eq. 4.3), m.
    pub toe_lengths_m: [f64; 3],
    /// Per-camera heights h_i, m (those of truncated toes are not used).
    pub heights_m: [f64; 3],
    /// Height estimate (mean of the h_i of untruncated toes), m.
    pub height_m: f64,
    /// Variance of the height estimate Sigma_l, m^2.
    pub height_variance_m2: f64,
    /// The t statistic of the toe-length test.
    pub t: f64,
    /// The tip triangulated from the toes' far ends (`triangulate_tip`), rig ground
    /// frame, m: where a leaning spear reaches, for obstacle avoidance.
    pub tip_m: Option<Vector3<f64>>,
    /// `None` when accepted.
    pub rejection: Option<Rejection>,
}

impl Hypothesis {
    /// Whether the hypothesis passed the acceptance test and suppression.
    #[must_use]
    pub fn accepted(&self) -> bool {
        self.rejection.is_none()
    }
}

/// Stage-3 output: blobs, all evaluated hypotheses and the closed masks (diagnostics).
#[derive(Debug, Clone, Default)]
pub struct HypothesisOutput {
    /// Blobs of all cameras that passed the area / eccentricity filter.
    pub blobs: Vec<Blob>,
    /// Every triple evaluated (accepted ones have `rejection == None`).
    pub hypotheses: Vec<Hypothesis>,
    /// Per camera: the thresholded and closed binary image (255 = plant).
    pub masks: Vec<GrayImage>,
}

impl HypothesisOutput {
    /// The accepted hypotheses.
    pub fn accepted(&self) -> impl Iterator<Item = &Hypothesis> {
        self.hypotheses.iter().filter(|h| h.accepted())
    }
}

/// What the hypothesis stage needs to know of a camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraGeometry {
    /// Ground foot point (x_i, y_i), m.
    pub foot_m: Vector2<f64>,
    /// Height z_i of the camera centre above the ground, m.
    pub height_m: f64,
}

/// Height of a spear from one toe (DESIGN.md §5.2): h = l z / (d + l), with d the
/// horizontal distance of the base from the camera's foot point and z the camera height.
/// Returns 0 for degenerate input (non-positive d + l).
#[must_use]
pub fn height_from_toe(toe_length_m: f64, base_distance_m: f64, camera_height_m: f64) -> f64 {
    let den = base_distance_m + toe_length_m;
    if den <= 0.0 || !den.is_finite() { 0.0 } else { toe_length_m * camera_height_m / den }
}

/// Toe length of a point at height h above a base at distance d from a camera at height
/// z: l = d h / (z - h) (the forward model of [`height_from_toe`]); `None` when h >= z.
#[must_use]
pub fn toe_from_height(height_m: f64, base_distance_m: f64, camera_height_m: f64) -> Option<f64> {
    (height_m < camera_height_m).then(|| base_distance_m * height_m / (camera_height_m - height_m))
}

/// The Steiner circumellipse of a triangle as the matrix 2C (m^2): the ellipse is
/// {x : (x - mu)^T (2C)^-1 (x - mu) = 1}, its semi-axes are the square roots of the
/// eigenvalues of 2C.
#[must_use]
pub fn steiner_matrix(v: &[Vector2<f64>; 3]) -> Matrix2<f64> {
    let mu = (v[0] + v[1] + v[2]) / 3.0;
    let c = v.iter().fold(Matrix2::zeros(), |acc, p| {
        let d = p - mu;
        acc + d * d.transpose()
    }) / 3.0;
    c * 2.0
}

/// Intersection of two lines given by a point and a direction; `None` when (nearly) parallel.
#[must_use]
pub fn intersect_lines(p1: &Vector2<f64>, d1: &Vector2<f64>, p2: &Vector2<f64>, d2: &Vector2<f64>) -> Option<Vector2<f64>> {
    let den = d1.x * d2.y - d1.y * d2.x;
    // sin of the angle between unit directions; below ~0.6 degrees they are parallel.
    if den.abs() < 1e-2 {
        return None;
    }
    let w = p2 - p1;
    let s = (w.x * d2.y - w.y * d2.x) / den;
    Some(p1 + d1 * s)
}

/// A line structuring element of `length_px` at `angle_rad` (image coordinates, from +col
/// towards +row).
#[must_use]
pub fn line_mask(length_px: u32, angle_rad: f64) -> Mask {
    let len = length_px.clamp(1, 255);
    let half = f64::from(len - 1) / 2.0;
    let size = len;
    let mut img = GrayImage::new(size, size);
    let c = half;
    let steps = len * 4;
    for s in 0..=steps {
        let t = -half + f64::from(s) * (2.0 * half) / f64::from(steps.max(1));
        let x = (c + t * angle_rad.cos()).round();
        let y = (c + t * angle_rad.sin()).round();
        if x >= 0.0 && y >= 0.0 && x < f64::from(size) && y < f64::from(size) {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            img.put_pixel(x as u32, y as u32, Luma([255]));
        }
    }
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let centre = c.round() as u8;
    Mask::from_image(&img, centre, centre)
}

/// Threshold (p >= threshold → 255) and closing with a line element.
#[must_use]
pub fn threshold_and_close(ground: &GrayImage, threshold: f64, mask: &Mask) -> GrayImage {
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let t = (threshold.clamp(0.0, 1.0) * 255.0).round().max(1.0) as u8;
    let mut bin = ground.clone();
    for p in bin.iter_mut() {
        *p = if *p >= t { 255 } else { 0 };
    }
    grayscale_close(&bin, mask)
}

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
    let size = ImageSize { width: w, height: h };
    let src = Image::<u8, 1>::new(size, binary.as_raw().clone()).map_err(|e| HypothesisError::Labelling(e.to_string()))?;
    let mut labels = Image::<i32, 1>::from_size_val(size, 0).map_err(|e| HypothesisError::Labelling(e.to_string()))?;
    let n = kornia_imgproc::connected_components::connected_components(
        &src,
        &mut labels,
        kornia_imgproc::connected_components::Connectivity::Eight,
    )
    .map_err(|e| HypothesisError::Labelling(e.to_string()))?;
    let n = usize::try_from(n.max(1)).unwrap_or(1);
    // Pixel lists per label (pixel-centre coordinates), and border flags.
    let mut pixels: Vec<Vec<(f64, f64)>> = vec![Vec::new(); n];
    let mut border = vec![false; n];
    let lab = labels.as_slice();
    for (row, line) in lab.chunks_exact(w).enumerate() {
        let at_border_row = row == 0 || row + 1 == h;
        for (col, &l) in line.iter().enumerate() {
            if l <= 0 {
                continue;
            }
            let li = usize::try_from(l).unwrap_or(0);
            if let Some(list) = pixels.get_mut(li) {
                #[allow(clippy::cast_precision_loss)]
                list.push((col as f64 + 0.5, row as f64 + 0.5));
                border[li] |= at_border_row || col == 0 || col + 1 == w;
            }
        }
    }
    let min_area = cfg.min_blob_area_px.max(3) as usize;
    let mut blobs = Vec::new();
    for (label, px) in pixels.iter().enumerate().skip(1) {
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
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let nbins = (((hi - lo) / bin_rad).floor() as usize + 1).min(100_000);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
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
    #[allow(clippy::cast_precision_loss)]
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

/// Direction (image angle, rad) of the toes of a camera at the region's centre: the
/// orientation of its line structuring element.
#[must_use]
pub fn toe_angle_px(geometry: &CameraGeometry, grid: &GroundGrid) -> f64 {
    let centre = grid.ground_from_pixel(f64::from(grid.width_px) / 2.0, f64::from(grid.height_px) / 2.0);
    let d = centre - geometry.foot_m;
    // Ground (dx, dy) -> pixel (dcol, drow) = (-dy, -dx).
    (-d.x).atan2(-d.y)
}

/// Stage 3 on three per-camera ground images (probability u8 on the grid).
///
/// # Errors
/// [`HypothesisError::BadInput`] when the image count is not three or sizes differ from
/// the grid; [`HypothesisError::Labelling`].
pub fn find_hypotheses(
    ground: &[GrayImage],
    cameras: &[CameraGeometry],
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
) -> Result<HypothesisOutput, HypothesisError> {
    use rayon::prelude::*;
    if ground.len() != 3 || cameras.len() != 3 {
        return Err(HypothesisError::BadInput(format!("{} images and {} cameras, need 3 of each", ground.len(), cameras.len())));
    }
    if let Some(g) = ground.iter().find(|g| g.width() != grid.width_px || g.height() != grid.height_px) {
        return Err(HypothesisError::BadInput(format!(
            "ground image {}x{} does not match the grid {}x{}",
            g.width(),
            g.height(),
            grid.width_px,
            grid.height_px
        )));
    }
    let per_cam: Vec<Result<(GrayImage, Vec<Blob>), HypothesisError>> = (0..3)
        .into_par_iter()
        .map(|i| {
            let mask = line_mask(cfg.closing_length_px, toe_angle_px(&cameras[i], grid));
            let closed = threshold_and_close(&ground[i], cfg.probability_threshold, &mask);
            let blobs = extract_blobs(&closed, i, &cameras[i], grid, cfg)?;
            Ok((closed, blobs))
        })
        .collect();
    let mut out = HypothesisOutput::default();
    let mut per_camera: [Vec<usize>; 3] = Default::default();
    for (i, r) in per_cam.into_iter().enumerate() {
        let (mask, blobs) = r?;
        out.masks.push(mask);
        let mut idx: Vec<usize> = Vec::new();
        for b in blobs {
            idx.push(out.blobs.len());
            out.blobs.push(b);
        }
        idx.retain(|&j| !(cfg.reject_truncated_blobs && out.blobs[j].truncated));
        idx.sort_by(|&a, &b| out.blobs[b].area_px.cmp(&out.blobs[a].area_px));
        idx.truncate(cfg.max_blobs_per_camera);
        per_camera[i] = idx;
    }
    let margin = cfg.max_unrefined_triangle_side_m.max(cfg.max_triangle_side_m);
    for &i0 in &per_camera[0] {
        for &i1 in &per_camera[1] {
            let (b0, b1) = (&out.blobs[i0], &out.blobs[i1]);
            let Some(a) = intersect_lines(&b0.centroid_m, &b0.direction, &b1.centroid_m, &b1.direction) else { continue };
            if !near_grid(grid, &a, margin) {
                continue;
            }
            for &i2 in &per_camera[2] {
                let b2 = &out.blobs[i2];
                let Some(b) = intersect_lines(&b0.centroid_m, &b0.direction, &b2.centroid_m, &b2.direction) else { continue };
                let Some(c) = intersect_lines(&b1.centroid_m, &b1.direction, &b2.centroid_m, &b2.direction) else { continue };
                let side_limit = if refine_enabled(cfg) {
                    cfg.max_unrefined_triangle_side_m.max(cfg.max_triangle_side_m)
                } else {
                    cfg.max_triangle_side_m
                };
                if longest_side(&[a, b, c]) > side_limit {
                    continue;
                }
                let vertices = refine_base([b0, b1, b2], [a, b, c], cfg).unwrap_or([a, b, c]);
                if longest_side(&vertices) > cfg.max_triangle_side_m {
                    continue;
                }
                let h = evaluate([i0, i1, i2], vertices, [false; 3], &out, cameras, grid, cfg);
                out.hypotheses.push(h);
            }
        }
    }
    suppress(&mut out.hypotheses, cfg);
    // A blob serving two accepted hypotheses holds two spears' toes: its far end is the
    // taller one's tip, so it gives both a line but neither a height.
    let mut uses = vec![0usize; out.blobs.len()];
    for h in out.hypotheses.iter().filter(|h| h.accepted()) {
        for &b in &h.blobs {
            uses[b] += 1;
        }
    }
    for k in 0..out.hypotheses.len() {
        let h = &out.hypotheses[k];
        if !h.accepted() || h.blobs.iter().all(|&b| uses[b] < 2) {
            continue;
        }
        let position_only = h.blobs.map(|b| uses[b] >= 2);
        out.hypotheses[k] = evaluate(h.blobs, h.vertices_m, position_only, &out, cameras, grid, cfg);
    }
    Ok(out)
}

/// Total-least-squares line (point, unit direction) through points; `None` when fewer
/// than two or degenerate.
#[must_use]
pub fn tls_line(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, Vector2<f64>)> {
    if points.len() < 2 {
        return None;
    }
    #[allow(clippy::cast_precision_loss)]
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let m = points.iter().fold(Matrix2::zeros(), |acc, p| {
        let d = p - c;
        acc + d * d.transpose()
    }) / n;
    let eig = SymmetricEigen::new(m);
    let i = if eig.eigenvalues[0] >= eig.eigenvalues[1] { 0 } else { 1 };
    let d = Vector2::new(eig.eigenvectors[(0, i)], eig.eigenvectors[(1, i)]).try_normalize(1e-12)?;
    (eig.eigenvalues[i] > 0.0).then_some((c, d))
}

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
    if !refine_enabled(cfg) {
        return None;
    }
    let mut lines: [(Vector2<f64>, Vector2<f64>); 3] = [0, 1, 2].map(|i| (blobs[i].centroid_m, blobs[i].direction));
    let mut v = vertices;
    let hw = cfg.base_refine_halfwidth_m.max(0.0);
    for _ in 0..cfg.base_refine_iterations {
        let mu = (v[0] + v[1] + v[2]) / 3.0;
        for (line, b) in lines.iter_mut().zip(blobs) {
            let d = line.1;
            // The corridor runs through the current mean, not along the line: the mean
            // is the three views' consensus, a merged toe's line can be 10 mm aside.
            let p = mu;
            let near: Vec<Vector2<f64>> = b
                .pixels_m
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
    Some(v)
}

fn refine_enabled(cfg: &HypothesisConfig) -> bool {
    cfg.base_refine_length_m > 0.0 && cfg.base_refine_iterations > 0
}

fn longest_side(v: &[Vector2<f64>; 3]) -> f64 {
    (v[0] - v[1]).norm().max((v[0] - v[2]).norm()).max((v[1] - v[2]).norm())
}

fn near_grid(grid: &GroundGrid, p: &Vector2<f64>, margin: f64) -> bool {
    p.x >= grid.x_min_m() - margin && p.x <= grid.x_max_m + margin && p.y >= grid.y_min_m() - margin && p.y <= grid.y_max_m + margin
}

fn evaluate(
    idx: [usize; 3],
    vertices_m: [Vector2<f64>; 3],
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
    #[allow(clippy::cast_precision_loss)]
    let nm = measured.len().max(1) as f64;
    let l_bar = measured.iter().map(|m| m.0).sum::<f64>() / nm;
    let mean_h = measured.iter().map(|m| m.1).sum::<f64>() / nm;
    // The tip triangulated from the toes' far ends (see `triangulate_tip`), or the mean h_i.
    let tip = if cfg.triangulate_tip && measured.len() >= 2 {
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
    } else {
        None
    };
    let height_m = tip.map_or(mean_h, |(t, _)| t.z.max(0.0));
    // Sample variance of the h_i (with few toes, a spread of at least the floor), over n.
    let var_h = if measured.len() > 1 { measured.iter().map(|m| (m.1 - height_m).powi(2)).sum::<f64>() / (nm - 1.0) } else { 0.0 };
    let height_variance_m2 = var_h / nm + cfg.min_height_variance_m2.max(0.0) * 3.0 / nm;
    let t = ((l_bar - cfg.typical_toe_length_m) / (cfg.toe_length_sigma_m.max(1e-9) / nm.sqrt())).abs();
    let on_blob = on_any_mask(&out.masks, grid, &mean_m);
    let rejection = if !oriented {
        Some(Rejection::Orientation)
    } else if measured.len() < cfg.min_height_toes.clamp(1, 3) {
        Some(Rejection::Truncated)
    } else if tip.map_or_else(
        || measured.iter().any(|m| (m.1 - height_m).abs() > cfg.max_height_spread_m),
        |(_, residual)| residual > cfg.max_height_spread_m,
    ) {
        Some(Rejection::HeightSpread)
    } else if mean_score >= cfg.max_mean_score {
        Some(Rejection::Score)
    } else if t >= cfg.max_t {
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
        t,
        tip_m: tip.map(|(p, _)| p),
        rejection,
    }
}

/// The point closest (least squares) to rays from each camera centre through its toe's
/// far end on the ground: the spear tip, wherever it leans. A vertical spear's toes give
/// back h_i = l_i z_i / (d_i + l_i); a leaning one's do not (its tip is off the base's
/// vertical), which biases the per-camera formula by up to ~2 cm at 7 degrees.
/// Returns (tip, largest distance of the tip from a ray), `None` when the rays are
/// (nearly) parallel or fewer than two.
#[must_use]
pub fn triangulate_tip(rays: &[(Vector3<f64>, Vector3<f64>)]) -> Option<(Vector3<f64>, f64)> {
    if rays.len() < 2 {
        return None;
    }
    let mut a = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    let mut projectors = Vec::with_capacity(rays.len());
    for (origin, through) in rays {
        let u = (through - origin).try_normalize(1e-12)?;
        let p = Matrix3::identity() - u * u.transpose();
        a += p;
        rhs += p * origin;
        projectors.push((p, *origin));
    }
    // Parallel rays make A singular in one direction: refuse ill-conditioned systems.
    let eig = a.symmetric_eigenvalues();
    if eig.min() < 1e-3 * eig.max() {
        return None;
    }
    let tip = a.try_inverse()? * rhs;
    let residual = projectors.iter().map(|(p, o)| (p * (tip - o)).norm()).fold(0.0, f64::max);
    (tip.iter().all(|v| v.is_finite()) && residual.is_finite()).then_some((tip, residual))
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
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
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
fn suppress(hyps: &mut [Hypothesis], cfg: &HypothesisConfig) {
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
