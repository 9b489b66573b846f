//! The error type of the `sim` crate.

use thiserror::Error;

/// Everything that can go wrong in the harvester simulation.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// A point is outside the delta robot's reach (no real inverse-kinematics solution).
    #[error("point ({x_m:.4}, {y_m:.4}, {z_m:.4}) m (robot base frame) is out of reach")]
    Unreachable {
        /// x of the point in the robot base frame, metres.
        x_m: f64,
        /// y of the point in the robot base frame, metres.
        y_m: f64,
        /// z of the point in the robot base frame, metres.
        z_m: f64,
    },
    /// The joint angles describe no assembly of the robot (forward kinematics has no solution).
    #[error("joint angles ({0:.4}, {1:.4}, {2:.4}) rad admit no assembly")]
    NoAssembly(f64, f64, f64),
    /// A parameter is out of its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Dotted name of the parameter, as in the scenario file.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What the valid range is.
        reason: &'static str,
    },
    /// The targets source failed while observing the world.
    #[error("targets source: {0}")]
    Source(String),
    /// No ballistic arc reaches the requested landing point.
    #[error("no ballistic arc reaches the landing point from the release point")]
    NoBallisticSolution,
}
