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
//!   (docs/design.md §5.2 resolution of eq. 4.2, plus a floor for exact intersections);
//! - blob score S = |1 - (e + A / mu_A) / 2|;
//! - toe lengths l_i = 2 ||mu_h - c_i|| (eq. 4.3; by default the distance from mu_h to
//!   the toe's far end instead, see `toe_length_from_extent`) and heights
//!   h_i = l_i z_i / (d_i + l_i)
//!   (the geometry eq. 4.4 garbles; docs/design.md §5.2), height = mean h_i;
//! - accepted when mean S < max, t < max, mu_h on a blob pixel and ||Sigma_h||_F < max;
//!   added here: a toe's far end found with a hysteresis threshold on the probability
//!   and a head cue ([`toe_end_extension`], [`HeadSampler`]: a purple head scores below
//!   the blob threshold, a strongly tinted one 0);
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

mod blobs;
mod closing;
mod evaluate;
mod geometry;

pub use blobs::{components_8, extract_blobs, toe_angle_px, toe_end_extension};
pub use closing::{LineElement, line_mask, threshold_and_close};
pub use evaluate::refine_base;
pub use geometry::{height_from_toe, intersect_lines, steiner_matrix, tls_line, toe_from_height, triangulate_tip};

use crate::config::HypothesisConfig;
use crate::ground::{GroundGrid, GroundWarpMap};
use crate::probability::ColourModel;
use evaluate::{evaluate, refine_base_lines, refine_enabled, suppress};
use geometry::{longest_side, near_grid};
use image::{GrayImage, RgbImage};
use nalgebra::{Matrix2, Vector2, Vector3};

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
    /// Whether its toes gave a height (false: accepted for its position only, see
    /// `HypothesisConfig::accept_position_only`; `height_m` is then meaningless).
    pub height_measured: bool,
    /// The t statistic of the toe-length test.
    pub t: f64,
    /// The tip triangulated from the toes' far ends (`triangulate_tip`), rig ground
    /// frame, m: where a leaning spear reaches, for obstacle avoidance.
    pub tip_m: Option<Vector3<f64>>,
    /// Unit directions of the toes' lines at the base, per camera (the lines refit near
    /// the base, [`refine_base`]; a blob's own line where it was not refit), pointing
    /// away from the camera's ground foot.
    pub toe_directions: [Vector2<f64>; 3],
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
    find_hypotheses_with_heads(ground, &[], cameras, grid, cfg)
}

/// [`find_hypotheses`] with the per-camera head ground images (`heads`, the grid's size:
/// [`HeadSampler::ground_image`], as kept for replays) for the toe-end walk
/// ([`toe_end_extension`]); empty for none.
///
/// # Errors
/// As [`find_hypotheses`], and [`HypothesisError::BadInput`] when `heads` is neither
/// empty nor three images of the grid's size.
pub fn find_hypotheses_with_heads(
    ground: &[GrayImage],
    heads: &[GrayImage],
    cameras: &[CameraGeometry],
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
) -> Result<HypothesisOutput, HypothesisError> {
    if !(heads.is_empty() || heads.len() == 3) {
        return Err(HypothesisError::BadInput(format!("{} head images, need 3 or none", heads.len())));
    }
    of_the_grid(heads, grid, "head image")?;
    find_with(ground, if heads.is_empty() { HeadCue::None } else { HeadCue::Images(heads) }, cameras, grid, cfg)
}

/// [`find_hypotheses`] with the head cue read cell by cell from each camera's image
/// (`samplers`, one per camera; empty for none): the same values as the ground images
/// of [`HeadSampler::ground_image`], for only the cells the walk visits.
///
/// # Errors
/// As [`find_hypotheses`], and [`HypothesisError::BadInput`] unless `samplers` is empty
/// or three samplers whose maps are of the grid.
pub fn find_hypotheses_with_head_samplers(
    ground: &[GrayImage],
    samplers: &[HeadSampler<'_>],
    cameras: &[CameraGeometry],
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
) -> Result<HypothesisOutput, HypothesisError> {
    if samplers.is_empty() {
        return find_with(ground, HeadCue::None, cameras, grid, cfg);
    }
    if samplers.len() != 3 || samplers.iter().any(|s| s.warp.grid != *grid) {
        return Err(HypothesisError::BadInput(format!("{} head samplers, need 3 on the grid or none", samplers.len())));
    }
    find_with(ground, HeadCue::Samplers(samplers), cameras, grid, cfg)
}

/// The head cue of one camera read cell by cell: the head model
/// ([`ColourModel::fit_with_head`]) of the camera image's bilinear blend at the cell
/// ([`GroundWarpMap::rgb_at_cell`]), 0 where the camera does not see the cell or the
/// image has no head model. The walk visits a few thousand cells a camera, so the cue
/// costs a fraction of a millisecond where a whole map costs milliseconds.
#[derive(Debug, Clone, Copy)]
pub struct HeadSampler<'a> {
    /// The camera image (RGB8).
    pub image: &'a RgbImage,
    /// Its warp onto the grid.
    pub warp: &'a GroundWarpMap,
    /// Its head model (`None`: no head cue in this image).
    pub model: Option<&'a ColourModel>,
}

