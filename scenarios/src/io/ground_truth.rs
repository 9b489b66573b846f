//! `ground_truth.json` of a render pass, and the per-spear ground truth that the
//! dataset's manifest repeats: spears (base, tip, centreline), weeds, the cameras'
//! intrinsics and mounts, and every frame's rig and camera poses.

use std::path::Path;

use anyhow::{Context, Result};
use glam::Affine3A;
use scenes::Bed;
use serde::{Deserialize, Serialize};

use crate::scenario::Scenario;

/// Ground truth of one spear as written to `ground_truth.json`.
#[derive(Debug, Serialize, Deserialize)]
pub struct SpearTruth {
    /// Instance id (as in the id images).
    pub id: u32,
    /// Base centre, world frame, metres.
    pub base_m: [f32; 3],
    /// Tip, world frame, metres.
    pub tip_m: [f32; 3],
    /// Vertical tip height above the base, metres.
    pub height_m: f32,
    /// Base diameter, metres.
    pub diameter_m: f32,
    /// Tilt from vertical, radians.
    pub tilt_rad: f32,
    /// In the harvest window and upright.
    pub harvestable: bool,
    /// Centreline length L, metres.
    pub length_m: f32,
    /// Unit stem direction at the base.
    pub axis: [f32; 3],
    /// Curvature vector c (perpendicular to `axis`), 1/m: the centreline is
    /// base + axis·(L s) + c·(L s)²/2 for s in [0, 1].
    pub bend_per_m: [f32; 3],
}

#[derive(Debug, Serialize)]
struct CameraTruth {
    name: String,
    width: u32,
    height: u32,
    #[serde(rename = "K")]
    k: [[f64; 3]; 3],
    distortion: [f64; 5],
    rig_from_camera: [[f64; 4]; 4],
}

/// One rendered frame's poses as written to `ground_truth.json`.
#[derive(Debug, Serialize)]
pub struct FrameTruth {
    /// Frame index.
    pub index: usize,
    /// Frame time, s.
    pub t_s: f64,
    /// Rig pose (row-major 4x4).
    pub world_from_rig: [[f64; 4]; 4],
    /// Each camera's pose (row-major 4x4), in camera order.
    pub world_from_camera: Vec<[[f64; 4]; 4]>,
}

/// A weed's ground truth in file form (fern stubs, also ids >= `scenes::WEED_ID_BASE`,
/// are clutter without an entry).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WeedTruth {
    /// Instance id (as in the id images).
    pub id: u32,
    /// Centre on the soil surface, world frame, metres.
    pub centre_m: [f32; 3],
    /// Rosette radius, metres.
    pub radius_m: f32,
}

#[derive(Debug, Serialize)]
struct GroundTruth<'a> {
    scenario: &'a str,
    seed: u64,
    spears: Vec<SpearTruth>,
    weeds: Vec<WeedTruth>,
    cameras: Vec<CameraTruth>,
    frames: Vec<FrameTruth>,
}

/// Row-major 4x4 of an affine transform.
#[must_use]
pub fn rows4(a: &Affine3A) -> [[f64; 4]; 4] {
    let m = glam::Mat4::from(*a).transpose().to_cols_array_2d();
    m.map(|r| r.map(f64::from))
}

/// The spears' ground truth in file form.
#[must_use]
pub fn spear_truth(bed: &Bed) -> Vec<SpearTruth> {
    bed.spears
        .iter()
        .map(|s| SpearTruth {
            id: s.id,
            base_m: s.base_m.to_array(),
            tip_m: s.tip_m.to_array(),
            height_m: s.height_m,
            diameter_m: s.diameter_m,
            tilt_rad: s.tilt_rad,
            harvestable: s.harvestable,
            length_m: s.length_m,
            axis: s.axis.to_array(),
            bend_per_m: s.bend_per_m.to_array(),
        })
        .collect()
}

/// The weeds' ground truth in file form.
#[must_use]
pub fn weed_truth(bed: &Bed) -> Vec<WeedTruth> {
    bed.weeds.iter().map(|w| WeedTruth { id: w.id, centre_m: w.centre_m.to_array(), radius_m: w.radius_m }).collect()
}

/// Writes `ground_truth.json` of a pass of `sc` over `bed` to `path`: the spears, the
/// weeds, the cameras (intrinsics and true mounts) and the rendered `frames`.
///
/// # Errors
/// The file cannot be created or written; the error names it.
pub fn write_ground_truth(path: &Path, sc: &Scenario, bed: &Bed, frames: Vec<FrameTruth>) -> Result<()> {
    let k = sc.cameras.intrinsics().matrix();
    let gt = GroundTruth {
        scenario: &sc.name,
        seed: sc.run.seed,
        spears: spear_truth(bed),
        weeds: weed_truth(bed),
        cameras: bed
            .enclosure
            .rig
            .cameras
            .iter()
            .map(|c| CameraTruth {
                name: c.name.clone(),
                width: sc.cameras.width,
                height: sc.cameras.height,
                k,
                distortion: sc.cameras.distortion,
                rig_from_camera: rows4(&c.rig_from_camera()),
            })
            .collect(),
        frames,
    };
    let f = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    serde_json::to_writer(std::io::BufWriter::new(f), &gt).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
