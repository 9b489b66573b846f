//! Adaptive ground speed on hand-built beds: the speed controller slows down for a dense
//! crown and speeds up on an empty stretch, within its band and acceleration limit;
//! the slowdown is what lets the robot cut the whole crown; runs are deterministic; the
//! oracle's targets follow the varying travel.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{empty_bed, spear};
use sim::oracle::{OracleParams, OracleTargets, TargetSource};
use sim::outcome::Fate;
use sim::robot_params::RobotParams;
use sim::runner::{RunConfig, RunOutcome, run};
use sim::world::PhysicsParams;

/// An empty 3 m bed with a dense crown of harvestable spears around x = 1.8 m: six
/// spears within 12 cm along the bed, alternating across it.
fn crown_bed() -> scenes::Bed {
    let mut bed = empty_bed();
    let spots = [(1.74, 0.06), (1.76, -0.07), (1.79, 0.02), (1.81, -0.03), (1.83, 0.08), (1.86, -0.05)];
    for (k, (x, y)) in spots.iter().enumerate() {
        let s = spear(&bed, k as u32 + 1, *x, *y, 0.23, true);
        bed.spears.push(s);
    }
    bed
}

fn adaptive() -> scenes::TractorParams {
    scenes::TractorParams { speed_m_per_s: 1.0, speed_control: scenes::SpeedControl::Adaptive, ..scenes::TractorParams::default() }
}

fn run_with(bed: &scenes::Bed, tractor: &scenes::TractorParams) -> RunOutcome {
    let robot = RobotParams::default();
    let physics = PhysicsParams::default();
    let mut source = OracleTargets::new(bed, &OracleParams::default(), 1);
    run(&RunConfig { bed, tractor, robot: &robot, physics: &physics, duration_s: None }, &mut source, &mut |_| {}).expect("run")
}

fn harvested(out: &RunOutcome) -> usize {
    out.spears.iter().filter(|s| s.harvestable && s.fate == Fate::InTray && !s.damaged).count()
}

/// The rig speed when the bed x under the robot is `bed_x_m`, m/s.
fn speed_under_robot(out: &RunOutcome, bed_x_m: f64) -> f64 {
    let mount_x = RobotParams::default().mount_m[0];
    let path = &out.rig_path;
    path.speed_at(path.time_at_x(bed_x_m - mount_x))
}

#[test]
fn the_speed_drops_for_a_dense_crown_and_rises_on_empty_bed_within_its_limits() {
    let tractor = adaptive();
    let out = run_with(&crown_bed(), &tractor);
    let empty = speed_under_robot(&out, 0.5);
    // The slowest while the crown is within reach of the robot (its spears are cut up to
    // about half a metre before and after the mount).
    let crown = (0..=26).map(|k| speed_under_robot(&out, 1.2 + 0.05 * f64::from(k))).fold(f64::INFINITY, f64::min);
    let after = speed_under_robot(&out, 2.9);
    // Six spears within 12 cm need six cycles of 0.4 s while the crown crosses the
    // ~0.6 m workspace: at most about 0.3 m/s. An empty bed lets it run as fast as it
    // can still brake to the speed the unseen bed is assumed to need before a spear
    // just beyond the view (0.85 m ahead of the rig) could reach the workspace.
    let robot = RobotParams::default();
    let view_to_workspace_m = OracleParams::default().view_far_x_m - (robot.mount_m[0] + robot.limits.working_radius_m);
    let cap = f64::from(tractor.speed_unseen_m_per_s);
    let brake_bound = (cap * cap + 2.0 * f64::from(tractor.speed_accel_max_m_per_s2) * view_to_workspace_m).sqrt();
    assert!(empty > 1.0 && empty <= brake_bound, "over the empty start: {empty} m/s (start 1.0, braking bound {brake_bound})");
    assert!(crown < 0.5 * empty, "in the crown: {crown} m/s vs {empty} m/s before it");
    assert!(after > crown + 0.3, "after the crown: {after} m/s vs {crown} m/s in it");
    // Within the band, and no knot-to-knot change above the acceleration limit.
    let (lo, hi, a) =
        (f64::from(tractor.speed_min_m_per_s), f64::from(tractor.speed_max_m_per_s), f64::from(tractor.speed_accel_max_m_per_s2));
    let knots: Vec<(f64, f64, f64)> = out.rig_path.knots().collect();
    assert!(knots.len() > 50, "only {} knots", knots.len());
    for w in knots.windows(2) {
        let ((t0, x0, v0), (t1, x1, v1)) = (w[0], w[1]);
        assert!((lo - 1e-12..=hi + 1e-12).contains(&v1), "speed {v1} m/s outside [{lo}, {hi}]");
        assert!((v1 - v0).abs() <= a * (t1 - t0) + 1e-9, "acceleration {} m/s² at t = {t0} s", (v1 - v0) / (t1 - t0));
        // Positions integrate the speeds (trapezoid of a linear speed: exact).
        assert!((x1 - x0 - 0.5 * (v0 + v1) * (t1 - t0)).abs() < 1e-12);
    }
}

