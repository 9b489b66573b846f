//! A logged run over a generated bed never exceeds a limit, and the same seed gives
//! the same outcome.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;

use sim::robot_params::RobotParams;

fn bed() -> scenes::Bed {
    let params = scenes::BedParams { length_m: 4.0, ..scenes::BedParams::default() };
    scenes::generate(&params, 3).expect("bed")
}

#[test]
fn limits_are_never_exceeded_in_a_logged_run() {
    let out = common::run_oracle(&bed(), 1.0);
    let l = RobotParams::default().limits;
    let log = out.limits;
    assert!(out.swings >= 3, "{}", out.swings);
    assert_eq!(log.steps as f64, (out.sim_s * 1000.0).round());
    assert_eq!(log.violations, 0, "{log:?}");
    assert!(log.max_speed_m_per_s <= l.max_speed_m_per_s, "{log:?}");
    assert!(log.max_acceleration_m_per_s2 <= l.max_acceleration_m_per_s2, "{log:?}");
    assert!(log.max_jerk_m_per_s3 <= l.max_jerk_m_per_s3, "{log:?}");
    assert!(log.max_joint_speed_rad_per_s <= l.max_joint_speed_rad_per_s, "{log:?}");
    assert!(log.max_joint_torque_n_m <= l.max_joint_torque_n_m, "{log:?}");
    assert!(log.min_joint_rad >= l.joint_min_rad && log.max_joint_rad <= l.joint_max_rad, "{log:?}");
    // The robot did work hard: the log is not trivially zero.
    assert!(log.max_acceleration_m_per_s2 > 0.5 * l.max_acceleration_m_per_s2, "{log:?}");
}

#[test]
fn the_same_seed_gives_the_same_outcome() {
    let a = common::run_oracle(&bed(), 1.0);
    let b = common::run_oracle(&bed(), 1.0);
    let ja = serde_json::to_string(&a).expect("json");
    let jb = serde_json::to_string(&b).expect("json");
    assert_eq!(ja, jb);
}
