//! Stage 4b, Kalman tracking of hypotheses (thesis §4.1.3, Algorithm 2 lines 19–20).
//!
//! One Kalman filter (adskalman) per track on X = (x, y, l) (l: height, m):
//! X_k = X_{k-1} + U_k + W_k, Z_k = X_k + V_k, Q_k = diag(Sigma_u, Sigma_v, q_l),
//! R_k = blockdiag(Sigma_h, Sigma_l). Association: greedy nearest-first on the squared
//! Mahalanobis distance of the position innovation inside a chi-square gate. A track in
//! view whose position covariance grows past a limit is dropped (the thesis's filter of
//! false hypotheses); a track is valid after m_h associated detections; tracks that leave
//! the view are predicted forward with U_k until they pass `forget_x_m` (valid ones) or
//! are dropped (tentative ones).

use crate::config::TrackingConfig;
use crate::flow::GroundMotion;
use crate::ground::GroundGrid;
use crate::hypotheses::Hypothesis;
use adskalman::{CovarianceUpdateMethod, ObservationModel, StateAndCovariance, TransitionModelLinearNoControl};
use nalgebra::{Matrix2, Matrix3, U3, Vector2, Vector3};

/// Tracking errors.
#[derive(Debug, thiserror::Error)]
pub enum TrackingError {
    /// A covariance was not positive definite.
    #[error("track {track_id}: Kalman update failed: {message}")]
    Update {
        /// The track.
        track_id: u64,
        /// adskalman's message.
        message: String,
    },
}

/// Random-walk-with-control transition: F = I, Q given.
struct Transition {
    f: Matrix3<f64>,
    q: Matrix3<f64>,
}

impl TransitionModelLinearNoControl<f64, U3> for Transition {
    fn F(&self) -> &Matrix3<f64> {
        &self.f
    }
    fn FT(&self) -> &Matrix3<f64> {
        &self.f
    }
    fn Q(&self) -> &Matrix3<f64> {
        &self.q
    }
}

/// Direct observation: H = I, R given.
struct Observation {
    h: Matrix3<f64>,
    r: Matrix3<f64>,
}

impl ObservationModel<f64, U3, U3> for Observation {
    fn H(&self) -> &Matrix3<f64> {
        &self.h
    }
    fn HT(&self) -> &Matrix3<f64> {
        &self.h
    }
    fn R(&self) -> &Matrix3<f64> {
        &self.r
    }
}

/// Predicts one step: X + U, P + Q (adskalman's predict plus the control term).
#[must_use]
pub fn predict(est: &StateAndCovariance<f64, U3>, motion: &GroundMotion, height_variance_m2: f64) -> StateAndCovariance<f64, U3> {
    let model = Transition {
        f: Matrix3::identity(),
        q: Matrix3::from_diagonal(&Vector3::new(motion.variance_m2[0], motion.variance_m2[1], height_variance_m2)),
    };
    let mut p = model.predict(est);
    *p.state_mut() += Vector3::new(motion.displacement_m[0], motion.displacement_m[1], 0.0);
    p
}

/// The height variance (m^2) a position-only hypothesis is given: its height carries no
/// information (the update's gain on the height is ~1e-9).
pub const UNMEASURED_HEIGHT_VARIANCE_M2: f64 = 1.0e4;

/// The measurement covariance R = blockdiag(Sigma_h, Sigma_l) of a hypothesis
/// ([`UNMEASURED_HEIGHT_VARIANCE_M2`] for Sigma_l of a position-only one).
#[must_use]
pub fn measurement_covariance(h: &Hypothesis) -> Matrix3<f64> {
    let mut r = Matrix3::zeros();
    r.fixed_view_mut::<2, 2>(0, 0).copy_from(&h.covariance_m2);
    r[(2, 2)] = if h.height_measured { h.height_variance_m2 } else { UNMEASURED_HEIGHT_VARIANCE_M2 };
    r
}

/// Updates with a measurement z and covariance R (Joseph form).
///
/// # Errors
/// When P + R is not positive definite.
pub fn update(
    prior: &StateAndCovariance<f64, U3>,
    z: &Vector3<f64>,
    r: &Matrix3<f64>,
) -> Result<StateAndCovariance<f64, U3>, adskalman::Error> {
    let obs = Observation { h: Matrix3::identity(), r: *r };
    obs.update(prior, z, CovarianceUpdateMethod::JosephForm)
}

