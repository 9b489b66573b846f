//! The harvester in rapier3d.
pub mod ballistics;
pub mod delta_geometry;
pub mod error;
pub mod event;
pub mod motion_limits;
pub mod oracle;
pub mod outcome;
pub mod robot;
pub mod robot_params;
pub mod runner;
pub mod scheduler;
pub mod swing;
pub mod target;
pub mod trajectory;
pub mod world;
