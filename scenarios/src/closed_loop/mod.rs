//! The closed loop (docs/design.md §1) shared by `run` and `sweep`: the robot's targets
//! ([`perception`]) from the perception pipeline on the rendered cameras ([`targets`],
//! with the online calibration of [`online_calibration`]) or from the ground truth (the
//! oracle), the faults injected between the cameras and the pipeline ([`faults`]), one simulated run of a scenario ([`simulation`]) and its `report.json`
//! ([`report`]), and a run's perception replayed with other thresholds ([`replay`]).

pub mod faults;
pub mod online_calibration;
pub mod perception;
pub mod replay;
pub mod report;
pub mod simulation;
pub mod targets;

pub use perception::Perception;
pub use report::{HarvestReport, Report, RobotsReport, SpearCounts, SpearFate, Timing};
pub use simulation::{RunResult, simulate, simulate_full, simulate_keeping_ground_steps, simulate_recorded};
pub use targets::{IssuedTarget, OverlayFrame, PerceptionLog, PipelineTargets};
