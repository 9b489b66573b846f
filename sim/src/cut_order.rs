//! Orders of cuts: the offline optimum of a run and the look-ahead scheduler's search.
//!
//! **The model.** A schedule is an order of targets. Each swing is the one the
//! scheduler's own swing choice ([`choose_swing`]) makes, and it starts as soon as both
//! the robot is free (the previous spear let go) and the target is within the
//! scheduler's approach horizon ([`MAX_APPROACH_S`]) of entering the workspace; when
//! the choice waits (a cleaner swing may come) or finds no swing, it is asked again
//! every [`RETRY_S`] until the target's deadline. A target that no swing reaches in
//! time is not cut. Swung-at targets are no longer obstacles to later swings. So the
//! feasibility and the durations are the swing planner's, exactly as in a run; what a
//! schedule chooses is which target is cut next.
//!
//! **The search** ([`search`]) is depth-first over the next target, in deadline order,
//! and keeps the order that cuts the most targets (ties: the one whose last spear is
//! let go earliest, leaving the most time to what comes next). Three things keep it
//! small:
//! - where the robot would be at rest before any remaining target comes within its
//!   horizon, what follows depends only on the rest pose, the targets left and the
//!   swung-at targets near them, so such a state's value is memoised exactly: beds
//!   decompose at their gaps;
//! - dominance: after a swing at target *i*, a state with the same *i*, side and
//!   recently swung-at targets that was free earlier is at least as good (the planner
//!   is first-in-first-out: a robot free earlier never cuts the next target later);
//! - branch and bound: no order cuts more than the targets that fit, in deadline
//!   order, at least the shortest possible cycle apart (`Search::bound`).
//!
//! A budget bounds the swing choices evaluated; where it runs out, the bound of the
//! state is taken instead, so the result is an upper bound rather than the exact
//! optimum. Exactness and bound rest on the first-in-first-out property, which the
//! tests check against brute force.
//!
//! No maintained crate schedules jobs with state-dependent, planner-computed setup
//! times and time windows, so the search is written here.

use std::collections::HashMap;

use serde::Serialize;

use crate::scheduler::{Choice, MAX_APPROACH_S, PendingTarget, Scheduler, SchedulerKind, choose_swing, min_lead_s, workspace_window};
use crate::swing::{SwingPlan, SwingPlanner};
use crate::target::{Obstacle, Target};
use crate::trajectory::Trajectory;

/// Period at which a decision that started nothing is asked again, s (the runner's).
pub const RETRY_S: f64 = 0.02;
/// A swung-at target still matters as a (removed) obstacle to targets within this
/// horizontal distance, m: the planner considers obstacles within 0.6 m of the cut
/// point by base or tip, and no spear reaches 0.6 m from its base.
const OBSTACLE_REACH_M: f64 = 1.2;

/// The earliest cut after a swing starts, s: the swing planner's approach lasts more
/// than the dive plus 20 ms, then the blade runs the approach lead at cutting speed.
fn first_cut_s(planner: &SwingPlanner<'_>) -> f64 {
    let sw = &planner.robot.params.swing;
    sw.approach_lead_m / sw.cutting_speed_m_per_s + sw.dive_s + 0.02
}

/// Where a search starts: the platform following `traj`, free from `t_s` on.
#[derive(Debug, Clone, PartialEq)]
pub struct Root {
    /// Time from which the robot is free, s.
    pub t_s: f64,
    /// The platform's trajectory (its state at and after `t_s`).
    pub traj: Trajectory,
    /// Side of the next throw (+1 left, -1 right).
    pub next_side: f64,
}

/// The first cut of an order.
#[derive(Debug, Clone, PartialEq)]
pub struct Move {
    /// Index of the target in the searched windows.
    pub index: usize,
    /// When the swing starts, s.
    pub start_s: f64,
    /// The swing.
    pub plan: SwingPlan,
}

/// The result of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct Best {
    /// Cuts of the best order found.
    pub cuts: usize,
    /// No order cuts more than this (equal to `cuts` when `exact`).
    pub upper_bound: usize,
    /// Whether the search was exhaustive (the budget did not run out).
    pub exact: bool,
    /// The best order's first cut (`None` when no target can be cut).
    pub first: Option<Move>,
    /// The best order: target ids in cut order.
    pub order: Vec<u32>,
    /// Swing choices evaluated.
    pub evaluations: usize,
}

/// A state of the model between swings.
#[derive(Debug, Clone)]
pub struct ModelState {
    /// Time from which the robot is free, s.
    pub t_free: f64,
    /// The platform's trajectory.
    pub traj: Trajectory,
    /// Side of the next throw (+1 left, -1 right).
    pub next_side: f64,
    /// Per window: whether its target has been swung at.
    pub done: Vec<bool>,
    /// The window of the last swing.
    pub last: Option<usize>,
}

