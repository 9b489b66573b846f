//! A neighbour 30 mm from the target is either left untouched, or its contact is
//! recorded (and counted as collateral damage).
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;

use sim::event::Event;
use sim::outcome::Fate;

fn check(dx: f32, dy: f32, neighbour_height_m: f32) {
    let mut bed = common::empty_bed();
    bed.spears.push(common::spear(&bed, 1, 1.5, 0.05, 0.22, true));
    bed.spears.push(common::spear(&bed, 2, 1.5 + dx, 0.05 + dy, neighbour_height_m, false));
    let out = common::run_oracle(&bed, 1.0);
    let (target, n) = (&out.spears[0], &out.spears[1]);
    assert_eq!(target.fate, Fate::InTray, "{target:?}");
    let recorded = out.events.iter().any(|e| matches!(e, Event::Contact { spear_id: 2, .. }));
    let disturbed = n.fate != Fate::Standing || n.damaged;
    // Anything that happened to it is recorded ...
    assert!(!disturbed || (recorded && n.collateral_contact), "{n:?} {:?}", out.events);
    assert_eq!(recorded, n.collateral_contact);
    // ... and with a free side to swing through, the planner leaves it alone.
    assert!(!n.collateral_contact, "{n:?} {:?}", out.events);
    assert_eq!(out.scores.collateral_damage_rate, 0.0);
}

#[test]
fn a_neighbour_30_mm_along_the_row_is_untouched() {
    check(0.03, 0.0, 0.15);
}

#[test]
fn a_neighbour_30_mm_across_the_row_is_untouched() {
    check(0.0, 0.03, 0.15);
}

#[test]
fn a_contact_is_recorded_when_the_neighbour_stands_in_the_blades_way() {
    // Ring the target with neighbours 30 mm away: every swing direction touches one.
    let mut bed = common::empty_bed();
    bed.spears.push(common::spear(&bed, 1, 1.5, 0.05, 0.22, true));
    for k in 0..8 {
        let a = k as f32 * std::f32::consts::FRAC_PI_4;
        bed.spears.push(common::spear(&bed, 2 + k, 1.5 + 0.03 * a.cos(), 0.05 + 0.03 * a.sin(), 0.15, false));
    }
    let out = common::run_oracle(&bed, 1.0);
    let touched: Vec<u32> = out.spears.iter().filter(|s| s.collateral_contact).map(|s| s.id).collect();
    assert!(!touched.is_empty(), "{:?}", out.events);
    for s in out.spears.iter().skip(1) {
        let recorded = out.events.iter().any(|e| matches!(e, Event::Contact { spear_id, .. } if *spear_id == s.id));
        assert_eq!(recorded, s.collateral_contact, "{s:?}");
        if s.fate != Fate::Standing || s.damaged {
            assert!(s.collateral_contact, "{s:?}");
        }
    }
    assert!((out.scores.collateral_damage_rate - touched.len() as f64 / 8.0).abs() < 1e-12);
}
