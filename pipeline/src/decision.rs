//! Stage 5, the harvest decision (thesis Algorithm 2 lines 21–23, §4.1.3).
//!
//! A valid track (m_h associated detections) whose height l lies strictly inside the
//! harvest window (default 0.20 m < l < 0.25 m) becomes a harvest target, once per
//! track; the cut point is 2 cm above the ground plane at the track's (x, y). With
//! `decide_on_exit` the decision waits until the track leaves the region of interest,
//! so that it uses every detection of the pass. With `edge_sigma_k` > 0 a track whose
//! height interval l ± k σ_l straddles a window edge waits while in view (the estimate
//! improves with each detection) and is decided on its point estimate when it leaves;
//! with `max_tilt_rad` below π/2, a track leaning more (its hypotheses' triangulated
//! tips) is not a target.

use crate::config::DecisionConfig;
use crate::tracking::Tracker;
use serde::Serialize;

/// A spear marked for harvest.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HarvestTarget {
    /// The track.
    pub track_id: u64,
    /// Frame index of the decision.
    pub frame: u64,
    /// Time of the decision (s).
    pub t_s: f64,
    /// Position along travel in the rig ground frame at that frame (m).
    pub x_m: f64,
    /// Position across the bed (m).
    pub y_m: f64,
    /// Estimated height (m).
    pub height_m: f64,
    /// Cut point (x, y, cut height), rig frame (m).
    pub cut_point_m: [f64; 3],
}

/// Whether a height lies inside the (exclusive) harvest window.
#[must_use]
pub fn in_harvest_window(height_m: f64, cfg: &DecisionConfig) -> bool {
    height_m > cfg.min_height_m && height_m < cfg.max_height_m
}

/// Whether `height_m` lies inside the window by at least `margin_m` on both sides.
#[must_use]
pub fn in_harvest_window_by(height_m: f64, margin_m: f64, cfg: &DecisionConfig) -> bool {
    height_m - margin_m > cfg.min_height_m && height_m + margin_m < cfg.max_height_m
}

/// Marks new harvest targets among the tracker's tracks (each track at most once).
pub fn decide(tracker: &mut Tracker, frame: u64, t_s: f64, cfg: &DecisionConfig) -> Vec<HarvestTarget> {
    let mut out = Vec::new();
    for t in &mut tracker.tracks {
        // A track of position-only detections has no height to decide on.
        if !t.valid || t.targeted || t.height_updates == 0 {
            continue;
        }
        if cfg.decide_on_exit && t.in_view {
            continue;
        }
        let h = t.height_m();
        if !in_harvest_window(h, cfg) {
            continue;
        }
        let margin = cfg.edge_sigma_k * t.height_sigma_m();
        if t.in_view && !in_harvest_window_by(h, margin, cfg) {
            continue;
        }
        if cfg.max_tilt_rad < std::f64::consts::FRAC_PI_2 && t.tilt_rad().is_some_and(|a| a > cfg.max_tilt_rad) {
            continue;
        }
        let p = t.position_m();
        if !(p.x.is_finite() && p.y.is_finite()) {
            continue;
        }
        t.targeted = true;
        out.push(HarvestTarget { track_id: t.id, frame, t_s, x_m: p.x, y_m: p.y, height_m: h, cut_point_m: [p.x, p.y, cfg.cut_height_m] });
    }
    out
}
