//! Ordering the cuts, among the targets that can still be cut.
//!
//! Targets enter the workspace behind the cameras as the rig moves on, and leave it at
//! the rear; the time a target's cut point leaves the (slightly shrunk) working circle
//! is its deadline. At each decision the scheduler drops targets that can no longer be
//! reached in time (they are reported as misses), then picks the next cut:
//! - [`SchedulerKind::Edf`], earliest deadline first: the pending targets are tried in
//!   order of deadline and the first with a swing to commit to now is cut;
//! - [`SchedulerKind::Lookahead`]: the cut that begins the order completing the most
//!   cuts of the targets known now ([`crate::cut_order`]); the robot waits when that
//!   order begins later.
//!
//! For one target at one time, both use the same swing choice ([`choose_swing`]).
//! Swings alternate sides (figure-8): the preferred side is the one opposite to the
//! last throw, and the other side and tilted passes are tried when the preferred pass
//! would touch a known neighbour.

use glam::DVec3;

use crate::cut_order;
use crate::robot::Robot;
use crate::swing::{SwingPlan, SwingPlanner};
use crate::target::{Obstacle, Target};
use crate::trajectory::{MotionState, Trajectory};

/// Margin by which the scheduler shrinks the working circle, m: the pass and the throw
/// extend a few centimetres beyond the cut point.
const WINDOW_MARGIN_M: f64 = 0.06;
/// The longest approach the scheduler commits to, s: a target further in the future is
/// planned again at a later decision (the robot waits at its hover pose meanwhile
/// instead of creeping towards the bed).
pub const MAX_APPROACH_S: f64 = 0.35;
/// Step between the pass angles tried, rad (15°).
const ANGLE_STEP_RAD: f64 = std::f64::consts::PI / 12.0;
/// A swing that would touch a known neighbour is deferred while the target's deadline
/// is more than this beyond the planning horizon, s.
const DEFER_SLACK_S: f64 = 0.05;
/// How many pending targets (by deadline) are tried per decision.
const CANDIDATES: usize = 8;
/// The look-ahead plans over the targets entering the workspace within this time, s.
const LOOKAHEAD_S: f64 = 1.0;
/// How many pending targets (by deadline) the look-ahead orders.
const LOOKAHEAD_CANDIDATES: usize = 6;
/// Swing choices the look-ahead may evaluate per decision before it settles for the
/// best order found (see [`cut_order::search`]).
const LOOKAHEAD_BUDGET: usize = 400;

/// How the next cut is chosen (scenario key `robot.scheduler`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SchedulerKind {
    /// Earliest deadline first.
    #[default]
    Edf,
    /// The first cut of the order that completes the most known cuts.
    Lookahead,
}

/// What a decision can do about one target at one time.
#[derive(Debug, Clone, PartialEq)]
pub enum Choice {
    /// Start this swing now.
    Commit(SwingPlan),
    /// The best swing now would touch a neighbour while the deadline leaves time for
    /// a cleaner one: ask again later.
    Wait,
    /// No swing from here and now cuts it (in time, or without touching more known
    /// neighbours than allowed).
    Infeasible,
}

/// A target waiting for its cut.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PendingTarget {
    /// The target.
    pub target: Target,
    /// When its cut point enters the working circle, s.
    pub enters_s: f64,
    /// When it leaves: the deadline, s.
    pub deadline_s: f64,
}

/// Why a target was not cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MissReason {
    /// Its cut point never enters the workspace.
    OutOfReach,
    /// It left the workspace before the robot could cut it.
    DeadlinePassed,
}

/// The cut scheduler.
#[derive(Debug, Clone, PartialEq)]
pub struct Scheduler {
    kind: SchedulerKind,
    pending: Vec<PendingTarget>,
    next_side: f64,
    missed: Vec<(u32, f64, MissReason)>,
}

impl Default for Scheduler {
    fn default() -> Self {
        Self::new(SchedulerKind::default())
    }
}

impl Scheduler {
    /// An empty scheduler whose first swing throws to the left tray.
    #[must_use]
    pub fn new(kind: SchedulerKind) -> Self {
        Self { kind, pending: Vec::new(), next_side: 1.0, missed: Vec::new() }
    }

    /// Targets waiting.
    #[must_use]
    pub fn pending(&self) -> &[PendingTarget] {
        &self.pending
    }

    /// Targets given up on: (id, time, reason).
    #[must_use]
    pub fn missed(&self) -> &[(u32, f64, MissReason)] {
        &self.missed
    }

    /// Side of the next throw (+1 left, -1 right).
    #[must_use]
    pub fn next_side(&self) -> f64 {
        self.next_side
    }

