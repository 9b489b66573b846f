//! The tractor's motion along the row: a constant or an adaptive ground speed
//! ([`SpeedControl`]; the rig's travel over time is a [`RigPath`]) plus optional
//! vibration (pitch, roll, heave), the reason the cameras are calibrated online
//! (docs/design.md §4).

use glam::{Affine3A, DVec3, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// Vibration of the towed enclosure: each channel is the sum of two sinusoids at
/// `frequency_hz` and 1.618·`frequency_hz`, so the motion never repeats exactly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VibrationParams {
    /// Peak pitch (rotation about y), radians.
    pub pitch_amplitude_rad: f32,
    /// Peak roll (rotation about x), radians.
    pub roll_amplitude_rad: f32,
    /// Peak heave (vertical displacement), metres.
    pub heave_amplitude_m: f32,
    /// Base frequency, hertz.
    pub frequency_hz: f32,
}

impl Default for VibrationParams {
    fn default() -> Self {
        Self { pitch_amplitude_rad: 0.0, roll_amplitude_rad: 0.0, heave_amplitude_m: 0.0, frequency_hz: 2.0 }
    }
}

/// How the tractor's ground speed is chosen (`tractor.speed_control`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SpeedControl {
    /// `speed_m_per_s` all along the bed.
    #[default]
    Constant,
    /// The harvester's speed controller (`sim::speed`) slows down where the targets
    /// seen ahead exceed what the robot can cut and speeds up where the bed is sparse,
    /// within `speed_min_m_per_s`..`speed_max_m_per_s` and `speed_accel_max_m_per_s2`;
    /// it starts at `speed_m_per_s` (clamped into that band).
    Adaptive,
}

/// The tractor pulling the enclosure along +x.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TractorParams {
    /// Travel speed, metres per second (1-2 m/s is the target band); with adaptive
    /// speed control, the speed at the start.
    pub speed_m_per_s: f32,
    /// Rig x position at t = 0, world frame, metres.
    pub start_x_m: f32,
    /// Constant or adaptive ground speed.
    pub speed_control: SpeedControl,
    /// Lowest speed of the adaptive control, m/s. Default 0.3.
    pub speed_min_m_per_s: f32,
    /// Highest speed of the adaptive control, m/s. Default 2.5.
    pub speed_max_m_per_s: f32,
    /// Largest acceleration or deceleration of the adaptive control, m/s² (what a
    /// towing tractor can follow). Default 0.5.
    pub speed_accel_max_m_per_s2: f32,
    /// The robot's time per spear the adaptive control plans with, s: it keeps the
    /// speed such that every group of n known targets gets n times this while it
    /// passes through the workspace. Default 0.4 (the thesis robot cycles in about
    /// 0.36 s a spear).
    pub speed_cycle_s: f32,
    /// The speed the adaptive control assumes the bed beyond the cameras' view may
    /// need, m/s: it always keeps the distance to brake to it before an unseen spear
    /// could reach the workspace. Values at or below `speed_min_m_per_s` assume the
    /// densest crown anywhere (the cameras see about 1.1 m ahead of the workspace,
    /// which caps the speed near 0.8 m/s); higher values drive faster through sparse
    /// bed at the risk of meeting a crown too fast to cut all of it. Default 1.1 (set
    /// on seeds 2-13 of the default bed: the fastest that lost no spear against a slow
    /// constant speed; docs/capacity.md).
    pub speed_unseen_m_per_s: f32,
    /// Standard deviation of the wheel encoder's travel error per metre travelled
    /// (dimensionless, metres per metre); the perception pipeline gets the measured
    /// travel between frames. Default 0.01.
    pub encoder_noise_m_per_m: f32,
    /// Vibration of the enclosure.
    pub vibration: VibrationParams,
}

