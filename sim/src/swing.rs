//! Planning one cut-and-throw swing (thesis §3.3.1, figure 3.4).
//!
//! A swing is four quintic segments in the rig frame:
//! 1. **approach** from wherever the platform is to the start of the pass;
//! 2. **pass**: a straight line at the cutting speed, blade at the cut height, through
//!    the spear; the pass is straight *relative to the ground* (the rig moves on at the
//!    tractor's speed, so in the rig frame the blade also moves back at that speed);
//! 3. **throw**: the glove carries the cut spear on and up to the release state, which
//!    is solved analytically so that the spear's ballistic arc clears the tray's rim
//!    and lands on the water of the tray on the swing's side;
//! 4. **recover**: decelerate to the waiting pose on that side, from which the next
//!    swing cuts in the other direction (the figure-8 of the thesis).
//!
//! The planner picks the cut time (the earliest at which the approach respects every
//! limit), the throw duration (the shortest that does), and among swing directions and
//! pass angles the one that touches the fewest known neighbours.

use glam::DVec3;

use crate::ballistics;
use crate::robot::{PLANNING_MARGIN, Robot};
use crate::target::{Obstacle, Target};
use crate::trajectory::{MotionState, Peaks, QuinticSegment};

/// Density of asparagus, kg/m³ (for the carried payload).
pub const SPEAR_DENSITY_KG_PER_M3: f64 = 1050.0;
/// Clearance kept between the carried spear and the tray's inner rim, m.
const RIM_CLEARANCE_M: f64 = 0.03;
/// The spear's centre lands at least this far from the tray's front and rear walls, m.
const LAND_WALL_MARGIN_M: f64 = 0.2;
/// Flight times tried for the throw, s.
const FLIGHT_TIMES_S: [f64; 9] = [0.10, 0.13, 0.16, 0.19, 0.22, 0.26, 0.30, 0.35, 0.40];
/// The shortest throw tried, s.
pub const MIN_THROW_S: f64 = 0.03;
/// Step of the cut-time search, s.
pub const CUT_TIME_STEP_S: f64 = 0.005;
/// Samples per segment for the joint-space (IK, rate, torque) check.
const JOINT_SAMPLES: usize = 12;
/// Longest sample period of the swept-volume check against known neighbours, s.
const SWEEP_SAMPLE_S: f64 = 0.002;
/// Largest tool travel between two samples of the swept-volume check, m (at 3 m/s a
/// 2 ms period would step 6 mm, enough to pass a thin spear between two samples).
const SWEEP_MAX_STEP_M: f64 = 0.002;
/// Margin added to the tool's boxes in the swept-volume check, m.
const SWEEP_MARGIN_M: f64 = 0.003;

/// The rig's nominal travel as the planner assumes it (no vibration): the run's
/// [`scenes::RigPath`], committed up to its last knot, the last speed held beyond.
pub use scenes::RigPath;

/// A planned swing.
#[derive(Debug, Clone, PartialEq)]
pub struct SwingPlan {
    /// Target id.
    pub target_id: u32,
    /// +1: cut towards +y and throw into the left tray; -1: the right tray.
    pub side: f64,
    /// Pass direction's angle away from the y axis, rad.
    pub pass_angle_rad: f64,
    /// The segments: approach, dive, pass, throw, recover.
    pub segments: Vec<QuinticSegment>,
    /// When the blade centre is at the cut point, s.
    pub cut_s: f64,
    /// When the glove releases the spear, s.
    pub release_s: f64,
    /// Platform state at the release (rig frame).
    pub release_state: MotionState,
    /// Predicted landing point of the spear's centre of mass, rig frame, m.
    pub landing_m: DVec3,
    /// Known neighbours the planned tool path touches.
    pub predicted_contacts: usize,
    /// Their ids.
    pub predicted_contact_ids: Vec<u32>,
}

/// Plans swings for one robot.
#[derive(Debug, Clone, Copy)]
pub struct SwingPlanner<'a> {
    /// The robot.
    pub robot: &'a Robot,
    /// The rig's nominal travel.
    pub rig: &'a RigPath,
    /// What the planner already worked out for these targets (one cache per robot and
    /// rig motion: it is keyed by the target, not by them).
    pub cache: &'a PlanCache,
}

