//! Where the perception lost each missed harvestable spear, and what each false target
//! was (report.json `perception.failures`; docs/perception.md): the failure analysis
//! that tuning and fixes start from.
//!
//! During the run, every pipeline step is checked against the ground truth for each
//! harvestable spear whose base lies on the ground grid (the pipeline's region of
//! interest): how many of the three cameras' probability ground images and closed masks
//! are on at the base (within [`BASE_PROBE_RADIUS_M`]), how many cameras have a blob
//! reaching the base (a blob pixel within [`BLOB_REACH_M`]), and whether an accepted
//! hypothesis, a track and a valid track lie within the match radius. A spear's *level* in a step is
//! the number of those stages passed in order; its best level over the run says where it
//! got furthest, and the next stage is the one that lost it:
//!
//! | lost at | the spear's best step |
//! |---|---|
//! | `never_in_view` | its base never lay on the ground grid |
//! | `probability` | on the grid, but in no step above the probability threshold at the base in all three cameras |
//! | `closing` | above threshold in all three, but not on all three closed masks |
//! | `blobs` | on all three masks, but some camera's blob at the base was dropped (area, eccentricity, bearing split) |
//! | `hypotheses` | a blob at the base from each camera, but no accepted hypothesis' mean within the match radius (no triple there — triangle limits, a merged line —, or its triples rejected: `hypotheses_lost_by_rejection` says why) |
//! | `tracking` | an accepted hypothesis, but no track within the match radius |
//! | `track_validation` | a track, never valid |
//! | `decision` | a valid track, but no target issued within the match radius (height outside the window, or never decided) |
//! | `matching` | a target within the match radius, taken by a closer spear (one-to-one matching) |
//!
//! Each missed spear also gets the situations it was in: `cluster` (another spear's base
//! within [`CLUSTER_RADIUS_M`]), `window_edge` (height within [`WINDOW_EDGE_M`] of the
//! decision window's limits), `tilted` (tilt over [`TILTED_RAD`]), `purple` (tint over
//! 0.5), `thin` (base diameter under [`THIN_M`]) and `grid_border` (base within
//! [`BORDER_M`] of the ground grid's edge across the bed). Occlusion by a neighbour is not
//! told apart from `cluster`.
//!
//! A target matched to no harvestable spear is `unharvestable` (within the match
//! radius of a spear that is not harvestable: too short, too tall or tilted — the
//! decision's height or the tilt let it through), `duplicate` (within the radius of a
//! harvestable spear matched to another target), `offset` (the nearest spear's base
//! within [`OFFSET_RADIUS_M`]: a localisation error) or `phantom` (no spear near).

use std::collections::BTreeMap;

use pipeline::StepOutput;
use pipeline::ground::GroundGrid;
use serde::Serialize;

use crate::perception_score::{Estimate, MATCH_RADIUS_M, dist};

/// Radius around a spear's base in which a probability or mask pixel counts as on, m.
pub const BASE_PROBE_RADIUS_M: f64 = 0.004;
/// Distance from a spear's base within which a blob pixel makes the blob reach it, m.
pub const BLOB_REACH_M: f64 = 0.006;
/// Another spear's base this close makes a `cluster`, m.
pub const CLUSTER_RADIUS_M: f64 = 0.04;
/// A height this close to the decision window's limits is at the `window_edge`, m.
pub const WINDOW_EDGE_M: f64 = 0.005;
/// Tilt above which a spear is `tilted`, rad (5 degrees).
pub const TILTED_RAD: f64 = 0.087_266_462_599_716_48;
/// Base diameter below which a spear is `thin`, m.
pub const THIN_M: f64 = 0.009;
/// A base this close to the ground grid's edge across the bed is at the `grid_border`, m.
pub const BORDER_M: f64 = 0.02;
/// A false target whose nearest spear is this close is `offset`, m.
pub const OFFSET_RADIUS_M: f64 = 0.04;

/// The stages in the order a spear passes them (index = the level reached).
pub const STAGES: [&str; 9] =
    ["never_in_view", "probability", "closing", "blobs", "hypotheses", "tracking", "track_validation", "decision", "matching"];