impl Default for TractorParams {
    fn default() -> Self {
        Self {
            speed_m_per_s: 1.0,
            start_x_m: -1.0,
            speed_control: SpeedControl::Constant,
            speed_min_m_per_s: 0.3,
            speed_max_m_per_s: 2.5,
            speed_accel_max_m_per_s2: 0.5,
            speed_cycle_s: 0.4,
            speed_unseen_m_per_s: 1.1,
            encoder_noise_m_per_m: 0.01,
            vibration: VibrationParams::default(),
        }
    }
}

fn wobble(amplitude: f32, f_hz: f32, t_s: f32, phase: f32) -> f32 {
    let w = std::f32::consts::TAU * f_hz * t_s;
    amplitude * (0.7 * (w + phase).sin() + 0.3 * (1.618 * w + 2.0 * phase).sin())
}

impl TractorParams {
    /// The ground speed settings' range checks, one per key: (dotted key, value,
    /// whether it is in range, the range). Shared by the scenario's validation and the
    /// simulation's, so that both refuse the same values with the same words.
    #[must_use]
    pub fn speed_checks(&self) -> [(&'static str, f64, bool, &'static str); 6] {
        let (v, lo, hi) = (self.speed_m_per_s, self.speed_min_m_per_s, self.speed_max_m_per_s);
        let (a, c, u) = (self.speed_accel_max_m_per_s2, self.speed_cycle_s, self.speed_unseen_m_per_s);
        let finite = |x: f32| x.is_finite();
        [
            ("tractor.speed_m_per_s", f64::from(v), finite(v) && v > 0.0 && v <= 10.0, "must be in (0, 10] m/s"),
            ("tractor.speed_min_m_per_s", f64::from(lo), finite(lo) && lo > 0.0 && lo <= 10.0, "must be in (0, 10] m/s"),
            (
                "tractor.speed_max_m_per_s",
                f64::from(hi),
                finite(hi) && hi >= lo && hi <= 10.0,
                "must be in [tractor.speed_min_m_per_s, 10] m/s",
            ),
            ("tractor.speed_accel_max_m_per_s2", f64::from(a), finite(a) && a > 0.0 && a <= 10.0, "must be in (0, 10] m/s²"),
            ("tractor.speed_cycle_s", f64::from(c), finite(c) && c > 0.0 && c <= 10.0, "must be in (0, 10] s"),
            ("tractor.speed_unseen_m_per_s", f64::from(u), finite(u) && (0.0..=10.0).contains(&u), "must be in [0, 10] m/s"),
        ]
    }

    /// Rig pose in the world at time `t_s` (seconds) at the constant `speed_m_per_s`,
    /// including vibration (what open-loop passes use; a closed-loop run follows its
    /// [`RigPath`] through [`TractorParams::world_from_rig_on`]).
    #[must_use]
    pub fn world_from_rig(&self, t_s: f32) -> Affine3A {
        self.world_from_rig_at(self.start_x_m + self.speed_m_per_s * t_s, t_s)
    }

    /// Rig pose with the rig at world x `x_m` (metres) at time `t_s` (seconds): the
    /// vibration at `t_s` on top of that travel.
    #[must_use]
    pub fn world_from_rig_at(&self, x_m: f32, t_s: f32) -> Affine3A {
        let v = &self.vibration;
        let heave = wobble(v.heave_amplitude_m, v.frequency_hz, t_s, 0.0);
        let pitch = wobble(v.pitch_amplitude_rad, v.frequency_hz, t_s, 1.3);
        let roll = wobble(v.roll_amplitude_rad, v.frequency_hz, t_s, 2.9);
        let rot = Quat::from_rotation_y(pitch) * Quat::from_rotation_x(roll);
        Affine3A::from_rotation_translation(rot, Vec3::new(x_m, 0.0, heave))
    }

    /// Rig pose at time `t_s` (seconds) on `path`; a constant path gives exactly
    /// [`TractorParams::world_from_rig`].
    #[must_use]
    pub fn world_from_rig_on(&self, path: &RigPath, t_s: f64) -> Affine3A {
        if path.is_constant() { self.world_from_rig(t_s as f32) } else { self.world_from_rig_at(path.x_at(t_s) as f32, t_s as f32) }
    }

