//! Ordering the cuts: earliest deadline first, among the targets that can still be cut.
//!
//! Targets enter the workspace behind the cameras as the rig moves on, and leave it at
//! the rear; the time a target's cut point leaves the (slightly shrunk) working circle
//! is its deadline. At each decision the scheduler drops targets that can no longer be
//! reached in time (they are reported as misses), then tries the pending targets in
//! order of deadline and commits the first that has a feasible swing. Swings alternate
//! sides (figure-8): the preferred side is the one opposite to the last throw, and the
//! other side and tilted passes are tried when the preferred pass would touch a known
//! neighbour.

use glam::DVec3;

use crate::robot::Robot;
use crate::swing::{SwingPlan, SwingPlanner};
use crate::target::{Obstacle, Target};
use crate::trajectory::MotionState;

/// Margin by which the scheduler shrinks the working circle, m: the pass and the throw
/// extend a few centimetres beyond the cut point.
const WINDOW_MARGIN_M: f64 = 0.06;
/// The longest approach the scheduler commits to, s: a target further in the future is
/// planned again at a later decision (the robot waits at its hover pose meanwhile
/// instead of creeping towards the bed).
const MAX_APPROACH_S: f64 = 0.35;
/// Step between the pass angles tried, rad (15°).
const ANGLE_STEP_RAD: f64 = std::f64::consts::PI / 12.0;
/// A swing that would touch a known neighbour is deferred while the target's deadline
/// is more than this beyond the planning horizon, s.
const DEFER_SLACK_S: f64 = 0.05;
/// How many pending targets (by deadline) are tried per decision.
const CANDIDATES: usize = 8;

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
    pending: Vec<PendingTarget>,
    next_side: f64,
    missed: Vec<(u32, f64, MissReason)>,
}

impl Default for Scheduler {
    fn default() -> Self {
        Self::new()
    }
}

impl Scheduler {
    /// An empty scheduler whose first swing throws to the left tray.
    #[must_use]
    pub fn new() -> Self {
        Self { pending: Vec::new(), next_side: 1.0, missed: Vec::new() }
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
        let robot = planner.robot;
        let r = robot.params.limits.working_radius_m - WINDOW_MARGIN_M;
        let m = robot.mount_m();
        let p0 = planner.rig.rig_from_world(target.cut_point_m.as_dvec3(), 0.0);
        let dy = p0.y - m.y;
        if dy.abs() >= r || planner.rig.speed_m_per_s <= 0.0 {
            self.missed.push((target.id, now_s, MissReason::OutOfReach));
            return;
        }
        let half = (r * r - dy * dy).sqrt();
        let v = planner.rig.speed_m_per_s;
        // x_rig(t) = p0.x - v t enters at m.x + half and leaves at m.x - half.
        let enters_s = (p0.x - (m.x + half)) / v;
        let deadline_s = (p0.x - (m.x - half)) / v;
        if deadline_s <= now_s {
            self.missed.push((target.id, now_s, MissReason::DeadlinePassed));
            return;
        }
        if self.pending.iter().any(|p| p.target.id == target.id) {
            return;
        }
        self.pending.push(PendingTarget { target, enters_s, deadline_s });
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

    /// Decides the next swing from platform state `start` at `now_s`, or `None` when
    /// nothing should start now. The committed target leaves the pending list.
    pub fn decide(&mut self, now_s: f64, start: &MotionState, planner: &SwingPlanner<'_>, obstacles: &[Obstacle]) -> Option<SwingPlan> {
        let sw = &planner.robot.params.swing;
        self.expire(now_s, sw.approach_lead_m / sw.cutting_speed_m_per_s + 0.03);
        // Pass angles from straight across the bed out to the largest, in steps of
        // 15 degrees, nearest to straight first.
        let steps = (sw.max_pass_angle_rad / ANGLE_STEP_RAD + 1e-9).floor() as i32;
        let angles: Vec<f64> = (0..=steps).flat_map(|k| [f64::from(k), -f64::from(k)]).skip(1).map(|k| k * ANGLE_STEP_RAD).collect();
        let sides = [self.next_side, -self.next_side];
        let horizon = now_s + MAX_APPROACH_S;
        for idx in 0..self.pending.len().min(CANDIDATES) {
            let p = self.pending[idx];
            if p.enters_s > horizon {
                continue;
            }
            let deadline = p.deadline_s.min(horizon);
            let mut best: Option<SwingPlan> = None;
            'search: for &side in &sides {
                for &angle in &angles {
                    let Some(plan) = planner.plan(now_s, start, &p.target, side, angle, p.enters_s, deadline, obstacles) else {
                        continue;
                    };
                    let better = best.as_ref().is_none_or(|b| {
                        plan.predicted_contacts < b.predicted_contacts
                            || (plan.predicted_contacts == b.predicted_contacts && plan.cut_s < b.cut_s)
                    });
                    if better {
                        best = Some(plan);
                    }
                    if best.as_ref().is_some_and(|b| b.predicted_contacts == 0) {
                        break 'search;
                    }
                }
            }
            // A swing that would touch a neighbour waits while the target's deadline
            // leaves room for a cleaner one (the rig's motion changes what is
            // reachable from where).
            if best.as_ref().is_some_and(|b| b.predicted_contacts > 0 && p.deadline_s > horizon + DEFER_SLACK_S) {
                continue;
            }
            // At the deadline: a swing that would touch more known neighbours than
            // allowed is not made (the target is given up when its deadline passes).
            if best.as_ref().is_some_and(|b| b.predicted_contacts > sw.max_predicted_contacts) {
                continue;
            }
            if let Some(plan) = best {
                self.pending.remove(idx);
                self.next_side = -plan.side;
                return Some(plan);
            }
        }
        None
    }

    /// Forgets a target (e.g. already severed by another swing).
    pub fn remove(&mut self, id: u32) {
        self.pending.retain(|p| p.target.id != id);
    }
}

/// Blade position of a hover pose, rig frame (for tests and diagnostics).
#[must_use]
pub fn hover_blade_m(robot: &Robot, side: f64) -> DVec3 {
    let s = &robot.params.swing;
    DVec3::new(robot.mount_m().x, side * s.hover_y_m, s.hover_height_m)
}
