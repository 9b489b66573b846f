//! The runner: tractor + robot + physics with targets from a [`TargetSource`], no
//! rendering. It returns per-spear outcomes, the harvest scores, the events and a log of
//! the largest values every limit reached.

use glam::DVec3;
use serde::Serialize;

use crate::error::SimError;
use crate::event::Event;
use crate::oracle::TargetSource;
use crate::outcome::{Fate, HarvestScores, SpearOutcome};
use crate::robot::Robot;
use crate::robot_params::RobotParams;
use crate::scheduler::Scheduler;
use crate::swing::{RigMotion, SwingPlan, SwingPlanner};
use crate::trajectory::Trajectory;
use crate::world::{HarvesterWorld, PhysicsParams, SpearStatus};

/// Time after the last target's deadline for thrown spears to land, s.
pub const SETTLE_S: f64 = 1.0;
/// Period of the scheduler's decisions while the robot is free, s.
const DECISION_PERIOD_S: f64 = 0.005;
/// Period of the scheduler's retries after a decision that started nothing, s.
const RETRY_PERIOD_S: f64 = 0.02;
/// Radius within which a target is associated with a spear of the ground truth, m.
const MATCH_RADIUS_M: f64 = 0.03;

/// The largest values the executed motion reached (checked at every physics step).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct LimitsLog {
    /// Platform speed, m/s.
    pub max_speed_m_per_s: f64,
    /// Platform acceleration, m/s².
    pub max_acceleration_m_per_s2: f64,
    /// Platform jerk, m/s³.
    pub max_jerk_m_per_s3: f64,
    /// Motor rate, rad/s.
    pub max_joint_speed_rad_per_s: f64,
    /// Motor torque, N·m.
    pub max_joint_torque_n_m: f64,
    /// Lowest joint angle, rad.
    pub min_joint_rad: f64,
    /// Highest joint angle, rad.
    pub max_joint_rad: f64,
    /// Steps at which a state broke a limit or left the reach of the IK.
    pub violations: usize,
    /// Steps checked.
    pub steps: usize,
}

/// Everything a run produced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunOutcome {
    /// Per spear.
    pub spears: Vec<SpearOutcome>,
    /// Aggregates.
    pub scores: HarvestScores,
    /// Events in time order.
    pub events: Vec<Event>,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Limits reached.
    pub limits: LimitsLog,
    /// Swings executed.
    pub swings: usize,
}

/// What to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunConfig<'a> {
    /// The bed.
    pub bed: &'a scenes::Bed,
    /// The tractor.
    pub tractor: &'a scenes::TractorParams,
    /// The robot.
    pub robot: &'a RobotParams,
    /// Physics settings.
    pub physics: &'a PhysicsParams,
    /// Stop after this much simulated time, s; `None`: once the last spear has left the
    /// workspace and thrown spears have landed.
    pub duration_s: Option<f64>,
}