    /// Nominal rig pose (no vibration) at time `t_s` at the constant speed.
    #[must_use]
    pub fn nominal_world_from_rig(&self, t_s: f32) -> Affine3A {
        Affine3A::from_translation(Vec3::new(self.start_x_m + self.speed_m_per_s * t_s, 0.0, 0.0))
    }

    /// The path a run starts with: for constant speed the whole pass, for adaptive
    /// speed the start speed (`speed_m_per_s` clamped into the adaptive band), which
    /// the speed controller extends knot by knot.
    #[must_use]
    pub fn initial_path(&self) -> RigPath {
        match self.speed_control {
            SpeedControl::Constant => RigPath::constant(f64::from(self.start_x_m), f64::from(self.speed_m_per_s)),
            SpeedControl::Adaptive => {
                let v = self.speed_m_per_s.clamp(self.speed_min_m_per_s, self.speed_max_m_per_s);
                RigPath::starting(f64::from(self.start_x_m), f64::from(v), RigPath::KNOT_S)
            }
        }
    }
}

/// The rig's travel along the world x axis over time: the speed at knots `knot_s`
/// apart from t = 0, constant acceleration between knots, the last knot's speed held
/// beyond it. A constant-speed pass is one knot. What lies beyond the last knot is a
/// prediction the speed controller may still change; up to it the path is committed.
///
/// Times in seconds, positions in metres (world x of the rig origin), speeds in m/s.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigPath {
    start_x_m: f64,
    knot_s: f64,
    /// Speed at each knot, m/s.
    speeds_m_per_s: Vec<f64>,
    /// Rig x at each knot, m.
    xs_m: Vec<f64>,
}

impl RigPath {
    /// The adaptive control's knot period, s.
    pub const KNOT_S: f64 = 0.05;

    /// Constant speed `speed_m_per_s` from `start_x_m`: x(t) = start + v·t.
    #[must_use]
    pub fn constant(start_x_m: f64, speed_m_per_s: f64) -> Self {
        Self::starting(start_x_m, speed_m_per_s, Self::KNOT_S)
    }

    /// One knot at t = 0: `speed_m_per_s` from `start_x_m`, knots `knot_s` apart to come.
    #[must_use]
    pub fn starting(start_x_m: f64, speed_m_per_s: f64, knot_s: f64) -> Self {
        Self { start_x_m, knot_s, speeds_m_per_s: vec![speed_m_per_s], xs_m: vec![start_x_m] }
    }

    /// Rig x at t = 0, m.
    #[must_use]
    pub fn start_x_m(&self) -> f64 {
        self.start_x_m
    }

    /// Whether the path is one speed throughout (no knot was added).
    #[must_use]
    pub fn is_constant(&self) -> bool {
        self.speeds_m_per_s.len() == 1
    }

    /// The knot period, s.
    #[must_use]
    pub fn knot_s(&self) -> f64 {
        self.knot_s
    }

    /// Time of the last knot, s: the path is committed up to here.
    #[must_use]
    pub fn committed_s(&self) -> f64 {
        (self.speeds_m_per_s.len() - 1) as f64 * self.knot_s
    }

    /// The last knot's speed, m/s.
    #[must_use]
    pub fn last_speed_m_per_s(&self) -> f64 {
        self.speeds_m_per_s[self.speeds_m_per_s.len() - 1]
    }

    /// The last knot's rig x, m.
    #[must_use]
    pub fn last_x_m(&self) -> f64 {
        self.xs_m[self.xs_m.len() - 1]
    }

    /// Appends a knot `knot_s` after the last with speed `speed_m_per_s` (the caller
    /// keeps it within its limits).
    pub fn push_speed(&mut self, speed_m_per_s: f64) {
        let v0 = self.last_speed_m_per_s();
        let x = self.last_x_m() + 0.5 * (v0 + speed_m_per_s) * self.knot_s;
        self.speeds_m_per_s.push(speed_m_per_s);
        self.xs_m.push(x);
    }

