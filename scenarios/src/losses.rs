//! Why harvest was lost (docs/design.md §6.2): every harvestable spear that did not end
//! in a tray undamaged gets one loss cause, and every damaged non-target spear the swing
//! that hit it.
//!
//! The causes are tried in a fixed order and the first that applies is the spear's:
//!
//! | cause | the spear ... |
//! |---|---|
//! | `not_detected` | was matched by no valid track (nor by a target) within 15 mm |
//! | `height_rejected` | was tracked, never targeted, and its track's height lies outside the harvest window |
//! | `not_targeted_other` | was tracked with a height in the window but never targeted |
//! | `out_of_reach` | was targeted, but its cut point never enters the robot's working circle |
//! | `deadline_passed` | was targeted, and left the working circle before the robot got to it |
//! | `cut_failed` | was swung at, and that swing did not sever and catch it |
//! | `thrown_off_tray` | was severed and caught by its own swing, and landed on the bed |
//! | `damaged` | ended in a tray, damaged (bent, bruised, or too fast into the water) |
//! | `knocked_by_neighbour` | was targeted and never swung at nor given up: a swing aimed at another spear severed it first (the scheduler drops such targets) |
//!
//! The counts add up to `harvestable - harvested`. The scheduler reports each target it
//! gives up as a `miss` event with its reason; the swings, cuts and contacts come from
//! `events.jsonl` as well, and a target's spear from the runner's association (the
//! spear base within 15 mm of the target's cut point).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use sim::event::{Event, ToolPart};
use sim::outcome::Fate;
use sim::runner::RunOutcome;
use sim::scheduler::MissReason;

use crate::perception_score::{Estimate, MATCH_RADIUS_M, match_estimates};

/// One loss cause, in the order the causes are tried.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// No valid track (or target) matched the spear.
    NotDetected,
    /// Tracked, but its estimated height put it outside the harvest window.
    HeightRejected,
    /// Tracked with a height in the window, yet never targeted.
    NotTargetedOther,
    /// Targeted, but its cut point never enters the workspace.
    OutOfReach,
    /// Targeted, and the robot could not get to it in time.
    DeadlinePassed,
    /// Its own swing reached it standing and did not sever it.
    CutFailed,
    /// Cut and caught by its own swing, landed on the bed.
    ThrownOffTray,
    /// In a tray, damaged.
    Damaged,
    /// Hit while another spear was cut.
    KnockedByNeighbour,
}

/// `harvest.losses`: the number of lost harvestable spears per first cause, in the
/// fixed order of [`Loss`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Losses {
    /// No valid track matched it.
    pub not_detected: usize,
    /// Tracked, height outside the window.
    pub height_rejected: usize,
    /// Tracked, not targeted for another reason.
    pub not_targeted_other: usize,
    /// Targeted, cut point never in the workspace.
    pub out_of_reach: usize,
    /// Targeted, the robot could not get to it in time.
    pub deadline_passed: usize,
    /// Its own swing did not sever it.
    pub cut_failed: usize,
    /// Cut and caught, landed on the bed.
    pub thrown_off_tray: usize,
    /// In a tray, damaged.
    pub damaged: usize,
    /// Hit while another spear was cut.
    pub knocked_by_neighbour: usize,
}

impl Losses {
    /// Counts one lost spear.
    pub fn add(&mut self, loss: Loss) {
        *self.slot(loss) += 1;
    }

    /// Adds another breakdown (pooling runs).
    pub fn merge(&mut self, other: &Self) {
        for (loss, n) in other.counts() {
            *self.slot(loss) += n;
        }
    }

    /// Every cause with its count, in the fixed order.
    #[must_use]
    pub fn counts(&self) -> [(Loss, usize); 9] {
        [
            (Loss::NotDetected, self.not_detected),
            (Loss::HeightRejected, self.height_rejected),
            (Loss::NotTargetedOther, self.not_targeted_other),
            (Loss::OutOfReach, self.out_of_reach),
            (Loss::DeadlinePassed, self.deadline_passed),
            (Loss::CutFailed, self.cut_failed),
            (Loss::ThrownOffTray, self.thrown_off_tray),
            (Loss::Damaged, self.damaged),
            (Loss::KnockedByNeighbour, self.knocked_by_neighbour),
        ]
    }

    /// All lost spears.
    #[must_use]
    pub fn total(&self) -> usize {
        self.counts().iter().map(|c| c.1).sum()
    }

