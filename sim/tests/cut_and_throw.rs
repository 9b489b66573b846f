//! One spear, a perfect target: it is cut 2 cm above the ground and lands in a tray.
mod common;

use sim::event::Event;
use sim::outcome::Fate;

#[test]
fn one_spear_with_a_perfect_target_lands_in_a_tray() {
    let mut bed = common::empty_bed();
    bed.spears.push(common::spear(&bed, 1, 1.5, 0.1, 0.22, true));
    let out = common::run_oracle(&bed, 1.0);
    for e in &out.events {
        eprintln!("{}", serde_json::to_string(e).unwrap());
    }
    let s = &out.spears[0];
    eprintln!("{s:?}");
    assert_eq!(s.fate, Fate::InTray, "{s:?}");
    let h = s.cut_height_m.expect("cut");
    assert!((h - 0.02).abs() <= 0.005, "cut height {h}");
    assert!(!s.damaged);
    assert_eq!(out.scores.success_rate, 1.0);
    assert!(out.events.iter().any(|e| matches!(e, Event::Release { .. })));
}
