//! Regression: a new swing was committed in the very step of the previous release, so
//! the previous spear stayed in the glove and several were thrown together (seen on
//! the default bed at 2 m/s). Every caught spear must be released on its own.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;

use sim::event::Event;

#[test]
fn every_caught_spear_is_released_alone_before_the_next_swing() {
    let params = scenes::BedParams { length_m: 5.0, ..scenes::BedParams::default() };
    let bed = scenes::generate(&params, 1).expect("bed");
    let out = common::run_oracle(&bed, 2.0);
    let caught: Vec<(f64, u32)> = out
        .events
        .iter()
        .filter_map(|e| if let Event::Cut { t_s, spear_id, caught: true, .. } = e { Some((*t_s, *spear_id)) } else { None })
        .collect();
    let releases: Vec<(f64, u32)> = out
        .events
        .iter()
        .filter_map(|e| if let Event::Release { t_s, spear_id, .. } = e { Some((*t_s, *spear_id)) } else { None })
        .collect();
    assert!(caught.len() >= 3, "{caught:?}");
    assert_eq!(caught.iter().map(|c| c.1).collect::<Vec<_>>(), releases.iter().map(|r| r.1).collect::<Vec<_>>());
    // Cut, release, cut, release, ...: each release comes before the next catch.
    for (k, (t_release, _)) in releases.iter().enumerate() {
        assert!(*t_release > caught[k].0);
        if let Some(next) = caught.get(k + 1) {
            assert!(*t_release < next.0, "spear {} was still in the glove when {} was cut", releases[k].1, next.1);
        }
    }
}