    /// (knot index, time into its interval) for `t_s`, or `None` past the last knot or
    /// before the first.
    fn interval(&self, t_s: f64) -> Option<(usize, f64)> {
        let n = self.speeds_m_per_s.len();
        if n == 1 || t_s.is_nan() || t_s < 0.0 || t_s >= self.committed_s() {
            return None;
        }
        let k = ((t_s / self.knot_s) as usize).min(n - 2);
        Some((k, t_s - k as f64 * self.knot_s))
    }

    /// Rig x at `t_s`, m (before t = 0 and beyond the last knot: at the end speed).
    #[must_use]
    pub fn x_at(&self, t_s: f64) -> f64 {
        if self.is_constant() {
            return self.start_x_m + self.speeds_m_per_s[0] * t_s;
        }
        if t_s < 0.0 {
            return self.start_x_m + self.speeds_m_per_s[0] * t_s;
        }
        match self.interval(t_s) {
            Some((k, tau)) => {
                let (v0, v1) = (self.speeds_m_per_s[k], self.speeds_m_per_s[k + 1]);
                self.xs_m[k] + v0 * tau + 0.5 * (v1 - v0) / self.knot_s * tau * tau
            }
            None => self.last_x_m() + self.last_speed_m_per_s() * (t_s - self.committed_s()),
        }
    }

    /// Rig speed at `t_s`, m/s.
    #[must_use]
    pub fn speed_at(&self, t_s: f64) -> f64 {
        if t_s < 0.0 {
            return self.speeds_m_per_s[0];
        }
        match self.interval(t_s) {
            Some((k, tau)) => {
                let (v0, v1) = (self.speeds_m_per_s[k], self.speeds_m_per_s[k + 1]);
                v0 + (v1 - v0) * tau / self.knot_s
            }
            None => self.last_speed_m_per_s(),
        }
    }

    /// Rig acceleration at `t_s`, m/s² (0 outside the knots).
    #[must_use]
    pub fn acceleration_at(&self, t_s: f64) -> f64 {
        self.interval(t_s).map_or(0.0, |(k, _)| (self.speeds_m_per_s[k + 1] - self.speeds_m_per_s[k]) / self.knot_s)
    }

    /// The time at which the rig has travelled `d_m` from its start x (negative `d_m`:
    /// before t = 0 at the start speed), s; infinite when the path stops short of it.
    /// For a constant path, `d_m / v` exactly.
    #[must_use]
    pub fn time_to_travel(&self, d_m: f64) -> f64 {
        let v0 = self.speeds_m_per_s[0];
        if self.is_constant() || d_m <= 0.0 {
            return if v0 > 0.0 {
                d_m / v0
            } else if d_m == 0.0 {
                0.0
            } else {
                f64::INFINITY
            };
        }
        let x = self.start_x_m + d_m;
        let last = self.last_x_m();
        if x >= last {
            let v = self.last_speed_m_per_s();
            return if x == last {
                self.committed_s()
            } else if v > 0.0 {
                self.committed_s() + (x - last) / v
            } else {
                f64::INFINITY
            };
        }
        // The last knot at or before x (positions never decrease).
        let k = self.xs_m.partition_point(|&xk| xk <= x).saturating_sub(1).min(self.xs_m.len() - 2);
        let (v0, v1) = (self.speeds_m_per_s[k], self.speeds_m_per_s[k + 1]);
        let a = (v1 - v0) / self.knot_s;
        let d = x - self.xs_m[k];
        // 0.5·a·τ² + v0·τ = d, in the form that stays exact as a → 0.
        let disc = (v0 * v0 + 2.0 * a * d).max(0.0);
        let tau = if v0 + disc.sqrt() > 0.0 { 2.0 * d / (v0 + disc.sqrt()) } else { self.knot_s };
        k as f64 * self.knot_s + tau.min(self.knot_s)
    }