impl ModelState {
    /// The state at a search's root, no target swung at yet.
    #[must_use]
    pub fn at_root(root: &Root, windows: usize) -> Self {
        Self { t_free: root.t_s, traj: root.traj.clone(), next_side: root.next_side, done: vec![false; windows], last: None }
    }
}

/// The budget of swing choices ran out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exhausted;

/// The model's next swing for window `i` from `state`: the state after it, the swing's
/// start and its plan; `Ok(None)` when no swing cuts it in time. Each swing choice
/// evaluated counts one in `evaluations`, which may not pass `budget`.
///
/// # Errors
/// [`Exhausted`] when the budget runs out first.
#[allow(clippy::too_many_arguments)]
pub fn next_cut(
    planner: &SwingPlanner<'_>,
    windows: &[PendingTarget],
    obstacles: &[Obstacle],
    state: &ModelState,
    i: usize,
    evaluations: &mut usize,
    budget: usize,
) -> Result<Option<(ModelState, f64, SwingPlan)>, Exhausted> {
    let p = windows[i];
    let last = p.deadline_s - min_lead_s(planner);
    let swung = |id: u32| windows.iter().zip(&state.done).any(|(w, &d)| d && w.target.id == id);
    let obstacles: Vec<Obstacle> = obstacles.iter().filter(|o| !swung(o.id)).copied().collect();
    let mut t = state.t_free.max(p.enters_s - MAX_APPROACH_S);
    while t < last {
        if *evaluations >= budget {
            return Err(Exhausted);
        }
        *evaluations += 1;
        if let Choice::Commit(plan) = choose_swing(planner, t, &state.traj.state_at(t), &p, state.next_side, &obstacles) {
            let mut traj = state.traj.clone();
            traj.replace_from(t, &plan.segments);
            traj.forget_before(t);
            let mut done = state.done.clone();
            done[i] = true;
            let child = ModelState { t_free: plan.release_s, traj, next_side: -plan.side, done, last: Some(i) };
            return Ok(Some((child, t, plan)));
        }
        t += RETRY_S;
    }
    Ok(None)
}

/// The value of a state: the best order from it.
#[derive(Debug, Clone)]
struct Value {
    cuts: usize,
    upper: usize,
    /// Whether the budget ran out below this state.
    exhausted: bool,
    /// When the order's last spear is let go, s.
    finish_s: f64,
    order: Vec<usize>,
    first: Option<(usize, f64, SwingPlan)>,
}

/// Memo key of a state at rest: rest position bits, next side, open targets and the
/// swung-at targets near them.
type Key = ([u64; 3], bool, Vec<usize>, Vec<usize>);
/// Dominance key of a state just after a swing: the target swung at, the next side,
/// and the swung-at targets whose windows have not long closed.
type DomKey = (usize, bool, Vec<usize>);

struct Search<'s, 'p> {
    planner: &'s SwingPlanner<'p>,
    windows: &'s [PendingTarget],
    obstacles: &'s [Obstacle],
    min_lead_s: f64,
    budget: usize,
    evaluations: usize,
    memo: HashMap<Key, Value>,
    dominance: HashMap<DomKey, (f64, Value)>,
    /// Swung-at targets whose deadline passed longer ago than this still count in the
    /// dominance key, s ([`OBSTACLE_REACH_M`] at the rig's speed).
    obstacle_s: f64,
    /// The most cuts of any complete order found so far.
    incumbent: usize,
    /// No cut comes sooner after the robot is free, s: the approach's lead and dive.
    first_cut_s: f64,
    /// No two cuts come closer, s: the follow-through, the shortest throw, then the
    /// next approach.
    cycle_s: f64,
}

/// The order of `windows` that cuts the most targets from `root`, evaluating at most
/// `budget` swing choices (see the module docs).
#[must_use]
pub fn search(planner: &SwingPlanner<'_>, windows: &[PendingTarget], obstacles: &[Obstacle], root: &Root, budget: usize) -> Best {
    let mut s = Search {
        planner,
        windows,
        obstacles,
        min_lead_s: min_lead_s(planner),
        budget,
        evaluations: 0,
        memo: HashMap::new(),
        dominance: HashMap::new(),
        obstacle_s: OBSTACLE_REACH_M / planner.rig.knots().map(|k| k.2).fold(f64::INFINITY, f64::min).max(1e-3),
        incumbent: 0,
        first_cut_s: first_cut_s(planner),
        cycle_s: first_cut_s(planner)
            + planner.robot.params.swing.follow_through_m / planner.robot.params.swing.cutting_speed_m_per_s
            + crate::swing::MIN_THROW_S,
    };
    let node = ModelState::at_root(root, windows.len());
    let v = s.value(&node, 0);
    Best {
        cuts: v.cuts,
        upper_bound: v.upper.max(v.cuts),
        exact: v.upper == v.cuts,
        first: v.first.map(|(index, start_s, plan)| Move { index, start_s, plan }),
        order: v.order.iter().map(|&i| windows[i].target.id).collect(),
        evaluations: s.evaluations,
    }
}

