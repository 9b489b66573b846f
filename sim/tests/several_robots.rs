//! Several robots on one rig (`robot.count`, `robot.mounts_m`): they never come within
//! reach of each other, never swing at the same spear, each throws into its own trays,
//! the rear robots cut what the front one had to give up, and a run is deterministic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeSet;

use common::{empty_bed, spear};
use sim::event::Event;
use sim::oracle::{OracleParams, OracleTargets};
use sim::outcome::Fate;
use sim::robot::Robot;
use sim::robot_params::RobotParams;
use sim::runner::{ROBOT_CLEARANCE_M, RunConfig, RunOutcome, run, run_observed};
use sim::world::PhysicsParams;

fn robots(count: usize) -> RobotParams {
    RobotParams { count, ..RobotParams::default() }
}

fn run_on(bed: &scenes::Bed, speed: f32, robot: &RobotParams) -> RunOutcome {
    let tractor = scenes::TractorParams { speed_m_per_s: speed, ..scenes::TractorParams::default() };
    let physics = PhysicsParams::default();
    let mut source = OracleTargets::new(bed, &OracleParams::default(), 1);
    run(&RunConfig { bed, tractor: &tractor, robot, physics: &physics, duration_s: None }, &mut source, &mut |_| {}).expect("run")
}

fn harvested_by(out: &RunOutcome, k: usize) -> usize {
    out.spears.iter().filter(|s| s.harvestable && s.fate == Fate::InTray && !s.damaged && s.robot == Some(k)).count()
}

/// A crown of eight harvestable spears within 20 cm: more than one robot cuts at 2 m/s.
fn crown_bed() -> scenes::Bed {
    let mut bed = empty_bed();
    for k in 0..8_u32 {
        let x = 1.5 + 0.025 * k as f32;
        let y = if k % 2 == 0 { 0.09 } else { -0.09 } + 0.01 * (k % 3) as f32;
        let s = spear(&bed, k + 1, x, y, 0.23, true);
        bed.spears.push(s);
    }
    bed
}

#[test]
fn two_robots_never_come_within_reach_of_each_other_and_never_share_a_spear() {
    let bed = scenes::generate(&scenes::BedParams { length_m: 3.0, ..scenes::BedParams::default() }, 6).expect("bed");
    let params =
        RobotParams { count: 2, mounts_m: vec![[-0.6, 0.0, 1.15], [-1.72, 0.0, 1.15]].try_into().unwrap(), ..RobotParams::default() };
    let arms: Vec<Robot> = params.robots().into_iter().map(|p| Robot::new(p).unwrap()).collect();
    let tractor = scenes::TractorParams { speed_m_per_s: 2.0, ..scenes::TractorParams::default() };
    let physics = PhysicsParams::default();
    let mut source = OracleTargets::new(&bed, &OracleParams::default(), 1);
    let mut closest = f64::INFINITY;
    let out = run_observed(
        &RunConfig { bed: &bed, tractor: &tractor, robot: &params, physics: &physics, duration_s: None },
        &mut source,
        &mut |_| {},
        &mut |w| {
            let (a, b) = (w.platform_body_rig_m_of(0).unwrap(), w.platform_body_rig_m_of(1).unwrap());
            closest = closest.min(arms[0].clearance_to(a, &arms[1], b).unwrap_or(f64::NEG_INFINITY));
        },
    )
    .expect("run");
    // 1 m apart the arms could meet; the clearance check keeps them apart (the
    // physics follows the commanded motion to within a few tenths of a millimetre).
    eprintln!(
        "closest {closest:.3} m, {} swings refused for clearance, harvested {} + {}",
        out.swings_refused_for_clearance,
        harvested_by(&out, 0),
        harvested_by(&out, 1)
    );
    assert!(closest >= ROBOT_CLEARANCE_M - 1e-3, "the robots came within {closest} m");
    let swung: Vec<(u32, usize)> = out
        .events
        .iter()
        .filter_map(|e| if let Event::Swing { target_id, robot, .. } = e { Some((*target_id, *robot)) } else { None })
        .collect();
    let ids: BTreeSet<u32> = swung.iter().map(|s| s.0).collect();
    assert_eq!(ids.len(), swung.len(), "a target was swung at twice: {swung:?}");
    assert!(swung.iter().any(|s| s.1 == 0) && swung.iter().any(|s| s.1 == 1), "both robots should swing: {swung:?}");
    assert_eq!(out.limits.violations, 0, "{:?}", out.limits);
    // Every harvested spear was cut by one of the two robots, and lies in a tray.
    assert_eq!(harvested_by(&out, 0) + harvested_by(&out, 1), out.scores.harvested);
}

#[test]
fn the_rear_robot_cuts_what_the_front_one_gives_up() {
    let bed = crown_bed();
    let one = run_on(&bed, 2.0, &robots(1));
    let two = run_on(&bed, 2.0, &robots(2));
    assert!(one.scores.harvested < 8, "one robot should not cut the whole crown at 2 m/s: {}", one.scores.harvested);
    // The front robot does what it did alone; the rear one adds to it.
    assert_eq!(harvested_by(&two, 0), one.scores.harvested);
    assert!(harvested_by(&two, 1) >= 1 && two.scores.harvested > one.scores.harvested, "{:?}", two.scores);
    // The rear robot's spears landed in its own trays, behind the front robot's.
    let rear_trays = robots(2).robot(1).trays;
    for s in two.spears.iter().filter(|s| s.robot == Some(1) && s.fate == Fate::InTray) {
        let landing = two
            .events
            .iter()
            .find_map(
                |e| if let Event::Landing { spear_id, position_m, .. } = e { (*spear_id == s.id).then_some(*position_m) } else { None },
            )
            .expect("landing");
        assert!(rear_trays.contains([landing[0], landing[1], rear_trays.water_z_m]), "spear {} landed at {landing:?}", s.id);
    }
}

