//! Adaptive ground speed (`tractor.speed_control = "adaptive"`): the harvester slows
//! down where the targets seen ahead exceed what the robot can cut at the current
//! speed, and speeds up where the bed is sparse, within the tractor's speed band and
//! acceleration limit.
//!
//! The rig's travel is a [`scenes::RigPath`]: speeds at knots [`scenes::RigPath::KNOT_S`]
//! apart. The controller keeps the path committed [`COMMIT_S`] ahead of the present, so
//! that every swing the scheduler starts (its cut at most
//! [`crate::scheduler::MAX_APPROACH_S`] ahead) is planned on the travel the rig will
//! really make; each new knot's speed is chosen from the targets known now.
//!
//! **The capacity model.** A target is in the workspace while the rig origin is within
//! a stretch of x ([`crate::scheduler::workspace_stretch_m`]). For any group of known
//! targets — those whose stretches lie within [a, b], a the earliest entry, b the
//! latest exit — the robot needs `speed_cycle_s` per target while the rig crosses
//! [a, b], so the speed over [a, b] is capped at (b − max(a, x_now)) / (n ·
//! `speed_cycle_s`). Beyond what the cameras have seen (the source's
//! [`crate::oracle::ViewHorizon`]) a crown may stand anywhere, so where an unseen spear
//! could be in the workspace the cap is `speed_unseen_m_per_s` (at least
//! `speed_min_m_per_s`): the controller always keeps the distance to brake to it. At
//! `speed_min_m_per_s` nothing unseen can surprise it, but the cameras see only about
//! 1.1 m ahead of the workspace, which holds the speed near 0.8 m/s everywhere.
//!
//! **The speed profile.** Each cap over [a, b] bounds the speed at a rig x before a by
//! `sqrt(cap² + 2·a_max·(a − x))` (braking at the acceleration limit). The next knot's
//! speed is the lowest of these bounds at the knot's position, clamped to what the
//! acceleration limit allows from the last knot and to the speed band: the classical
//! forward–backward velocity profile of path planning, evaluated one knot at a time.
//! Written out here because it is a few lines over the caps and no crate offers it for
//! this model.

use crate::oracle::ViewHorizon;
use crate::robot::Robot;
use crate::scheduler::{PendingTarget, workspace_stretch_m};

/// How far ahead of the present the rig's travel is committed, s: longer than the
/// longest approach the scheduler starts ([`crate::scheduler::MAX_APPROACH_S`]) plus
/// the dive onto the pass.
pub const COMMIT_S: f64 = 0.4;

/// The adaptive speed control's settings (from `[tractor]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedLimits {
    /// Lowest speed, m/s.
    pub min_m_per_s: f64,
    /// Highest speed, m/s.
    pub max_m_per_s: f64,
    /// Largest acceleration and deceleration, m/s².
    pub accel_max_m_per_s2: f64,
    /// The robot's time per spear the controller plans with, s.
    pub cycle_s: f64,
    /// The speed the unseen bed is assumed to need, m/s (at least `min_m_per_s`).
    pub unseen_m_per_s: f64,
}

impl SpeedLimits {
    /// The settings of `tractor`.
    #[must_use]
    pub fn of(tractor: &scenes::TractorParams) -> Self {
        Self {
            min_m_per_s: f64::from(tractor.speed_min_m_per_s),
            max_m_per_s: f64::from(tractor.speed_max_m_per_s),
            accel_max_m_per_s2: f64::from(tractor.speed_accel_max_m_per_s2),
            cycle_s: f64::from(tractor.speed_cycle_s),
            unseen_m_per_s: f64::from(tractor.speed_unseen_m_per_s.max(tractor.speed_min_m_per_s)),
        }
    }

    /// The settings for `robots` robots one behind the other: every group of targets
    /// crosses each robot's workspace in turn, so together they cut it in
    /// `cycle_s / robots` per target. The unseen bed's speed stays the setting's: a
    /// crown first seen late is a crown the front robot sees late, and raising it with
    /// the robots lost spears on the seeds it was tried on (docs/capacity.md).
    #[must_use]
    pub fn for_robots(self, robots: usize) -> Self {
        Self { cycle_s: self.cycle_s / robots.max(1) as f64, ..self }
    }
}

/// A speed cap over a stretch of rig x: at most `cap_m_per_s` while the rig origin is
/// within [`from_m`, `to_m`] (world x, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedCap {
    /// Start of the stretch, m.
    pub from_m: f64,
    /// End of the stretch, m.
    pub to_m: f64,
    /// The cap, m/s.
    pub cap_m_per_s: f64,
}

