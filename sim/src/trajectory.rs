//! Jerk-limited Cartesian trajectories for the delta platform.
//!
//! A trajectory is a chain of quintic (fifth-order) polynomial segments in the rig frame,
//! each joining two [`MotionState`]s (position, velocity, acceleration): position,
//! velocity and acceleration are continuous at every joint, jerk is bounded and piecewise
//! smooth. A straight constant-velocity segment (the blade pass) is a quintic with zero
//! higher coefficients. The planner (see `swing.rs`) picks each segment's duration so that
//! the speed, acceleration and jerk limits of [`crate::MotionLimits`] hold everywhere;
//! [`QuinticSegment::peaks`] is that check.

use glam::DVec3;

/// Position, velocity and acceleration of the platform (rig frame, SI units).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotionState {
    /// Position, metres.
    pub position_m: DVec3,
    /// Velocity, metres per second.
    pub velocity_m_per_s: DVec3,
    /// Acceleration, metres per second squared.
    pub acceleration_m_per_s2: DVec3,
}

impl MotionState {
    /// A state at rest at `position_m`.
    #[must_use]
    pub fn at_rest(position_m: DVec3) -> Self {
        Self { position_m, ..Self::default() }
    }
}

/// Peak magnitudes over a segment.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Peaks {
    /// Largest speed, m/s.
    pub speed_m_per_s: f64,
    /// Largest acceleration magnitude, m/s².
    pub acceleration_m_per_s2: f64,
    /// Largest jerk magnitude, m/s³.
    pub jerk_m_per_s3: f64,
}

impl Peaks {
    /// Element-wise maximum.
    #[must_use]
    pub fn max(self, o: Self) -> Self {
        Self {
            speed_m_per_s: self.speed_m_per_s.max(o.speed_m_per_s),
            acceleration_m_per_s2: self.acceleration_m_per_s2.max(o.acceleration_m_per_s2),
            jerk_m_per_s3: self.jerk_m_per_s3.max(o.jerk_m_per_s3),
        }
    }
}

/// One quintic segment `p(t0 + u) = Σ c_k u^k`, u in [0, duration].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuinticSegment {
    /// Start time, seconds.
    pub start_s: f64,
    /// Duration, seconds (> 0).
    pub duration_s: f64,
    coeffs: [DVec3; 6],
}

/// Samples per segment for the peak check (plus the analytic jerk extremum).
const PEAK_SAMPLES: usize = 48;

impl QuinticSegment {
    /// The unique quintic from `a` at `start_s` to `b` at `start_s + duration_s`.
    #[must_use]
    pub fn hermite(start_s: f64, duration_s: f64, a: &MotionState, b: &MotionState) -> Self {
        let t = duration_s.max(1e-9);
        let (p0, v0, a0) = (a.position_m, a.velocity_m_per_s, a.acceleration_m_per_s2);
        let (p1, v1, a1) = (b.position_m, b.velocity_m_per_s, b.acceleration_m_per_s2);
        let (t2, t3, t4, t5) = (t * t, t * t * t, t.powi(4), t.powi(5));
        let c3 = (20.0 * (p1 - p0) - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t2) / (2.0 * t3);
        let c4 = (30.0 * (p0 - p1) + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t2) / (2.0 * t4);
        let c5 = (12.0 * (p1 - p0) - 6.0 * (v1 + v0) * t - (a0 - a1) * t2) / (2.0 * t5);
        Self { start_s, duration_s: t, coeffs: [p0, v0, 0.5 * a0, c3, c4, c5] }
    }

    /// End time, seconds.
    #[must_use]
    pub fn end_s(&self) -> f64 {
        self.start_s + self.duration_s
    }

    /// State at absolute time `t_s` (clamped to the segment).
    #[must_use]
    pub fn state_at(&self, t_s: f64) -> MotionState {
        let u = (t_s - self.start_s).clamp(0.0, self.duration_s);
        let c = &self.coeffs;
        let p = c[0] + u * (c[1] + u * (c[2] + u * (c[3] + u * (c[4] + u * c[5]))));
        let v = c[1] + u * (2.0 * c[2] + u * (3.0 * c[3] + u * (4.0 * c[4] + u * 5.0 * c[5])));
        let a = 2.0 * c[2] + u * (6.0 * c[3] + u * (12.0 * c[4] + u * 20.0 * c[5]));
        MotionState { position_m: p, velocity_m_per_s: v, acceleration_m_per_s2: a }
    }

    /// Jerk at absolute time `t_s` (clamped to the segment), m/s³.
    #[must_use]
    pub fn jerk_at(&self, t_s: f64) -> DVec3 {
        let u = (t_s - self.start_s).clamp(0.0, self.duration_s);
        let c = &self.coeffs;
        6.0 * c[3] + u * (24.0 * c[4] + u * 60.0 * c[5])
    }