/// The situations a missed spear can be in (module docs).
pub const SITUATIONS: [&str; 6] = ["cluster", "window_edge", "tilted", "purple", "thin", "grid_border"];

/// The kinds of false target (module docs).
pub const FALSE_KINDS: [&str; 4] = ["unharvestable", "duplicate", "offset", "phantom"];

/// Why no accepted hypothesis stood at a spear's base in a step: the rejection of a
/// hypothesis within the match radius ([`pipeline::hypotheses::Rejection`]), or
/// `no_triple` when no triple of blobs made one there.
pub const REJECTIONS: [&str; 9] =
    ["no_triple", "score", "toe_length", "not_on_blob", "covariance", "orientation", "truncated", "height_spread", "suppressed"];

/// The name in [`REJECTIONS`] of a rejection.
#[must_use]
pub fn rejection_name(r: pipeline::hypotheses::Rejection) -> &'static str {
    use pipeline::hypotheses::Rejection as R;
    match r {
        R::Score => "score",
        R::ToeLength => "toe_length",
        R::NotOnBlob => "not_on_blob",
        R::Covariance => "covariance",
        R::Orientation => "orientation",
        R::Truncated => "truncated",
        R::HeightSpread => "height_spread",
        R::Suppressed => "suppressed",
    }
}

/// What one step showed of one spear.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StepChecks {
    /// The base lies on the ground grid.
    pub in_view: bool,
    /// Cameras whose probability ground image is above the threshold at the base.
    pub probability_cameras: u8,
    /// Cameras whose closed mask is on at the base.
    pub mask_cameras: u8,
    /// Cameras with a blob reaching the base.
    pub blob_cameras: u8,
    /// An accepted hypothesis' mean within the match radius.
    pub hypothesis: bool,
    /// A track within the match radius.
    pub track: bool,
    /// A valid track within the match radius.
    pub valid_track: bool,
}

impl StepChecks {
    /// Stages passed in order (0: not in view ... 7: a valid track).
    #[must_use]
    pub fn level(&self) -> usize {
        let passed = [
            self.in_view,
            self.probability_cameras >= 3,
            self.mask_cameras >= 3,
            self.blob_cameras >= 3,
            self.hypothesis,
            self.track,
            self.valid_track,
        ];
        passed.iter().take_while(|&&p| p).count()
    }
}

/// The best of each check over the run, for one spear.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SpearTrace {
    /// Steps with the base on the ground grid.
    pub steps_in_view: u32,
    /// Highest [`StepChecks::level`] of any step.
    pub best_level: usize,
    /// Most cameras above the probability threshold at the base in one step.
    pub probability_cameras: u8,
    /// Most cameras with the closed mask on at the base in one step.
    pub mask_cameras: u8,
    /// Most cameras with a blob reaching the base in one step.
    pub blob_cameras: u8,
    /// Steps with a blob of every camera at the base but no accepted hypothesis within
    /// the match radius, by the rejections of the hypotheses there ([`REJECTIONS`]; a
    /// step counts once per distinct reason).
    pub hypothesis_rejections: BTreeMap<&'static str, u32>,
    /// The height estimate (m) of the valid track nearest the base in the last step
    /// one lay within the match radius: for a spear lost at the `decision`, the height
    /// that kept it out of the window (null when no valid track came near).
    pub valid_track_height_m: Option<f64>,
}

impl SpearTrace {
    /// The reason in most steps of [`SpearTrace::hypothesis_rejections`] (ties: the
    /// first in [`REJECTIONS`]), if any.
    #[must_use]
    pub fn main_rejection(&self) -> Option<&'static str> {
        REJECTIONS.iter().copied().filter(|r| self.hypothesis_rejections.contains_key(r)).fold(None, |best, r| match best {
            Some(b) if self.hypothesis_rejections[b] >= self.hypothesis_rejections[r] => Some(b),
            _ => Some(r),
        })
    }
}

/// The per-step checks of every harvestable spear (kept in the closed loop's
/// perception log).
#[derive(Debug, Clone, Default)]
pub struct StageTrace {
    /// Per bed spear index (harvestable ones only).
    pub spears: BTreeMap<usize, SpearTrace>,
}