impl SpeedCap {
    /// The highest speed at rig x `x_m` from which the rig can still brake to the cap
    /// at `accel_m_per_s2` (infinite past the stretch).
    #[must_use]
    pub fn bound_at(&self, x_m: f64, accel_m_per_s2: f64) -> f64 {
        if x_m > self.to_m {
            f64::INFINITY
        } else if x_m >= self.from_m {
            self.cap_m_per_s
        } else {
            (self.cap_m_per_s * self.cap_m_per_s + 2.0 * accel_m_per_s2 * (self.from_m - x_m)).sqrt()
        }
    }
}

/// The caps the known targets and the unseen bed put on the speed beyond the
/// committed end of `path` (see the module docs). `pending` are the targets not yet
/// cut; `unseen_from_m` is the world x beyond which spears may not have been reported.
/// A group already in the workspace before the committed end counts the time the rig
/// spends there up to it.
#[must_use]
pub fn caps(
    robot: &Robot,
    limits: &SpeedLimits,
    pending: &[PendingTarget],
    path: &scenes::RigPath,
    now_s: f64,
    unseen_from_m: f64,
) -> Vec<SpeedCap> {
    let (t_end, x_end) = (path.committed_s().max(now_s), path.x_at(path.committed_s().max(now_s)));
    let mut stretches: Vec<(f64, f64)> =
        pending.iter().filter_map(|p| workspace_stretch_m(robot, p.target.cut_point_m.as_dvec3())).filter(|&(_, to)| to > x_end).collect();
    stretches.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut out = Vec::new();
    let mut exits = Vec::with_capacity(stretches.len());
    for (i, &(a, _)) in stretches.iter().enumerate() {
        // Time the group starting at this entry already has before the committed end.
        let banked_s = if a < x_end { t_end - path.time_at_x(a).max(now_s) } else { 0.0 };
        let from = a.max(x_end);
        // Groups starting with the i-th entry: the targets entering at or after a, by
        // their exit; each prefix of them ends at its last exit.
        exits.clear();
        exits.extend(stretches[i..].iter().map(|s| s.1));
        exits.sort_by(f64::total_cmp);
        for (k, &b) in exits.iter().enumerate() {
            let need_s = (k + 1) as f64 * limits.cycle_s - banked_s;
            if need_s > 0.0 {
                out.push(SpeedCap { from_m: from, to_m: b, cap_m_per_s: (b - from) / need_s });
            }
        }
    }
    // An unseen spear at x ≥ unseen_from_m is in the workspace from rig x
    // unseen_from_m − (mount x + the working radius) on.
    let reach = robot.mount_m().x + robot.params.limits.working_radius_m;
    out.push(SpeedCap { from_m: unseen_from_m - reach, to_m: f64::INFINITY, cap_m_per_s: limits.unseen_m_per_s });
    out
}

/// The next knot's speed, m/s: the lowest bound of `caps` at the knot's rig x,
/// within the acceleration limit from `last_speed_m_per_s` over `knot_s` and the speed
/// band. `last_x_m` is the rig x of the last knot.
#[must_use]
pub fn next_knot_speed(limits: &SpeedLimits, caps: &[SpeedCap], last_x_m: f64, last_speed_m_per_s: f64, knot_s: f64) -> f64 {
    let dv = limits.accel_max_m_per_s2 * knot_s;
    let (lo, hi) = ((last_speed_m_per_s - dv).max(limits.min_m_per_s), (last_speed_m_per_s + dv).min(limits.max_m_per_s));
    // Where the knot will be if the speed is held (the bound is evaluated there; a
    // slower knot lies a little behind, where the bound is no lower).
    let x = last_x_m + last_speed_m_per_s * knot_s;
    let bound = caps.iter().map(|c| c.bound_at(x, limits.accel_max_m_per_s2)).fold(f64::INFINITY, f64::min);
    // Speed up only to one step below the bound: a knot that reached it exactly would
    // have to brake at the next (a saw-tooth of full accelerations and brakings).
    let wanted = if bound > last_speed_m_per_s { (bound - dv).max(last_speed_m_per_s) } else { bound };
    wanted.min(hi).max(lo).min(hi.max(lo))
}

/// Extends `path` with knots until it is committed [`COMMIT_S`] beyond `now_s`, each
/// knot's speed from the targets `pending` and what `horizon` says is still unseen.
/// Returns whether a knot was added.
pub fn extend(
    path: &mut scenes::RigPath,
    robot: &Robot,
    limits: &SpeedLimits,
    pending: &[PendingTarget],
    horizon: ViewHorizon,
    now_s: f64,
) -> bool {
    if path.committed_s() >= now_s + COMMIT_S {
        return false;
    }
    // Spears past rig x `horizon.rig_x_m` before now − latency have been reported.
    let unseen_from = path.x_at(now_s - horizon.latency_s) + horizon.rig_x_m;
    let caps = caps(robot, limits, pending, path, now_s, unseen_from);
    while path.committed_s() < now_s + COMMIT_S {
        let v = next_knot_speed(limits, &caps, path.last_x_m(), path.last_speed_m_per_s(), path.knot_s());
        path.push_speed(v);
    }
    true
}