/// The part of a swing after the approach: (pass start, [pass, throw, recover], release
/// state, landing point).
type PassThrowRecover = (MotionState, [QuinticSegment; 3], MotionState, DVec3);

/// (target id, bits of its cut point and height, side > 0, pass angle bits, cut time in
/// steps of [`CUT_TIME_STEP_S`], bits of the rig's x and speed at the cut): a target
/// re-issued under the same id with other values, or a cut time the speed control has
/// since moved the rig at, is another entry.
type PassKey = (u32, [u32; 4], bool, u64, i64, [u64; 2]);

/// Memo of the part of a swing after the approach. It depends only on the target, the
/// side, the pass angle and the cut time (on a fixed grid of [`CUT_TIME_STEP_S`]), not
/// on where the platform comes from, so the many decisions that try the same target
/// from different states share it.
#[derive(Debug, Default)]
pub struct PlanCache {
    pass: std::cell::RefCell<std::collections::HashMap<PassKey, Option<PassThrowRecover>>>,
}

/// Entries the cache holds at most (about 0.5 kB each): past it, it starts afresh, so
/// that a long bed's search stays within a few hundred megabytes.
const PLAN_CACHE_MAX_ENTRIES: usize = 400_000;

impl PlanCache {
    /// Keeps only the entries of the targets for which `keep(id)` holds.
    pub fn retain_targets(&self, keep: impl Fn(u32) -> bool) {
        self.pass.borrow_mut().retain(|k, _| keep(k.0));
    }

    /// Entries held.
    #[must_use]
    pub fn len(&self) -> usize {
        self.pass.borrow().len()
    }

    /// Whether nothing is held.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Geometry of the carried spear part, from the target's height estimate.
#[derive(Debug, Clone, Copy)]
struct Payload {
    kg: f64,
    half_length_m: f64,
}

impl<'a> SwingPlanner<'a> {
    /// Unit pass direction (ground frame) for a side and angle.
    #[must_use]
    pub fn pass_direction(side: f64, angle_rad: f64) -> DVec3 {
        DVec3::new(angle_rad.sin(), side * angle_rad.cos(), 0.0)
    }

    fn payload(&self, target: &Target) -> Payload {
        let cut = self.robot.params.swing.cut_height_m;
        let len = (f64::from(target.height_m) - cut).max(0.02);
        let r = 0.0065;
        Payload { kg: SPEAR_DENSITY_KG_PER_M3 * std::f64::consts::PI * r * r * len, half_length_m: 0.5 * len }
    }

    /// Whether a segment respects every limit (Cartesian peaks, then joint space).
    #[must_use]
    pub fn segment_ok(&self, seg: &QuinticSegment, payload_kg: f64) -> bool {
        let l = &self.robot.params.limits;
        let limits = Peaks {
            speed_m_per_s: l.max_speed_m_per_s * PLANNING_MARGIN,
            acceleration_m_per_s2: l.max_acceleration_m_per_s2 * PLANNING_MARGIN,
            jerk_m_per_s3: l.max_jerk_m_per_s3 * PLANNING_MARGIN,
        };
        if !seg.within(&limits) {
            return false;
        }
        (0..=JOINT_SAMPLES).all(|i| {
            let t = seg.start_s + seg.duration_s * i as f64 / JOINT_SAMPLES as f64;
            let s = seg.state_at(t);
            self.robot.check(&s, 0.0, payload_kg, PLANNING_MARGIN).is_ok()
        })
    }

    /// The waiting pose on side `side` (platform, rig frame).
    #[must_use]
    pub fn hover_state(&self, side: f64) -> MotionState {
        let s = &self.robot.params.swing;
        let m = self.robot.mount_m();
        MotionState::at_rest(self.robot.platform_from_blade(DVec3::new(m.x + s.hover_ahead_m, side * s.hover_y_m, s.hover_height_m)))
    }

    /// Shortest duration in `[lo, hi]` (step `step`) for which `make(duration)` is
    /// within limits.
    fn shortest(&self, lo: f64, hi: f64, step: f64, payload_kg: f64, make: impl Fn(f64) -> QuinticSegment) -> Option<QuinticSegment> {
        let mut t = lo;
        while t <= hi + 1e-12 {
            let seg = make(t);
            if self.segment_ok(&seg, payload_kg) {
                return Some(seg);
            }
            t += step;
        }
        None
    }

