//! Procedural asparagus beds with ground truth (docs/design.md §2, thesis §3.1 and §3.3).
//!
//! A [`Bed`] is plain data: a soil [`Heightfield`] with a millimetre-scale albedo
//! texture, [`Spear`]s with their ground truth, [`Weed`]s, and the harvester's
//! [`Enclosure`] with its lights and camera [`Rig`]. It is a pure function of
//! ([`BedParams`], seed): the same inputs give bit-identical beds.
//!
//! Frames and units: world frame, x along the row in the direction of travel, y across
//! the bed (left positive), z up, nominal ground z = 0; metres, radians.

mod bed;
mod enclosure;
mod error;
mod footprint;
mod motion;
mod noise;
mod params;
mod soil;
mod spear;
mod weed;

pub use bed::{Bed, BedStats, END_APRON_M, generate};
pub use enclosure::{CameraMount, Enclosure, Light, Rig};
pub use error::SceneError;
pub use footprint::{Footprint, MAX_BED_BYTES, human_bytes};
pub use motion::{RigPath, SpeedControl, TractorParams, VibrationParams};
pub use params::{BedParams, SoilParams, SpearParams, WeedParams};
pub use soil::{AlbedoTexture, Heightfield};
pub use spear::{Spear, radius_profile};
pub use weed::{Leaf, WEED_ID_BASE, Weed};