    /// Speed, acceleration and jerk magnitudes at the samples of the peak check, then
    /// the jerk at each per-axis vertex of its parabola inside the segment (with zero
    /// speed and acceleration): jerk is quadratic in time, so its magnitude peaks at an
    /// end or at a vertex; speed and acceleration are sampled densely.
    fn peak_samples(&self) -> impl Iterator<Item = Peaks> + '_ {
        let samples = (0..=PEAK_SAMPLES).map(move |i| {
            let t = self.start_s + self.duration_s * i as f64 / PEAK_SAMPLES as f64;
            let s = self.state_at(t);
            Peaks {
                speed_m_per_s: s.velocity_m_per_s.length(),
                acceleration_m_per_s2: s.acceleration_m_per_s2.length(),
                jerk_m_per_s3: self.jerk_at(t).length(),
            }
        });
        let c = &self.coeffs;
        let vertices = c[4].to_array().into_iter().zip(c[5].to_array()).filter_map(move |(c4, c5)| {
            let (b, a) = (24.0 * c4, 60.0 * c5);
            let u = -b / (2.0 * a);
            (a.abs() > 1e-12 && (0.0..=self.duration_s).contains(&u))
                .then(|| Peaks { jerk_m_per_s3: self.jerk_at(self.start_s + u).length(), ..Peaks::default() })
        });
        samples.chain(vertices)
    }

    /// Whether [`peaks`](Self::peaks) stays within `limits` (each peak at most its
    /// limit), stopping at the first sample that exceeds one (the planner's
    /// feasibility checks reject most candidates early).
    #[must_use]
    pub fn within(&self, limits: &Peaks) -> bool {
        self.peak_samples().all(|p| {
            !(p.speed_m_per_s > limits.speed_m_per_s
                || p.acceleration_m_per_s2 > limits.acceleration_m_per_s2
                || p.jerk_m_per_s3 > limits.jerk_m_per_s3)
        })
    }

    /// Peak speed, acceleration and jerk over the segment (see
    /// [`peak_samples`](Self::peak_samples)).
    #[must_use]
    pub fn peaks(&self) -> Peaks {
        self.peak_samples().fold(Peaks::default(), Peaks::max)
    }
}

/// A chain of segments; before the first and after the last the platform holds its
/// boundary state (at rest if planned so).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    segments: Vec<QuinticSegment>,
    rest: MotionState,
}

impl Trajectory {
    /// A trajectory resting at `state` (its velocity and acceleration are zeroed).
    #[must_use]
    pub fn resting(position_m: DVec3) -> Self {
        Self { segments: Vec::new(), rest: MotionState::at_rest(position_m) }
    }

    /// The segments.
    #[must_use]
    pub fn segments(&self) -> &[QuinticSegment] {
        &self.segments
    }

    /// Time at which the last segment ends (or `f64::NEG_INFINITY` when there is none).
    #[must_use]
    pub fn end_s(&self) -> f64 {
        self.segments.last().map_or(f64::NEG_INFINITY, QuinticSegment::end_s)
    }

    fn segment_index(&self, t_s: f64) -> Option<usize> {
        let i = self.segments.partition_point(|s| s.end_s() < t_s);
        (i < self.segments.len()).then_some(i)
    }

    /// State at time `t_s`.
    #[must_use]
    pub fn state_at(&self, t_s: f64) -> MotionState {
        match self.segment_index(t_s) {
            Some(i) => self.segments[i].state_at(t_s),
            None => self.rest,
        }
    }

    /// Jerk at time `t_s`, m/s³.
    #[must_use]
    pub fn jerk_at(&self, t_s: f64) -> DVec3 {
        self.segment_index(t_s).map_or(DVec3::ZERO, |i| self.segments[i].jerk_at(t_s))
    }

    /// Drops everything after `t_s`, splitting the segment that spans it, so that new
    /// segments can be appended from the state at `t_s`.
    pub fn truncate_at(&mut self, t_s: f64) {
        let state = self.state_at(t_s);
        if let Some(i) = self.segment_index(t_s) {
            let seg = self.segments[i];
            self.segments.truncate(i);
            if t_s > seg.start_s + 1e-12 {
                let a = seg.state_at(seg.start_s);
                // A prefix of a quintic is the quintic through its boundary states.
                self.segments.push(QuinticSegment::hermite(seg.start_s, t_s - seg.start_s, &a, &state));
            }
        }
        self.rest = state;
    }

    /// Follows `segments` from `t_s` on instead of what was planned after it (a new
    /// swing starting at `t_s`).
    pub fn replace_from(&mut self, t_s: f64, segments: &[QuinticSegment]) {
        self.truncate_at(t_s);
        for seg in segments {
            self.push(*seg);
        }
    }

