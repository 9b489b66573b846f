//! Physics step time of the harvester world: the robot's tool, the towed enclosure with
//! its trays, and 300 standing spears (docs/design.md §8: "sim: physics step time").
//!
//! `CARGO_TARGET_DIR=/work/target-sim cargo bench -p sim --bench bench_physics_step`
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use sim::robot::Robot;
use sim::robot_params::RobotParams;
use sim::trajectory::MotionState;
use sim::world::{HarvesterWorld, PhysicsParams};

fn bed_with_300_spears() -> scenes::Bed {
    let mut length = 40.0;
    loop {
        let params = scenes::BedParams { length_m: length, ..scenes::BedParams::default() };
        let mut bed = scenes::generate(&params, 11).expect("bed");
        if bed.spears.len() >= 300 {
            bed.spears.truncate(300);
            return bed;
        }
        length += 10.0;
    }
}

fn physics_step(c: &mut Criterion) {
    let bed = bed_with_300_spears();
    let robot = Robot::new(RobotParams::default()).expect("robot");
    // The rig parked over the middle of the spears, the tool circling above the bed.
    let mid = bed.spears[150].base_m.x;
    let tractor = scenes::TractorParams { speed_m_per_s: 0.0, start_x_m: mid + 0.6, ..scenes::TractorParams::default() };
    let hover = robot.platform_from_blade(DVec3::new(robot.mount_m().x, 0.0, 0.25));
    let mut world = HarvesterWorld::new(&bed, &tractor, &robot, &PhysicsParams::default(), &MotionState::at_rest(hover));
    let mut k = 0u64;
    c.bench_function("physics_step_robot_300_spears", |b| {
        b.iter(|| {
            k += 1;
            let a = k as f64 * 0.01;
            let p = hover + DVec3::new(0.2 * a.cos(), 0.3 * a.sin(), 0.0);
            world.step(&MotionState::at_rest(p), None, false, false);
        });
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = physics_step
}
criterion_main!(benches);
