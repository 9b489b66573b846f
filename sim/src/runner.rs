//! The runner: tractor + robot + physics with targets from a [`TargetSource`], no
//! rendering. It returns per-spear outcomes, the harvest scores, the events and a log of
//! the largest values every limit reached.

use std::collections::{BTreeMap, BTreeSet};

use glam::DVec3;
use serde::Serialize;

use crate::error::SimError;
use crate::event::Event;
use crate::oracle::TargetSource;
use crate::outcome::{Fate, HarvestScores, SpearOutcome};
use crate::robot::Robot;
use crate::robot_params::{RobotParams, TrayParams};
use crate::scheduler::MissReason;
use crate::scheduler::Scheduler;
use crate::speed::SpeedLimits;
use crate::swing::{PlanCache, SwingPlan, SwingPlanner};
use crate::target::Target;
use crate::trajectory::{MotionState, Trajectory};
use crate::world::{HarvesterWorld, PhysicsParams, SpearStatus, ToolStep};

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
    /// Each target id the source issued, with the id of the spear it was associated
    /// with (its base within 30 mm of the cut point), in target-id order.
    pub target_spears: std::collections::BTreeMap<u32, u32>,
    /// The rig's travel over the run (one knot at constant speed; the speed control's
    /// knots with adaptive speed).
    pub rig_path: scenes::RigPath,
    /// Swings not started because they would have come within
    /// [`ROBOT_CLEARANCE_M`] of another robot (0 with one robot).
    pub swings_refused_for_clearance: usize,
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
    run_observed(config, source, progress, &mut |_| {})
}

/// Where a run's wall-clock time went, s (not part of the outcome: the same run gives
/// the same [`RunOutcome`] and different timings).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct RunTiming {
    /// In the target source: observing frames (for the closed loop: rendering and
    /// perception) and polling targets.
    pub source_s: f64,
    /// Scheduling: taking new targets, dropping severed ones, deciding swings (the
    /// swing planner) and reporting misses.
    pub scheduling_s: f64,
    /// Physics: the rapier step, the commanded trajectory and the limit checks.
    pub physics_s: f64,
    /// Physics steps taken.
    pub steps: usize,
}

/// [`run`], and where its wall-clock time went.
///
/// # Errors
/// As [`run`].
pub fn run_timed(
    config: &RunConfig<'_>,
    source: &mut dyn TargetSource,
    progress: &mut dyn FnMut(f64),
) -> Result<(RunOutcome, RunTiming), SimError> {
    let mut timing = RunTiming::default();
    let outcome = run_loop(config, source, progress, &mut |_| {}, &mut timing)?;
    Ok((outcome, timing))
}

/// [`run`], showing the world to `after_step` after every physics step. The world is
/// lent read-only, so the outcome is the one [`run`] returns; this is how the rapier
/// bodies (e.g. [`HarvesterWorld::platform_body_rig_m`]) can be followed over a run.
///
/// # Errors
/// As [`run`].
pub fn run_observed(
    config: &RunConfig<'_>,
    source: &mut dyn TargetSource,
    progress: &mut dyn FnMut(f64),
    after_step: &mut dyn FnMut(&HarvesterWorld),
) -> Result<RunOutcome, SimError> {
    run_loop(config, source, progress, after_step, &mut RunTiming::default())
}

