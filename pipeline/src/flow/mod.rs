//! Stage 4a, ground motion U_k between timesteps (thesis §4.1.3: "Lucas–Kanade optical
//! flow ... u_k, v_k, Sigma_u, Sigma_v obtained from the pixel-wise displacement").
//!
//! Sparse pyramidal Lucas–Kanade ([`lk`], hand-written after OpenCV's; see there why not
//! kornia's) on a regular grid of points between consecutive summed ground images; U_k
//! is the median displacement and the spread (1.4826 MAD, squared, plus a floor) gives
//! Sigma_u, Sigma_v. LK is seeded with a guess of U_k: the previous step's, or the wheel
//! encoder's when the pipeline has a reading ([`crate::odometry`], which also fuses the
//! measured U_k with the encoder's along x).
//! Deliberate difference: the flow runs on the ground-projected *luminance* rather than
//! the probability map, because the probability map is flat (0) on soil and so has no
//! texture to track; luminance of the same ground cells carries the soil texture.

pub mod lk;

use crate::config::FlowConfig;
use crate::ground::GroundGrid;
use lk::{LkParams, Pyramid};
use nalgebra::Vector2;
use std::cell::RefCell;

/// Flow errors.
#[derive(Debug, thiserror::Error)]
pub enum FlowError {
    /// The two images differ in size or do not match the grid.
    #[error("flow images: {0}")]
    BadInput(String),
    /// The LK solver failed.
    #[error("Lucas-Kanade: {0}")]
    Solver(String),
}

/// The ground motion between two timesteps (rig frame: static ground moves by U_k).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct GroundMotion {
    /// (u_k, v_k): displacement of static ground points (m).
    pub displacement_m: [f64; 2],
    /// (Sigma_u, Sigma_v): variances of the displacement (m^2).
    pub variance_m2: [f64; 2],
    /// Points tracked / points seeded.
    pub tracked_points: usize,
    /// Points seeded.
    pub seeded_points: usize,
    /// False when the displacement is a fallback guess: too few points tracked (and, in
    /// the pipeline, no wheel-encoder reading; a U_k fused with one,
    /// [`crate::odometry::Odometry::fuse`], is measured even when the flow's was not:
    /// `tracked_points` below the flow's minimum tells that case).
    pub measured: bool,
}

impl GroundMotion {
    /// No motion with the given variance (first frame, or fallback).
    #[must_use]
    pub fn unmeasured(displacement_m: [f64; 2], variance_m2: f64) -> Self {
        Self { displacement_m, variance_m2: [variance_m2; 2], tracked_points: 0, seeded_points: 0, measured: false }
    }
}

/// The median of `v` (mean of the middle pair), 0 for an empty list.
fn median(v: &mut [f64]) -> f64 {
    crate::stats::median(v).unwrap_or(0.0)
}

/// The pyramids of one `ground_motion` call, kept to reuse their buffers and, in
/// [`FlowState`], the next image's pyramid as the following call's previous one.
#[derive(Debug, Clone, Default)]
pub struct FlowState {
    prev: Pyramid,
    next: Pyramid,
}

thread_local! {
    /// Buffers of the stateless [`ground_motion`], one set per thread.
    static WORKSPACE: RefCell<FlowState> = RefCell::new(FlowState::default());
}

impl FlowState {
    /// An empty state (the first call builds both pyramids).
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// [`ground_motion`], reusing the previous call's `next` pyramid when `prev` is the
    /// image it was built from (compared byte for byte, so the result is always that of
    /// the stateless call).
    ///
    /// # Errors
    /// As [`ground_motion`].
    pub fn ground_motion(
        &mut self,
        prev: &[u8],
        next: &[u8],
        grid: &GroundGrid,
        initial_m: [f64; 2],
        cfg: &FlowConfig,
    ) -> Result<GroundMotion, FlowError> {
        self.motion(prev, next, grid, initial_m, cfg, true)
    }

    /// [`Self::ground_motion`]; with `reuse` false both pyramids are built afresh (only
    /// the buffers are reused).
    fn motion(
        &mut self,
        prev: &[u8],
        next: &[u8],
        grid: &GroundGrid,
        initial_m: [f64; 2],
        cfg: &FlowConfig,
        reuse: bool,
    ) -> Result<GroundMotion, FlowError> {
        let (w, h) = checked_size(prev, next, grid)?;
        let (wb, hb, base) = self.next.level(0).unwrap_or((0, 0, &[]));
        if reuse && (wb, hb) == (w, h) && self.next.max_level() == Some(cfg.pyramid_levels) && base == prev {
            std::mem::swap(&mut self.prev, &mut self.next);
        } else {
            self.prev.build(prev, w, h, cfg.pyramid_levels)?;
        }
        self.next.build(next, w, h, cfg.pyramid_levels)?;
        motion_from_pyramids(&self.prev, &self.next, grid, initial_m, cfg)
    }
}