/// One tracked hypothesis.
#[derive(Debug, Clone)]
pub struct Track {
    /// Unique id (increasing).
    pub id: u64,
    /// State (x, y, l) and covariance.
    pub estimate: StateAndCovariance<f64, U3>,
    /// Associated detections m_h.
    pub length: u32,
    /// Steps since the last association.
    pub misses: u32,
    /// Reached `min_track_length`.
    pub valid: bool,
    /// A harvest target was emitted for it.
    pub targeted: bool,
    /// Whether the predicted position is inside the region of interest.
    pub in_view: bool,
    /// Associated detections that measured the height (all but position-only ones).
    pub height_updates: u32,
    /// Sum of the associated hypotheses' leans (triangulated tip minus base, x and y,
    /// m; leans longer than [`MAX_LEAN_M`] left out) and their count.
    pub lean_sum_m: (Vector2<f64>, u32),
}

/// Longest horizontal reach of a triangulated tip from its base taken as a lean, m: a
/// tip farther off is a mis-triangulation.
pub const MAX_LEAN_M: f64 = 0.15;

/// The lean (tip minus base, x and y, m) of a hypothesis, if its tip was triangulated
/// within [`MAX_LEAN_M`] of its base.
#[must_use]
pub fn lean_of(h: &Hypothesis) -> Option<Vector2<f64>> {
    let tip = h.tip_m?;
    let lean = Vector2::new(tip.x - h.mean_m.x, tip.y - h.mean_m.y);
    (lean.iter().all(|v| v.is_finite()) && lean.norm() < MAX_LEAN_M).then_some(lean)
}

impl Track {
    /// Position (x, y), m.
    #[must_use]
    pub fn position_m(&self) -> Vector2<f64> {
        let s = self.estimate.state();
        Vector2::new(s[0], s[1])
    }

    /// Height l, m.
    #[must_use]
    pub fn height_m(&self) -> f64 {
        self.estimate.state()[2]
    }

    /// Adds hypothesis `h`'s lean ([`lean_of`]) to the track's sum, when it has one.
    fn add_lean(&mut self, h: &Hypothesis) {
        if let Some(l) = lean_of(h) {
            self.lean_sum_m.0 += l;
            self.lean_sum_m.1 += 1;
        }
    }

    /// Mean lean of the associated hypotheses (tip minus base, m), if any had one.
    #[must_use]
    pub fn lean_m(&self) -> Option<Vector2<f64>> {
        let (sum, n) = self.lean_sum_m;
        (n > 0).then(|| sum / f64::from(n))
    }

    /// Tilt from the vertical (rad) of the mean lean over the estimated height, if known.
    #[must_use]
    pub fn tilt_rad(&self) -> Option<f64> {
        self.lean_m().map(|l| l.norm().atan2(self.height_m().max(0.0)))
    }

    /// Standard deviation of the height estimate (m).
    #[must_use]
    pub fn height_sigma_m(&self) -> f64 {
        self.estimate.covariance()[(2, 2)].max(0.0).sqrt()
    }

    /// Largest standard deviation of the position (m).
    #[must_use]
    pub fn position_sigma_m(&self) -> f64 {
        let p: Matrix2<f64> = self.estimate.covariance().fixed_view::<2, 2>(0, 0).into_owned();
        p.symmetric_eigenvalues().max().max(0.0).sqrt()
    }
}

/// Per-step tracking diagnostics.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct TrackingDiagnostics {
    /// (track id, hypothesis index, squared Mahalanobis distance) of each association.
    pub associations: Vec<(u64, usize, f64)>,
    /// Ids of tracks created this step.
    pub created: Vec<u64>,
    /// Ids of tracks pruned on the covariance limit this step.
    pub pruned: Vec<u64>,
    /// Ids of tracks forgotten (left the view unconfirmed, or passed `forget_x_m`).
    pub forgotten: Vec<u64>,
}

/// The multi-target tracker.
#[derive(Debug, Clone, Default)]
pub struct Tracker {
    /// Live tracks, ordered by id.
    pub tracks: Vec<Track>,
    next_id: u64,
}

