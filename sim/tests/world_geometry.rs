//! The physics world matches the scene: the rapier heightfield lies where the scene's
//! soil is (parry's heightfields are y-up; the world turns it to z-up).
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;

use glam::{DVec3, Vec3};
use rapier3d::prelude::{QueryFilter, Ray};
use sim::robot::Robot;
use sim::robot_params::RobotParams;
use sim::trajectory::MotionState;
use sim::world::{HarvesterWorld, PhysicsParams};

#[test]
fn the_soil_collider_matches_the_scene_heightfield() {
    let bed = common::empty_bed();
    let robot = Robot::new(RobotParams::default()).expect("robot");
    // Park the rig far from the probed points so that its trays do not catch the rays.
    let tractor = scenes::TractorParams { speed_m_per_s: 0.0, start_x_m: -2.4, ..scenes::TractorParams::default() };
    let start = MotionState::at_rest(robot.platform_from_blade(DVec3::new(-0.6, 0.0, 0.3)));
    let mut world = HarvesterWorld::new(&bed, &tractor, &robot, &PhysicsParams::default(), &start);
    world.step(&start, None, false, false);
    let (lo, hi) = bed.soil.extent_m();
    let mut checked = 0;
    for i in 1..40 {
        for j in 1..8 {
            let x = 0.2 + (3.0 - 0.4) * i as f32 / 40.0;
            let y = -0.7 + 1.4 * j as f32 / 8.0;
            assert!(x > lo.x && x < hi.x && y > lo.y && y < hi.y);
            // Slightly off vertical: parry 0.31 misses some exactly vertical rays on
            // heightfields (its cell traversal has no horizontal direction to follow).
            let dir = Vec3::new(1e-3, 2e-3, -1.0).normalize();
            let ray = Ray::new(Vec3::new(x, y, 1.0), dir);
            let (_, toi) = world
                .physics
                .cast_ray(&ray, 2.0, true, QueryFilter::default())
                .unwrap_or_else(|| panic!("the ray at ({x}, {y}) misses the soil"));
            let hit = ray.origin + dir * toi;
            let want = bed.soil.height_at(hit.x, hit.y);
            assert!((hit.z - want).abs() < 0.002, "({x}, {y}): physics {}, scene {want}", hit.z);
            checked += 1;
        }
    }
    assert!(checked > 200);
    // The soil is not flat here, so a mirrored grid would have failed.
    let spread =
        (0..50).map(|k| bed.soil.height_at(0.3 + 0.05 * k as f32, 0.4)).fold((f32::MAX, f32::MIN), |(a, b), h| (a.min(h), b.max(h)));
    assert!(spread.1 - spread.0 > 0.002, "{spread:?}");
}