/// The run itself, adding its wall-clock split to `timing`.
fn run_loop(
    config: &RunConfig<'_>,
    source: &mut dyn TargetSource,
    progress: &mut dyn FnMut(f64),
    after_step: &mut dyn FnMut(&HarvesterWorld),
    timing: &mut RunTiming,
) -> Result<RunOutcome, SimError> {
    use std::time::Instant;
    config.robot.validate()?;
    let robots: Vec<Robot> = config.robot.robots().into_iter().map(Robot::new).collect::<Result<_, _>>()?;
    let limits = checked_tractor(config.tractor)?.map(|l| l.for_robots(robots.len()));
    let caches: Vec<PlanCache> = robots.iter().map(|_| PlanCache::default()).collect();
    let mut run = RunLoop::new(config, &robots, &caches, limits)?;
    run.control_speed(0.0, source);
    // The rearmost robot decides when the bed has passed.
    let rearmost = robots.iter().min_by(|a, b| a.mount_m().x.total_cmp(&b.mount_m().x)).unwrap_or(&robots[0]);
    let frame_period = source.frame_period_s().filter(|p| p.is_finite() && *p > 0.0);
    let mut frame = 0_u64;
    let mut last_progress = 0;
    let mut step = 0_usize;
    loop {
        // The end moves with the speed control's knots (fixed at constant speed).
        let steps = (end_time_s(config, rearmost, run.world.rig_path()) / run.dt).ceil() as usize;
        if step >= steps {
            break;
        }
        let t = run.world.time_s();
        let w0 = Instant::now();
        if let Some(p) = frame_period
            && t + 0.5 * run.dt >= frame as f64 * p
        {
            source.observe(&run.world.view(run.arms[0].traj.state_at(t).position_m))?;
            frame += 1;
        }
        let polled = source.poll(t, run.world.rig_path());
        let w1 = Instant::now();
        run.add_targets(polled, t);
        run.drop_severed_targets();
        run.control_speed(t, source);
        run.decide_swing(t, source);
        run.report_misses(t);
        let w2 = Instant::now();
        run.advance(t);
        let w3 = Instant::now();
        timing.source_s += (w1 - w0).as_secs_f64();
        timing.scheduling_s += (w2 - w1).as_secs_f64();
        timing.physics_s += (w3 - w2).as_secs_f64();
        timing.steps += 1;
        after_step(&run.world);
        let pct = step * 100 / steps.max(1);
        if pct != last_progress {
            last_progress = pct;
            progress(pct as f64 / 100.0);
        }
        step += 1;
    }
    progress(1.0);
    Ok(run.finish())
}

/// The tractor's settings, if they are ones the run supports: the speed in (0, 10]
/// m/s and, for adaptive speed, its band, acceleration and cycle; the adaptive
/// control's settings (`None` at constant speed).
fn checked_tractor(tractor: &scenes::TractorParams) -> Result<Option<SpeedLimits>, SimError> {
    // The speed settings matter only to the adaptive control; the speed always does.
    let checks = tractor.speed_checks();
    let used = if tractor.speed_control == scenes::SpeedControl::Constant { &checks[..1] } else { &checks[..] };
    if let Some(&(name, value, _, reason)) = used.iter().find(|c| !c.2) {
        return Err(SimError::InvalidParameter { name, value, reason });
    }
    Ok((tractor.speed_control == scenes::SpeedControl::Adaptive).then(|| SpeedLimits::of(tractor)))
}

/// When the run stops, s: once the last spear has left the workspace, plus time to
/// land, or earlier at the configured duration. On an adaptive path, the prediction
/// beyond the committed knots (the last speed held).
fn end_time_s(config: &RunConfig<'_>, robot: &Robot, rig: &scenes::RigPath) -> f64 {
    let reach = robot.params.limits.working_radius_m;
    let last_x = config.bed.spears.iter().map(|s| f64::from(s.base_m.x)).fold(f64::NEG_INFINITY, f64::max);
    let end_s =
        if last_x.is_finite() { rig.time_to_travel(last_x - rig.start_x_m() - robot.mount_m().x + reach).max(0.0) } else { 0.0 } + SETTLE_S;
    config.duration_s.filter(|d| d.is_finite() && *d > 0.0).map_or(end_s, |d| d.min(end_s))
}

/// The spear of the world whose base lies within [`MATCH_RADIUS_M`] of `p` (nearest
/// first), if any.
fn spear_at(p: DVec3, world: &HarvesterWorld) -> Option<usize> {
    world
        .spears
        .iter()
        .enumerate()
        .map(|(i, s)| (i, (s.spear.base_m.as_dvec3() - p).truncate().length()))
        .filter(|&(_, d)| d < MATCH_RADIUS_M)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// The swing under way.
struct ActiveSwing {
    /// Its plan.
    plan: SwingPlan,
    /// The spear of the world it aims at, if its target matched one.
    spear_index: Option<usize>,
    /// Whether the carried spear has been let go.
    released: bool,
}

/// Closest the robots' parts may come to each other's, m (checked along every swing
/// before it starts against the other robots' committed motion).
pub const ROBOT_CLEARANCE_M: f64 = 0.05;
/// Sample period of that check, s (at 3 m/s the tool moves 1.5 cm between samples,
/// well inside the clearance and the parts' radii).
const CLEARANCE_SAMPLE_S: f64 = 0.005;

/// One robot of the run: its scheduler, commanded trajectory and swing under way.
struct Arm<'r> {
    robot: &'r Robot,
    cache: &'r PlanCache,
    scheduler: Scheduler,
    traj: Trajectory,
    active: Option<ActiveSwing>,
    /// Earliest time of the scheduler's next decision, s.
    next_decision: f64,
    /// Misses of the scheduler already handed on or turned into events.
    misses_handled: usize,
}