impl Tracker {
    /// An empty tracker.
    #[must_use]
    pub fn new() -> Self {
        Self { tracks: Vec::new(), next_id: 1 }
    }

    /// One step: predict every track with `motion`, associate `hypotheses` (only the
    /// accepted ones are used; indices refer to the slice), update, create, prune.
    ///
    /// # Errors
    /// [`TrackingError::Update`] when a covariance is not positive definite.
    pub fn step(
        &mut self,
        hypotheses: &[Hypothesis],
        motion: &GroundMotion,
        grid: &GroundGrid,
        cfg: &TrackingConfig,
    ) -> Result<TrackingDiagnostics, TrackingError> {
        let mut diag = TrackingDiagnostics::default();
        for t in &mut self.tracks {
            t.estimate = predict(&t.estimate, motion, cfg.height_process_variance_m2.max(0.0));
            t.misses += 1;
            t.in_view = grid.contains(&t.position_m());
        }
        // Candidate pairs inside the gate.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (ti, t) in self.tracks.iter().enumerate() {
            let p: Matrix2<f64> = t.estimate.covariance().fixed_view::<2, 2>(0, 0).into_owned();
            for (hi, h) in hypotheses.iter().enumerate().filter(|(_, h)| h.accepted()) {
                let s = p + h.covariance_m2;
                let Some(s_inv) = s.try_inverse() else { continue };
                let nu = h.mean_m - t.position_m();
                let d2 = (nu.transpose() * s_inv * nu)[(0, 0)];
                if d2.is_finite() && d2 <= cfg.gate_mahalanobis_sq {
                    pairs.push((d2, ti, hi));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut track_used = vec![false; self.tracks.len()];
        let mut hyp_used = vec![false; hypotheses.len()];
        for (d2, ti, hi) in pairs {
            if track_used[ti] || hyp_used[hi] {
                continue;
            }
            track_used[ti] = true;
            hyp_used[hi] = true;
            let h = &hypotheses[hi];
            let t = &mut self.tracks[ti];
            // A position-only detection leaves the height where it is.
            let z = Vector3::new(h.mean_m.x, h.mean_m.y, if h.height_measured { h.height_m } else { t.height_m() });
            t.height_updates += u32::from(h.height_measured);
            t.estimate = update(&t.estimate, &z, &measurement_covariance(h))
                .map_err(|e| TrackingError::Update { track_id: t.id, message: e.to_string() })?;
            t.length += 1;
            t.misses = 0;
            t.add_lean(h);
            t.valid |= t.length >= cfg.min_track_length;
            t.in_view = grid.contains(&t.position_m());
            diag.associations.push((t.id, hi, d2));
        }
        for (hi, h) in hypotheses.iter().enumerate() {
            if hyp_used[hi] || !h.accepted() {
                continue;
            }
            let id = self.next_id.max(1);
            self.next_id = id + 1;
            let height = if h.height_measured { h.height_m } else { 0.0 };
            let est = StateAndCovariance::new(Vector3::new(h.mean_m.x, h.mean_m.y, height), measurement_covariance(h));
            self.tracks.push(Track {
                id,
                estimate: est,
                length: 1,
                misses: 0,
                valid: cfg.min_track_length <= 1,
                targeted: false,
                in_view: true,
                height_updates: u32::from(h.height_measured),
                lean_sum_m: (Vector2::zeros(), 0),
            });
            if let Some(t) = self.tracks.last_mut() {
                t.add_lean(h);
            }
            diag.created.push(id);
        }
        let x_min = grid.x_min_m();
        let max_sigma = cfg.max_position_sigma_m;
        self.tracks.retain(|t| {
            let x = t.position_m().x;
            let finite = t.estimate.state().iter().chain(t.estimate.covariance().iter()).all(|v| v.is_finite());
            if !finite {
                diag.pruned.push(t.id);
                return false;
            }
            if t.in_view {
                if t.position_sigma_m() > max_sigma {
                    diag.pruned.push(t.id);
                    return false;
                }
                return true;
            }
            // Out of view: valid tracks behind the region are predicted forward until forgotten.
            let keep = t.valid && x < x_min && x >= cfg.forget_x_m;
            if !keep {
                diag.forgotten.push(t.id);
            }
            keep
        });
        Ok(diag)
    }
}
