//! Speed, acceleration, jerk, joint-rate and torque limits of the delta robot.

use serde::{Deserialize, Serialize};

/// Limits the planner must respect and the runner checks at every physics step.
///
/// Defaults follow an ABB IRB 360-class industrial delta: up to 10 m/s and about
/// 100 m/s² at the tool (docs/design.md §4), a jerk limit that keeps 100 m/s² reachable within
/// 10 ms, and motor limits of a 3 kW-class servo through a gearbox.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionLimits {
    /// Largest platform speed, m/s. Default 10.
    pub max_speed_m_per_s: f64,
    /// Largest platform acceleration, m/s². Default 100.
    pub max_acceleration_m_per_s2: f64,
    /// Largest platform jerk, m/s³. Default 10 000 (0 → 100 m/s² in 10 ms).
    pub max_jerk_m_per_s3: f64,
    /// Largest motor (upper-arm) rate, rad/s. Default 30 (10 m/s at the tool needs ~25).
    pub max_joint_speed_rad_per_s: f64,
    /// Largest motor torque at the arm, N·m. Default 300.
    pub max_joint_torque_n_m: f64,
    /// Lowest joint angle (upper arm raised above horizontal), rad. Default -0.7 (-40°).
    pub joint_min_rad: f64,
    /// Highest joint angle (upper arm swung down), rad. Default 1.6 (92°).
    pub joint_max_rad: f64,
    /// Radius of the cylindrical Cartesian workspace about the base axis, m.
    /// Default 0.565 (1.13 m working diameter, the IRB 360-8/1130).
    pub working_radius_m: f64,
}

impl Default for MotionLimits {
    fn default() -> Self {
        Self {
            max_speed_m_per_s: 10.0,
            max_acceleration_m_per_s2: 100.0,
            max_jerk_m_per_s3: 10_000.0,
            max_joint_speed_rad_per_s: 30.0,
            max_joint_torque_n_m: 300.0,
            joint_min_rad: -0.7,
            joint_max_rad: 1.6,
            working_radius_m: 0.565,
        }
    }
}