    /// The `n` largest causes with a non-zero count, largest first (ties in the fixed
    /// order).
    #[must_use]
    pub fn largest(&self, n: usize) -> Vec<(Loss, usize)> {
        let mut c: Vec<(Loss, usize)> = self.counts().into_iter().filter(|c| c.1 > 0).collect();
        c.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        c.truncate(n);
        c
    }

    fn slot(&mut self, loss: Loss) -> &mut usize {
        match loss {
            Loss::NotDetected => &mut self.not_detected,
            Loss::HeightRejected => &mut self.height_rejected,
            Loss::NotTargetedOther => &mut self.not_targeted_other,
            Loss::OutOfReach => &mut self.out_of_reach,
            Loss::DeadlinePassed => &mut self.deadline_passed,
            Loss::CutFailed => &mut self.cut_failed,
            Loss::ThrownOffTray => &mut self.thrown_off_tray,
            Loss::Damaged => &mut self.damaged,
            Loss::KnockedByNeighbour => &mut self.knocked_by_neighbour,
        }
    }
}

impl Loss {
    /// The key in report.json.
    #[must_use]
    pub fn key(self) -> &'static str {
        match self {
            Self::NotDetected => "not_detected",
            Self::HeightRejected => "height_rejected",
            Self::NotTargetedOther => "not_targeted_other",
            Self::OutOfReach => "out_of_reach",
            Self::DeadlinePassed => "deadline_passed",
            Self::CutFailed => "cut_failed",
            Self::ThrownOffTray => "thrown_off_tray",
            Self::Damaged => "damaged",
            Self::KnockedByNeighbour => "knocked_by_neighbour",
        }
    }
}

/// What a spear went through, as the classifier needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpearRecord {
    /// Spear id.
    pub id: u32,
    /// Ground truth: harvestable.
    pub harvestable: bool,
    /// Where it ended.
    pub fate: Fate,
    /// Damaged.
    pub damaged: bool,
    /// Some target of the source was associated with it.
    pub targeted: bool,
    /// A valid track (or a target) matched it within the match radius.
    pub tracked: bool,
    /// Height estimate of the matched track, m.
    pub track_height_m: Option<f64>,
}

/// What happened to a non-target spear that was hit: which swing, and with what effect.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CollateralHit {
    /// The spear hit.
    pub spear_id: u32,
    /// Time of the first contact, s.
    pub t_s: f64,
    /// Target id of the swing in progress (null: no swing was in progress).
    pub swing_target_id: Option<u32>,
    /// The spear that swing was aimed at (null: not a spear of the bed, or no swing).
    pub swing_spear_id: Option<u32>,
    /// What touched it first (`blade` or `glove`; null when severed without a recorded
    /// contact).
    pub tool: Option<ToolPart>,
    /// `severed`, `bent` or `touched`.
    pub effect: String,
}

/// `harvest.collateral`: the non-target spears and what hit them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Collateral {
    /// Spears that were no target.
    pub non_target: usize,
    /// Of those, the ones touched, cut or damaged (the collateral damage rate's numerator).
    pub damaged: usize,
    /// Severed, bent and merely touched.
    pub severed: usize,
    /// Bent by a slow blade (still standing).
    pub bent: usize,
    /// Touched only.
    pub touched: usize,
    /// Every damaged non-target spear, in the bed's order.
    pub hits: Vec<CollateralHit>,
}

/// A swing as the events record it.
#[derive(Debug, Clone, Copy)]
struct SwingSpan {
    start_s: f64,
    release_s: f64,
    target_id: u32,
}

/// The classifier's view of a run's events.
struct Timeline {
    swings: Vec<SwingSpan>,
    /// Per spear id: time of the first contact (any tool), and the tool.
    first_contact: BTreeMap<u32, (f64, ToolPart)>,
    /// Per spear id: (time, caught) of its severing cut.
    cut: BTreeMap<u32, (f64, bool)>,
    /// Per spear id: time of the first bending blade contact.
    bent: BTreeMap<u32, f64>,
    /// Per target id: the scheduler's reason for giving it up.
    missed: BTreeMap<u32, MissReason>,
}