#[test]
fn more_robots_harvest_more_at_two_metres_per_second() {
    // Pooled over three short beds: a regression that lost the cascade (rear robots
    // idle) would give the same count for one and two robots.
    let (mut one, mut two, mut total) = (0, 0, 0);
    for seed in [21, 22, 23] {
        let bed = scenes::generate(&scenes::BedParams { length_m: 2.5, ..scenes::BedParams::default() }, seed).expect("bed");
        let a = run_on(&bed, 2.0, &robots(1));
        let b = run_on(&bed, 2.0, &robots(2));
        one += a.scores.harvested;
        two += b.scores.harvested;
        total += a.scores.harvestable;
    }
    assert!(two >= one + 3, "two robots harvested {two} of {total}, one {one}");
}

#[test]
fn one_robot_by_count_or_by_mount_is_the_default_run() {
    let bed = crown_bed();
    let json = |o: &RunOutcome| serde_json::to_string(o).expect("json");
    let default = run_on(&bed, 1.0, &RobotParams::default());
    let listed = run_on(&bed, 1.0, &RobotParams { mounts_m: vec![[-0.6, 0.0, 1.15]].try_into().unwrap(), ..RobotParams::default() });
    assert_eq!(json(&default), json(&listed));
    let (a, b) = (run_on(&bed, 2.0, &robots(3)), run_on(&bed, 2.0, &robots(3)));
    assert_eq!(json(&a), json(&b), "three robots: not deterministic");
}

#[test]
fn bad_robot_layouts_are_refused_by_name() {
    let bed = crown_bed();
    let tractor = scenes::TractorParams::default();
    let physics = PhysicsParams::default();
    let cases: [(RobotParams, &str); 4] = [
        (robots(0), "robot.count"),
        (robots(5), "robot.count"),
        (RobotParams { count: 2, mounts_m: vec![[-0.6, 0.0, 1.15]].try_into().unwrap(), ..RobotParams::default() }, "robot.mounts_m"),
        // Trays overlapping along the rig.
        (
            RobotParams { count: 2, mounts_m: vec![[-0.6, 0.0, 1.15], [-1.0, 0.0, 1.15]].try_into().unwrap(), ..RobotParams::default() },
            "robot.mounts_m",
        ),
    ];
    for (robot, key) in cases {
        let mut source = OracleTargets::new(&bed, &OracleParams::default(), 1);
        let err =
            run(&RunConfig { bed: &bed, tractor: &tractor, robot: &robot, physics: &physics, duration_s: None }, &mut source, &mut |_| {})
                .expect_err(key);
        assert!(err.to_string().contains(key), "{err}");
    }
    // A tray length apart the trays fit, but the waiting robots' arms would touch.
    let close =
        RobotParams { count: 2, mounts_m: vec![[-0.6, 0.0, 1.15], [-1.5, 0.0, 1.15]].try_into().unwrap(), ..RobotParams::default() };
    let mut source = OracleTargets::new(&bed, &OracleParams::default(), 1);
    let err =
        run(&RunConfig { bed: &bed, tractor: &tractor, robot: &close, physics: &physics, duration_s: None }, &mut source, &mut |_| {})
            .expect_err("close");
    assert!(err.to_string().contains("robot.mounts_m") && err.to_string().contains("waiting"), "{err}");
    // More than four mounts cannot even be written.
    let five: Result<sim::robot_params::Mounts, _> = vec![[0.0; 3]; 5].try_into();
    assert!(five.is_err());
}

#[test]
fn adaptive_speed_counts_every_robot_through_a_crown() {
    // With two robots the controller plans with their combined rate (half the cycle per
    // spear), so it crosses the crown faster than with one and still cuts as much.
    let bed = crown_bed();
    let tractor = scenes::TractorParams { speed_control: scenes::SpeedControl::Adaptive, ..scenes::TractorParams::default() };
    let physics = PhysicsParams::default();
    let go = |robot: &RobotParams| {
        let mut source = OracleTargets::new(&bed, &OracleParams::default(), 1);
        run(&RunConfig { bed: &bed, tractor: &tractor, robot, physics: &physics, duration_s: None }, &mut source, &mut |_| {}).expect("run")
    };
    let (one, two) = (go(&robots(1)), go(&robots(2)));
    // The slowest speed while the crown (x 1.5-1.7 m) is within the front robot's reach.
    let mount_x = RobotParams::default().mount_m[0];
    let slowest = |out: &RunOutcome| {
        (0..=20)
            .map(|k| {
                let x = 1.0 + 0.06 * f64::from(k) - mount_x;
                out.rig_path.speed_at(out.rig_path.time_at_x(x))
            })
            .fold(f64::INFINITY, f64::min)
    };
    let (s1, s2) = (slowest(&one), slowest(&two));
    eprintln!("crown of 8: one robot {} harvested, slowest {s1:.2} m/s; two {} at {s2:.2} m/s", one.scores.harvested, two.scores.harvested);
    // Eight spears at 0.4 s each while the crown crosses the ~0.6 m workspace: one robot
    // would need 0.19 m/s and is held at the band's 0.3 m/s floor; two need about 0.37.
    let floor = f64::from(tractor.speed_min_m_per_s);
    assert!((s1 - floor).abs() < 1e-6, "one robot's slowest {s1} m/s should be the floor {floor}");
    assert!(s2 > floor + 0.05, "two robots' slowest {s2} m/s should be above the floor {floor}");
    assert!(two.scores.harvested > one.scores.harvested, "{:?} vs {:?}", two.scores, one.scores);
    assert!(harvested_by(&two, 1) >= 1, "the rear robot should cut some of the crown");
}
