//! Oracle runs over default 5 m beds: harvested spears, wall time of the runs (bed
//! generation excluded), simulated time, and a digest of every event. A change that
//! should only make the simulation faster must leave the digest as it was.
//!
//! `cargo run --release -p sim --example oracle_digest -- [SPEED_M_PER_S [FIRST_SEED [SEEDS]]]`
//! (defaults 1.0, 100, 4).
#![allow(clippy::print_stdout, clippy::unwrap_used, clippy::expect_used)]
use sim::oracle::{OracleParams, OracleTargets};
use sim::robot_params::RobotParams;
use sim::runner::{RunConfig, run};
use sim::world::PhysicsParams;
use std::time::Instant;
/// Runs the beds and prints the figures.
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let speed: f32 = args.first().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let first: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(100);
    let n: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(4);
    let tractor = scenes::TractorParams { speed_m_per_s: speed, ..scenes::TractorParams::default() };
    let physics = PhysicsParams::default();
    let robot = RobotParams::default();
    let mut h = 0;
    let mut tot = 0;
    let mut wall = 0.0;
    let mut sim_s = 0.0;
    let mut digest = String::new();
    for seed in first..first + n {
        let bed = scenes::generate(&scenes::BedParams { length_m: 5.0, ..scenes::BedParams::default() }, seed).expect("bed");
        let mut source = OracleTargets::new(&bed, &OracleParams::default(), seed);
        let t = Instant::now();
        let out =
            run(&RunConfig { bed: &bed, tractor: &tractor, robot: &robot, physics: &physics, duration_s: None }, &mut source, &mut |_| {})
                .expect("run");
        wall += t.elapsed().as_secs_f64();
        sim_s += out.sim_s;
        h += out.scores.harvested;
        tot += out.scores.harvestable;
        digest.push_str(&format!("{:?}", out.events));
    }
    // FNV-1a over the events' debug text.
    let hash = digest.bytes().fold(0xcbf29ce484222325_u64, |a, b| (a ^ u64::from(b)).wrapping_mul(0x100000001b3));
    println!("harvested {h}/{tot}, wall {wall:.2} s, sim {sim_s:.1} s, events hash {hash:016x}");
}
