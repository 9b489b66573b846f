//! Events of a run, one JSON line each in `events.jsonl`.

use serde::Serialize;

use crate::scheduler::MissReason;

/// Which part of the tool touched something.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ToolPart {
    /// The blade at the bottom of the glove.
    Blade,
    /// The glove above it.
    Glove,
}

/// One thing that happened, with ground truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A swing was committed.
    Swing {
        /// Decision time, s.
        t_s: f64,
        /// Target id.
        target_id: u32,
        /// +1 left tray, -1 right tray.
        side: f64,
        /// Planned cut time, s.
        cut_s: f64,
        /// Planned release time, s.
        release_s: f64,
        /// Known neighbours the planned path touches.
        predicted_contacts: usize,
        /// The robot that swings (0: the first of `robot.mounts_m`).
        robot: usize,
    },
    /// A blade contact severed a spear.
    Cut {
        /// Time, s.
        t_s: f64,
        /// Spear id (ground truth).
        spear_id: u32,
        /// Whether the glove caught it: the target of the swing in progress, cut in
        /// that swing's pass (anything else falls where it was cut).
        caught: bool,
        /// Cut height above the spear's base, m.
        height_m: f64,
        /// Blade speed relative to the spear, m/s.
        blade_speed_m_per_s: f64,
        /// The robot whose blade cut it.
        robot: usize,
    },
    /// A blade contact too slow to sever: the spear is bent and stays.
    Damage {
        /// Time, s.
        t_s: f64,
        /// Spear id.
        spear_id: u32,
        /// Blade speed relative to the spear, m/s.
        blade_speed_m_per_s: f64,
    },
    /// The tool touched a spear that is not the current target.
    Contact {
        /// Time, s.
        t_s: f64,
        /// Spear id.
        spear_id: u32,
        /// Blade or glove.
        tool: ToolPart,
    },
    /// The blade touched the soil.
    SoilContact {
        /// Time, s.
        t_s: f64,
        /// Target of the swing in progress, if any.
        target_id: Option<u32>,
    },
    /// The glove released a carried spear.
    Release {
        /// Time, s.
        t_s: f64,
        /// Spear id.
        spear_id: u32,
        /// Landing point of the centre of mass predicted analytically from the actual
        /// release state, rig frame, m.
        predicted_landing_m: [f64; 3],
    },
    /// A released spear reached the water of a tray, or the bed.
    Landing {
        /// Time, s.
        t_s: f64,
        /// Spear id.
        spear_id: u32,
        /// Whether it landed in a tray.
        in_tray: bool,
        /// Speed relative to the rig at landing, m/s.
        speed_m_per_s: f64,
        /// Centre of mass at landing, rig frame, m.
        position_m: [f64; 3],
    },
    /// A harvested spear hit something hard.
    Impact {
        /// Time, s.
        t_s: f64,
        /// Spear id.
        spear_id: u32,
        /// Relative speed, m/s.
        speed_m_per_s: f64,
    },
    /// A target was given up.
    Miss {
        /// Time, s.
        t_s: f64,
        /// Target id.
        target_id: u32,
        /// Why.
        reason: MissReason,
    },
}