    /// Platform state at the start of the pass for a cut at `cut_s`.
    fn pass_start(&self, target: &Target, side: f64, angle: f64, cut_s: f64) -> MotionState {
        let sw = &self.robot.params.swing;
        let vc = sw.cutting_speed_m_per_s;
        let v_blade = Self::pass_direction(side, angle) * vc - DVec3::X * self.rig.speed_at(cut_s);
        let cut_rig = self.rig.rig_from_world(target.cut_point_m.as_dvec3(), cut_s);
        let lead_s = sw.approach_lead_m / vc;
        MotionState {
            position_m: self.robot.platform_from_blade(cut_rig - v_blade * lead_s),
            velocity_m_per_s: v_blade,
            acceleration_m_per_s2: DVec3::ZERO,
        }
    }

    /// [`Self::pass_throw_recover`] for the cut at grid step `cut_tick`, from the cache.
    fn pass_throw_recover_cached(&self, target: &Target, side: f64, angle: f64, cut_tick: i64) -> Option<PassThrowRecover> {
        let p = target.cut_point_m;
        let cut_s = cut_tick as f64 * CUT_TIME_STEP_S;
        let rig = [self.rig.x_at(cut_s).to_bits(), self.rig.speed_at(cut_s).to_bits()];
        let key = (
            target.id,
            [p.x.to_bits(), p.y.to_bits(), p.z.to_bits(), target.height_m.to_bits()],
            side > 0.0,
            angle.to_bits(),
            cut_tick,
            rig,
        );
        if let Some(hit) = self.cache.pass.borrow().get(&key) {
            return *hit;
        }
        let value = self.pass_throw_recover(target, side, angle, cut_s);
        let mut cache = self.cache.pass.borrow_mut();
        if cache.len() >= PLAN_CACHE_MAX_ENTRIES {
            cache.clear();
        }
        cache.insert(key, value);
        value
    }

    /// Plans the part of a swing after the approach for a cut at `cut_s`: pass, throw
    /// and recover. Returns (segments, release state, landing point).
    fn pass_throw_recover(&self, target: &Target, side: f64, angle: f64, cut_s: f64) -> Option<PassThrowRecover> {
        let sw = &self.robot.params.swing;
        let trays = &self.robot.params.trays;
        let payload = self.payload(target);
        let vc = sw.cutting_speed_m_per_s;
        let dir = Self::pass_direction(side, angle);
        // Blade velocity in the rig frame: straight relative to the ground (at the
        // rig's speed at the cut: over the pass of a few hundredths of a second the
        // speed control changes it by well under 1 %).
        let v_blade = dir * vc - DVec3::X * self.rig.speed_at(cut_s);
        let cut_rig = self.rig.rig_from_world(target.cut_point_m.as_dvec3(), cut_s);
        let t_in = cut_s - sw.approach_lead_m / vc;
        let t_out = cut_s + sw.follow_through_m / vc;
        let pass_state = |t: f64| MotionState {
            position_m: self.robot.platform_from_blade(cut_rig + v_blade * (t - cut_s)),
            velocity_m_per_s: v_blade,
            acceleration_m_per_s2: DVec3::ZERO,
        };
        let (s_in, s_out) = (pass_state(t_in), pass_state(t_out));
        let pass = QuinticSegment::hermite(t_in, t_out - t_in, &s_in, &s_out);
        if !self.segment_ok(&pass, 0.0) {
            return None;
        }
        // Release pose: carried on along the pass direction and lifted.
        let mut release_p = s_out.position_m + dir * sw.release_travel_m + DVec3::Z * sw.lift_m;
        let max_y = trays.inner_y_m - 0.02;
        release_p.y = release_p.y.clamp(-max_y, max_y);
        let com_offset = DVec3::Z * (payload.half_length_m - self.robot.params.tool.length_m);
        let com0 = release_p + com_offset;
        let land = DVec3::from_array(trays.landing_point_m(side));
        let land_x = com0.x.clamp(trays.x_range_m[0] + LAND_WALL_MARGIN_M, trays.x_range_m[1] - LAND_WALL_MARGIN_M);
        let land_com = DVec3::new(land_x, land.y, trays.water_z_m + payload.half_length_m);
        let rim_y = side * trays.inner_y_m;
        let mut candidates: Vec<(f64, DVec3)> = FLIGHT_TIMES_S
            .iter()
            .map(|&tf| ballistics::velocity_to_hit(com0, land_com, tf))
            .filter(|v| {
                // The spear's lowest point clears the inner rim.
                if v.y * side <= 0.0 {
                    return false;
                }
                let t_rim = (rim_y - com0.y) / v.y;
                t_rim <= 0.0 || ballistics::position_at(com0, *v, t_rim).z - payload.half_length_m > trays.rim_z_m + RIM_CLEARANCE_M
            })
            .map(|v| ((v - s_out.velocity_m_per_s).length(), v))
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, v_release) in candidates {
            let release = MotionState { position_m: release_p, velocity_m_per_s: v_release, acceleration_m_per_s2: DVec3::ZERO };
            let Some(throw) = self.shortest(MIN_THROW_S, 0.30, 0.005, payload.kg, |t| QuinticSegment::hermite(t_out, t, &s_out, &release))
            else {
                continue;
            };
            let hover = self.hover_state(side);
            let Some(recover) = self.shortest(0.06, 1.0, 0.01, 0.0, |t| QuinticSegment::hermite(throw.end_s(), t, &release, &hover)) else {
                continue;
            };
            let landing = ballistics::landing(com0, v_release, land_com.z).map_or(land_com, |l| l.1);
            return Some((s_in, [pass, throw, recover], release, landing));
        }
        None
    }