/// The state of a run between physics steps: the world, each robot's commanded
/// trajectory and scheduler, and the bookkeeping of targets, swings and limits.
///
/// **Several robots** share the targets by a cascade: a new target goes to the first
/// robot (the front one with the default mounts); a target a robot gives up (its
/// deadline passed, or never in its reach) goes on to the next robot, whose workspace
/// the bed reaches later; only the last robot's misses are misses of the run. A
/// target is pending at one robot at a time, so no two robots swing at the same spear,
/// and a swing starts only if every sample of it keeps [`ROBOT_CLEARANCE_M`] from the
/// other robots' committed motion (arms, forearms and tools as capsules).
struct RunLoop<'r> {
    arms: Vec<Arm<'r>>,
    /// The adaptive speed control's settings (`None`: constant speed).
    speed: Option<SpeedLimits>,
    world: HarvesterWorld,
    /// Physics step, s.
    dt: f64,
    /// Per spear of the world: whether a target matched it.
    targeted: Vec<bool>,
    /// Target id to the spear it matched.
    target_spear: BTreeMap<u32, usize>,
    /// Every target the source issued, by id (to hand one on to the next robot).
    issued: BTreeMap<u32, Target>,
    /// Targets swung at or severed by another swing.
    done_targets: Vec<u32>,
    /// Time from each swing's start to its release, s.
    cycle_times: Vec<f64>,
    /// Earliest entry and latest deadline of the scheduled targets, s.
    window: (f64, f64),
    limits: LimitsLog,
    swings: usize,
    /// Swings refused because they would come too close to another robot.
    refused_for_clearance: usize,
}

impl<'r> RunLoop<'r> {
    /// The robots hovering at rest over their first throws' sides, the world built
    /// around them.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] (`robot.mounts_m`) when two robots' waiting poses
    /// come closer than [`ROBOT_CLEARANCE_M`].
    fn new(config: &RunConfig<'_>, robots: &'r [Robot], caches: &'r [PlanCache], speed: Option<SpeedLimits>) -> Result<Self, SimError> {
        let path = config.tractor.initial_path();
        let arms: Vec<Arm<'r>> = robots
            .iter()
            .zip(caches)
            .map(|(robot, cache)| {
                let scheduler = Scheduler::new(config.robot.scheduler);
                let start = SwingPlanner { robot, rig: &path, cache }.hover_state(-scheduler.next_side());
                Arm {
                    robot,
                    cache,
                    scheduler,
                    traj: Trajectory::resting(start.position_m),
                    active: None,
                    next_decision: 0.0,
                    misses_handled: 0,
                }
            })
            .collect();
        for (a, arm) in arms.iter().enumerate() {
            for other in &arms[a + 1..] {
                let gap = arm.robot.clearance_to(arm.traj.state_at(0.0).position_m, other.robot, other.traj.state_at(0.0).position_m);
                if gap.is_none_or(|g| g < ROBOT_CLEARANCE_M) {
                    return Err(SimError::InvalidParameter {
                        name: "robot.mounts_m",
                        value: gap.unwrap_or(f64::NAN),
                        reason: "two robots' waiting poses come closer than 5 cm: mount them further apart",
                    });
                }
            }
        }
        let starts: Vec<(Robot, MotionState)> = arms.iter().map(|a| (*a.robot, a.traj.state_at(0.0))).collect();
        let world = HarvesterWorld::with_robots(config.bed, config.tractor, &starts, config.physics);
        let dt = world.dt_s();
        let targeted = vec![false; world.spears.len()];
        Ok(Self {
            arms,
            speed,
            world,
            dt,
            targeted,
            target_spear: BTreeMap::new(),
            issued: BTreeMap::new(),
            done_targets: Vec::new(),
            cycle_times: Vec::new(),
            window: (f64::INFINITY, f64::NEG_INFINITY),
            limits: LimitsLog { min_joint_rad: f64::INFINITY, max_joint_rad: f64::NEG_INFINITY, ..LimitsLog::default() },
            swings: 0,
            refused_for_clearance: 0,
        })
    }

