//! Shared synthetic scene for the end-to-end tests.
#![allow(dead_code, clippy::unwrap_used)]

use pipeline::synthetic::SyntheticSpear;

/// Rig speed (m per frame at 30 Hz, 1 m/s).
pub const STEP_M: f64 = 1.0 / 30.0;

/// Four spears: two in the harvest window, one short, one tall.
pub fn spears() -> Vec<SyntheticSpear> {
    vec![
        SyntheticSpear { base_m: [0.75, 0.05], height_m: 0.22, diameter_m: 0.012, taper: 0.75 },
        SyntheticSpear { base_m: [0.95, -0.25], height_m: 0.23, diameter_m: 0.015, taper: 0.75 },
        SyntheticSpear { base_m: [1.05, 0.30], height_m: 0.12, diameter_m: 0.010, taper: 0.75 },
        SyntheticSpear { base_m: [0.85, 0.35], height_m: 0.30, diameter_m: 0.016, taper: 0.75 },
    ]
}

/// The harvestable ones (0.20 < h < 0.25).
pub fn harvestable() -> Vec<SyntheticSpear> {
    spears().into_iter().filter(|s| s.height_m > 0.2 && s.height_m < 0.25).collect()
}