    /// Counts known neighbours that the tool's boxes (blade and glove, inflated by a
    /// small margin and the neighbour's radius) sweep through. Each neighbour is its
    /// base-to-tip segment, sampled every centimetre.
    fn predicted_contacts(&self, segments: &[QuinticSegment], obstacles: &[Obstacle], target: &Target) -> Vec<u32> {
        let tool = &self.robot.params.tool;
        let b = DVec3::from_array(tool.blade_half_extents_m);
        let g = DVec3::from_array(tool.glove_half_extents_m);
        let glove_dz = b.z + g.z;
        let (Some(first), Some(last)) = (segments.first(), segments.last()) else { return Vec::new() };
        let (t0, t1) = (first.start_s, last.end_s());
        // The target itself is an obstacle to the approach (hitting it from above would
        // cut it off high), not to the dive and the pass.
        let approach_end = first.end_s();
        let centre = target.cut_point_m.as_dvec3();
        let near: Vec<(u32, f64, Vec<DVec3>)> = obstacles
            .iter()
            .filter(|o| {
                let (a, c) = (o.base_m.as_dvec3(), o.tip_m.as_dvec3());
                (a - centre).truncate().length().min((c - centre).truncate().length()) < 0.6
            })
            .map(|o| {
                let (a, c) = (o.base_m.as_dvec3(), o.tip_m.as_dvec3());
                let n = ((c - a).length() / 0.01).ceil().max(1.0) as usize;
                let pts = (0..=n).map(|k| a + (c - a) * (k as f64 / n as f64)).collect();
                (o.id, f64::from(o.radius_m) + SWEEP_MARGIN_M, pts)
            })
            .collect();
        // Broad phase: a neighbour's sample points lie in their bounding box, and a point
        // within r of a tool box lies within the box grown by r on every axis; where
        // those boxes do not overlap, no point can pass the exact test (grown by 1 µm
        // more, so that rounding never hides a hit).
        let bounds: Vec<(DVec3, DVec3)> = near
            .iter()
            .map(|(_, r, pts)| {
                let lo = pts.iter().fold(DVec3::splat(f64::INFINITY), |m, p| m.min(*p));
                let hi = pts.iter().fold(DVec3::splat(f64::NEG_INFINITY), |m, p| m.max(*p));
                let grow = DVec3::splat(r + 1e-6);
                (lo - grow, hi + grow)
            })
            .collect();
        let mut hit = vec![false; near.len()];
        let mut t = t0;
        let mut k = 0;
        while t <= t1 {
            while k + 1 < segments.len() && segments[k].end_s() < t {
                k += 1;
            }
            let state = segments[k].state_at(t);
            let blade = self.robot.blade_from_platform(state.position_m);
            let speed = (state.velocity_m_per_s - DVec3::X * self.rig.speed_at(t)).length();
            // Rig-frame offset of world points at this instant.
            let shift = DVec3::X * self.rig.x_at(t);
            for (i, (id, r, pts)) in near.iter().enumerate() {
                if hit[i] || (*id == target.id && t > approach_end) {
                    continue;
                }
                let (lo, hi) = (bounds[i].0 - shift, bounds[i].1 - shift);
                for (c, h) in [(blade, b), (blade + DVec3::Z * glove_dz, g)] {
                    if (c + h).cmplt(lo).any() || (c - h).cmpgt(hi).any() {
                        continue;
                    }
                    // Exact sphere-box test for each sample point of the neighbour.
                    if pts.iter().any(|p| ((*p - shift - c).abs() - h).max(DVec3::ZERO).length_squared() < r * r) {
                        hit[i] = true;
                        break;
                    }
                }
            }
            t += SWEEP_SAMPLE_S.min(SWEEP_MAX_STEP_M / speed.max(1e-6));
        }
        near.iter().zip(&hit).filter(|(_, h)| **h).map(|(n, _)| n.0).collect()
    }