impl Timeline {
    fn new(events: &[Event]) -> Self {
        let mut t = Self {
            swings: Vec::new(),
            first_contact: BTreeMap::new(),
            cut: BTreeMap::new(),
            bent: BTreeMap::new(),
            missed: BTreeMap::new(),
        };
        for e in events {
            match *e {
                Event::Swing { t_s, target_id, release_s, .. } => t.swings.push(SwingSpan { start_s: t_s, release_s, target_id }),
                Event::Contact { t_s, spear_id, tool } => {
                    t.first_contact.entry(spear_id).or_insert((t_s, tool));
                }
                Event::Cut { t_s, spear_id, caught, .. } => {
                    t.cut.entry(spear_id).or_insert((t_s, caught));
                }
                Event::Damage { t_s, spear_id, .. } => {
                    t.bent.entry(spear_id).or_insert(t_s);
                }
                Event::Miss { target_id, reason, .. } => {
                    t.missed.entry(target_id).or_insert(reason);
                }
                _ => {}
            }
        }
        t.swings.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        t
    }

    /// The swing in progress at `t_s`: the last one decided at or before it, unless it
    /// had released more than `RELEASE_SLACK_S` before.
    fn swing_at(&self, t_s: f64) -> Option<SwingSpan> {
        /// The tool is still moving out of its throw for a moment after the release, s.
        const RELEASE_SLACK_S: f64 = 0.25;
        self.swings.iter().rev().find(|s| s.start_s <= t_s).filter(|s| t_s <= s.release_s + RELEASE_SLACK_S).copied()
    }

    /// The earliest time anything hit the spear (contact, cut or bend).
    fn first_hit_s(&self, id: u32) -> Option<f64> {
        [self.first_contact.get(&id).map(|c| c.0), self.cut.get(&id).map(|c| c.0), self.bent.get(&id).copied()]
            .into_iter()
            .flatten()
            .min_by(f64::total_cmp)
    }
}

/// Classifies every lost harvestable spear (see the module docs). `target_spears` maps
/// a target id to the id of the spear it was associated with; `window_m` is the
/// decision's harvest window (min, max height, m).
#[must_use]
pub fn classify(
    spears: &[SpearRecord],
    events: &[Event],
    target_spears: &BTreeMap<u32, u32>,
    window_m: (f64, f64),
) -> (Vec<Option<Loss>>, Losses) {
    classify_on(spears, &Timeline::new(events), target_spears, window_m)
}

/// [`classify`] over a timeline already read from the events.
fn classify_on(
    spears: &[SpearRecord],
    tl: &Timeline,
    target_spears: &BTreeMap<u32, u32>,
    window_m: (f64, f64),
) -> (Vec<Option<Loss>>, Losses) {
    let mut targets_of: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for (&t, &s) in target_spears {
        targets_of.entry(s).or_default().push(t);
    }
    let mut losses = Losses::default();
    let mut per_spear = Vec::with_capacity(spears.len());
    for s in spears {
        let loss = (s.harvestable && (s.fate != Fate::InTray || s.damaged)).then(|| {
            let targets = targets_of.get(&s.id).map_or(&[][..], Vec::as_slice);
            classify_one(s, targets, tl, window_m)
        });
        if let Some(l) = loss {
            losses.add(l);
        }
        per_spear.push(loss);
    }
    (per_spear, losses)
}

fn classify_one(s: &SpearRecord, targets: &[u32], tl: &Timeline, window_m: (f64, f64)) -> Loss {
    if !s.targeted && targets.is_empty() {
        if !s.tracked {
            return Loss::NotDetected;
        }
        return match s.track_height_m {
            Some(h) if !(h > window_m.0 && h < window_m.1) => Loss::HeightRejected,
            _ => Loss::NotTargetedOther,
        };
    }
    let Some(own) = tl.swings.iter().find(|w| targets.contains(&w.target_id)) else {
        // Never swung at: given up by the scheduler, or dropped because another swing
        // severed it first.
        return match targets.iter().find_map(|t| tl.missed.get(t)) {
            Some(MissReason::OutOfReach) => Loss::OutOfReach,
            Some(MissReason::DeadlinePassed) => Loss::DeadlinePassed,
            None => Loss::KnockedByNeighbour,
        };
    };
    match tl.cut.get(&s.id) {
        Some(&(t, true)) if t >= own.start_s => {
            if s.fate == Fate::InTray {
                Loss::Damaged
            } else {
                Loss::ThrownOffTray
            }
        }
        _ => Loss::CutFailed,
    }
}

