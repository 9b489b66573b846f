//! One spear with a perfect target: cut 2 cm above the ground at cutting speed, carried
//! on, released on the analytic ballistic arc, and confirmed by the physics in a tray.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;

use sim::event::Event;
use sim::outcome::Fate;

#[test]
fn one_spear_with_a_perfect_target_lands_in_a_tray() {
    let mut bed = common::empty_bed();
    bed.spears.push(common::spear(&bed, 1, 1.5, 0.1, 0.22, true));
    let out = common::run_oracle(&bed, 1.0);
    let s = &out.spears[0];
    assert_eq!(s.fate, Fate::InTray, "{s:?}");
    let h = s.cut_height_m.expect("cut");
    assert!((h - 0.02).abs() <= 0.005, "cut height {h}");
    let v = s.blade_speed_m_per_s.expect("blade speed");
    assert!(v >= sim::robot_params::CutParams::default().speed_threshold_m_per_s, "{v}");
    assert!(!s.damaged && !s.tool_soil_contact, "{s:?}");
    assert_eq!(out.scores.success_rate, 1.0);
    assert_eq!(out.scores.harvested, 1);
}

#[test]
fn analytic_landing_point_matches_the_physics_within_2_cm() {
    let mut bed = common::empty_bed();
    // Both trays: a spear on each side of the bed, far apart.
    bed.spears.push(common::spear(&bed, 1, 1.2, 0.3, 0.23, true));
    bed.spears.push(common::spear(&bed, 2, 1.9, -0.35, 0.21, true));
    let out = common::run_oracle(&bed, 1.0);
    let mut checked = 0;
    for e in &out.events {
        let Event::Release { spear_id, predicted_landing_m, .. } = e else { continue };
        let landed = out.events.iter().find_map(|l| match l {
            Event::Landing { spear_id: id, position_m, in_tray: true, .. } if id == spear_id => Some(*position_m),
            _ => None,
        });
        let p = landed.unwrap_or_else(|| panic!("spear {spear_id} did not land in a tray: {:?}", out.events));
        let dx = p[0] - predicted_landing_m[0];
        let dy = p[1] - predicted_landing_m[1];
        let err = dx.hypot(dy);
        assert!(err < 0.02, "spear {spear_id}: physics {p:?} vs analytic {predicted_landing_m:?} ({err} m)");
        checked += 1;
    }
    assert_eq!(checked, 2, "{:?}", out.events);
}
