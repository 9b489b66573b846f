//! The robot model: kinematic platform driven by the closed-form IK, with joint-rate
//! and torque checks from a lumped-mass inverse-dynamics model.
//!
//! # Why a kinematic platform and not a fully dynamic delta
//! The delta's closed chain (three motor-driven upper arms, parallelogram forearms,
//! spherical joints) was stable in rapier with force-based motors, and tracked its
//! set-points within 0.04 mm at 1000 Hz (shared/NOTES.md). That error is 100 times below
//! what matters here (the cut-height tolerance is ±5 mm), while the chain costs about
//! 36 µs a step alone and makes every contact of the tool a contact of a 10-body
//! island. So the platform follows its planned trajectory exactly (a kinematic body in
//! rapier, whose tool colliders detect contacts with spears and soil), and the motors
//! are modelled where they bite: every planned and every executed state is mapped
//! through the inverse kinematics to joint angles, rates and torques, and the planner
//! rejects any swing that would exceed the joint range, the motor rate or the motor
//! torque. Torques follow the usual lumped-mass model of delta dynamics (Codourey
//! 1998): upper arm inertia about the motor axis plus half of each forearm at the
//! elbow, the other half and the tool at the platform, mapped through the Jacobian
//! transpose.

use glam::DVec3;

use crate::error::SimError;
use crate::robot_params::RobotParams;
use crate::trajectory::MotionState;

/// Gravity, m/s².
pub const GRAVITY_M_PER_S2: f64 = 9.81;

/// Joint-space state of the robot at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointState {
    /// Upper-arm angles, rad.
    pub angles_rad: [f64; 3],
    /// Upper-arm rates, rad/s.
    pub rates_rad_per_s: [f64; 3],
    /// Motor torques needed, N·m.
    pub torques_n_m: [f64; 3],
}

/// Which limit a state breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    /// Cartesian speed.
    Speed,
    /// Cartesian acceleration.
    Acceleration,
    /// Cartesian jerk.
    Jerk,
    /// Outside the cylindrical workspace or unreachable by the IK.
    Workspace,
    /// Joint angle range.
    JointRange,
    /// Motor rate.
    JointSpeed,
    /// Motor torque.
    Torque,
}

/// The harvesting robot: parameters plus the kinematic and dynamic model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robot {
    /// The parameters.
    pub params: RobotParams,
    mount: DVec3,
}

/// Time step of the central differences that give the joint rates and accelerations, s.
const JOINT_RATE_STEP_S: f64 = 1e-4;

/// Joint rates, rad/s, by central differences of [`Robot::joint_angles`]' angles.
fn joint_rates(angles: &[[f64; 3]; 3]) -> [f64; 3] {
    let [_, tp, tm] = angles;
    std::array::from_fn(|i| (tp[i] - tm[i]) / (2.0 * JOINT_RATE_STEP_S))
}

/// Relative margin the planner keeps below every limit, so that states between the
/// sampled ones stay inside too.
pub const PLANNING_MARGIN: f64 = 0.97;

/// Radius of an upper arm's capsule, m (a carbon tube with its motor flange).
const ARM_RADIUS_M: f64 = 0.04;