/// The grid's size (w, h) px, if both images have it.
fn checked_size(prev: &[u8], next: &[u8], grid: &GroundGrid) -> Result<(usize, usize), FlowError> {
    let (w, h) = (grid.width_px as usize, grid.height_px as usize);
    if prev.len() != w * h || next.len() != w * h {
        return Err(FlowError::BadInput(format!("{} and {} px for a {w}x{h} grid", prev.len(), next.len())));
    }
    Ok((w, h))
}

/// Measures U_k from `prev` to `next` (luminance on `grid`, row-major u8).
/// `initial_m` is a guess of the displacement (e.g. the previous U_k, or the wheel
/// encoder's) that seeds LK, and the fallback displacement when too few points track.
///
/// # Errors
/// [`FlowError::BadInput`] for mismatched sizes.
pub fn ground_motion(
    prev: &[u8],
    next: &[u8],
    grid: &GroundGrid,
    initial_m: [f64; 2],
    cfg: &FlowConfig,
) -> Result<GroundMotion, FlowError> {
    // Stateless: never a pyramid of an earlier call, only its buffers (a nested call on
    // the same thread gets buffers of its own).
    WORKSPACE.with(|ws| match ws.try_borrow_mut() {
        Ok(mut ws) => ws.motion(prev, next, grid, initial_m, cfg, false),
        Err(_) => FlowState::new().motion(prev, next, grid, initial_m, cfg, false),
    })
}

/// The seed points: `cols` x `rows` cell centres of the image less a 12 px margin.
fn seed_points(w: usize, h: usize, cfg: &FlowConfig) -> Vec<[f32; 2]> {
    let margin = 12.0f32;
    let (cols, rows) = (cfg.grid_cols.max(1), cfg.grid_rows.max(1));
    let mut pts = Vec::with_capacity(cols * rows);
    for r in 0..rows {
        for c in 0..cols {
            let x = margin + (w as f32 - 2.0 * margin) * (c as f32 + 0.5) / cols as f32;
            let y = margin + (h as f32 - 2.0 * margin) * (r as f32 + 0.5) / rows as f32;
            pts.push([x, y]);
        }
    }
    pts
}

/// U_k from the two images' pyramids (built on `grid` with `cfg.pyramid_levels`).
fn motion_from_pyramids(
    prev: &Pyramid,
    next: &Pyramid,
    grid: &GroundGrid,
    initial_m: [f64; 2],
    cfg: &FlowConfig,
) -> Result<GroundMotion, FlowError> {
    let (w, h) = (grid.width_px as usize, grid.height_px as usize);
    let pts = seed_points(w, h, cfg);
    // Ground displacement (dx, dy) -> pixel (dcol, drow) = (-dy, -dx) / res.
    let res = grid.m_per_px;
    let guess = [(-initial_m[1] / res) as f32, (-initial_m[0] / res) as f32];
    let init: Vec<[f32; 2]> = pts.iter().map(|p| [p[0] + guess[0], p[1] + guess[1]]).collect();
    let params = LkParams { min_eigen_threshold: cfg.min_eigen_threshold, ..LkParams::default() };
    let tracked = lk::track(prev, next, &pts, &init, &params)?;
    let (wf, hf) = (w as f32, h as f32);
    let mut du = Vec::new();
    let mut dv = Vec::new();
    for (p, q) in pts.iter().zip(&tracked) {
        let Some(q) = q else { continue };
        if !q[0].is_finite() || !q[1].is_finite() || q[0] < 0.0 || q[1] < 0.0 || q[0] >= wf || q[1] >= hf {
            continue;
        }
        // pixel displacement -> ground metres
        du.push(-f64::from(q[1] - p[1]) * res);
        dv.push(-f64::from(q[0] - p[0]) * res);
    }
    let floor = cfg.min_motion_variance_m2.max(0.0);
    if du.len() < cfg.min_tracked_points.max(1) {
        let mut m = GroundMotion::unmeasured(initial_m, floor * 100.0);
        m.tracked_points = du.len();
        m.seeded_points = pts.len();
        return Ok(m);
    }
    let mu = median(&mut du.clone());
    let mv = median(&mut dv.clone());
    let mut adu: Vec<f64> = du.iter().map(|x| (x - mu).abs()).collect();
    let mut adv: Vec<f64> = dv.iter().map(|x| (x - mv).abs()).collect();
    let su = 1.4826 * median(&mut adu);
    let sv = 1.4826 * median(&mut adv);
    Ok(GroundMotion {
        displacement_m: [mu, mv],
        variance_m2: [su * su + floor, sv * sv + floor],
        tracked_points: du.len(),
        seeded_points: pts.len(),
        measured: true,
    })
}

/// A convenience: the displacement as a vector.
#[must_use]
pub fn displacement(m: &GroundMotion) -> Vector2<f64> {
    Vector2::new(m.displacement_m[0], m.displacement_m[1])
}