    /// Adds a target, computing its workspace window from the nominal rig motion.
    pub fn add(&mut self, target: Target, planner: &SwingPlanner<'_>, now_s: f64) {
        let Some(p) = workspace_window(target, planner) else {
            self.missed.push((target.id, now_s, MissReason::OutOfReach));
            return;
        };
        if p.deadline_s <= now_s {
            self.missed.push((target.id, now_s, MissReason::DeadlinePassed));
            return;
        }
        if self.pending.iter().any(|q| q.target.id == target.id) {
            return;
        }
        self.pending.push(p);
        self.pending.sort_by(|a, b| a.deadline_s.total_cmp(&b.deadline_s).then(a.target.id.cmp(&b.target.id)));
    }

    /// Recomputes every pending target's workspace window from the planner's rig path
    /// (after the speed control added knots: the windows of targets still ahead move
    /// with the speed), keeping the deadline order.
    pub fn refresh_windows(&mut self, planner: &SwingPlanner<'_>) {
        for p in &mut self.pending {
            if let Some(w) = workspace_window(p.target, planner) {
                *p = w;
            }
        }
        self.pending.sort_by(|a, b| a.deadline_s.total_cmp(&b.deadline_s).then(a.target.id.cmp(&b.target.id)));
    }

    /// Drops targets whose deadline is too close to make (reported as misses).
    pub fn expire(&mut self, now_s: f64, min_lead_s: f64) {
        let missed = &mut self.missed;
        self.pending.retain(|p| {
            let keep = p.deadline_s > now_s + min_lead_s;
            if !keep {
                missed.push((p.target.id, now_s, MissReason::DeadlinePassed));
            }
            keep
        });
    }

    /// Decides the next swing at `now_s`, the platform following `traj` (its state at
    /// `now_s` is where the swing starts), or `None` when nothing should start now.
    /// The committed target leaves the pending list.
    pub fn decide(&mut self, now_s: f64, traj: &Trajectory, planner: &SwingPlanner<'_>, obstacles: &[Obstacle]) -> Option<SwingPlan> {
        self.decide_with(now_s, traj, planner, obstacles, &|_| true)
    }

    /// [`Scheduler::decide`], committing only to a swing that `accept` approves (e.g.
    /// one clear of the other robots' motion); a refused swing waits like one that
    /// would touch a neighbour.
    pub fn decide_with(
        &mut self,
        now_s: f64,
        traj: &Trajectory,
        planner: &SwingPlanner<'_>,
        obstacles: &[Obstacle],
        accept: &dyn Fn(&SwingPlan) -> bool,
    ) -> Option<SwingPlan> {
        self.expire(now_s, min_lead_s(planner));
        let plan = match self.kind {
            SchedulerKind::Edf => self.decide_edf(now_s, &traj.state_at(now_s), planner, obstacles, accept),
            SchedulerKind::Lookahead => self.decide_lookahead(now_s, traj, planner, obstacles).filter(|p| accept(p)),
        }?;
        self.pending.retain(|p| p.target.id != plan.target_id);
        self.next_side = -plan.side;
        Some(plan)
    }

    /// Earliest deadline first: the first of the pending targets, by deadline, with a
    /// swing to commit to now.
    fn decide_edf(
        &self,
        now_s: f64,
        start: &MotionState,
        planner: &SwingPlanner<'_>,
        obstacles: &[Obstacle],
        accept: &dyn Fn(&SwingPlan) -> bool,
    ) -> Option<SwingPlan> {
        self.pending.iter().take(CANDIDATES).find_map(|p| match choose_swing(planner, now_s, start, p, self.next_side, obstacles) {
            Choice::Commit(plan) => accept(&plan).then_some(plan),
            Choice::Wait | Choice::Infeasible => None,
        })
    }

    /// Look-ahead: the first cut of the order that completes the most cuts of the
    /// targets known now ([`crate::cut_order`]), if that cut starts now.
    fn decide_lookahead(&self, now_s: f64, traj: &Trajectory, planner: &SwingPlanner<'_>, obstacles: &[Obstacle]) -> Option<SwingPlan> {
        let known: Vec<PendingTarget> =
            self.pending.iter().filter(|p| p.enters_s <= now_s + LOOKAHEAD_S).take(LOOKAHEAD_CANDIDATES).copied().collect();
        let root = cut_order::Root { t_s: now_s, traj: traj.clone(), next_side: self.next_side };
        let best = cut_order::search(planner, &known, obstacles, &root, LOOKAHEAD_BUDGET);
        best.first.filter(|m| m.start_s <= now_s).map(|m| m.plan)
    }

    /// Forgets a target (e.g. already severed by another swing).
    pub fn remove(&mut self, id: u32) {
        self.pending.retain(|p| p.target.id != id);
    }
}