impl Search<'_, '_> {
    /// Targets still open at `node`, in deadline order (the windows are sorted so).
    fn open(&self, node: &ModelState) -> Vec<usize> {
        (0..self.windows.len()).filter(|&i| !node.done[i] && self.windows[i].deadline_s > node.t_free + self.min_lead_s).collect()
    }

    /// The memo key of `node` when what follows cannot depend on its history.
    fn key(&self, node: &ModelState, open: &[usize]) -> Option<Key> {
        let wake = open.iter().map(|&i| self.windows[i].enters_s - MAX_APPROACH_S).fold(f64::INFINITY, f64::min);
        if !(wake >= node.t_free && node.traj.end_s() <= wake) {
            return None;
        }
        let rest = node.traj.state_at(wake).position_m;
        let near = |j: usize| {
            let pj = self.windows[j].target.cut_point_m;
            open.iter().any(|&c| (self.windows[c].target.cut_point_m - pj).truncate().length() < OBSTACLE_REACH_M as f32)
        };
        let done_near = (0..self.windows.len()).filter(|&j| node.done[j] && near(j)).collect();
        Some((rest.to_array().map(f64::to_bits), node.next_side > 0.0, open.to_vec(), done_near))
    }

    /// The dominance key of `node`, if it follows a swing.
    fn dominance_key(&self, node: &ModelState) -> Option<DomKey> {
        let last = node.last?;
        let recent =
            (0..self.windows.len()).filter(|&j| node.done[j] && self.windows[j].deadline_s > node.t_free - self.obstacle_s).collect();
        Some((last, node.next_side > 0.0, recent))
    }

    /// No order from `node` cuts more of `open` than this: cuts at least
    /// [`Self::cycle_s`] apart, the first no earlier than the approach allows, each
    /// before its deadline (release times relaxed; with equal spacing, taking the
    /// targets in deadline order whenever one fits is then optimal).
    fn bound(&self, node: &ModelState, open: &[usize]) -> usize {
        let mut cut = node.t_free + self.first_cut_s;
        let mut n = 0;
        for &i in open {
            if cut <= self.windows[i].deadline_s {
                n += 1;
                cut += self.cycle_s;
            }
        }
        n
    }

    /// The best order from `node`, `so_far` targets having been cut before it.
    fn value(&mut self, node: &ModelState, so_far: usize) -> Value {
        let open = self.open(node);
        let key = self.key(node, &open);
        if let Some(v) = key.as_ref().and_then(|k| self.memo.get(k)) {
            return v.clone();
        }
        let dom = self.dominance_key(node);
        if let Some((_, v)) = dom.as_ref().and_then(|k| self.dominance.get(k)).filter(|(t, _)| *t <= node.t_free) {
            return v.clone();
        }
        let bound = self.bound(node, &open);
        let mut best = Value { cuts: 0, upper: 0, exhausted: false, finish_s: node.t_free, order: Vec::new(), first: None };
        if so_far + bound <= self.incumbent && bound > 0 {
            // Cannot beat the best order found: not searched.
            best.upper = bound;
            return best;
        }
        for &i in &open {
            if best.cuts == bound {
                break;
            }
            let Ok(child) = next_cut(self.planner, self.windows, self.obstacles, node, i, &mut self.evaluations, self.budget) else {
                best.exhausted = true;
                best.upper = best.upper.max(bound);
                break;
            };
            let Some((child, start_s, plan)) = child else { continue };
            let sub = self.value(&child, so_far + 1);
            best.exhausted |= sub.exhausted;
            best.upper = best.upper.max(1 + sub.upper);
            let cuts = 1 + sub.cuts;
            if cuts > best.cuts || (cuts == best.cuts && sub.finish_s < best.finish_s) {
                best.cuts = cuts;
                best.finish_s = sub.finish_s.max(plan.release_s);
                best.order = std::iter::once(i).chain(sub.order.iter().copied()).collect();
                best.first = Some((i, start_s, plan));
                self.incumbent = self.incumbent.max(so_far + cuts);
            }
        }
        best.upper = best.upper.max(best.cuts).min(bound.max(best.cuts));
        // Only a closed value (no better order below it) is the same from every path.
        if best.upper == best.cuts && !best.exhausted {
            if let Some(k) = key {
                self.memo.insert(k, best.clone());
            }
            if let Some(k) = dom {
                self.dominance.insert(k, (node.t_free, best.clone()));
            }
        }
        best
    }
}