impl HeadSampler<'_> {
    /// The head value (0..=255) at cell (col, row).
    #[must_use]
    pub fn at(&self, col: u32, row: u32) -> u8 {
        let Some(m) = self.model else { return 0 };
        self.warp.rgb_at_cell(self.image.as_raw(), self.image.width(), col, row).map_or(0, |c| m.probability_u8(c[0], c[1], c[2]))
    }

    /// Every cell's value: the head ground image kept for replays
    /// ([`find_hypotheses_with_heads`]). Rows in parallel.
    #[must_use]
    pub fn ground_image(&self) -> GrayImage {
        use rayon::prelude::*;
        let (w, h) = (self.warp.grid.width_px, self.warp.grid.height_px);
        let mut out = GrayImage::new(w, h);
        if w > 0 {
            out.par_chunks_mut(w as usize).enumerate().for_each(|(row, px)| {
                for (col, v) in px.iter_mut().enumerate() {
                    *v = self.at(col as u32, row as u32);
                }
            });
        }
        out
    }
}

/// Where the toe-end walk reads the head cue.
#[derive(Clone, Copy)]
enum HeadCue<'a> {
    None,
    Images(&'a [GrayImage]),
    Samplers(&'a [HeadSampler<'a>]),
}

impl HeadCue<'_> {
    /// Camera `cam`'s head value at cell (col, row), if the cue has that camera.
    fn value(&self, cam: usize, col: u32, row: u32) -> Option<u8> {
        match self {
            HeadCue::None => None,
            HeadCue::Images(h) => h.get(cam).and_then(|g| g.get_pixel_checked(col, row)).map(|p| p.0[0]),
            HeadCue::Samplers(s) => s.get(cam).map(|s| s.at(col, row)),
        }
    }
}

/// [`HypothesisError::BadInput`] naming the first of `images` (a `what`) that is not of
/// the grid's size.
fn of_the_grid(images: &[GrayImage], grid: &GroundGrid, what: &str) -> Result<(), HypothesisError> {
    match images.iter().find(|g| g.width() != grid.width_px || g.height() != grid.height_px) {
        Some(g) => Err(HypothesisError::BadInput(format!(
            "{what} {}x{} does not match the grid {}x{}",
            g.width(),
            g.height(),
            grid.width_px,
            grid.height_px
        ))),
        None => Ok(()),
    }
}

/// Stage 3 with the head cue `heads` (the inputs' shapes checked here).
fn find_with(
    ground: &[GrayImage],
    heads: HeadCue<'_>,
    cameras: &[CameraGeometry],
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
) -> Result<HypothesisOutput, HypothesisError> {
    if ground.len() != 3 || cameras.len() != 3 {
        return Err(HypothesisError::BadInput(format!("{} images and {} cameras, need 3 of each", ground.len(), cameras.len())));
    }
    of_the_grid(ground, grid, "ground image")?;
    let (mut out, per_camera) = blobs_of_cameras(ground, heads, cameras, grid, cfg)?;
    out.hypotheses = evaluate_triples(&out, &per_camera, cameras, grid, cfg);
    suppress(&mut out.hypotheses, cfg);
    position_only_for_shared_blobs(&mut out, cameras, grid, cfg);
    Ok(out)
}