    /// With adaptive speed: extends the rig's travel to [`crate::speed::COMMIT_S`] ahead
    /// of `t` from the targets pending at every robot and what the source has not seen
    /// yet, and moves the pending targets' windows with it.
    fn control_speed(&mut self, t: f64, source: &dyn TargetSource) {
        let Some(limits) = self.speed else { return };
        // A knot is due only every `KNOT_S` (the other steps would collect the pending
        // targets for nothing).
        if self.world.rig_path().committed_s() >= t + crate::speed::COMMIT_S {
            return;
        }
        let pending: Vec<_> = self.arms.iter().flat_map(|a| a.scheduler.pending().iter().copied()).collect();
        // The front robot's reach decides how far ahead the unseen bed matters.
        if crate::speed::extend(self.world.rig_path_mut(), self.arms[0].robot, &limits, &pending, source.view_horizon(), t) {
            let rig = self.world.rig_path();
            for arm in &mut self.arms {
                let planner = SwingPlanner { robot: arm.robot, rig, cache: arm.cache };
                arm.scheduler.refresh_windows(&planner);
            }
        }
    }

    /// Gives `target` to robot `k`'s scheduler; widens the harvest window if it took it.
    fn hand_to(&mut self, k: usize, target: Target, t: f64) {
        let rig = self.world.rig_path();
        let arm = &mut self.arms[k];
        let before = arm.scheduler.pending().len();
        let planner = SwingPlanner { robot: arm.robot, rig, cache: arm.cache };
        arm.scheduler.add(target, &planner, t);
        if arm.scheduler.pending().len() > before
            && let Some(p) = arm.scheduler.pending().iter().find(|p| p.target.id == target.id)
        {
            self.window.0 = self.window.0.min(target.available_s.max(p.enters_s));
            self.window.1 = self.window.1.max(p.deadline_s);
        }
    }

    /// Matches new targets with spears and hands them to the first robot.
    fn add_targets(&mut self, targets: Vec<Target>, t: f64) {
        for target in targets {
            if let Some(i) = spear_at(target.cut_point_m.as_dvec3(), &self.world) {
                self.targeted[i] = true;
                self.target_spear.insert(target.id, i);
            }
            self.issued.insert(target.id, target);
            self.hand_to(0, target, t);
        }
    }

    /// Targets severed by someone else's swing are gone.
    fn drop_severed_targets(&mut self) {
        for (&id, &i) in &self.target_spear {
            if self.world.spears[i].status == SpearStatus::Severed && !self.done_targets.contains(&id) {
                self.done_targets.push(id);
                for arm in &mut self.arms {
                    arm.scheduler.remove(id);
                }
            }
        }
    }

    /// Asks each free robot's scheduler for a swing when a decision is due.
    fn decide_swing(&mut self, t: f64, source: &dyn TargetSource) {
        for k in 0..self.arms.len() {
            let arm = &self.arms[k];
            // Free once the carried spear has been let go (never before the release).
            let free = arm.active.as_ref().is_none_or(|a| a.released && t >= a.plan.release_s);
            if !(free && t >= arm.next_decision && !arm.scheduler.pending().is_empty()) {
                continue;
            }
            let obstacles: Vec<_> = source.obstacles().iter().filter(|o| !self.done_targets.contains(&o.id)).copied().collect();
            let refused = std::cell::Cell::new(0_usize);
            let rig = self.world.rig_path();
            // This robot mutably, the others' committed motion by reference.
            let (before, rest) = self.arms.split_at_mut(k);
            let Some((arm, after)) = rest.split_first_mut() else { continue };
            let others: Vec<(&Robot, &Trajectory)> = before.iter().chain(after.iter()).map(|a| (a.robot, &a.traj)).collect();
            let robot = arm.robot;
            let accept = |plan: &SwingPlan| {
                let ok = clear_of(robot, plan, &others);
                if !ok {
                    refused.set(refused.get() + 1);
                }
                ok
            };
            arm.next_decision = t + DECISION_PERIOD_S;
            let planner = SwingPlanner { robot: arm.robot, rig, cache: arm.cache };
            let decided = arm.scheduler.decide_with(t, &arm.traj, &planner, &obstacles, &accept);
            self.refused_for_clearance += refused.get();
            let arm = &mut self.arms[k];
            if decided.is_none() {
                // Nothing to start (or only swings worth waiting for): look again a
                // little later rather than at every step.
                arm.next_decision = t + RETRY_PERIOD_S;
            }
            if let Some(plan) = decided {
                self.start_swing(k, t, plan);
                // What was planned for targets no longer pending (this one, those given
                // up) is not asked for again.
                let arm = &self.arms[k];
                let pending = arm.scheduler.pending();
                arm.cache.retain_targets(|id| pending.iter().any(|p| p.target.id == id));
            }
        }
    }