/// The shortest distance between segments [p0, p1] and [q0, q1], m (the closest points
/// by the clamped closed form of Ericson, Real-Time Collision Detection §5.1.9).
#[must_use]
pub fn segment_distance(p0: DVec3, p1: DVec3, q0: DVec3, q1: DVec3) -> f64 {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.length_squared(), d2.length_squared(), d2.dot(r));
    let eps = 1e-18;
    let (s, t) = if a <= eps && e <= eps {
        (0.0, 0.0)
    } else if a <= eps {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(r);
        if e <= eps {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(d2);
            let denom = a * e - b * b;
            let mut s = if denom > eps { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    ((p0 + d1 * s) - (q0 + d2 * t)).length()
}

impl Robot {
    /// A robot from validated parameters.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] from [`RobotParams::validate`].
    pub fn new(params: RobotParams) -> Result<Self, SimError> {
        params.validate()?;
        Ok(Self { params, mount: DVec3::from_array(params.mount_m) })
    }

    /// Robot base frame origin in the rig frame, m.
    #[must_use]
    pub fn mount_m(&self) -> DVec3 {
        self.mount
    }

    /// Platform position (rig frame) of a blade position (rig frame).
    #[must_use]
    pub fn platform_from_blade(&self, blade_m: DVec3) -> DVec3 {
        blade_m + DVec3::Z * self.params.tool.length_m
    }

    /// Blade position (rig frame) of a platform position (rig frame).
    #[must_use]
    pub fn blade_from_platform(&self, platform_m: DVec3) -> DVec3 {
        platform_m - DVec3::Z * self.params.tool.length_m
    }

    /// The robot's moving parts with the platform at `platform_rig_m` (rig frame) as
    /// capsules (start, end, radius, metres): three upper arms, three forearms (each
    /// parallelogram as one capsule as wide as it) and the tool from the platform to
    /// the blade; `None` where the IK has no solution.
    #[must_use]
    pub fn capsules(&self, platform_rig_m: DVec3) -> Option<Vec<(DVec3, DVec3, f64)>> {
        let theta = self.angles(platform_rig_m).ok()?;
        let g = &self.params.geometry;
        let mut out = Vec::with_capacity(7);
        for [motor, elbow, wrist] in g.arm_points(theta, platform_rig_m - self.mount) {
            out.push((self.mount + motor, self.mount + elbow, ARM_RADIUS_M));
            out.push((self.mount + elbow, self.mount + wrist, 0.5 * g.effector_side_m.min(0.1)));
        }
        let tool_r = self.params.tool_extent_m();
        out.push((platform_rig_m, self.blade_from_platform(platform_rig_m), tool_r));
        Some(out)
    }

    /// The smallest gap between this robot's parts with its platform at `a` and
    /// `other`'s with its platform at `b` (rig frame), m (negative: they overlap);
    /// `None` where either IK has no solution.
    #[must_use]
    pub fn clearance_to(&self, a: DVec3, other: &Robot, b: DVec3) -> Option<f64> {
        let (pa, pb) = (self.capsules(a)?, other.capsules(b)?);
        let mut gap = f64::INFINITY;
        for &(a0, a1, ra) in &pa {
            for &(b0, b1, rb) in &pb {
                gap = gap.min(segment_distance(a0, a1, b0, b1) - ra - rb);
            }
        }
        Some(gap)
    }

    fn angles(&self, platform_rig_m: DVec3) -> Result<[f64; 3], SimError> {
        self.params.geometry.inverse(platform_rig_m - self.mount)
    }

    /// Joint angles, rates and torques for a platform state (rig frame), with
    /// `payload_kg` carried by the glove.
    ///
    /// # Errors
    /// [`SimError::Unreachable`] when the IK has no solution at or near the state.
    pub fn joint_state(&self, s: &MotionState, payload_kg: f64) -> Result<JointState, SimError> {
        let angles = self.joint_angles(s)?;
        self.joint_state_from(s, &angles, payload_kg)
    }

    /// The joint angles at the state and a step of [`JOINT_RATE_STEP_S`] before and
    /// after it along its motion (for the rates), rad.
    fn joint_angles(&self, s: &MotionState) -> Result<[[f64; 3]; 3], SimError> {
        const H: f64 = JOINT_RATE_STEP_S;
        let (p, v, a) = (s.position_m, s.velocity_m_per_s, s.acceleration_m_per_s2);
        let at = |h: f64| self.angles(p + v * h + a * (0.5 * h * h));
        Ok([at(0.0)?, at(H)?, at(-H)?])
    }

    /// [`joint_state`](Self::joint_state) from the angles of [`joint_angles`](Self::joint_angles).
    fn joint_state_from(&self, s: &MotionState, angles: &[[f64; 3]; 3], payload_kg: f64) -> Result<JointState, SimError> {
        const H: f64 = JOINT_RATE_STEP_S;
        let g = &self.params.geometry;
        let m = &self.params.masses;
        let a = s.acceleration_m_per_s2;
        let [th, tp, tm] = *angles;
        let rates = joint_rates(angles);
        let jac = g.jacobian(th)?;
        let rf = g.upper_arm_m;
        let inertia = m.upper_arm_kg * rf * rf / 3.0 + 0.5 * m.forearm_kg * rf * rf;
        let arm_weight_moment = (0.5 * m.upper_arm_kg + 0.5 * m.forearm_kg) * GRAVITY_M_PER_S2 * rf;
        let platform_kg = m.platform_kg + 1.5 * m.forearm_kg + payload_kg;
        let force = platform_kg * (a + DVec3::Z * GRAVITY_M_PER_S2);
        let mut out = JointState { angles_rad: th, ..JointState::default() };
        for i in 0..3 {
            let accel = (tp[i] - 2.0 * th[i] + tm[i]) / (H * H);
            out.rates_rad_per_s[i] = rates[i];
            out.torques_n_m[i] = inertia * accel - arm_weight_moment * th[i].cos() + jac[i].dot(force);
        }
        Ok(out)
    }

    /// Checks a state against every limit, scaled by `margin` (1 = the limits
    /// themselves, [`PLANNING_MARGIN`] for planning). Returns the joint state if it
    /// passes.
    ///
    /// # Errors
    /// The first [`Limit`] broken.
    pub fn check(&self, s: &MotionState, jerk_m_per_s3: f64, payload_kg: f64, margin: f64) -> Result<JointState, Limit> {
        self.check_cartesian(s, jerk_m_per_s3, margin)?;
        let angles = self.joint_angles(s).map_err(|_| Limit::Workspace)?;
        // Range and rate first: they need only the inverse kinematics, the torques the
        // Jacobian too (the same values as joint_state's, so the same verdict).
        self.check_range_and_rate(&angles[0], &joint_rates(&angles), margin)?;
        let js = self.joint_state_from(s, &angles, payload_kg).map_err(|_| Limit::Workspace)?;
        self.check_torque(&js.torques_n_m, margin)?;
        Ok(js)
    }

    /// [`check`](Self::check) of a state whose joint state `js` is already known
    /// (from [`joint_state`](Self::joint_state)): the same verdict without solving the
    /// kinematics again.
    ///
    /// # Errors
    /// The first [`Limit`] broken.
    pub fn check_known(&self, s: &MotionState, jerk_m_per_s3: f64, js: &JointState, margin: f64) -> Result<(), Limit> {
        self.check_cartesian(s, jerk_m_per_s3, margin)?;
        self.check_range_and_rate(&js.angles_rad, &js.rates_rad_per_s, margin)?;
        self.check_torque(&js.torques_n_m, margin)
    }

    /// Joint range (kept `(1 - margin) / 2` rad inside the stops) and motor rate.
    fn check_range_and_rate(&self, angles_rad: &[f64; 3], rates_rad_per_s: &[f64; 3], margin: f64) -> Result<(), Limit> {
        let l = &self.params.limits;
        let edge = 0.5 * (1.0 - margin);
        for i in 0..3 {
            let th = angles_rad[i];
            if th < l.joint_min_rad + edge || th > l.joint_max_rad - edge {
                return Err(Limit::JointRange);
            }
            if rates_rad_per_s[i].abs() > l.max_joint_speed_rad_per_s * margin {
                return Err(Limit::JointSpeed);
            }
        }
        Ok(())
    }

    /// Motor torque.
    fn check_torque(&self, torques_n_m: &[f64; 3], margin: f64) -> Result<(), Limit> {
        let max = self.params.limits.max_joint_torque_n_m * margin;
        if torques_n_m.iter().any(|t| t.abs() > max) { Err(Limit::Torque) } else { Ok(()) }
    }

    /// The Cartesian part of [`check`](Self::check): speed, acceleration, jerk and the
    /// workspace's radius.
    fn check_cartesian(&self, s: &MotionState, jerk_m_per_s3: f64, margin: f64) -> Result<(), Limit> {
        let l = &self.params.limits;
        if s.velocity_m_per_s.length() > l.max_speed_m_per_s * margin {
            return Err(Limit::Speed);
        }
        if s.acceleration_m_per_s2.length() > l.max_acceleration_m_per_s2 * margin {
            return Err(Limit::Acceleration);
        }
        if jerk_m_per_s3 > l.max_jerk_m_per_s3 * margin {
            return Err(Limit::Jerk);
        }
        // Planning keeps clear of the workspace edge and the joint stops too (the
        // margin in metres and radians is (1 - margin) / 2).
        let edge = 0.5 * (1.0 - margin);
        let r = (s.position_m - self.mount).truncate().length();
        if r > l.working_radius_m - edge {
            return Err(Limit::Workspace);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> Robot {
        Robot::new(RobotParams::default()).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn segment_distance_matches_dense_sampling() {
        // Pairs in general position, parallel, crossing, touching and degenerate.
        let v = |x, y, z| DVec3::new(x, y, z);
        let cases = [
            (v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.5, 1.0, -1.0), v(0.5, 1.0, 1.0)),
            (v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(2.0, 0.3, 0.0), v(3.0, 0.3, 0.0)),
            (v(0.0, 0.0, 0.0), v(1.0, 1.0, 0.0), v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0)),
            (v(0.1, 0.2, 0.3), v(0.1, 0.2, 0.3), v(-1.0, 0.0, 0.5), v(1.0, 0.5, 0.0)),
            (v(0.0, 0.0, 0.0), v(0.0, 0.0, 1.0), v(0.3, 0.4, 0.2), v(0.3, 0.4, 0.9)),
            (v(-0.2, 0.1, 0.0), v(0.7, -0.4, 0.3), v(0.2, 0.5, -0.6), v(0.9, 0.1, 0.4)),
        ];
        for (p0, p1, q0, q1) in cases {
            let n = 400;
            let mut brute = f64::INFINITY;
            for i in 0..=n {
                let a = p0 + (p1 - p0) * (f64::from(i) / f64::from(n));
                for j in 0..=n {
                    let b = q0 + (q1 - q0) * (f64::from(j) / f64::from(n));
                    brute = brute.min((a - b).length());
                }
            }
            let d = segment_distance(p0, p1, q0, q1);
            assert!(d <= brute + 1e-12 && brute - d < 5e-3, "{d} vs sampled {brute}");
            assert!((segment_distance(q0, q1, p0, p1) - d).abs() < 1e-12);
        }
    }

    #[test]
    fn two_robots_overlap_only_when_their_parts_meet() {
        let a = robot();
        let far = Robot::new(RobotParams { mount_m: [-2.6, 0.0, 1.15], ..RobotParams::default() }).unwrap_or_else(|e| panic!("{e}"));
        let near = Robot::new(RobotParams { mount_m: [-0.9, 0.0, 1.15], ..RobotParams::default() }).unwrap_or_else(|e| panic!("{e}"));
        let pa = a.mount_m() - DVec3::Z * 1.0;
        let gap_far = a.clearance_to(pa, &far, far.mount_m() - DVec3::Z * 1.0).unwrap_or(f64::NAN);
        let gap_near = a.clearance_to(pa, &near, near.mount_m() - DVec3::Z * 1.0).unwrap_or(f64::NAN);
        // 2 m apart they are clear by about 2 m minus the two arm spans; 0.3 m apart the
        // motor axes themselves overlap.
        assert!(gap_far > 0.5 && gap_far < 2.0, "{gap_far}");
        assert!(gap_near < 0.0, "{gap_near}");
        // Symmetric.
        let back = far.clearance_to(far.mount_m() - DVec3::Z * 1.0, &a, pa).unwrap_or(f64::NAN);
        assert!((back - gap_far).abs() < 1e-12);
    }

    /// Potential energy (J) of the lumped masses of the model in the module docs at joint
    /// angles `theta`, with `payload_kg` in the glove, zero in the motor plane: per arm the
    /// upper arm's mass at half its length and half a forearm at the elbow (an upper arm at
    /// angle θ, positive down, puts its far end rf sin θ below the motor plane), and the
    /// platform with the other forearm halves and the payload at the forward kinematics'
    /// height.
    fn potential_energy_j(r: &Robot, theta: [f64; 3], payload_kg: f64) -> f64 {
        let (g, m) = (&r.params.geometry, &r.params.masses);
        let rf = g.upper_arm_m;
        let z = g.forward(theta).unwrap_or_else(|e| panic!("{theta:?}: {e}")).z;
        let platform_kg = m.platform_kg + 1.5 * m.forearm_kg + payload_kg;
        let arms: f64 = theta.iter().map(|t| -(m.upper_arm_kg * 0.5 * rf + 0.5 * m.forearm_kg * rf) * t.sin()).sum();
        GRAVITY_M_PER_S2 * (platform_kg * z + arms)
    }

    /// Static torques by virtual work: holding still, the motors' work over any small
    /// joint displacement equals the rise of the potential energy, Σ τᵢ δθᵢ = δU (for the
    /// platform alone δU = m g δz). Checked joint by joint (δθ along each joint, the
    /// platform's δz from the forward kinematics) and along Cartesian displacements of the
    /// platform (δθ from the inverse kinematics), at centred and off-centre positions.
    #[test]
    fn static_torque_balances_the_platform_weight() {
        let r = robot();
        let positions = [
            DVec3::new(0.0, 0.0, -1.0),
            DVec3::new(0.2, 0.1, -1.0),
            DVec3::new(-0.3, 0.25, -0.9),
            DVec3::new(0.1, -0.35, -1.1),
            DVec3::new(0.05, 0.4, -0.85),
        ];
        let g = &r.params.geometry;
        for offset in positions {
            for payload_kg in [0.0, 0.3] {
                let p = r.mount_m() + offset;
                let js = r.joint_state(&MotionState::at_rest(p), payload_kg).unwrap_or_else(|e| panic!("{e}"));
                let (th, tau) = (js.angles_rad, js.torques_n_m);
                assert!(js.rates_rad_per_s.iter().all(|w| w.abs() < 1e-6));
                let tol = 1e-6 * (1.0 + tau.iter().fold(0.0_f64, |m, t| m.max(t.abs())));
                // One joint at a time: τᵢ = ∂U/∂θᵢ, central differences of U.
                const H: f64 = 1e-5;
                for i in 0..3 {
                    let (mut plus, mut minus) = (th, th);
                    plus[i] += H;
                    minus[i] -= H;
                    let du = potential_energy_j(&r, plus, payload_kg) - potential_energy_j(&r, minus, payload_kg);
                    let work = tau[i] * 2.0 * H;
                    assert!((work - du).abs() < 2.0 * H * tol, "{offset:?}, joint {i}: τ = {tau:?}, ∂U/∂θ = {}", du / (2.0 * H));
                    // Gravity loads every joint: no torque is near zero (the smallest
                    // here, near the reach's edge, is about 0.3 N·m).
                    assert!(tau[i].abs() > 0.1, "{offset:?}: τ = {tau:?}");
                }
                // Cartesian displacements: δθ from the inverse kinematics.
                const D: f64 = 1e-5;
                for dir in [DVec3::X, DVec3::Y, DVec3::Z, DVec3::new(0.6, -0.48, 0.64)] {
                    let (tp, tm) = (
                        g.inverse(p - r.mount_m() + dir * D).unwrap_or_else(|e| panic!("{e}")),
                        g.inverse(p - r.mount_m() - dir * D).unwrap_or_else(|e| panic!("{e}")),
                    );
                    let work: f64 = (0..3).map(|i| tau[i] * (tp[i] - tm[i])).sum();
                    let du = potential_energy_j(&r, tp, payload_kg) - potential_energy_j(&r, tm, payload_kg);
                    let moved: f64 = (0..3).map(|i| (tp[i] - tm[i]).abs()).sum();
                    assert!((work - du).abs() < moved * tol, "{offset:?} along {dir:?}: work {work}, δU {du}");
                    if dir == DVec3::Z {
                        // Lifting the platform by δz costs at least its own weight times δz
                        // (the upper arms rise too).
                        let m = r.params.masses.platform_kg + 1.5 * r.params.masses.forearm_kg + payload_kg;
                        assert!(work > m * GRAVITY_M_PER_S2 * 2.0 * D, "{offset:?}: work {work} for δz = {}", 2.0 * D);
                    }
                }
            }
        }
        // By symmetry the three torques are equal under the base's centre.
        let js = r.joint_state(&MotionState::at_rest(r.mount_m() - DVec3::Z), 0.0).unwrap_or_else(|e| panic!("{e}"));
        assert!((js.torques_n_m[0] - js.torques_n_m[1]).abs() < 1e-3 && (js.torques_n_m[0] - js.torques_n_m[2]).abs() < 1e-3);
    }

    #[test]
    fn fast_moves_need_more_torque_and_rate() {
        let r = robot();
        let p = r.mount_m() + DVec3::new(0.2, 0.1, -1.0);
        let slow = r.joint_state(&MotionState::at_rest(p), 0.0).unwrap_or_else(|e| panic!("{e}"));
        let fast = r
            .joint_state(
                &MotionState {
                    position_m: p,
                    velocity_m_per_s: DVec3::new(0.0, 8.0, 0.0),
                    acceleration_m_per_s2: DVec3::new(0.0, 90.0, 0.0),
                },
                0.0,
            )
            .unwrap_or_else(|e| panic!("{e}"));
        let max = |a: [f64; 3]| a.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        assert!(max(fast.torques_n_m) > 3.0 * max(slow.torques_n_m));
        assert!(max(fast.rates_rad_per_s) > 5.0);
    }

    /// `check_known` with the joint state of `joint_state` gives `check`'s verdict, and
    /// `check` returns that joint state, over random states that pass and break every
    /// limit.
    #[test]
    fn check_known_agrees_with_check() {
        use rand::{Rng, SeedableRng};
        let r = robot();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut verdicts = std::collections::BTreeMap::new();
        for _ in 0..4000 {
            let mut v = |s: f64| DVec3::new(rng.random_range(-s..s), rng.random_range(-s..s), rng.random_range(-s..s));
            let p = r.mount_m() + DVec3::new(0.0, 0.0, -0.95) + v(0.6);
            let s = MotionState { position_m: p, velocity_m_per_s: v(9.0), acceleration_m_per_s2: v(150.0) };
            let jerk = rng.random_range(0.0..3000.0);
            let margin = if rng.random_bool(0.5) { 1.0 } else { PLANNING_MARGIN };
            let full = r.check(&s, jerk, 0.0, margin);
            match r.joint_state(&s, 0.0) {
                Ok(js) => {
                    assert_eq!(full.is_ok(), r.check_known(&s, jerk, &js, margin).is_ok(), "{s:?}");
                    if let Ok(j) = full {
                        assert_eq!(j, js);
                    }
                }
                Err(_) => assert!(full.is_err()),
            }
            *verdicts.entry(format!("{:?}", full.map(|_| ()))).or_insert(0) += 1;
        }
        // Every verdict occurs.
        assert!(verdicts.len() >= 6, "{verdicts:?}");
    }

    #[test]
    fn the_whole_bed_width_is_reachable_at_cut_height() {
        let r = robot();
        for iy in -10..=10 {
            let blade = DVec3::new(r.mount_m().x, f64::from(iy) * 0.055, 0.02);
            let s = MotionState::at_rest(r.platform_from_blade(blade));
            assert!(r.check(&s, 0.0, 0.0, 1.0).is_ok(), "{blade:?}");
        }
    }
}
