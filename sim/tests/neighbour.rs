//! A neighbour 30 mm from the target is either left untouched, or its contact is
//! recorded (and counted as collateral damage).
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;

use sim::event::Event;
use sim::outcome::Fate;
use sim::robot_params::RobotParams;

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

fn ringed_bed() -> scenes::Bed {
    // The target ringed by neighbours 30 mm away: every swing direction touches one.
    let mut bed = common::empty_bed();
    bed.spears.push(common::spear(&bed, 1, 1.5, 0.05, 0.22, true));
    for k in 0..8 {
        let a = k as f32 * std::f32::consts::FRAC_PI_4;
        bed.spears.push(common::spear(&bed, 2 + k, 1.5 + 0.03 * a.cos(), 0.05 + 0.03 * a.sin(), 0.15, false));
    }
    bed
}

#[test]
fn a_contact_is_recorded_when_the_neighbour_stands_in_the_blades_way() {
    // A robot told to cut whatever it touches.
    let mut robot = RobotParams::default();
    robot.swing.max_predicted_contacts = usize::MAX;
    let out = common::run_oracle_with(&ringed_bed(), 1.0, &robot);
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

#[test]
fn by_default_a_target_that_cannot_be_cut_cleanly_is_left_standing() {
    let out = common::run_oracle(&ringed_bed(), 1.0);
    assert!(out.spears.iter().all(|s| s.fate == Fate::Standing && !s.collateral_contact), "{:?}", out.events);
    assert!(out.events.iter().any(|e| matches!(e, Event::Miss { target_id: 1, .. })), "{:?}", out.events);
    assert_eq!(out.scores.collateral_damage_rate, 0.0);
    assert_eq!(out.scores.success_rate, 0.0);
}