    /// Replaces robot `k`'s trajectory from `t` on by the swing's and records it.
    fn start_swing(&mut self, k: usize, t: f64, plan: SwingPlan) {
        self.arms[k].traj.replace_from(t, &plan.segments);
        self.world.events.push(Event::Swing {
            t_s: t,
            target_id: plan.target_id,
            side: plan.side,
            cut_s: plan.cut_s,
            release_s: plan.release_s,
            predicted_contacts: plan.predicted_contacts,
            robot: k,
        });
        self.cycle_times.push(plan.release_s - t);
        self.swings += 1;
        self.done_targets.push(plan.target_id);
        let spear_index = self.target_spear.get(&plan.target_id).copied();
        self.arms[k].active = Some(ActiveSwing { plan, spear_index, released: false });
    }

    /// Hands each robot's new misses on to the next robot; the last robot's become
    /// miss events (robots in order, so that a target handed on and refused at once
    /// goes on in the same step).
    fn report_misses(&mut self, t: f64) {
        for k in 0..self.arms.len() {
            let new: Vec<(u32, f64, MissReason)> = self.arms[k].scheduler.missed()[self.arms[k].misses_handled..].to_vec();
            self.arms[k].misses_handled += new.len();
            for (id, t_miss, reason) in new {
                let next = self.issued.get(&id).copied().filter(|_| k + 1 < self.arms.len() && !self.done_targets.contains(&id));
                match next {
                    Some(target) => self.hand_to(k + 1, target, t),
                    None => self.world.events.push(Event::Miss { t_s: t_miss, target_id: id, reason }),
                }
            }
        }
    }

    /// Checks each robot's commanded state at the end of the step against the limits,
    /// then steps the physics to them.
    fn advance(&mut self, t: f64) {
        let t_next = t + self.dt;
        let mut steps = Vec::with_capacity(self.arms.len());
        for k in 0..self.arms.len() {
            let next = self.arms[k].traj.state_at(t_next);
            let jerk = self.arms[k].traj.jerk_at(t_next).length();
            self.limits.record(self.arms[k].robot, &next, jerk);
            steps.push(self.tool_command(k, t, t_next, next));
        }
        self.world.step_robots(&steps);
        for arm in &mut self.arms {
            arm.traj.forget_before(t - 1.0);
        }
    }

    /// What robot `k`'s tool does in the step from `t` to `t_next`, its platform
    /// commanded to `next`; marks its active swing's spear released at its release time.
    fn tool_command(&mut self, k: usize, t: f64, t_next: f64, next: MotionState) -> ToolStep {
        let dt = self.dt;
        let mut release_now = false;
        let (mut target_index, mut carrying) = (None, false);
        if let Some(ActiveSwing { plan, spear_index, released }) = self.arms[k].active.as_mut() {
            let pass_start = plan.segments.get(2).map_or(plan.cut_s, |s| s.start_s);
            if !*released && plan.release_s <= t + 0.5 * dt {
                release_now = true;
                *released = true;
            }
            if t_next <= plan.release_s + dt {
                target_index = *spear_index;
                carrying = t_next >= pass_start - 0.05 && !*released;
            }
        }
        ToolStep { next, target_index, carrying, release_now }
    }

    /// Gives up on what is still pending and gathers the outcome.
    fn finish(mut self) -> RunOutcome {
        let end = self.world.time_s();
        for arm in &mut self.arms {
            arm.scheduler.expire(f64::INFINITY, 0.0);
            for &(id, t_miss, reason) in &arm.scheduler.missed()[arm.misses_handled..] {
                self.world.events.push(Event::Miss { t_s: t_miss.min(end), target_id: id, reason });
            }
        }
        let params: Vec<RobotParams> = self.arms.iter().map(|a| a.robot.params).collect();
        let outcomes = spear_outcomes(&self.world, &params, &self.targeted);
        let window_s = if self.window.1 > self.window.0 { self.window.1 - self.window.0 } else { 0.0 };
        let scores = HarvestScores::from_outcomes(&outcomes, params[0].swing.cut_height_m, window_s, &self.cycle_times);
        let mut events = std::mem::take(&mut self.world.events);
        events.sort_by(|a, b| event_time(a).total_cmp(&event_time(b)));
        let target_spears = self.target_spear.iter().map(|(&t, &i)| (t, self.world.spears[i].spear.id)).collect();
        RunOutcome {
            spears: outcomes,
            scores,
            events,
            sim_s: self.world.time_s(),
            limits: self.limits,
            swings: self.swings,
            target_spears,
            rig_path: self.world.rig_path().clone(),
            swings_refused_for_clearance: self.refused_for_clearance,
        }
    }
}

