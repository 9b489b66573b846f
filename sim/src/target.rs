//! Harvest targets and known obstacles, as a targets source hands them to the robot.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// A harvest target: where to cut, in the world frame as the robot believes it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// Target (track) id of the source.
    pub id: u32,
    /// Cut point (2 cm above the ground at the spear), world frame, m.
    pub cut_point_m: Vec3,
    /// Estimated spear height above the ground, m (sets the carried mass and the
    /// release height of the throw).
    pub height_m: f32,
    /// Time from which the robot may use the target, s.
    pub available_s: f64,
}

/// Something standing on the bed that the tool should not touch (a spear that is not
/// a target, as far as the source knows).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    /// Id in the source's id space (the same as target ids: a target is never an
    /// obstacle to its own cut).
    pub id: u32,
    /// Base centre, world frame, m.
    pub base_m: Vec3,
    /// Tip, world frame, m (a leaning or fallen spear reaches far from its base).
    pub tip_m: Vec3,
    /// Radius, m.
    pub radius_m: f32,
}