/// How the optimum was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OptimumMethod {
    /// Exhaustive search (memoised at the robot's rests): the exact optimum.
    Exact,
    /// The budget ran out: an upper bound.
    UpperBound,
}

/// The most targets any order could cut over a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Optimum {
    /// Targets cut by the best order (an upper bound when `method` says so).
    pub cuttable: usize,
    /// Exact or upper bound.
    pub method: OptimumMethod,
    /// Swing choices evaluated.
    pub evaluations: usize,
}

/// Swing choices the offline optimum evaluates at most (about 1.5 ms each on one core:
/// a dense 5 m bed at 1 m/s needs up to about 13 000).
pub const OPTIMUM_BUDGET: usize = 40_000;

/// The offline optimum of a run: every target known from the start, the robot at rest
/// over its first throw's opposite side at t = 0, as a run starts.
#[must_use]
pub fn optimum(planner: &SwingPlanner<'_>, targets: &[Target], obstacles: &[Obstacle], budget: usize) -> Optimum {
    let windows = windows(planner, targets);
    let root = start_root(planner);
    let best = search(planner, &windows, obstacles, &root, budget);
    let method = if best.exact { OptimumMethod::Exact } else { OptimumMethod::UpperBound };
    Optimum { cuttable: best.upper_bound, method, evaluations: best.evaluations }
}

/// The offline optimum of a pass over `bed`: a target at the true cut point of every
/// harvestable spear, known from the start, every spear an obstacle.
///
/// # Errors
/// [`crate::SimError::InvalidParameter`] for invalid robot parameters.
pub fn bed_optimum(
    bed: &scenes::Bed,
    rig: &scenes::RigPath,
    robot: &crate::robot_params::RobotParams,
    budget: usize,
) -> Result<Optimum, crate::SimError> {
    let robot = crate::robot::Robot::new(*robot)?;
    let oracle = crate::oracle::OracleParams { position_noise_m: 0.0, latency_s: 0.0, ..crate::oracle::OracleParams::default() };
    let source = crate::oracle::OracleTargets::new(bed, &oracle, 0);
    let cache = crate::swing::PlanCache::default();
    let planner = SwingPlanner { robot: &robot, rig, cache: &cache };
    Ok(optimum(&planner, &source.targets_on(rig), crate::oracle::TargetSource::obstacles(&source), budget))
}

/// The workspace windows of the targets that enter it, in deadline order.
#[must_use]
pub fn windows(planner: &SwingPlanner<'_>, targets: &[Target]) -> Vec<PendingTarget> {
    let mut w: Vec<PendingTarget> = targets.iter().filter_map(|&t| workspace_window(t, planner)).filter(|p| p.deadline_s > 0.0).collect();
    w.sort_by(|a, b| a.deadline_s.total_cmp(&b.deadline_s).then(a.target.id.cmp(&b.target.id)));
    w
}

/// A run's start: the robot at rest at the waiting pose opposite its first throw.
#[must_use]
pub fn start_root(planner: &SwingPlanner<'_>) -> Root {
    let next_side = Scheduler::new(SchedulerKind::Edf).next_side();
    Root { t_s: 0.0, traj: Trajectory::resting(planner.hover_state(-next_side).position_m), next_side }
}

/// The cuts the scheduler `kind` makes in the model (no physics, every target known
/// from the start), from a run's start: target ids in cut order.
#[must_use]
pub fn dry_run(kind: SchedulerKind, planner: &SwingPlanner<'_>, targets: &[Target], obstacles: &[Obstacle]) -> Vec<u32> {
    let mut scheduler = Scheduler::new(kind);
    let root = start_root(planner);
    let mut traj = root.traj;
    for &t in targets {
        scheduler.add(t, planner, 0.0);
    }
    let mut cut = Vec::new();
    let mut t = 0.0;
    while !scheduler.pending().is_empty() {
        let obs: Vec<Obstacle> = obstacles.iter().filter(|o| !cut.contains(&o.id)).copied().collect();
        match scheduler.decide(t, &traj, planner, &obs) {
            Some(plan) => {
                traj.replace_from(t, &plan.segments);
                cut.push(plan.target_id);
                t = plan.release_s;
            }
            None => t += RETRY_S,
        }
    }
    cut
}
