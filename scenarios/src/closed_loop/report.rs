//! `report.json` of a closed-loop run: spear counts, the harvest and perception scores
//! (docs/design.md §6), timing, the calibration's history, the gates and each spear's fate.

use serde::Serialize;

use crate::closed_loop::online_calibration::CalibrationSummary;
use crate::perception_score::PerceptionReport;

/// `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Scenario name.
    pub scenario: String,
    /// Seed used.
    pub seed: u64,
    /// Targets source (`pipeline` or `oracle`), also `perception.source`.
    pub targets_source: String,
    /// Spear counts.
    pub spears: SpearCounts,
    /// Harvest scores (docs/design.md §6).
    pub harvest: HarvestReport,
    /// Perception scores against ground truth (docs/design.md §6).
    pub perception: PerceptionReport,
    /// Timing (wall-clock figures: the only part of the report that differs between
    /// two runs of the same scenario and seed, with a fixed `run.pipeline_latency_s`).
    pub timing: Timing,
    /// The pipeline's calibration: `true`, or `online` with its attempts and its pose
    /// errors against the true mounts (`run.calibration`); `none` for the oracle.
    pub calibration: CalibrationSummary,
    /// > 85 % success, <= 5 % collateral, <= 5 % harvested damage.
    pub economic_bar_cleared: bool,
    /// What the scenario's `[faults]` did, and the pipeline's targets the closed loop
    /// refused (non-finite, outside the bed, duplicates).
    pub faults: crate::closed_loop::faults::FaultReport,
    /// The scenario's `[gate]` checks that failed (empty: passed or no gate).
    pub gates_failed: Vec<String>,
    /// Each spear's fate, in the bed's order.
    pub fates: Vec<SpearFate>,
}

/// Spear counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpearCounts {
    /// All spears.
    pub total: usize,
    /// Harvestable spears.
    pub harvestable: usize,
}

/// Harvest scores.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HarvestReport {
    /// Harvestable spears in a tray undamaged / harvestable spears.
    pub success_rate: f64,
    /// 95 % Wilson score interval of the success rate (`harvested` of `harvestable`).
    pub success_ci95: [f64; 2],
    /// Harvestable spears in a tray undamaged.
    pub harvested: usize,
    /// Harvestable spears.
    pub harvestable: usize,
    /// Harvestable spears not harvested.
    pub missed: usize,
    /// Non-target spears touched or cut / non-target spears.
    pub collateral_damage_rate: f64,
    /// 95 % Wilson interval of the collateral damage rate (`collateral.damaged` of
    /// `collateral.non_target`).
    pub collateral_damage_ci95: [f64; 2],
    /// Damaged / spears in a tray.
    pub harvested_damage_rate: f64,
    /// 95 % Wilson interval of the harvested damage rate (`in_tray_damaged` of `in_tray`).
    pub harvested_damage_ci95: [f64; 2],
    /// Spears in a tray (harvestable or not).
    pub in_tray: usize,
    /// Damaged spears in a tray.
    pub in_tray_damaged: usize,
    /// Harvested spears per second of the harvesting window.
    pub throughput_spears_per_s: f64,
    /// The rig's mean ground speed over the bed (bed length / the time its origin took
    /// from the bed's start to its end), m/s.
    pub mean_speed_m_per_s: f64,
    /// Bed length covered per hour at that mean speed, m/h.
    pub bed_m_per_hour: f64,
    /// The time the rig origin took from the bed's start to its end, s.
    pub over_bed_s: f64,
    /// Harvested spears per hour of travel over the bed.
    pub spears_per_hour: f64,
    /// Mean swing duration (decision to release), s.
    pub mean_cycle_time_s: f64,
    /// RMS cut-height error of cut targets, mm.
    pub cut_height_error_mm_rmse: f64,
    /// Every harvestable spear not harvested, counted once by its first cause
    /// (`crate::losses`); the counts add up to `missed`.
    pub losses: crate::losses::Losses,
    /// The non-target spears and the swings that hit them.
    pub collateral: crate::losses::Collateral,
    /// The robots: how many, what each harvested, and the swings the clearance
    /// check between them refused.
    pub robots: RobotsReport,
    /// The offline optimum of the pass (`run.optimum`; `null` when not searched).
    pub optimum: Option<OptimumReport>,
    /// `harvested` / `optimum.harvestable_cuttable` (`null` without the optimum; 1 when
    /// nothing is cuttable).
    pub scheduler_efficiency: Option<f64>,
}

