//! A logged run over a generated bed never exceeds a limit, and the same seed gives
//! the same outcome.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;

use glam::DVec3;
use sim::oracle::{OracleParams, OracleTargets};
use sim::robot_params::RobotParams;
use sim::runner::{RunConfig, RunOutcome, run_observed};
use sim::world::PhysicsParams;

fn bed() -> scenes::Bed {
    let params = scenes::BedParams { length_m: 4.0, ..scenes::BedParams::default() };
    scenes::generate(&params, 3).expect("bed")
}

/// The run of [`common::run_oracle`], with the rig-frame position of the platform's
/// rapier body after every physics step, and the physics step (s).
fn run_following_the_platform(bed: &scenes::Bed, speed: f32) -> (RunOutcome, Vec<DVec3>, f64) {
    let tractor = scenes::TractorParams { speed_m_per_s: speed, ..scenes::TractorParams::default() };
    let robot = RobotParams::default();
    let physics = PhysicsParams::default();
    let mut source = OracleTargets::new(bed, &OracleParams::default(), 1);
    let (mut positions, mut dt) = (Vec::new(), 0.0);
    let out = run_observed(
        &RunConfig { bed, tractor: &tractor, robot: &robot, physics: &physics, duration_s: None },
        &mut source,
        &mut |_| {},
        &mut |world| {
            positions.push(world.platform_body_rig_m().expect("platform body"));
            dt = world.dt_s();
        },
    )
    .expect("run");
    (out, positions, dt)
}

#[test]
fn limits_are_never_exceeded_in_a_logged_run() {
    let (out, body, dt) = run_following_the_platform(&bed(), 1.0);
    let params = RobotParams::default();
    let l = params.limits;
    let log = out.limits;
    assert!(out.swings >= 3, "{}", out.swings);
    assert_eq!(log.steps as f64, (out.sim_s * 1000.0).round());
    assert_eq!(body.len(), log.steps);
    assert_eq!(log.violations, 0, "{log:?}");
    assert!(log.max_speed_m_per_s <= l.max_speed_m_per_s, "{log:?}");
    assert!(log.max_acceleration_m_per_s2 <= l.max_acceleration_m_per_s2, "{log:?}");
    assert!(log.max_jerk_m_per_s3 <= l.max_jerk_m_per_s3, "{log:?}");
    assert!(log.max_joint_speed_rad_per_s <= l.max_joint_speed_rad_per_s, "{log:?}");
    assert!(log.max_joint_torque_n_m <= l.max_joint_torque_n_m, "{log:?}");
    assert!(log.min_joint_rad >= l.joint_min_rad && log.max_joint_rad <= l.joint_max_rad, "{log:?}");
    // The robot did work hard: the log is not trivially zero.
    assert!(log.max_acceleration_m_per_s2 > 0.5 * l.max_acceleration_m_per_s2, "{log:?}");

    // The same limits, measured on the physics: finite differences of the platform
    // body's rapier pose, independent of the planner's trajectory and its check. A
    // central difference over spacing h is a weighted mean of the derivative over
    // [t - h, t + h] (first difference: box kernel; second: hat kernel, both positive
    // with unit weight), so it never exceeds the true peak. The only allowance is the
    // rounding of the body's f32 world pose: `eps` per coordinate, the half-ulp of
    // the largest world coordinate doubled (the rig pose and the product are rounded
    // too), which the differences amplify by 1/h and 4/h².
    let tractor = scenes::TractorParams::default();
    let far_x = f64::from(tractor.start_x_m).abs() + f64::from(tractor.speed_m_per_s) * out.sim_s + 2.0;
    let eps = 2.0 * f64::from(f32::EPSILON) * far_x * 3f64.sqrt();
    let (speed_h, accel_h) = (1, 2);
    let mut max_speed = 0.0_f64;
    for k in speed_h..body.len() - speed_h {
        let v = (body[k + speed_h] - body[k - speed_h]) / (2.0 * speed_h as f64 * dt);
        max_speed = max_speed.max(v.length());
    }
    let mut max_accel = 0.0_f64;
    for k in accel_h..body.len() - accel_h {
        let h = accel_h as f64 * dt;
        let a = (body[k + accel_h] - 2.0 * body[k] + body[k - accel_h]) / (h * h);
        max_accel = max_accel.max(a.length());
    }
    let speed_tol = eps / (speed_h as f64 * dt);
    let accel_tol = 4.0 * eps / (accel_h as f64 * dt).powi(2);
    assert!(max_speed <= l.max_speed_m_per_s + speed_tol, "body speed {max_speed} m/s (tolerance {speed_tol})");
    assert!(max_accel <= l.max_acceleration_m_per_s2 + accel_tol, "body acceleration {max_accel} m/s² (tolerance {accel_tol})");
    // The body moved as hard as the log says: its differences see the same peaks.
    assert!(max_accel > 0.5 * l.max_acceleration_m_per_s2, "body acceleration {max_accel} m/s²");
    assert!(max_speed > 0.5 * log.max_speed_m_per_s, "body speed {max_speed} m/s vs {log:?}");

    // Joint angles recomputed by the closed-form inverse kinematics at the body's
    // positions (relative to the robot's mount) stay in the joint range, and their
    // central differences within the motor rate.
    let mount = DVec3::from_array(params.mount_m);
    let joints: Vec<[f64; 3]> = body
        .iter()
        .map(|p| params.geometry.inverse(*p - mount).unwrap_or_else(|e| panic!("body at {p:?} outside the reach: {e}")))
        .collect();
    let (lo, hi) = joints.iter().flatten().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| (lo.min(*t), hi.max(*t)));
    assert!(lo >= l.joint_min_rad && hi <= l.joint_max_rad, "joints from the body span [{lo}, {hi}] rad");
    let mut max_rate = 0.0_f64;
    for w in joints.windows(3) {
        for (after, before) in w[2].iter().zip(&w[0]) {
            max_rate = max_rate.max(((after - before) / (2.0 * dt)).abs());
        }
    }
    // Rounding moves the joints by the IK's sensitivity times that of the platform: in
    // this run at most about 3 rad per metre of platform travel, bounded here by 10.
    let rate_tol = 10.0 * speed_tol;
    assert!(max_rate <= l.max_joint_speed_rad_per_s + rate_tol, "joint rate from the body {max_rate} rad/s");
    for p in &body {
        let r = (*p - mount).truncate().length();
        assert!(r <= l.working_radius_m + eps, "body at {p:?}: {r} m from the axis");
    }
}

#[test]
fn the_same_seed_gives_the_same_outcome() {
    // The second run also follows the platform body: looking at the world between
    // steps does not change the outcome.
    let a = common::run_oracle(&bed(), 1.0);
    let (b, _, _) = run_following_the_platform(&bed(), 1.0);
    let ja = serde_json::to_string(&a).expect("json");
    let jb = serde_json::to_string(&b).expect("json");
    assert_eq!(ja, jb);
}