#[test]
fn slowing_down_is_what_cuts_the_whole_crown() {
    let bed = crown_bed();
    let adaptive_out = run_with(&bed, &adaptive());
    // The same harvester held at the adaptive run's speed over the empty bed before the
    // crown.
    let cruise = speed_under_robot(&adaptive_out, 0.5) as f32;
    let constant_out = run_with(&bed, &scenes::TractorParams { speed_m_per_s: cruise, ..scenes::TractorParams::default() });
    let (a, c) = (harvested(&adaptive_out), harvested(&constant_out));
    eprintln!("crown of 6: adaptive harvested {a}, constant {cruise:.2} m/s harvested {c}");
    assert!(a >= 5, "adaptive speed harvested {a} of the crown's 6");
    assert!(a >= c + 2, "adaptive {a} vs constant {cruise} m/s {c}: the slowdown should win at least two spears");
    assert_eq!(adaptive_out.limits.violations, 0, "{:?}", adaptive_out.limits);
}

#[test]
fn an_adaptive_run_is_deterministic() {
    let bed = scenes::generate(&scenes::BedParams { length_m: 2.0, ..scenes::BedParams::default() }, 5).expect("bed");
    let tractor = adaptive();
    let (a, b) = (run_with(&bed, &tractor), run_with(&bed, &tractor));
    assert_eq!(serde_json::to_string(&a).expect("json"), serde_json::to_string(&b).expect("json"));
    assert!(!a.rig_path.is_constant());
}

#[test]
fn the_oracle_reports_a_spear_when_the_view_edge_passes_it_on_the_varying_travel() {
    let bed = crown_bed();
    let out = run_with(&bed, &adaptive());
    let params = OracleParams::default();
    let mut source = OracleTargets::new(&bed, &params, 1);
    let path = &out.rig_path;
    for t in source.targets_on(path) {
        let base_x = bed.spears.iter().find(|s| s.id == t.id).map(|s| f64::from(s.base_m.x)).expect("spear");
        // The rig-frame x of the base at the time it became available is the view edge.
        let rig_x = base_x - path.x_at(t.available_s);
        assert!((rig_x - params.view_far_x_m).abs() < 1e-5, "target {} available with its base at rig x {rig_x} m", t.id);
    }
    // Polled on the path, nothing comes before its time and everything by the end.
    let early = source.poll(0.0, path).len();
    let all = source.poll(out.sim_s, path).len();
    assert_eq!((early, early + all), (0, 6));
}

#[test]
fn bad_adaptive_settings_are_refused_by_name() {
    let bed = crown_bed();
    let robot = RobotParams::default();
    let physics = PhysicsParams::default();
    let cases: [(&str, scenes::TractorParams); 3] = [
        ("tractor.speed_min_m_per_s", scenes::TractorParams { speed_min_m_per_s: 0.0, ..adaptive() }),
        ("tractor.speed_max_m_per_s", scenes::TractorParams { speed_max_m_per_s: 0.1, ..adaptive() }),
        ("tractor.speed_accel_max_m_per_s2", scenes::TractorParams { speed_accel_max_m_per_s2: f32::NAN, ..adaptive() }),
    ];
    for (key, tractor) in cases {
        let mut source = OracleTargets::new(&bed, &OracleParams::default(), 1);
        let err =
            run(&RunConfig { bed: &bed, tractor: &tractor, robot: &robot, physics: &physics, duration_s: None }, &mut source, &mut |_| {})
                .expect_err(key);
        assert!(err.to_string().contains(key), "{err}");
    }
    // The source's view horizon is the oracle's view edge.
    let source = OracleTargets::new(&bed, &OracleParams::default(), 1);
    assert_eq!(source.view_horizon().rig_x_m, OracleParams::default().view_far_x_m);
}