/// Whether every sample of `plan` (robot `robot`) keeps [`ROBOT_CLEARANCE_M`] from each
/// of `others` (a robot and its committed trajectory) at the same instant.
fn clear_of(robot: &Robot, plan: &SwingPlan, others: &[(&Robot, &Trajectory)]) -> bool {
    if others.is_empty() {
        return true;
    }
    let (Some(first), Some(last)) = (plan.segments.first(), plan.segments.last()) else { return true };
    let (t0, t1) = (first.start_s, last.end_s());
    let n = ((t1 - t0) / CLEARANCE_SAMPLE_S).ceil().max(1.0) as usize;
    let mut k = 0;
    (0..=n).all(|i| {
        let t = t0 + (t1 - t0) * i as f64 / n as f64;
        while k + 1 < plan.segments.len() && plan.segments[k].end_s() < t {
            k += 1;
        }
        let p = plan.segments[k].state_at(t).position_m;
        others.iter().all(|(r, traj)| robot.clearance_to(p, r, traj.state_at(t).position_m).is_some_and(|g| g >= ROBOT_CLEARANCE_M))
    })
}

impl LimitsLog {
    /// Widens the log by one commanded state (`jerk` is its jerk's magnitude).
    fn record(&mut self, robot: &Robot, next: &MotionState, jerk: f64) {
        self.steps += 1;
        self.max_speed_m_per_s = self.max_speed_m_per_s.max(next.velocity_m_per_s.length());
        self.max_acceleration_m_per_s2 = self.max_acceleration_m_per_s2.max(next.acceleration_m_per_s2.length());
        self.max_jerk_m_per_s3 = self.max_jerk_m_per_s3.max(jerk);
        match robot.joint_state(next, 0.0) {
            Ok(js) => {
                for i in 0..3 {
                    self.max_joint_speed_rad_per_s = self.max_joint_speed_rad_per_s.max(js.rates_rad_per_s[i].abs());
                    self.max_joint_torque_n_m = self.max_joint_torque_n_m.max(js.torques_n_m[i].abs());
                    self.min_joint_rad = self.min_joint_rad.min(js.angles_rad[i]);
                    self.max_joint_rad = self.max_joint_rad.max(js.angles_rad[i]);
                }
                if robot.check_known(next, jerk, &js, 1.0).is_err() {
                    self.violations += 1;
                }
            }
            Err(_) => self.violations += 1,
        }
    }
}

/// Each spear's outcome at the end of the run; `targeted` says per spear whether a
/// target matched it.
fn spear_outcomes(world: &HarvesterWorld, robots: &[RobotParams], targeted: &[bool]) -> Vec<SpearOutcome> {
    let cut = robots[0].cut;
    let trays: Vec<TrayParams> = robots.iter().map(|r| r.trays).collect();
    let bent: BTreeSet<u32> =
        world.events.iter().filter_map(|e| if let Event::Damage { spear_id, .. } = e { Some(*spear_id) } else { None }).collect();
    let mut outcomes = Vec::with_capacity(world.spears.len());
    for (i, s) in world.spears.iter().enumerate() {
        let fate = spear_fate(world, i, &trays);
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
            robot: s.cut_by,
        });
    }
    outcomes
}

/// Where spear `i` of the world ended: standing, in a tray (of any robot) or on the bed
/// (a part still carried at the end counts as on the bed).
fn spear_fate(world: &HarvesterWorld, i: usize, trays: &[TrayParams]) -> Fate {
    let s = &world.spears[i];
    match (s.part, s.carry) {
        (None, _) => Fate::Standing,
        (Some(_), Some(_)) => Fate::OnBed,
        (Some(_), None) if world.part_in_tray(i, trays) => Fate::InTray,
        (Some(_), None) => Fate::OnBed,
    }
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
