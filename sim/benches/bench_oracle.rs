//! The oracle run's real-time factor, and the highest sustainable throughput for a
//! dense target stream at 1 and 2 m/s (issue #4's benchmarks).
//!
//! `CARGO_TARGET_DIR=/work/target-sim cargo bench -p sim --bench bench_oracle`
//!
//! Besides criterion's timing of a whole oracle run over the default 5 m bed, it prints
//! one line per figure: real-time factor (simulated s per wall s) and, for a bed whose
//! every spear is harvestable and planted far denser than the robot can cut, the
//! harvested spears per second at 1 and 2 m/s.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use sim::oracle::{OracleParams, OracleTargets};
use sim::robot_params::RobotParams;
use sim::runner::{RunConfig, RunOutcome, run};
use sim::world::PhysicsParams;

fn run_once(bed: &scenes::Bed, speed: f32) -> RunOutcome {
    let tractor = scenes::TractorParams { speed_m_per_s: speed, ..scenes::TractorParams::default() };
    let robot = RobotParams::default();
    let physics = PhysicsParams::default();
    let mut source = OracleTargets::new(bed, &OracleParams::default(), 1);
    run(&RunConfig { bed, tractor: &tractor, robot: &robot, physics: &physics, duration_s: None }, &mut source, &mut |_| {}).expect("run")
}

fn default_bed() -> scenes::Bed {
    let params = scenes::BedParams { length_m: 5.0, width_m: 1.0, ..scenes::BedParams::default() };
    scenes::generate(&params, 1).expect("bed")
}

fn dense_bed() -> scenes::Bed {
    let mut params = scenes::BedParams { length_m: 10.0, ..scenes::BedParams::default() };
    params.spears.ready_fraction = 1.0;
    params.spears.crown_spacing_min_m = 0.08;
    params.spears.crown_spacing_max_m = 0.12;
    params.spears.crown_offset_sd_m = 0.2;
    params.spears.spears_per_crown = 1.0;
    params.spears.leaning_fraction = 0.0;
    params.spears.fallen_fraction = 0.0;
    scenes::generate(&params, 5).expect("bed")
}

fn oracle(c: &mut Criterion) {
    let bed = default_bed();
    let t = Instant::now();
    let out = run_once(&bed, 1.0);
    let wall = t.elapsed().as_secs_f64();
    println!(
        "oracle run, default bed (5 m, seed 1) at 1 m/s: sim {:.2} s, wall {:.2} s, real-time factor {:.2}, success {:.3}, collateral {:.3}",
        out.sim_s,
        wall,
        out.sim_s / wall,
        out.scores.success_rate,
        out.scores.collateral_damage_rate
    );
    let dense = dense_bed();
    for speed in [1.0_f32, 2.0] {
        let out = run_once(&dense, speed);
        println!(
            "dense stream ({} harvestable on 10 m) at {speed} m/s: throughput {:.2} spears/s, mean cycle {:.3} s, success {:.3}, collateral {:.3}",
            out.scores.harvestable,
            out.scores.throughput_spears_per_s,
            out.scores.mean_cycle_time_s,
            out.scores.success_rate,
            out.scores.collateral_damage_rate
        );
    }
    c.bench_function("oracle_run_default_bed_1m_per_s", |b| b.iter(|| run_once(&bed, 1.0)));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(20));
    targets = oracle
}
criterion_main!(benches);