/// The robots of a run (`robot.count`, `robot.mounts_m`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotsReport {
    /// How many robots the rig carries.
    pub count: usize,
    /// Each robot's mount in the rig frame, m, front to back as configured.
    pub mounts_m: Vec<[f64; 3]>,
    /// Harvestable spears each robot cut that ended in a tray undamaged.
    pub harvested_by_robot: Vec<usize>,
    /// Swings not started because they would have come within 5 cm of another robot.
    pub swings_refused_for_clearance: usize,
}

/// The most harvestable spears any cut order could cut over the pass, every spear known
/// from the start (`sim::cut_order`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OptimumReport {
    /// Harvestable spears the best order cuts (an upper bound when `method` is
    /// `upper_bound`).
    pub harvestable_cuttable: usize,
    /// `exact` (the search was exhaustive) or `upper_bound` (its budget ran out).
    pub method: sim::cut_order::OptimumMethod,
    /// Swing choices the search evaluated.
    pub evaluations: usize,
    /// Wall time of the search, s.
    pub wall_s: f64,
}

impl OptimumReport {
    /// `method` as written in report.json.
    #[must_use]
    pub fn method_name(&self) -> &'static str {
        match self.method {
            sim::cut_order::OptimumMethod::Exact => "exact",
            sim::cut_order::OptimumMethod::UpperBound => "upper bound",
        }
    }
}

/// Timing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timing {
    /// Wall-clock time of the run, s.
    pub wall_s: f64,
    /// Simulated time, s.
    pub sim_s: f64,
    /// sim_s / wall_s.
    pub real_time_factor: f64,
    /// Median wall time of a three-camera render, ms (null for the oracle).
    pub render_ms_median: Option<f64>,
    /// Median wall time of a pipeline step, ms (null for the oracle).
    pub pipeline_ms_median: Option<f64>,
    /// Median of each pipeline stage, ms.
    pub pipeline_stage_ms_median: std::collections::BTreeMap<String, f64>,
    /// Where the wall time went, s, summed over the run: `setup` (bed, renderer,
    /// pipeline), the closed loop's frames (`frame_upload`, `render`, `frame_images`,
    /// `online_calibration`, `pipeline`, `recording`, `frame_bookkeeping`),
    /// `scheduling`, `physics` and `other` (the rest of `wall_s`); after the run,
    /// `scoring` and `report_writing` (all files but report.json), which are not in `wall_s`.
    pub breakdown_s: std::collections::BTreeMap<String, f64>,
    /// Median of each part of a three-camera render, ms: `encode`, `gpu_wait` (the
    /// rasteriser), `readback` (of which `distortion`), and with GPU timestamps the GPU
    /// time of the `shadow_pass` and of each `camera_pass.NAME` (empty for the oracle).
    pub render_ms_median_by_part: std::collections::BTreeMap<String, f64>,
    /// GPU adapter that rendered (null for the oracle).
    pub adapter: Option<String>,
}

/// One spear's fate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpearFate {
    /// Spear id.
    pub id: u32,
    /// Base position, world frame, m.
    pub base_m: [f64; 2],
    /// True height, m.
    pub height_m: f64,
    /// In the harvest window and upright enough.
    pub harvestable: bool,
    /// Where it ended.
    pub fate: sim::outcome::Fate,
    /// Damaged (bent, bruised, or hit water too fast).
    pub damaged: bool,
    /// A target of the source was associated with it.
    pub targeted: bool,
    /// A target matched it within the perception match radius.
    pub detected: bool,
    /// Estimated height of the matched target, m.
    pub estimated_height_m: Option<f64>,
    /// Cut height above the base, m.
    pub cut_height_m: Option<f64>,
    /// Touched by the tool while not the target.
    pub collateral_contact: bool,
    /// The robot whose blade severed it (0: the first of `robot.mounts_m`); null when
    /// no blade did.
    pub robot: Option<usize>,
    /// Why a harvestable spear was not harvested (`crate::losses::Loss`); null when it
    /// was, or when it was not harvestable.
    pub loss: Option<crate::losses::Loss>,
}