fn near(a: [f64; 2], b: [f64; 2], r: f64) -> bool {
    dist(a, b) < r
}

/// Cameras (of `images`) with a pixel at least `on` within `radius_m` of `p` (rig ground
/// frame, m).
fn cameras_on(images: &[image::GrayImage], grid: &GroundGrid, p: [f64; 2], radius_m: f64, on: u8) -> u8 {
    let (col, row) = grid.pixel_from_ground(&nalgebra::Vector2::new(p[0], p[1]));
    let r_px = (radius_m / grid.m_per_px).max(0.0);
    let (c0, c1) = ((col - r_px).floor().max(0.0) as u32, (col + r_px).ceil().max(0.0) as u32);
    let (r0, r1) = ((row - r_px).floor().max(0.0) as u32, (row + r_px).ceil().max(0.0) as u32);
    let mut n = 0;
    for img in images {
        let hit = (r0..=r1.min(img.height().saturating_sub(1))).any(|r| {
            (c0..=c1.min(img.width().saturating_sub(1))).any(|c| {
                let (dc, dr) = (f64::from(c) + 0.5 - col, f64::from(r) + 0.5 - row);
                dc.hypot(dr) <= r_px + 0.5 && img.get_pixel(c, r).0[0] >= on
            })
        });
        n += u8::from(hit);
    }
    n
}

impl StageTrace {
    /// Checks one step: `step` from the pipeline at `rig_x0_m`, the world x of the rig
    /// ground frame's origin by odometry at the step's time (m); `threshold` is the
    /// hypotheses' probability threshold in [0, 1].
    pub fn observe(&mut self, bed: &scenes::Bed, grid: &GroundGrid, step: &StepOutput, rig_x0_m: f64, threshold: f64) {
        let on = (threshold * 255.0).ceil().clamp(1.0, 255.0) as u8;
        for (i, s) in bed.spears.iter().enumerate().filter(|(_, s)| s.harvestable) {
            let p = [f64::from(s.base_m.x) - rig_x0_m, f64::from(s.base_m.y)];
            let (col, row) = grid.pixel_from_ground(&nalgebra::Vector2::new(p[0], p[1]));
            let in_view = (0.0..=f64::from(grid.width_px)).contains(&col) && (0.0..=f64::from(grid.height_px)).contains(&row);
            let trace = self.spears.entry(i).or_default();
            if !in_view {
                continue;
            }
            let mut blob_cams = [false; 3];
            for b in &step.hypotheses.blobs {
                if b.camera < 3 && !blob_cams[b.camera] && b.pixels_m.iter().any(|q| near([q.x, q.y], p, BLOB_REACH_M)) {
                    blob_cams[b.camera] = true;
                }
            }
            let nearest_valid = step
                .tracks
                .iter()
                .filter(|t| t.valid && near([t.state[0], t.state[1]], p, MATCH_RADIUS_M))
                .min_by(|a, b| dist([a.state[0], a.state[1]], p).total_cmp(&dist([b.state[0], b.state[1]], p)));
            let near_base: Vec<&pipeline::hypotheses::Hypothesis> =
                step.hypotheses.hypotheses.iter().filter(|hy| near([hy.mean_m.x, hy.mean_m.y], p, MATCH_RADIUS_M)).collect();
            let checks = StepChecks {
                in_view,
                probability_cameras: cameras_on(&step.ground, grid, p, BASE_PROBE_RADIUS_M, on),
                mask_cameras: cameras_on(&step.hypotheses.masks, grid, p, BASE_PROBE_RADIUS_M, 1),
                blob_cameras: blob_cams.iter().map(|&b| u8::from(b)).sum(),
                hypothesis: near_base.iter().any(|hy| hy.accepted()),
                track: step.tracks.iter().any(|t| near([t.state[0], t.state[1]], p, MATCH_RADIUS_M)),
                valid_track: nearest_valid.is_some(),
            };
            if let Some(t) = nearest_valid {
                trace.valid_track_height_m = Some(t.state[2]);
            }
            trace.steps_in_view += 1;
            trace.best_level = trace.best_level.max(checks.level());
            trace.probability_cameras = trace.probability_cameras.max(checks.probability_cameras);
            trace.mask_cameras = trace.mask_cameras.max(checks.mask_cameras);
            trace.blob_cameras = trace.blob_cameras.max(checks.blob_cameras);
            if checks.level() == 4 {
                let mut reasons: Vec<&'static str> = near_base.iter().filter_map(|hy| hy.rejection.map(rejection_name)).collect();
                if reasons.is_empty() {
                    reasons.push("no_triple");
                }
                reasons.sort_unstable();
                reasons.dedup();
                for r in reasons {
                    *trace.hypothesis_rejections.entry(r).or_default() += 1;
                }
            }
        }
    }
}

