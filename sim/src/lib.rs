//! The harvester in rapier3d.
pub mod delta_geometry;
pub mod error;
pub mod motion_limits;
pub mod robot;
pub mod robot_params;
pub mod trajectory;