/// Runs the harvester over the bed. `progress` gets the fraction done (0..1) now and
/// then. A source with a frame period observes the world at each frame.
///
/// # Errors
/// [`SimError::InvalidParameter`] for invalid robot parameters or tractor speed;
/// [`SimError::Source`] when the source fails to observe a frame.
pub fn run(config: &RunConfig<'_>, source: &mut dyn TargetSource, progress: &mut dyn FnMut(f64)) -> Result<RunOutcome, SimError> {
    let robot = Robot::new(*config.robot)?;
    let speed = f64::from(config.tractor.speed_m_per_s);
    if !(speed.is_finite() && speed > 0.0 && speed <= 10.0) {
        return Err(SimError::InvalidParameter { name: "tractor.speed_m_per_s", value: speed, reason: "must be in (0, 10] m/s" });
    }
    let rig = RigMotion { start_x_m: f64::from(config.tractor.start_x_m), speed_m_per_s: speed };
    let planner = SwingPlanner { robot: &robot, rig };
    let mut scheduler = Scheduler::new();
    let start = planner.hover_state(-scheduler.next_side());
    let mut traj = Trajectory::resting(start.position_m);
    let mut world = HarvesterWorld::new(config.bed, config.tractor, &robot, config.physics, &start);
    let dt = world.dt_s();

    // Run until the last spear has left the workspace, plus time to land.
    let reach = robot.params.limits.working_radius_m;
    let last_x = config.bed.spears.iter().map(|s| f64::from(s.base_m.x)).fold(f64::NEG_INFINITY, f64::max);
    let end_s = if last_x.is_finite() { ((last_x - rig.start_x_m - robot.mount_m().x + reach) / speed).max(0.0) } else { 0.0 } + SETTLE_S;
    let end_s = config.duration_s.filter(|d| d.is_finite() && *d > 0.0).map_or(end_s, |d| d.min(end_s));
    let steps = (end_s / dt).ceil() as usize;

    let spear_at = |p: DVec3, world: &HarvesterWorld| -> Option<usize> {
        world
            .spears
            .iter()
            .enumerate()
            .map(|(i, s)| (i, (s.spear.base_m.as_dvec3() - p).truncate().length()))
            .filter(|&(_, d)| d < MATCH_RADIUS_M)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    };
    let mut targeted = vec![false; world.spears.len()];
    let mut target_spear: std::collections::BTreeMap<u32, usize> = std::collections::BTreeMap::new();
    let mut done_targets: Vec<u32> = Vec::new();
    let mut active: Option<(SwingPlan, Option<usize>, bool)> = None;
    let mut cycle_times = Vec::new();
    let mut window = (f64::INFINITY, f64::NEG_INFINITY);
    let mut limits = LimitsLog { min_joint_rad: f64::INFINITY, max_joint_rad: f64::NEG_INFINITY, ..LimitsLog::default() };
    let mut next_decision = 0.0;
    let mut swings = 0;
    let mut misses_reported = 0;
    let mut last_progress = 0;
    let frame_period = source.frame_period_s().filter(|p| p.is_finite() && *p > 0.0);
    let mut frame = 0_u64;

    for step in 0..steps {
        let t = world.time_s();
        if let Some(p) = frame_period
            && t + 0.5 * dt >= frame as f64 * p
        {
            source.observe(&world.view(traj.state_at(t).position_m))?;
            frame += 1;
        }
        for target in source.poll(t) {
            if let Some(i) = spear_at(target.cut_point_m.as_dvec3(), &world) {
                targeted[i] = true;
                target_spear.insert(target.id, i);
            }
            let before = scheduler.pending().len();
            scheduler.add(target, &planner, t);
            if let Some(p) = scheduler.pending().iter().find(|p| p.target.id == target.id).filter(|_| scheduler.pending().len() > before) {
                window.0 = window.0.min(target.available_s.max(p.enters_s));
                window.1 = window.1.max(p.deadline_s);
            }
        }
        // Targets severed by someone else's swing are gone.
        for (&id, &i) in &target_spear {
            if world.spears[i].status == SpearStatus::Severed && !done_targets.contains(&id) {
                done_targets.push(id);
                scheduler.remove(id);
            }
        }
        // Free once the carried spear has been let go (never before the release).
        let free = active.as_ref().is_none_or(|(p, _, released)| *released && t >= p.release_s);
        if free && t >= next_decision && !scheduler.pending().is_empty() {
            next_decision = t + DECISION_PERIOD_S;
            let obstacles: Vec<_> = source.obstacles().iter().filter(|o| !done_targets.contains(&o.id)).copied().collect();
            let state = traj.state_at(t);
            let decided = scheduler.decide(t, &state, &planner, &obstacles);
            if decided.is_none() {
                // Nothing to start (or only swings worth waiting for): look again a
                // little later rather than at every step.
                next_decision = t + RETRY_PERIOD_S;
            }
            if let Some(plan) = decided {
                traj.truncate_at(t);
                for seg in &plan.segments {
                    traj.push(*seg);
                }
                world.events.push(Event::Swing {
                    t_s: t,
                    target_id: plan.target_id,
                    side: plan.side,
                    cut_s: plan.cut_s,
                    release_s: plan.release_s,
                    predicted_contacts: plan.predicted_contacts,
                });
                cycle_times.push(plan.release_s - t);
                swings += 1;
                done_targets.push(plan.target_id);
                let idx = target_spear.get(&plan.target_id).copied();
                active = Some((plan, idx, false));
            }
        }
        for &(id, t_miss, reason) in &scheduler.missed()[misses_reported..] {
            world.events.push(Event::Miss { t_s: t_miss, target_id: id, reason });
        }
        misses_reported = scheduler.missed().len();

        let t_next = t + dt;
        let next = traj.state_at(t_next);
        let jerk = traj.jerk_at(t_next).length();
        limits.steps += 1;
        limits.max_speed_m_per_s = limits.max_speed_m_per_s.max(next.velocity_m_per_s.length());
        limits.max_acceleration_m_per_s2 = limits.max_acceleration_m_per_s2.max(next.acceleration_m_per_s2.length());
        limits.max_jerk_m_per_s3 = limits.max_jerk_m_per_s3.max(jerk);
        match robot.joint_state(&next, 0.0) {
            Ok(js) => {
                for i in 0..3 {
                    limits.max_joint_speed_rad_per_s = limits.max_joint_speed_rad_per_s.max(js.rates_rad_per_s[i].abs());
                    limits.max_joint_torque_n_m = limits.max_joint_torque_n_m.max(js.torques_n_m[i].abs());
                    limits.min_joint_rad = limits.min_joint_rad.min(js.angles_rad[i]);
                    limits.max_joint_rad = limits.max_joint_rad.max(js.angles_rad[i]);
                }
                if robot.check(&next, jerk, 0.0, 1.0).is_err() {
                    limits.violations += 1;
                }
            }
            Err(_) => limits.violations += 1,
        }
        let mut release_now = false;
        let (mut target_index, mut carrying) = (None, false);
        if let Some((plan, idx, released)) = active.as_mut() {
            let pass_start = plan.segments.get(2).map_or(plan.cut_s, |s| s.start_s);
            if !*released && plan.release_s <= t + 0.5 * dt {
                release_now = true;
                *released = true;
            }
            if t_next <= plan.release_s + dt {
                target_index = *idx;
                carrying = t_next >= pass_start - 0.05 && !*released;
            }
        }
        world.step(&next, target_index, carrying, release_now);
        traj.forget_before(t - 1.0);
        let pct = step * 100 / steps.max(1);
        if pct != last_progress {
            last_progress = pct;
            progress(pct as f64 / 100.0);
        }
    }
    progress(1.0);
    scheduler.expire(f64::INFINITY, 0.0);
    for &(id, t_miss, reason) in &scheduler.missed()[misses_reported..] {
        world.events.push(Event::Miss { t_s: t_miss.min(world.time_s()), target_id: id, reason });
    }

    let trays = robot.params.trays;
    let cut = robot.params.cut;
    let bent: std::collections::BTreeSet<u32> =
        world.events.iter().filter_map(|e| if let Event::Damage { spear_id, .. } = e { Some(*spear_id) } else { None }).collect();
    let mut outcomes = Vec::with_capacity(world.spears.len());
    for (i, s) in world.spears.iter().enumerate() {
        let fate = match (s.part, s.carry) {
            (None, _) => Fate::Standing,
            (Some(_), Some(_)) => Fate::OnBed,
            (Some(_), None) => match world.part_position_rig(i) {
                Some(p) if trays.contains(p.to_array()) => Fate::InTray,
                _ => Fate::OnBed,
            },
        };
        let landing_speed = s.landing.map(|l| l.2);
        let bruised =
            s.max_impact_m_per_s > cut.bruise_speed_m_per_s || s.landing.is_some_and(|l| l.1 && l.2 > cut.water_entry_damage_speed_m_per_s);
        outcomes.push(SpearOutcome {
            id: s.spear.id,
            harvestable: s.spear.harvestable,
            targeted: targeted[i],
            x_m: f64::from(s.spear.base_m.x),
            fate,
            cut_height_m: s.cut.map(|c| c.0),
            blade_speed_m_per_s: s.cut.map(|c| c.1),
            landing_speed_m_per_s: landing_speed,
            collateral_contact: s.touched,
            damaged: bent.contains(&s.spear.id) || (s.part.is_some() && bruised),
            tool_soil_contact: s.soil_contact,
        });
    }
    let window_s = if window.1 > window.0 { window.1 - window.0 } else { 0.0 };
    let scores = HarvestScores::from_outcomes(&outcomes, robot.params.swing.cut_height_m, window_s, &cycle_times);
    let mut events = std::mem::take(&mut world.events);
    events.sort_by(|a, b| event_time(a).total_cmp(&event_time(b)));
    Ok(RunOutcome { spears: outcomes, scores, events, sim_s: world.time_s(), limits, swings })
}

/// The time stamp of an event, s.
#[must_use]
pub fn event_time(e: &Event) -> f64 {
    match e {
        Event::Swing { t_s, .. }
        | Event::Cut { t_s, .. }
        | Event::Damage { t_s, .. }
        | Event::Contact { t_s, .. }
        | Event::SoilContact { t_s, .. }
        | Event::Release { t_s, .. }
        | Event::Landing { t_s, .. }
        | Event::Impact { t_s, .. }
        | Event::Miss { t_s, .. } => *t_s,
    }
}
