//! One asparagus spear: shape, appearance and ground truth.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Fraction of the spear's length (from the tip) taken by the bract head.
pub const HEAD_FRACTION: f32 = 0.2;
/// How much the bract head bulges beyond the tapered stem (relative radius).
pub const HEAD_BULGE: f32 = 0.25;

/// A spear. Its centreline is `base + axis·(L s) + bend·(L s)²/2` for s in [0, 1]
/// (L = `length_m`): a gently curved stem whose curvature vector `bend_per_m` is
/// perpendicular to `axis`. The renderer and the physics use the same shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spear {
    /// Instance id, >= 1 (the renderer's id images hold it; 0 is background).
    pub id: u32,
    /// Centre of the spear's base on the soil surface, world frame, metres.
    pub base_m: Vec3,
    /// Unit direction of the stem at its base.
    pub axis: Vec3,
    /// Curvature vector (perpendicular to `axis`), 1/m.
    pub bend_per_m: Vec3,
    /// Length of the stem along `axis` (the centreline parameter), metres.
    pub length_m: f32,
    /// Base diameter, metres.
    pub diameter_m: f32,
    /// Tip radius as a fraction of the base radius, before the bract head.
    pub taper: f32,
    /// Tip (end of the centreline), world frame, metres.
    pub tip_m: Vec3,
    /// Vertical height of the tip above the base, metres: what a harvester measures.
    pub height_m: f32,
    /// Angle between the base-to-tip chord and the vertical, radians.
    pub tilt_rad: f32,
    /// Upright within tolerance and height inside the harvest window.
    pub harvestable: bool,
    /// Linear-RGB colour of the stem.
    pub colour_rgb: [f32; 3],
    /// Strength of the purple tint at tip and base, in [0, 1].
    pub purple: f32,
}

impl Spear {
    /// Centreline point at parameter `s` in [0, 1] (0 = base, 1 = tip), world frame, metres.
    #[must_use]
    pub fn point_at(&self, s: f32) -> Vec3 {
        let d = self.length_m * s;
        self.base_m + self.axis * d + self.bend_per_m * (0.5 * d * d)
    }

    /// Unit tangent of the centreline at parameter `s`.
    #[must_use]
    pub fn tangent_at(&self, s: f32) -> Vec3 {
        (self.axis + self.bend_per_m * (self.length_m * s)).normalize_or(self.axis)
    }

    /// Stem radius at parameter `s`, metres: a linear taper, then the bract head that
    /// bulges slightly and closes to a point at the tip.
    #[must_use]
    pub fn radius_at(&self, s: f32) -> f32 {
        radius_profile(0.5 * self.diameter_m, self.taper, s)
    }

    /// Height of the centreline point at parameter `s` above the base, metres.
    #[must_use]
    pub fn height_at(&self, s: f32) -> f32 {
        self.point_at(s).z - self.base_m.z
    }
}

/// The radius profile shared by the renderer's shader and the physics, metres.
#[must_use]
pub fn radius_profile(base_radius_m: f32, taper: f32, s: f32) -> f32 {
    let s = s.clamp(0.0, 1.0);
    let stem = base_radius_m * (1.0 - (1.0 - taper) * s);
    let u = ((s - (1.0 - HEAD_FRACTION)) / HEAD_FRACTION).max(0.0);
    let head = (1.0 + HEAD_BULGE * (std::f32::consts::PI * u).sin()) * (1.0 - u.powi(4)).max(0.0).sqrt();
    stem * head
}
