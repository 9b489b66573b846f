//! The cut-order search against brute force, and the look-ahead scheduler against
//! earliest deadline first, on random small instances: a few spears close together
//! (the crowns where one robot cannot cut them all), passed at 1 or 2 m/s.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::print_stderr)]

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::cut_order::{self, Exhausted, ModelState, OptimumMethod};
use sim::robot::Robot;
use sim::robot_params::RobotParams;
use sim::scheduler::{PendingTarget, SchedulerKind};
use sim::swing::{PlanCache, RigPath, SwingPlanner};
use sim::target::{Obstacle, Target};

/// `n` targets within a `spread_m` stretch of the row (every target an obstacle to
/// the others: a spear 6 mm thick and 0.2 m tall), and the rig's speed.
fn instance(seed: u64, n: usize, spread_m: f32) -> (Vec<Target>, Vec<Obstacle>, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let speed = if seed.is_multiple_of(2) { 1.0 } else { 2.0 };
    let targets: Vec<Target> = (0..n)
        .map(|k| Target {
            id: k as u32 + 1,
            cut_point_m: Vec3::new(2.0 + rng.random_range(0.0..spread_m), rng.random_range(-0.25..0.25), 0.02),
            height_m: rng.random_range(0.2..0.3),
            available_s: 0.0,
        })
        .collect();
    let obstacles = targets
        .iter()
        .map(|t| Obstacle {
            id: t.id,
            base_m: Vec3::new(t.cut_point_m.x, t.cut_point_m.y, 0.0),
            tip_m: Vec3::new(t.cut_point_m.x, t.cut_point_m.y, t.height_m),
            radius_m: 0.006,
        })
        .collect();
    (targets, obstacles, speed)
}

/// The most cuts of any order, by trying every order of every subset.
fn brute_force(planner: &SwingPlanner<'_>, windows: &[PendingTarget], obstacles: &[Obstacle], state: &ModelState) -> usize {
    let mut best = 0;
    for i in 0..windows.len() {
        if state.done[i] {
            continue;
        }
        let mut evaluations = 0;
        let next = cut_order::next_cut(planner, windows, obstacles, state, i, &mut evaluations, usize::MAX);
        if let Ok(Some((child, _, _))) = next {
            best = best.max(1 + brute_force(planner, windows, obstacles, &child));
        }
    }
    best
}

struct Case {
    robot: Robot,
    cache: PlanCache,
    rig: RigPath,
}

impl Case {
    fn new(speed: f64) -> Self {
        Self { robot: Robot::new(RobotParams::default()).unwrap(), cache: PlanCache::default(), rig: RigPath::constant(0.0, speed) }
    }

    fn planner(&self) -> SwingPlanner<'_> {
        SwingPlanner { robot: &self.robot, rig: &self.rig, cache: &self.cache }
    }
}

#[test]
fn the_search_finds_the_brute_force_optimum_and_the_lookahead_never_does_worse_than_edf() {
    let (mut pooled_opt, mut pooled_edf, mut pooled_la, mut below_all) = (0, 0, 0, 0);
    for seed in 0..8 {
        let (targets, obstacles, speed) = instance(seed, 4, 0.25);
        let case = Case::new(speed);
        let planner = case.planner();
        let windows = cut_order::windows(&planner, &targets);
        let root = cut_order::start_root(&planner);
        let truth = brute_force(&planner, &windows, &obstacles, &ModelState::at_root(&root, windows.len()));
        let best = cut_order::search(&planner, &windows, &obstacles, &root, usize::MAX);
        assert!(best.exact, "seed {seed}: an unlimited search is exhaustive");
        assert_eq!(best.cuts, truth, "seed {seed}: search vs brute force");
        assert_eq!(best.order.len(), best.cuts, "seed {seed}: the order has as many cuts as claimed");
        let optimum = cut_order::optimum(&planner, &targets, &obstacles, usize::MAX);
        assert_eq!((optimum.cuttable, optimum.method), (truth, OptimumMethod::Exact), "seed {seed}");
        let edf = cut_order::dry_run(SchedulerKind::Edf, &planner, &targets, &obstacles);
        let la = cut_order::dry_run(SchedulerKind::Lookahead, &planner, &targets, &obstacles);
        assert!(la.len() >= edf.len(), "seed {seed}: look-ahead {la:?} cut fewer than EDF {edf:?}");
        assert!(la.len() <= truth && edf.len() <= truth, "seed {seed}: a scheduler beat the optimum {truth}: {la:?} {edf:?}");
        pooled_opt += truth;
        pooled_edf += edf.len();
        pooled_la += la.len();
        below_all += usize::from(truth < targets.len());
    }
    eprintln!("pooled over 8 instances: optimum {pooled_opt}, look-ahead {pooled_la}, EDF {pooled_edf}; {below_all} leave a target uncut");
    // The instances are crowded enough that the robot cannot always cut everything
    // (otherwise the comparison would show nothing).
    assert!(below_all >= 3, "only {below_all} of 8 instances leave a target uncut");
    assert!(pooled_la >= pooled_edf && pooled_opt >= pooled_la, "optimum {pooled_opt}, look-ahead {pooled_la}, EDF {pooled_edf}");
}