    /// Appends a segment that starts where the trajectory ends. Its end state becomes
    /// the state held afterwards.
    pub fn push(&mut self, segment: QuinticSegment) {
        self.rest = segment.state_at(segment.end_s());
        self.segments.push(segment);
    }

    /// Forgets segments that ended before `t_s` (keeps memory flat in long runs).
    pub fn forget_before(&mut self, t_s: f64) {
        let n = self.segments.partition_point(|s| s.end_s() < t_s);
        self.segments.drain(..n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(p: [f64; 3], v: [f64; 3], a: [f64; 3]) -> MotionState {
        MotionState {
            position_m: DVec3::from_array(p),
            velocity_m_per_s: DVec3::from_array(v),
            acceleration_m_per_s2: DVec3::from_array(a),
        }
    }

    /// `within` is `peaks` compared with the limits, on random segments and limits
    /// around their peaks.
    #[test]
    fn within_agrees_with_peaks() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let v3 = |rng: &mut rand_chacha::ChaCha8Rng, s: f64| [rng.random_range(-s..s), rng.random_range(-s..s), rng.random_range(-s..s)];
        let (mut inside, mut outside) = (0, 0);
        for _ in 0..2000 {
            let a = state(v3(&mut rng, 0.5), v3(&mut rng, 3.0), v3(&mut rng, 30.0));
            let b = state(v3(&mut rng, 0.5), v3(&mut rng, 3.0), v3(&mut rng, 30.0));
            let seg = QuinticSegment::hermite(rng.random_range(0.0..2.0), rng.random_range(0.02..0.6), &a, &b);
            let p = seg.peaks();
            let mut f = || rng.random_range(0.8..1.2);
            let limits = Peaks {
                speed_m_per_s: p.speed_m_per_s * f(),
                acceleration_m_per_s2: p.acceleration_m_per_s2 * f(),
                jerk_m_per_s3: p.jerk_m_per_s3 * f(),
            };
            let expected = p.speed_m_per_s <= limits.speed_m_per_s
                && p.acceleration_m_per_s2 <= limits.acceleration_m_per_s2
                && p.jerk_m_per_s3 <= limits.jerk_m_per_s3;
            assert_eq!(seg.within(&limits), expected, "{seg:?} {limits:?}");
            if expected {
                inside += 1
            } else {
                outside += 1
            }
            // At exactly its own peaks a segment is within them.
            assert!(seg.within(&p));
        }
        assert!(inside > 100 && outside > 100, "{inside} {outside}");
    }

    #[test]
    fn hermite_meets_both_boundary_states() {
        let a = state([0.1, -0.2, 0.3], [1.0, 2.0, -0.5], [10.0, 0.0, -3.0]);
        let b = state([0.4, 0.3, 0.1], [-2.0, 0.5, 0.0], [0.0, 5.0, 1.0]);
        let seg = QuinticSegment::hermite(1.0, 0.25, &a, &b);
        let s0 = seg.state_at(1.0);
        let s1 = seg.state_at(1.25);
        for (x, y) in [(s0, a), (s1, b)] {
            assert!((x.position_m - y.position_m).length() < 1e-12);
            assert!((x.velocity_m_per_s - y.velocity_m_per_s).length() < 1e-9);
            assert!((x.acceleration_m_per_s2 - y.acceleration_m_per_s2).length() < 1e-6);
        }
    }

    #[test]
    fn rest_to_rest_peaks_match_the_minimum_jerk_closed_form() {
        // Distance D in time T: peak speed 1.875 D/T, acceleration 5.7735 D/T², jerk 60 D/T³.
        let (d, t) = (0.5, 0.2);
        let seg = QuinticSegment::hermite(0.0, t, &MotionState::at_rest(DVec3::ZERO), &MotionState::at_rest(DVec3::X * d));
        let p = seg.peaks();
        assert!((p.speed_m_per_s - 1.875 * d / t).abs() < 1e-9);
        assert!((p.acceleration_m_per_s2 - 5.773_502_7 * d / (t * t)).abs() < 0.02);
        assert!((p.jerk_m_per_s3 - 60.0 * d / (t * t * t)).abs() < 1e-6);
    }

    #[test]
    fn truncation_keeps_the_path_up_to_the_cut() {
        let mut traj = Trajectory::resting(DVec3::ZERO);
        traj.push(QuinticSegment::hermite(0.0, 0.3, &MotionState::at_rest(DVec3::ZERO), &MotionState::at_rest(DVec3::Y)));
        let before = traj.state_at(0.1);
        traj.truncate_at(0.2);
        let after = traj.state_at(0.1);
        assert!((before.position_m - after.position_m).length() < 1e-12);
        assert!((traj.end_s() - 0.2).abs() < 1e-12);
    }
}