/// The time a target's cut point is in the (shrunk) working circle, from the nominal
/// rig path; `None` when it never is.
#[must_use]
pub fn workspace_window(target: Target, planner: &SwingPlanner<'_>) -> Option<PendingTarget> {
    let robot = planner.robot;
    let r = robot.params.limits.working_radius_m - WINDOW_MARGIN_M;
    let m = robot.mount_m();
    let p0 = planner.rig.rig_from_world(target.cut_point_m.as_dvec3(), 0.0);
    let dy = p0.y - m.y;
    if dy.abs() >= r {
        return None;
    }
    let half = (r * r - dy * dy).sqrt();
    // x_rig(t) = p0.x - travel(t) enters at m.x + half and leaves at m.x - half.
    let deadline_s = planner.rig.time_to_travel(p0.x - (m.x - half));
    deadline_s.is_finite().then(|| PendingTarget { target, enters_s: planner.rig.time_to_travel(p0.x - (m.x + half)), deadline_s })
}

/// The rig x interval over which a world point is in the (shrunk) working circle, m:
/// (rig x where it enters, rig x where it leaves); `None` when it never is. The speed
/// control plans on these.
#[must_use]
pub fn workspace_stretch_m(robot: &Robot, p_world: DVec3) -> Option<(f64, f64)> {
    let r = robot.params.limits.working_radius_m - WINDOW_MARGIN_M;
    let m = robot.mount_m();
    let dy = p_world.y - m.y;
    if dy.abs() >= r {
        return None;
    }
    let half = (r * r - dy * dy).sqrt();
    Some((p_world.x - (m.x + half), p_world.x - (m.x - half)))
}

/// A decision at `now_s` drops targets whose deadline is less than this ahead, s: the
/// blade cannot be on the pass in time.
#[must_use]
pub fn min_lead_s(planner: &SwingPlanner<'_>) -> f64 {
    let sw = &planner.robot.params.swing;
    sw.approach_lead_m / sw.cutting_speed_m_per_s + 0.03
}

/// The swing a decision at `now_s` would make for `p`, the platform in `start` and the
/// next throw preferred to side `next_side`: among both sides and the pass angles from
/// straight across the bed outwards in steps of 15°, the swing touching the fewest known
/// neighbours, then the earliest cut; the first contact-free one ends the search.
#[must_use]
pub fn choose_swing(
    planner: &SwingPlanner<'_>,
    now_s: f64,
    start: &MotionState,
    p: &PendingTarget,
    next_side: f64,
    obstacles: &[Obstacle],
) -> Choice {
    let sw = &planner.robot.params.swing;
    let horizon = now_s + MAX_APPROACH_S;
    if p.enters_s > horizon {
        return Choice::Infeasible;
    }
    let steps = (sw.max_pass_angle_rad / ANGLE_STEP_RAD + 1e-9).floor() as i32;
    let angles = (0..=steps).flat_map(|k| [f64::from(k), -f64::from(k)]).skip(1).map(|k| k * ANGLE_STEP_RAD);
    let deadline = p.deadline_s.min(horizon);
    let mut best: Option<SwingPlan> = None;
    'search: for side in [next_side, -next_side] {
        for angle in angles.clone() {
            let Some(plan) = planner.plan(now_s, start, &p.target, side, angle, p.enters_s, deadline, obstacles) else {
                continue;
            };
            let better = best.as_ref().is_none_or(|b| {
                plan.predicted_contacts < b.predicted_contacts || (plan.predicted_contacts == b.predicted_contacts && plan.cut_s < b.cut_s)
            });
            if better {
                best = Some(plan);
            }
            if best.as_ref().is_some_and(|b| b.predicted_contacts == 0) {
                break 'search;
            }
        }
    }
    match best {
        None => Choice::Infeasible,
        // A swing that would touch a neighbour waits while the target's deadline leaves
        // room for a cleaner one (the rig's motion changes what is reachable from where).
        Some(b) if b.predicted_contacts > 0 && p.deadline_s > horizon + DEFER_SLACK_S => Choice::Wait,
        // At the deadline: a swing that would touch more known neighbours than allowed is
        // not made (the target is given up when its deadline passes).
        Some(b) if b.predicted_contacts > sw.max_predicted_contacts => Choice::Infeasible,
        Some(b) => Choice::Commit(b),
    }
}

/// Blade position of a hover pose, rig frame (for tests and diagnostics).
#[must_use]
pub fn hover_blade_m(robot: &Robot, side: f64) -> DVec3 {
    let s = &robot.params.swing;
    DVec3::new(robot.mount_m().x, side * s.hover_y_m, s.hover_height_m)
}