/// Per camera (in parallel): threshold, closing along the toe direction and the blobs,
/// their toes' far ends walked on along the probability and head images.
/// The output holds the masks and every blob; per camera, the indices of the blobs that
/// form triples (untruncated ones if so configured, the largest `max_blobs_per_camera`).
fn blobs_of_cameras(
    ground: &[GrayImage],
    heads: HeadCue<'_>,
    cameras: &[CameraGeometry],
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
) -> Result<(HypothesisOutput, [Vec<usize>; 3]), HypothesisError> {
    use rayon::prelude::*;
    let per_cam: Vec<Result<(GrayImage, Vec<Blob>), HypothesisError>> = (0..3)
        .into_par_iter()
        .map(|i| {
            let mask = line_mask(cfg.closing_length_px, toe_angle_px(&cameras[i], grid));
            let closed = threshold_and_close(&ground[i], cfg.probability_threshold, &mask);
            let mut blobs = extract_blobs(&closed, i, &cameras[i], grid, cfg)?;
            let head_at = |c: u32, r: u32| heads.value(i, c, r).unwrap_or(0);
            let head: Option<&dyn Fn(u32, u32) -> u8> = if matches!(heads, HeadCue::None) { None } else { Some(&head_at) };
            for b in &mut blobs {
                let (more_m, at_border) = toe_end_extension(b, &ground[i], head, grid, cfg);
                b.extent_m.1 += more_m;
                b.truncated |= at_border;
            }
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
    Ok((out, per_camera))
}

/// Every triple of blobs (one per camera) whose lines meet near the grid in a small
/// enough triangle, refined at its base ([`refine_base`]) and evaluated.
fn evaluate_triples(
    out: &HypothesisOutput,
    per_camera: &[Vec<usize>; 3],
    cameras: &[CameraGeometry],
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
) -> Vec<Hypothesis> {
    let mut hypotheses = Vec::new();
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
                let (vertices, directions) =
                    refine_base_lines([b0, b1, b2], [a, b, c], cfg).unwrap_or(([a, b, c], [b0.direction, b1.direction, b2.direction]));
                if longest_side(&vertices) > cfg.max_triangle_side_m {
                    continue;
                }
                hypotheses.push(evaluate([i0, i1, i2], vertices, directions, [false; 3], out, cameras, grid, cfg));
            }
        }
    }
    hypotheses
}

/// A blob serving two accepted hypotheses holds two spears' toes: its far end is one
/// spear's tip (the one whose toe reaches farther), so it gives both a line and, by
/// default, neither a height (both are evaluated again with that blob for the position
/// only). With `shared_toe_max_offset_m` > 0 the far end gives its height to the one
/// hypothesis whose toe line at the base ([`Hypothesis::toe_directions`]) passes
/// nearest it, if within that distance: the toes of two spears merged in one view run
/// side by side, and the far end lies on its own spear's line.
fn position_only_for_shared_blobs(out: &mut HypothesisOutput, cameras: &[CameraGeometry], grid: &GroundGrid, cfg: &HypothesisConfig) {
    let mut users: Vec<Vec<usize>> = vec![Vec::new(); out.blobs.len()];
    for (k, h) in out.hypotheses.iter().enumerate().filter(|(_, h)| h.accepted()) {
        for &b in &h.blobs {
            users[b].push(k);
        }
    }
    // Per shared blob, the hypothesis that keeps its height (if any).
    let mut keeper: Vec<Option<usize>> = vec![None; out.blobs.len()];
    if cfg.shared_toe_max_offset_m > 0.0 {
        for (b, us) in users.iter().enumerate().filter(|(_, us)| us.len() >= 2) {
            let blob = &out.blobs[b];
            let end = blob.centroid_m + blob.direction * blob.extent_m.1;
            let offset = |k: usize| {
                let h = &out.hypotheses[k];
                let slot = h.blobs.iter().position(|&x| x == b).unwrap_or(0);
                (end - h.mean_m).perp(&h.toe_directions[slot]).abs()
            };
            keeper[b] =
                us.iter().copied().min_by(|&a, &c| offset(a).total_cmp(&offset(c))).filter(|&k| offset(k) <= cfg.shared_toe_max_offset_m);
        }
    }
    for k in 0..out.hypotheses.len() {
        let h = &out.hypotheses[k];
        if !h.accepted() || h.blobs.iter().all(|&b| users[b].len() < 2) {
            continue;
        }
        let position_only = h.blobs.map(|b| users[b].len() >= 2 && keeper[b] != Some(k));
        if position_only.iter().all(|p| !p) {
            continue;
        }
        out.hypotheses[k] = evaluate(h.blobs, h.vertices_m, h.toe_directions, position_only, out, cameras, grid, cfg);
    }
}