    /// Plans a swing for `target` with the platform in `start` at `start_s`: the
    /// earliest cut time in `[earliest_cut_s, deadline_s]`, on the grid of multiples of
    /// [`CUT_TIME_STEP_S`], for which the whole swing is within limits, for the given
    /// side and pass angle.
    #[must_use]
    #[allow(clippy::too_many_arguments)]
    pub fn plan(
        &self,
        start_s: f64,
        start: &MotionState,
        target: &Target,
        side: f64,
        angle: f64,
        earliest_cut_s: f64,
        deadline_s: f64,
        obstacles: &[Obstacle],
    ) -> Option<SwingPlan> {
        let sw = &self.robot.params.swing;
        let lead_s = sw.approach_lead_m / sw.cutting_speed_m_per_s;
        let mut cut_tick = (earliest_cut_s.max(start_s + lead_s + 0.02) / CUT_TIME_STEP_S).ceil() as i64;
        loop {
            let cut_s = cut_tick as f64 * CUT_TIME_STEP_S;
            if cut_s > deadline_s {
                return None;
            }
            let approach_s = cut_s - lead_s - start_s;
            // The approach first (cheap, and what usually fails), then the rest.
            let s_in = self.pass_start(target, side, angle, cut_s);
            let (dive_h, dive_s) = (sw.dive_height_m, sw.dive_s);
            // The approach dives onto the pass from above, so that the blade is low only
            // over the last few centimetres before the spear.
            // It drops almost vertically (at rest relative to the ground horizontally)
            // and accelerates into the pass over the last few centimetres.
            // Horizontal velocity at the top of the drop: a blend between at rest
            // relative to the ground (a vertical drop onto the spear) and at rest in the
            // rig (nothing to match from the approach).
            let v_top = -DVec3::X * (self.rig.speed_at(cut_s) * sw.dive_ground_fraction);
            let v_bottom = s_in.velocity_m_per_s;
            let dive = MotionState {
                position_m: s_in.position_m + DVec3::Z * dive_h - (v_top + v_bottom) * (0.5 * dive_s),
                velocity_m_per_s: v_top - DVec3::Z * (2.0 * dive_h / dive_s),
                acceleration_m_per_s2: DVec3::ZERO,
            };
            let approach = QuinticSegment::hermite(start_s, approach_s - dive_s, start, &dive);
            let dive_seg = QuinticSegment::hermite(start_s + approach_s - dive_s, dive_s, &dive, &s_in);
            if approach_s > dive_s + 0.02
                && self.segment_ok(&approach, 0.0)
                && self.segment_ok(&dive_seg, 0.0)
                && let Some((_, [pass, throw, recover], release, landing)) = self.pass_throw_recover_cached(target, side, angle, cut_tick)
            {
                let segments = vec![approach, dive_seg, pass, throw, recover];
                // The whole planned motion, the recovery to the waiting pose included.
                let predicted_contact_ids = self.predicted_contacts(&segments, obstacles, target);
                return Some(SwingPlan {
                    target_id: target.id,
                    side,
                    pass_angle_rad: angle,
                    release_s: throw.end_s(),
                    segments,
                    cut_s,
                    release_state: release,
                    landing_m: landing,
                    predicted_contacts: predicted_contact_ids.len(),
                    predicted_contact_ids,
                });
            }
            cut_tick += 1;
        }
    }
}