/// One missed harvestable spear.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissedSpear {
    /// Index into the bed's spears (report.json `fates`).
    pub spear: usize,
    /// The stage that lost it (module docs).
    pub lost_at: &'static str,
    /// The situations it was in (module docs).
    pub situations: Vec<&'static str>,
    /// Its best checks over the run.
    pub trace: SpearTrace,
}

/// One target matched to no harvestable spear.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FalseTarget {
    /// Index into the run's targets (events.jsonl order).
    pub target: usize,
    /// `unharvestable`, `duplicate`, `offset` or `phantom` (module docs).
    pub kind: &'static str,
    /// Distance to the nearest spear's base, m (null on a bed without spears).
    pub nearest_spear_m: Option<f64>,
}

/// report.json `perception.failures`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PerceptionFailures {
    /// Missed harvestable spears per stage that lost them (every stage listed; the
    /// counts add up to `harvestable - matched`).
    pub missed_by_stage: BTreeMap<&'static str, usize>,
    /// Missed harvestable spears per situation (a spear may be in several).
    pub missed_by_situation: BTreeMap<&'static str, usize>,
    /// False targets per kind (the counts add up to `targets - matched`).
    pub false_by_kind: BTreeMap<&'static str, usize>,
    /// Spears lost at `hypotheses`, by the reason of most of their steps
    /// ([`SpearTrace::main_rejection`]; every reason listed).
    pub hypotheses_lost_by_rejection: BTreeMap<&'static str, usize>,
    /// Each missed spear.
    pub missed: Vec<MissedSpear>,
    /// Each false target.
    pub false_targets: Vec<FalseTarget>,
}

/// The situations of spear `i` of `bed` (module docs); `window_m` is the decision's
/// height window (min, max), `grid_y_m` the ground grid's extent across the bed
/// (min, max), m.
#[must_use]
pub fn situations(bed: &scenes::Bed, i: usize, window_m: (f64, f64), grid_y_m: (f64, f64)) -> Vec<&'static str> {
    let s = &bed.spears[i];
    let base = [f64::from(s.base_m.x), f64::from(s.base_m.y)];
    let h = f64::from(s.height_m);
    let mut out = Vec::new();
    if bed.spears.iter().enumerate().any(|(j, o)| j != i && near(base, [f64::from(o.base_m.x), f64::from(o.base_m.y)], CLUSTER_RADIUS_M)) {
        out.push("cluster");
    }
    if (h - window_m.0).abs() < WINDOW_EDGE_M || (h - window_m.1).abs() < WINDOW_EDGE_M {
        out.push("window_edge");
    }
    if f64::from(s.tilt_rad) > TILTED_RAD {
        out.push("tilted");
    }
    if s.purple > 0.5 {
        out.push("purple");
    }
    if f64::from(s.diameter_m) < THIN_M {
        out.push("thin");
    }
    if base[1] - grid_y_m.0 < BORDER_M || grid_y_m.1 - base[1] < BORDER_M {
        out.push("grid_border");
    }
    out
}