    /// The time at which the rig origin reaches world x `x_m`, s (see
    /// [`RigPath::time_to_travel`]).
    #[must_use]
    pub fn time_at_x(&self, x_m: f64) -> f64 {
        self.time_to_travel(x_m - self.start_x_m)
    }

    /// Rig-frame position of a world point at `t_s` (the nominal travel, no vibration).
    #[must_use]
    pub fn rig_from_world(&self, p_world: DVec3, t_s: f64) -> DVec3 {
        p_world - DVec3::X * self.x_at(t_s)
    }

    /// The knots: (time s, rig x m, speed m/s).
    pub fn knots(&self) -> impl Iterator<Item = (f64, f64, f64)> + '_ {
        self.speeds_m_per_s.iter().zip(&self.xs_m).enumerate().map(|(k, (&v, &x))| (k as f64 * self.knot_s, x, v))
    }

    /// Mean speed over `[0, t_s]`, m/s (the start speed for `t_s` ≤ 0).
    #[must_use]
    pub fn mean_speed_m_per_s(&self, t_s: f64) -> f64 {
        if t_s > 0.0 { (self.x_at(t_s) - self.start_x_m) / t_s } else { self.speeds_m_per_s[0] }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A path that accelerates at 0.5 m/s² from 1 m/s for ten knots, then brakes at
    /// 1 m/s² for five.
    fn ramp() -> RigPath {
        let mut p = RigPath::starting(-1.0, 1.0, 0.05);
        for k in 1..=10 {
            p.push_speed(1.0 + 0.025 * f64::from(k));
        }
        for k in 1..=5 {
            p.push_speed(1.25 - 0.05 * f64::from(k));
        }
        p
    }

    #[test]
    fn positions_follow_the_closed_form_of_constant_acceleration() {
        let p = ramp();
        for i in 0..=100 {
            let t = 0.5 * f64::from(i) / 100.0;
            let want = -1.0 + t + 0.25 * t * t;
            assert!((p.x_at(t) - want).abs() < 1e-12, "x({t}) = {} vs {want}", p.x_at(t));
            assert!((p.speed_at(t) - (1.0 + 0.5 * t)).abs() < 1e-12);
        }
        // Braking, then the last speed held.
        let (x_half, t_end) = (-1.0 + 0.5 + 0.25 * 0.25, 0.75);
        let want_end = x_half + 1.25 * 0.25 - 0.5 * 0.25 * 0.25;
        assert!((p.x_at(t_end) - want_end).abs() < 1e-12);
        assert!((p.x_at(1.75) - (want_end + 1.0)).abs() < 1e-12);
        assert!((p.acceleration_at(0.6) + 1.0).abs() < 1e-9 && (p.acceleration_at(0.2) - 0.5).abs() < 1e-9);
        assert_eq!(p.committed_s(), t_end);
    }

    #[test]
    fn time_to_travel_inverts_the_travel() {
        let p = ramp();
        for i in 0..=200 {
            let t = 1.2 * f64::from(i) / 200.0;
            let d = p.x_at(t) - p.start_x_m();
            assert!((p.time_to_travel(d) - t).abs() < 1e-9, "t({d}) = {} vs {t}", p.time_to_travel(d));
            assert!((p.time_at_x(p.x_at(t)) - t).abs() < 1e-9);
        }
        assert!((p.time_to_travel(-0.5) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_constant_path_is_exactly_start_plus_speed_times_time() {
        let p = RigPath::constant(-1.0, 1.7);
        assert!(p.is_constant());
        for t in [0.0, 0.3, 2.9, 17.0] {
            assert_eq!(p.x_at(t), -1.0 + 1.7 * t);
            assert_eq!(p.time_to_travel(1.7 * t), 1.7 * t / 1.7);
        }
        let tractor = TractorParams { speed_m_per_s: 1.7, ..TractorParams::default() };
        assert_eq!(tractor.world_from_rig_on(&tractor.initial_path(), 2.0), tractor.world_from_rig(2.0));
        assert!((p.mean_speed_m_per_s(4.0) - 1.7).abs() < 1e-12);
    }
}
