//! Weeds: small rosettes of flat leaves, clutter for the perception.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Instance ids of weeds and debris start here; spear ids stay below it, so an id
/// image tells spears (1..`WEED_ID_BASE`) from clutter (>= `WEED_ID_BASE`).
pub const WEED_ID_BASE: u32 = 32768;

/// One leaf of a weed: a flat pointed ellipse rising from the weed's centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Leaf {
    /// Direction of the leaf around the vertical, radians.
    pub azimuth_rad: f32,
    /// Angle of the leaf above the horizontal, radians.
    pub lift_rad: f32,
    /// Leaf length, metres.
    pub length_m: f32,
    /// Leaf width, metres.
    pub width_m: f32,
}

/// A weed rosette, or a fern stub (an upright short stem) when `stub` is set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Weed {
    /// Instance id, >= [`WEED_ID_BASE`].
    pub id: u32,
    /// Centre on the soil surface, world frame, metres.
    pub centre_m: Vec3,
    /// Radius of the rosette, metres.
    pub radius_m: f32,
    /// Its leaves.
    pub leaves: Vec<Leaf>,
    /// Linear-RGB leaf colour.
    pub colour_rgb: [f32; 3],
}
