//! Per-spear outcomes and the harvest scores of docs/design.md §6.

use serde::Serialize;

/// Where a spear ended up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Fate {
    /// Still standing (never severed).
    Standing,
    /// Severed and lying in a collection tray.
    InTray,
    /// Severed and anywhere else (on the bed, caught on something).
    OnBed,
}

/// What happened to one spear.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpearOutcome {
    /// Spear id.
    pub id: u32,
    /// Ground truth: harvestable.
    pub harvestable: bool,
    /// Whether the targets source ever named it as a target.
    pub targeted: bool,
    /// Base position along the row, world x, m.
    pub x_m: f64,
    /// Where it ended up.
    pub fate: Fate,
    /// Cut height above the base, m, if severed.
    pub cut_height_m: Option<f64>,
    /// Blade speed at the cut, m/s, if severed.
    pub blade_speed_m_per_s: Option<f64>,
    /// Speed at landing (water or bed), m/s.
    pub landing_speed_m_per_s: Option<f64>,
    /// The tool touched it while it was not the target of the swing in progress.
    pub collateral_contact: bool,
    /// Bent by a slow blade, or bruised by a hard landing.
    pub damaged: bool,
    /// The blade touched the soil during the swing that cut it.
    pub tool_soil_contact: bool,
    /// The robot whose blade severed it (0: the first of `robot.mounts_m`), if any.
    pub robot: Option<usize>,
}

/// Aggregate harvest scores (docs/design.md §6).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HarvestScores {
    /// Spears on the bed.
    pub total: usize,
    /// Harvestable spears.
    pub harvestable: usize,
    /// Harvestable spears that ended in a tray undamaged.
    pub harvested: usize,
    /// Harvestable spears that did not.
    pub missed: usize,
    /// `harvested / harvestable` (1 when there is nothing to harvest).
    pub success_rate: f64,
    /// Non-target spears touched or cut / non-target spears.
    pub collateral_damage_rate: f64,
    /// Damaged spears among those that ended in a tray.
    pub harvested_damage_rate: f64,
    /// Harvested spears per second over the harvesting window (from the first target
    /// becoming available to the last deadline), spears/s.
    pub throughput_spears_per_s: f64,
    /// Mean duration of a swing from its decision to its release, s.
    pub mean_cycle_time_s: f64,
    /// RMS error of the cut height against the planned 2 cm, over severed targets, mm.
    pub cut_height_error_mm_rmse: f64,
    /// Whether the run clears the thesis's economic bar (> 85 % success, <= 5 %
    /// collateral damage, <= 5 % harvested-spear damage).
    pub economic_bar_cleared: bool,
}

/// Thesis §3.2.1: harvest success must exceed this.
pub const BAR_SUCCESS: f64 = 0.85;
/// Thesis §3.2.1: collateral damage at most this.
pub const BAR_COLLATERAL: f64 = 0.05;
/// Thesis §3.2.1: damage to harvested spears at most this.
pub const BAR_HARVESTED_DAMAGE: f64 = 0.05;

fn ratio(n: usize, d: usize, empty: f64) -> f64 {
    if d == 0 { empty } else { n as f64 / d as f64 }
}

impl HarvestScores {
    /// Scores from per-spear outcomes.
    #[must_use]
    pub fn from_outcomes(spears: &[SpearOutcome], cut_height_target_m: f64, window_s: f64, cycle_times_s: &[f64]) -> Self {
        let harvestable = spears.iter().filter(|s| s.harvestable).count();
        let harvested = spears.iter().filter(|s| s.harvestable && s.fate == Fate::InTray && !s.damaged).count();
        let non_target: Vec<&SpearOutcome> = spears.iter().filter(|s| !s.targeted).collect();
        let collateral = non_target.iter().filter(|s| s.collateral_contact || s.fate != Fate::Standing || s.damaged).count();
        let in_tray: Vec<&SpearOutcome> = spears.iter().filter(|s| s.fate == Fate::InTray).collect();
        let damaged_in_tray = in_tray.iter().filter(|s| s.damaged).count();
        let errors: Vec<f64> =
            spears.iter().filter(|s| s.targeted).filter_map(|s| s.cut_height_m).map(|h| (h - cut_height_target_m) * 1000.0).collect();
        let rmse = if errors.is_empty() { 0.0 } else { (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt() };
        let success_rate = ratio(harvested, harvestable, 1.0);
        let collateral_damage_rate = ratio(collateral, non_target.len(), 0.0);
        let harvested_damage_rate = ratio(damaged_in_tray, in_tray.len(), 0.0);
        let throughput = if window_s > 0.0 { harvested as f64 / window_s } else { 0.0 };
        let mean_cycle = if cycle_times_s.is_empty() { 0.0 } else { cycle_times_s.iter().sum::<f64>() / cycle_times_s.len() as f64 };
        Self {
            total: spears.len(),
            harvestable,
            harvested,
            missed: harvestable - harvested,
            success_rate,
            collateral_damage_rate,
            harvested_damage_rate,
            throughput_spears_per_s: throughput,
            mean_cycle_time_s: mean_cycle,
            cut_height_error_mm_rmse: rmse,
            economic_bar_cleared: success_rate > BAR_SUCCESS
                && collateral_damage_rate <= BAR_COLLATERAL
                && harvested_damage_rate <= BAR_HARVESTED_DAMAGE,
        }
    }
}
