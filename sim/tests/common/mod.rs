//! Helpers shared by the integration tests: small beds with hand-placed spears.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use glam::Vec3;
use sim::oracle::{OracleParams, OracleTargets};
use sim::robot_params::RobotParams;
use sim::runner::{RunConfig, RunOutcome, run};
use sim::world::PhysicsParams;

/// A straight vertical spear standing on the soil of `bed` at (x, y).
pub fn spear(bed: &scenes::Bed, id: u32, x: f32, y: f32, height_m: f32, harvestable: bool) -> scenes::Spear {
    let z = bed.soil.height_at(x, y);
    let base = Vec3::new(x, y, z);
    scenes::Spear {
        id,
        base_m: base,
        axis: Vec3::Z,
        bend_per_m: Vec3::ZERO,
        length_m: height_m,
        diameter_m: 0.013,
        taper: 0.75,
        tip_m: base + Vec3::Z * height_m,
        height_m,
        tilt_rad: 0.0,
        harvestable,
        colour_rgb: [0.1, 0.3, 0.04],
        purple: 0.0,
    }
}

/// A 3 m bed without its generated spears.
pub fn empty_bed() -> scenes::Bed {
    let params = scenes::BedParams { length_m: 3.0, ..scenes::BedParams::default() };
    let mut bed = scenes::generate(&params, 7).expect("bed");
    bed.spears.clear();
    bed.stubs.clear();
    bed
}

/// Runs the oracle over `bed` at `speed` with the default robot.
pub fn run_oracle(bed: &scenes::Bed, speed: f32) -> RunOutcome {
    run_oracle_with(bed, speed, &RobotParams::default())
}

/// Runs the oracle over `bed` at `speed` with `robot`.
pub fn run_oracle_with(bed: &scenes::Bed, speed: f32, robot: &RobotParams) -> RunOutcome {
    let tractor = scenes::TractorParams { speed_m_per_s: speed, ..scenes::TractorParams::default() };
    let robot = *robot;
    let physics = PhysicsParams::default();
    let mut source = OracleTargets::new(bed, &OracleParams::default(), 1);
    run(&RunConfig { bed, tractor: &tractor, robot: &robot, physics: &physics, duration_s: None }, &mut source, &mut |_| {}).expect("run")
}