/// The failure analysis of a run: `trace` from the steps, `targets` as scored and
/// `matched` the scoring's target index per bed spear.
#[must_use]
pub fn analyse(
    bed: &scenes::Bed,
    trace: &StageTrace,
    targets: &[Estimate],
    matched: &[Option<usize>],
    window_m: (f64, f64),
    grid: &GroundGrid,
) -> PerceptionFailures {
    let grid_y_m = (grid.y_max_m - f64::from(grid.width_px) * grid.m_per_px, grid.y_max_m);
    let base = |i: usize| [f64::from(bed.spears[i].base_m.x), f64::from(bed.spears[i].base_m.y)];
    let mut missed = Vec::new();
    for (i, s) in bed.spears.iter().enumerate() {
        if !s.harvestable || matched.get(i).is_some_and(Option::is_some) {
            continue;
        }
        let t = trace.spears.get(&i).cloned().unwrap_or_default();
        // Past a valid track: a target near (taken by another spear) or none.
        let level = if t.best_level >= 7 && targets.iter().any(|e| near(e.xy_m, base(i), MATCH_RADIUS_M)) { 8 } else { t.best_level };
        missed.push(MissedSpear {
            spear: i,
            lost_at: STAGES[level.min(STAGES.len() - 1)],
            situations: situations(bed, i, window_m, grid_y_m),
            trace: t,
        });
    }
    let used: Vec<usize> = matched.iter().flatten().copied().collect();
    let mut false_targets = Vec::new();
    for (j, e) in targets.iter().enumerate().filter(|(j, _)| !used.contains(j)) {
        let d: Vec<f64> = (0..bed.spears.len()).map(|i| dist(e.xy_m, base(i))).collect();
        let nearest = d.iter().copied().min_by(f64::total_cmp);
        let within = |harvestable: bool| d.iter().zip(&bed.spears).any(|(&d, s)| d < MATCH_RADIUS_M && s.harvestable == harvestable);
        let kind = if within(false) {
            "unharvestable"
        } else if within(true) {
            "duplicate"
        } else if nearest.is_some_and(|d| d < OFFSET_RADIUS_M) {
            "offset"
        } else {
            "phantom"
        };
        false_targets.push(FalseTarget { target: j, kind, nearest_spear_m: nearest });
    }
    let mut missed_by_stage: BTreeMap<&'static str, usize> = STAGES.iter().map(|&s| (s, 0)).collect();
    let mut missed_by_situation: BTreeMap<&'static str, usize> = SITUATIONS.into_iter().map(|s| (s, 0)).collect();
    for m in &missed {
        *missed_by_stage.entry(m.lost_at).or_default() += 1;
        for s in &m.situations {
            *missed_by_situation.entry(s).or_default() += 1;
        }
    }
    let mut false_by_kind: BTreeMap<&'static str, usize> = FALSE_KINDS.into_iter().map(|s| (s, 0)).collect();
    for f in &false_targets {
        *false_by_kind.entry(f.kind).or_default() += 1;
    }
    let mut hypotheses_lost_by_rejection: BTreeMap<&'static str, usize> = REJECTIONS.into_iter().map(|s| (s, 0)).collect();
    for m in missed.iter().filter(|m| m.lost_at == "hypotheses") {
        *hypotheses_lost_by_rejection.entry(m.trace.main_rejection().unwrap_or("no_triple")).or_default() += 1;
    }
    PerceptionFailures { missed_by_stage, missed_by_situation, false_by_kind, hypotheses_lost_by_rejection, missed, false_targets }
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn the_level_counts_the_stages_passed_in_order() {
        let mut c = StepChecks::default();
        assert_eq!(c.level(), 0);
        c.in_view = true;
        c.probability_cameras = 3;
        c.mask_cameras = 2;
        // A hypothesis without the third mask: the closing lost it first.
        c.hypothesis = true;
        assert_eq!(c.level(), 2);
        c.mask_cameras = 3;
        c.blob_cameras = 3;
        assert_eq!(c.level(), 5);
        c.track = true;
        c.valid_track = true;
        assert_eq!(c.level(), 7);
    }

    /// A step of the pipeline with only `tracks` (id, rig-frame state, valid).
    fn step_with_tracks(tracks: &[(u64, [f64; 3], bool)]) -> StepOutput {
        StepOutput {
            frame: 0,
            t_s: 0.0,
            hypotheses: pipeline::hypotheses::HypothesisOutput::default(),
            motion: pipeline::flow::GroundMotion {
                displacement_m: [0.0; 2],
                variance_m2: [0.0; 2],
                tracked_points: 0,
                seeded_points: 0,
                measured: false,
            },
            tracks: tracks
                .iter()
                .map(|&(id, state, valid)| pipeline::TrackReport {
                    record: pipeline::track_report::TrackRecord { track_id: id, length: 3, state, covariance: [[0.0; 3]; 3] },
                    valid,
                    in_view: true,
                    targeted: false,
                })
                .collect(),
            new_targets: Vec::new(),
            associations: Vec::new(),
            timings: pipeline::StageTimings::default(),
            ground: Vec::new(),
            head_ground: Vec::new(),
            colour_models: Vec::new(),
        }
    }

    #[test]
    fn the_trace_keeps_the_height_of_the_last_valid_track_nearest_the_base() {
        let bed = scenes::generate(&scenes::BedParams { length_m: 8.0, ..scenes::BedParams::default() }, 5).expect("bed");
        let grid = GroundGrid::new(&pipeline::PipelineConfig::default().ground).expect("grid");
        let i = isolated(&bed, true)[0];
        let (bx, by) = (f64::from(bed.spears[i].base_m.x), f64::from(bed.spears[i].base_m.y));
        // The rig frame puts the base mid-grid: x_rig = x_world - rig_x0.
        let rig_x0 = bx - (grid.x_max_m - 0.5 * f64::from(grid.height_px) * grid.m_per_px);
        let (x, y) = (bx - rig_x0, by);
        let mut trace = StageTrace::default();
        // No valid track near yet: an invalid one at the base does not count.
        trace.observe(&bed, &grid, &step_with_tracks(&[(1, [x, y, 0.30], false)]), rig_x0, 0.3);
        assert_eq!(trace.spears[&i].valid_track_height_m, None);
        // Two valid tracks within the match radius: the nearer one's height.
        let two = [(2, [x + 0.006, y, 0.21], true), (3, [x, y + 0.002, 0.262], true), (4, [x + 0.5, y, 0.23], true)];
        trace.observe(&bed, &grid, &step_with_tracks(&two), rig_x0, 0.3);
        assert_eq!(trace.spears[&i].valid_track_height_m, Some(0.262));
        // A later step with no valid track near keeps it; one with a track near updates it.
        trace.observe(&bed, &grid, &step_with_tracks(&[(4, [x + 0.5, y, 0.23], true)]), rig_x0, 0.3);
        assert_eq!(trace.spears[&i].valid_track_height_m, Some(0.262));
        trace.observe(&bed, &grid, &step_with_tracks(&[(3, [x, y + 0.001, 0.255], true)]), rig_x0, 0.3);
        assert_eq!(trace.spears[&i].valid_track_height_m, Some(0.255));
    }

    /// Spears of `bed` with no other spear's base within 50 mm.
    fn isolated(bed: &scenes::Bed, harvestable: bool) -> Vec<usize> {
        let xy = |i: usize| [f64::from(bed.spears[i].base_m.x), f64::from(bed.spears[i].base_m.y)];
        (0..bed.spears.len())
            .filter(|&i| bed.spears[i].harvestable == harvestable)
            .filter(|&i| (0..bed.spears.len()).all(|j| j == i || !near(xy(i), xy(j), 0.05)))
            .collect()
    }

    #[test]
    fn missed_spears_and_false_targets_are_classified_against_the_bed() {
        let bed = scenes::generate(&scenes::BedParams { length_m: 8.0, ..scenes::BedParams::default() }, 5).expect("bed");
        let grid = GroundGrid::new(&pipeline::PipelineConfig::default().ground).expect("grid");
        let h = isolated(&bed, true);
        let u = isolated(&bed, false);
        assert!(h.len() >= 4 && !u.is_empty(), "bed needs isolated spears: {} harvestable, {} not", h.len(), u.len());
        let at = |i: usize, dx: f64| Estimate {
            xy_m: [f64::from(bed.spears[i].base_m.x) + dx, f64::from(bed.spears[i].base_m.y)],
            height_m: 0.22,
        };
        // Targets: h[0] found; a second target on h[0] (duplicate); one on an
        // unharvestable spear; one 25 mm off h[1] (offset); one far from everything.
        let targets =
            vec![at(h[0], 0.001), at(h[0], 0.004), at(u[0], 0.0), at(h[1], 0.025), Estimate { xy_m: [-3.0, 0.0], height_m: 0.22 }];
        let (report, matched) = crate::perception_score::score("pipeline", &bed, &targets, &[], &[]);
        assert_eq!((report.matched, matched[h[0]]), (1, Some(0)));
        let mut trace = StageTrace::default();
        trace.spears.insert(
            h[1],
            SpearTrace {
                steps_in_view: 10,
                best_level: 3,
                probability_cameras: 3,
                mask_cameras: 3,
                blob_cameras: 2,
                ..SpearTrace::default()
            },
        );
        trace.spears.insert(
            h[2],
            SpearTrace {
                steps_in_view: 10,
                best_level: 7,
                probability_cameras: 3,
                mask_cameras: 3,
                blob_cameras: 3,
                ..SpearTrace::default()
            },
        );
        // Lost at the hypotheses: rejected for its toes in 5 steps, its score in 3.
        let rejected = SpearTrace {
            steps_in_view: 10,
            best_level: 4,
            hypothesis_rejections: [("truncated", 5), ("score", 3)].into_iter().collect(),
            ..SpearTrace::default()
        };
        trace.spears.insert(h[3], rejected);
        let f = analyse(&bed, &trace, &targets, &matched, (0.20, 0.25), &grid);
        // The counts add up to the scores'.
        assert_eq!(f.missed.len(), report.harvestable - report.matched);
        assert_eq!(f.false_targets.len(), report.targets - report.matched);
        assert_eq!(f.missed_by_stage.values().sum::<usize>(), f.missed.len());
        assert_eq!(f.false_by_kind.values().sum::<usize>(), f.false_targets.len());
        let lost = |i: usize| f.missed.iter().find(|m| m.spear == i).map(|m| m.lost_at);
        assert_eq!(lost(h[1]), Some("blobs"));
        assert_eq!(lost(h[2]), Some("decision"));
        assert_eq!(lost(h[3]), Some("hypotheses"));
        assert_eq!(f.hypotheses_lost_by_rejection["truncated"], 1);
        assert_eq!(f.hypotheses_lost_by_rejection.values().sum::<usize>(), 1);
        // A spear never traced was never in view.
        assert!(h.len() >= 5, "bed needs five isolated harvestable spears");
        assert_eq!(lost(h[4]), Some("never_in_view"));
        let kind = |j: usize| f.false_targets.iter().find(|t| t.target == j).map(|t| t.kind);
        assert_eq!([kind(1), kind(2), kind(3), kind(4)], [Some("duplicate"), Some("unharvestable"), Some("offset"), Some("phantom")]);
        // A valid track with a target near that a closer spear took: lost at matching.
        let mut trace = StageTrace::default();
        trace.spears.insert(h[1], SpearTrace { best_level: 7, ..SpearTrace::default() });
        let close = vec![at(h[1], 0.012)];
        let f = analyse(&bed, &trace, &close, &vec![None; bed.spears.len()], (0.20, 0.25), &grid);
        assert_eq!(f.missed.iter().find(|m| m.spear == h[1]).map(|m| m.lost_at), Some("matching"));
    }

    #[test]
    fn situations_follow_the_spear() {
        let bed = scenes::generate(&scenes::BedParams { length_m: 3.0, ..scenes::BedParams::default() }, 5).expect("bed");
        for i in 0..bed.spears.len() {
            let s = &bed.spears[i];
            let got = situations(&bed, i, (0.20, 0.25), (-0.5, 0.5));
            assert_eq!(got.contains(&"thin"), f64::from(s.diameter_m) < THIN_M);
            assert_eq!(
                got.contains(&"window_edge"),
                (f64::from(s.height_m) - 0.20).abs() < 0.005 || (f64::from(s.height_m) - 0.25).abs() < 0.005
            );
            let nearest = bed
                .spears
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, o)| (f64::from(o.base_m.x) - f64::from(s.base_m.x)).hypot(f64::from(o.base_m.y) - f64::from(s.base_m.y)))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(got.contains(&"cluster"), nearest < CLUSTER_RADIUS_M, "spear {i}: nearest {nearest}");
        }
    }
}