#[test]
fn an_exhausted_search_reports_an_upper_bound_not_below_the_optimum() {
    for seed in [1, 4, 7] {
        let (targets, obstacles, speed) = instance(seed, 4, 0.25);
        let case = Case::new(speed);
        let planner = case.planner();
        let exact = cut_order::optimum(&planner, &targets, &obstacles, usize::MAX);
        for budget in [1, 5, 20] {
            let o = cut_order::optimum(&planner, &targets, &obstacles, budget);
            assert!(o.evaluations <= budget, "seed {seed}: {} evaluations for a budget of {budget}", o.evaluations);
            if o.method == OptimumMethod::UpperBound {
                assert!(
                    o.cuttable >= exact.cuttable,
                    "seed {seed} budget {budget}: bound {} below the optimum {}",
                    o.cuttable,
                    exact.cuttable
                );
                assert!(o.cuttable <= targets.len());
            } else {
                assert_eq!(o.cuttable, exact.cuttable, "seed {seed} budget {budget}");
            }
        }
        let mut evaluations = 0;
        let windows = cut_order::windows(&planner, &targets);
        let root = cut_order::start_root(&planner);
        let first = cut_order::next_cut(&planner, &windows, &obstacles, &ModelState::at_root(&root, windows.len()), 0, &mut evaluations, 0);
        assert_eq!(first.err(), Some(Exhausted), "a zero budget evaluates nothing");
    }
}

#[test]
fn spread_out_targets_are_all_cut_by_every_order() {
    // One target every 0.6 m: the robot has time for each, so the optimum is all of
    // them and both schedulers reach it.
    let case = Case::new(1.0);
    let planner = case.planner();
    let targets: Vec<Target> = (0..5)
        .map(|k| Target { id: k + 1, cut_point_m: Vec3::new(2.0 + 0.6 * k as f32, 0.05, 0.02), height_m: 0.25, available_s: 0.0 })
        .collect();
    let o = cut_order::optimum(&planner, &targets, &[], usize::MAX);
    assert_eq!((o.cuttable, o.method), (5, OptimumMethod::Exact));
    assert_eq!(cut_order::dry_run(SchedulerKind::Edf, &planner, &targets, &[]).len(), 5);
    assert_eq!(cut_order::dry_run(SchedulerKind::Lookahead, &planner, &targets, &[]).len(), 5);
}

#[test]
fn a_lookahead_run_is_deterministic_and_within_the_limits() {
    use sim::oracle::{OracleParams, OracleTargets};
    use sim::runner::{RunConfig, run};
    let bed = scenes::generate(&scenes::BedParams { length_m: 3.0, ..scenes::BedParams::default() }, 4).expect("bed");
    let tractor = scenes::TractorParams { speed_m_per_s: 2.0, ..scenes::TractorParams::default() };
    let robot = RobotParams { scheduler: SchedulerKind::Lookahead, ..RobotParams::default() };
    let physics = sim::PhysicsParams::default();
    let once = || {
        let mut source = OracleTargets::new(&bed, &OracleParams::default(), 1);
        run(&RunConfig { bed: &bed, tractor: &tractor, robot: &robot, physics: &physics, duration_s: None }, &mut source, &mut |_| {})
            .expect("run")
    };
    let (a, b) = (once(), once());
    assert_eq!(serde_json::to_string(&a).expect("json"), serde_json::to_string(&b).expect("json"));
    assert_eq!(a.limits.violations, 0, "{:?}", a.limits);
    assert!(a.swings > 0 && a.scores.harvested > 0, "the look-ahead cut nothing: {:?}", a.scores);
}

#[test]
fn the_plan_cache_changes_no_decision() {
    // The same decisions with a fresh cache, a warm one and one emptied between them
    // give the same swings: the cache only saves work.
    let (targets, obstacles, speed) = instance(3, 4, 0.25);
    let warm = Case::new(speed);
    let planner = warm.planner();
    let first = cut_order::dry_run(SchedulerKind::Edf, &planner, &targets, &obstacles);
    assert!(!warm.cache.is_empty());
    let again = cut_order::dry_run(SchedulerKind::Edf, &planner, &targets, &obstacles);
    warm.cache.retain_targets(|_| false);
    assert!(warm.cache.is_empty());
    let emptied = cut_order::dry_run(SchedulerKind::Edf, &planner, &targets, &obstacles);
    let fresh = Case::new(speed);
    let cold = cut_order::dry_run(SchedulerKind::Edf, &fresh.planner(), &targets, &obstacles);
    assert_eq!((&first, &again, &emptied), (&cold, &cold, &cold));
    assert!(!cold.is_empty());
}