/// The collateral breakdown of the non-target spears (`targeted == false`): each one
/// touched, cut or damaged, with the swing in progress at its first hit.
#[must_use]
pub fn collateral(spears: &[SpearRecord], touched: &[bool], events: &[Event], target_spears: &BTreeMap<u32, u32>) -> Collateral {
    collateral_on(spears, touched, &Timeline::new(events), target_spears)
}

/// [`collateral`] over a timeline already read from the events.
fn collateral_on(spears: &[SpearRecord], touched: &[bool], tl: &Timeline, target_spears: &BTreeMap<u32, u32>) -> Collateral {
    let mut c = Collateral { non_target: 0, damaged: 0, severed: 0, bent: 0, touched: 0, hits: Vec::new() };
    for (s, &touch) in spears.iter().zip(touched) {
        if s.targeted {
            continue;
        }
        c.non_target += 1;
        let severed = s.fate != Fate::Standing;
        if !(touch || severed || s.damaged) {
            continue;
        }
        c.damaged += 1;
        let effect = if severed {
            c.severed += 1;
            "severed"
        } else if s.damaged {
            c.bent += 1;
            "bent"
        } else {
            c.touched += 1;
            "touched"
        };
        let t_s = tl.first_hit_s(s.id).unwrap_or(f64::NAN);
        let swing = t_s.is_finite().then(|| tl.swing_at(t_s)).flatten();
        c.hits.push(CollateralHit {
            spear_id: s.id,
            t_s: if t_s.is_finite() { t_s } else { 0.0 },
            swing_target_id: swing.map(|w| w.target_id),
            swing_spear_id: swing.and_then(|w| target_spears.get(&w.target_id).copied()),
            tool: tl.first_contact.get(&s.id).map(|c| c.1),
            effect: effect.into(),
        });
    }
    c
}

/// A run's losses and collateral, with each spear's loss (in the bed's order).
#[derive(Debug, Clone, PartialEq)]
pub struct Breakdown {
    /// Per spear of the bed: its loss cause (`None`: harvested, or not harvestable).
    pub per_spear: Vec<Option<Loss>>,
    /// The counts per cause.
    pub losses: Losses,
    /// The non-target spears that were hit.
    pub collateral: Collateral,
}

