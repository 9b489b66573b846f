//! The harvester in rapier3d (docs/design.md §4, thesis §3.3.1–3.3.2): the tractor-towed
//! enclosure with its two water-filled trays, the delta robot with its glove-and-blade
//! end effector, the cut-and-throw swing, and the outcome of every spear.
//!
//! | module | what it is |
//! |---|---|
//! | [`delta_geometry`] | closed-form IK/FK of the standard delta (f, e, rf, re) |
//! | [`robot`], [`robot_params`], [`motion_limits`] | the robot: kinematic platform driven by the IK, joint-rate and torque checks (and why not a fully dynamic delta) |
//! | [`trajectory`] | jerk-limited quintic segments |
//! | [`ballistics`] | analytic free flight of a released spear |
//! | [`swing`] | one cut-and-throw swing: approach, dive, pass, throw, recover |
//! | [`scheduler`] | choosing the next cut (earliest deadline first or look-ahead), misses |
//! | [`cut_order`] | searching orders of cuts: the offline optimum, the look-ahead |
//! | [`world`] | the rapier world: soil, spears (fixed until cut), enclosure, trays, tool sensors, cutting |
//! | [`oracle`] | targets sources: the [`oracle::TargetSource`] trait and ground-truth targets |
//! | [`runner`] | the run loop, the limits log |
//! | [`outcome`], [`event`] | per-spear outcomes, harvest scores (docs/design.md §6), events |
//!
//! Frames: world (x along the row, y left, z up, ground z = 0), rig (origin on the
//! ground under the camera bar, moving with the tractor), robot base (origin in the
//! motor plane, see [`delta_geometry`]); the robot's base sits at
//! [`robot_params::RobotParams::mount_m`] in the rig frame, axes parallel. SI units.
//!
//! Determinism: single-threaded rapier, fixed time step, seeded random draws: the same
//! inputs give the same outcome on the same binary (tested). rapier's
//! `enhanced-determinism` (cross-platform bitwise repeatability) is not enabled.
pub mod ballistics;
pub mod cut_order;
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
pub mod speed;
pub mod swing;
pub mod target;
pub mod trajectory;
pub mod world;

pub use error::SimError;
pub use motion_limits::MotionLimits;
pub use oracle::{OracleParams, OracleTargets, TargetSource};
pub use robot_params::RobotParams;
pub use runner::{RunConfig, RunOutcome, RunTiming, run, run_timed};
pub use world::PhysicsParams;