/// The loss breakdown of a run: `tracks` are the source's valid tracks (empty for the
/// oracle), matched one to one to the harvestable spears within the perception match
/// radius; `window_m` the decision's harvest window (min, max height, m).
#[must_use]
pub fn breakdown(bed: &scenes::Bed, outcome: &RunOutcome, tracks: &[Estimate], window_m: (f64, f64)) -> Breakdown {
    let harvestable: Vec<usize> = (0..bed.spears.len()).filter(|&i| bed.spears[i].harvestable).collect();
    let bases: Vec<[f64; 2]> =
        harvestable.iter().map(|&i| [f64::from(bed.spears[i].base_m.x), f64::from(bed.spears[i].base_m.y)]).collect();
    let mut track_of = vec![None; bed.spears.len()];
    for (k, j) in match_estimates(&bases, tracks, MATCH_RADIUS_M).into_iter().enumerate() {
        track_of[harvestable[k]] = j;
    }
    let records: Vec<SpearRecord> = outcome
        .spears
        .iter()
        .zip(&track_of)
        .map(|(o, t)| SpearRecord {
            id: o.id,
            harvestable: o.harvestable,
            fate: o.fate,
            damaged: o.damaged,
            targeted: o.targeted,
            tracked: t.is_some(),
            track_height_m: t.map(|j| tracks[j].height_m),
        })
        .collect();
    // The events are read into one timeline for both breakdowns.
    let timeline = Timeline::new(&outcome.events);
    let (per_spear, losses) = classify_on(&records, &timeline, &outcome.target_spears, window_m);
    let touched: Vec<bool> = outcome.spears.iter().map(|o| o.collateral_contact).collect();
    let collateral = collateral_on(&records, &touched, &timeline, &outcome.target_spears);
    Breakdown { per_spear, losses, collateral }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spear(id: u32, harvestable: bool, fate: Fate, damaged: bool, targeted: bool, track_height_m: Option<f64>) -> SpearRecord {
        SpearRecord { id, harvestable, fate, damaged, targeted, tracked: track_height_m.is_some(), track_height_m }
    }

    fn swing(t_s: f64, target_id: u32) -> Event {
        Event::Swing { t_s, target_id, side: 1.0, cut_s: t_s + 0.1, release_s: t_s + 0.3, predicted_contacts: 0, robot: 0 }
    }

    fn cut(t_s: f64, spear_id: u32, caught: bool) -> Event {
        Event::Cut { t_s, spear_id, caught, height_m: 0.02, blade_speed_m_per_s: 3.0, robot: 0 }
    }

    /// One spear per cause, built by hand, each classified as its story says.
    #[test]
    fn every_cause_is_found_and_the_counts_add_up() {
        let spears = [
            spear(1, true, Fate::Standing, false, false, None),
            spear(2, true, Fate::Standing, false, false, Some(0.27)),
            spear(3, true, Fate::Standing, false, false, Some(0.22)),
            spear(4, true, Fate::Standing, false, true, Some(0.22)),
            spear(5, true, Fate::Standing, false, true, Some(0.22)),
            spear(6, true, Fate::Standing, false, true, Some(0.22)),
            spear(7, true, Fate::OnBed, false, true, Some(0.22)),
            spear(8, true, Fate::InTray, true, true, Some(0.22)),
            spear(9, true, Fate::OnBed, false, true, Some(0.22)),
            spear(10, true, Fate::InTray, false, true, Some(0.22)),
            spear(11, false, Fate::Standing, false, false, None),
            spear(12, false, Fate::OnBed, false, false, None),
        ];
        let targets: BTreeMap<u32, u32> = [(40, 4), (50, 5), (60, 6), (70, 7), (80, 8), (90, 9), (100, 10)].into_iter().collect();
        let events = vec![
            Event::Miss { t_s: 0.5, target_id: 40, reason: MissReason::OutOfReach },
            Event::Miss { t_s: 0.6, target_id: 50, reason: MissReason::DeadlinePassed },
            swing(1.0, 60),
            Event::Contact { t_s: 1.1, spear_id: 11, tool: ToolPart::Glove },
            swing(2.0, 70),
            cut(2.1, 7, true),
            // Spear 9 severed (not caught) while the robot cut spear 7: its target is
            // dropped without a miss.
            cut(2.12, 9, false),
            swing(3.0, 80),
            cut(3.1, 8, true),
            swing(4.0, 100),
            cut(4.1, 10, true),
            // A non-target severed during spear 10's swing.
            cut(4.15, 12, false),
        ];
        let (per, losses) = classify(&spears, &events, &targets, (0.20, 0.25));
        use Loss::*;
        let expected = [
            Some(NotDetected),
            Some(HeightRejected),
            Some(NotTargetedOther),
            Some(OutOfReach),
            Some(DeadlinePassed),
            Some(CutFailed),
            Some(ThrownOffTray),
            Some(Damaged),
            Some(KnockedByNeighbour),
            None,
            None,
            None,
        ];
        assert_eq!(per, expected);
        assert_eq!(losses.total(), 9);
        assert!(losses.counts().iter().all(|c| c.1 == 1), "{losses:?}");
        assert_eq!(losses.largest(2), vec![(NotDetected, 1), (HeightRejected, 1)]);

        let touched: Vec<bool> = spears.iter().map(|s| s.id == 11).collect();
        let c = collateral(&spears, &touched, &events, &targets);
        // Non-targets: 1, 2, 3, 11, 12; hit: 11 (touched in spear 6's swing), 12
        // (severed in spear 10's).
        assert_eq!((c.non_target, c.damaged, c.severed, c.bent, c.touched), (5, 2, 1, 0, 1));
        assert_eq!(c.hits[0].swing_spear_id, Some(6));
        assert_eq!(c.hits[0].tool, Some(ToolPart::Glove));
        assert_eq!((c.hits[1].swing_spear_id, c.hits[1].effect.as_str()), (Some(10), "severed"));
    }

    #[test]
    fn merged_losses_add_and_serialise_in_the_fixed_order() {
        let mut a = Losses::default();
        a.add(Loss::DeadlinePassed);
        a.add(Loss::DeadlinePassed);
        let mut b = Losses::default();
        b.add(Loss::NotDetected);
        a.merge(&b);
        assert_eq!((a.deadline_passed, a.not_detected, a.total()), (2, 1, 3));
        assert_eq!(a.largest(1), vec![(Loss::DeadlinePassed, 2)]);
        let json = serde_json::to_string(&a).unwrap_or_default();
        let keys: Vec<usize> = Losses::default().counts().iter().map(|(l, _)| json.find(l.key()).unwrap_or(usize::MAX)).collect();
        assert!(keys.windows(2).all(|w| w[0] < w[1]), "{json}");
    }
}
