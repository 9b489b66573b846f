//! A dataset configuration file (`scenarios/dataset.toml`, strict): the base scene,
//! what is randomised over which range, the split and the output formats.

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::scenario::Scenario;

/// The most samples one dataset may hold (`samples`, `--samples`): about 6 TB of images
/// at 1024 x 768.
pub const MAX_SAMPLES: usize = 1_000_000;

/// A closed range `[min, max]` to draw uniformly from.
pub type Range = [f32; 2];

/// What is randomised, and over which range. A missing range leaves the base
/// scenario's value as it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Randomise {
    /// Relative LED power.
    pub led_intensity: Option<Range>,
    /// LED colour temperature, kelvin.
    pub colour_temperature_k: Option<Range>,
    /// Probability that one LED (drawn at random) has failed.
    pub one_light_failed_probability: f32,
    /// Probability of a cover-off daylight sample.
    pub cover_off_probability: f32,
    /// Sun elevation for cover-off samples, radians.
    pub sun_elevation_rad: Option<Range>,
    /// Scale of the soil albedo.
    pub soil_albedo_scale: Option<Range>,
    /// Soil texture contrast (`bed.soil.albedo_variation`).
    pub soil_texture_variation: Option<Range>,
    /// Soil moisture in [0, 1].
    pub soil_moisture: Option<Range>,
    /// Clods per square metre.
    pub clods_per_m2: Option<Range>,
    /// Straw pieces per square metre.
    pub straw_per_m2: Option<Range>,
    /// Weeds per square metre.
    pub weeds_per_m2: Option<Range>,
    /// Scale of the spear colour.
    pub spear_colour_scale: Option<Range>,
    /// Mean spear base diameter, metres.
    pub diameter_mean_m: Option<Range>,
    /// Shortest spear, metres.
    pub height_min_m: Option<Range>,
    /// Tallest spear, metres.
    pub height_max_m: Option<Range>,
    /// Tilt spread of upright spears, radians.
    pub tilt_sd_rad: Option<Range>,
    /// Largest centreline curvature, 1/m.
    pub curvature_max_per_m: Option<Range>,
    /// Relative camera exposure.
    pub exposure: Option<Range>,
    /// Sensor gain, decibels.
    pub gain_db: Option<Range>,
    /// Shot-noise variance per unit signal.
    pub shot_noise: Option<Range>,
    /// Read-noise standard deviation.
    pub read_noise: Option<Range>,
    /// Gaussian blur standard deviation (defocus, motion), pixels.
    pub blur_px: Option<Range>,
    /// Vignetting strength.
    pub vignetting: Option<Range>,
    /// Rig pitch and roll (vibration), radians, symmetric about 0: draws in [-a, a].
    pub rig_tilt_rad: Option<f32>,
    /// Rig heave, metres, symmetric about 0.
    pub rig_heave_m: Option<f32>,
    /// Calibration drift: each camera rotated by up to this angle about a random
    /// axis, radians (the true, drifted pose is what the labels use).
    pub camera_drift_rad: Option<f32>,
}

impl Default for Randomise {
    fn default() -> Self {
        Self {
            led_intensity: Some([0.5, 1.5]),
            colour_temperature_k: Some([4500.0, 6500.0]),
            one_light_failed_probability: 0.1,
            cover_off_probability: 0.1,
            sun_elevation_rad: Some([0.5, 1.3]),
            soil_albedo_scale: Some([0.7, 1.3]),
            soil_texture_variation: Some([0.2, 0.5]),
            soil_moisture: Some([0.0, 0.8]),
            clods_per_m2: Some([20.0, 120.0]),
            straw_per_m2: Some([0.0, 200.0]),
            weeds_per_m2: Some([0.0, 8.0]),
            spear_colour_scale: Some([0.75, 1.25]),
            diameter_mean_m: Some([0.009, 0.016]),
            height_min_m: Some([0.02, 0.08]),
            height_max_m: Some([0.28, 0.4]),
            tilt_sd_rad: Some([0.02, 0.12]),
            curvature_max_per_m: Some([0.0, 1.5]),
            exposure: Some([0.7, 1.4]),
            gain_db: Some([0.0, 9.0]),
            shot_noise: Some([0.0002, 0.002]),
            read_noise: Some([0.001, 0.008]),
            blur_px: Some([0.0, 1.2]),
            vignetting: Some([0.0, 0.6]),
            rig_tilt_rad: Some(0.03),
            rig_heave_m: Some(0.02),
            camera_drift_rad: Some(0.005),
        }
    }
}

/// Train / validation / test fractions (they must sum to 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Split {
    /// Training fraction.
    pub train: f32,
    /// Validation fraction.
    pub val: f32,
    /// Test fraction.
    pub test: f32,
}

impl Default for Split {
    fn default() -> Self {
        Self { train: 0.8, val: 0.1, test: 0.1 }
    }
}

/// Which formats to write.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Formats {
    /// COCO instance segmentation and keypoints.
    pub coco: bool,
    /// RGB / depth pairs.
    pub depth: bool,
    /// One MCAP recording per sample (`mcap/NNNNNN.mcap`): images, calibration,
    /// frame transforms and ground-truth spears with Foxglove's schemas.
    pub mcap: bool,
}

impl Default for Formats {
    fn default() -> Self {
        Self { coco: true, depth: true, mcap: false }
    }
}

/// A dataset configuration file (`scenarios/dataset.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetConfig {
    /// Number of samples (three-camera frame sets).
    pub samples: usize,
    /// Dataset seed: sample i's seed is derived from it and i.
    pub seed: u64,
    /// Length of each sample's bed, metres.
    pub bed_length_m: f32,
    /// The base scene: every section of a scenario file (bed, lighting, cameras, ...).
    pub scene: Scenario,
    /// Ranges of the randomised parameters.
    pub randomise: Randomise,
    /// Train / val / test split.
    pub split: Split,
    /// Output formats.
    pub formats: Formats,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        let mut scene = Scenario::default();
        scene.cameras.width = 1024;
        scene.cameras.height = 768;
        Self {
            samples: 20,
            seed: 1,
            bed_length_m: 2.0,
            scene,
            randomise: Randomise::default(),
            split: Split::default(),
            formats: Formats::default(),
        }
    }
}

impl DatasetConfig {
    /// Loads and validates a dataset configuration.
    ///
    /// # Errors
    /// Unreadable file, unknown keys (named by their dotted path), invalid ranges.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read dataset config {}", path.display()))?;
        let de = toml::Deserializer::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let cfg: Self = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            anyhow::anyhow!("{}: key `{key}`: {}", path.display(), e.into_inner().message())
        })?;
        cfg.validate().map_err(|m| anyhow::anyhow!("{}: {m}", path.display()))?;
        Ok(cfg)
    }

    /// Checks ranges, probabilities and the split; errors name the key.
    ///
    /// # Errors
    /// A message naming the first invalid key.
    pub fn validate(&self) -> Result<(), String> {
        let r = &self.randomise;
        let ranges: [(&str, Option<Range>, f32, f32); 23] = [
            ("led_intensity", r.led_intensity, 0.0, 100.0),
            ("colour_temperature_k", r.colour_temperature_k, 1000.0, 20000.0),
            ("sun_elevation_rad", r.sun_elevation_rad, 0.0, std::f32::consts::FRAC_PI_2),
            ("soil_albedo_scale", r.soil_albedo_scale, 0.0, 5.0),
            ("soil_texture_variation", r.soil_texture_variation, 0.0, 1.0),
            ("soil_moisture", r.soil_moisture, 0.0, 1.0),
            ("clods_per_m2", r.clods_per_m2, 0.0, 2000.0),
            ("straw_per_m2", r.straw_per_m2, 0.0, 5000.0),
            ("weeds_per_m2", r.weeds_per_m2, 0.0, 200.0),
            ("spear_colour_scale", r.spear_colour_scale, 0.0, 3.0),
            ("diameter_mean_m", r.diameter_mean_m, 0.002, 0.05),
            ("height_min_m", r.height_min_m, 0.005, 1.0),
            ("height_max_m", r.height_max_m, 0.005, 1.0),
            ("tilt_sd_rad", r.tilt_sd_rad, 0.0, 1.0),
            ("curvature_max_per_m", r.curvature_max_per_m, 0.0, 5.0),
            ("exposure", r.exposure, 0.01, 100.0),
            ("gain_db", r.gain_db, 0.0, 48.0),
            ("shot_noise", r.shot_noise, 0.0, 1.0),
            ("read_noise", r.read_noise, 0.0, 1.0),
            ("blur_px", r.blur_px, 0.0, 10.0),
            ("vignetting", r.vignetting, 0.0, 1.0),
            ("rig_tilt_rad", r.rig_tilt_rad.map(|a| [0.0, a]), 0.0, 0.2),
            ("rig_heave_m", r.rig_heave_m.map(|a| [0.0, a]), 0.0, 0.1),
        ];
        for (key, range, lo, hi) in ranges {
            if let Some([a, b]) = range {
                if !(a.is_finite() && b.is_finite()) || a > b {
                    return Err(format!("invalid range for `randomise.{key}`: [{a}, {b}] (min must be <= max)"));
                }
                if a < lo || b > hi {
                    return Err(format!("invalid range for `randomise.{key}`: [{a}, {b}] (must lie within [{lo}, {hi}])"));
                }
            }
        }
        if let Some(d) = r.camera_drift_rad
            && !(0.0..=0.1).contains(&d)
        {
            return Err(format!("invalid value for `randomise.camera_drift_rad`: {d} (must be in [0, 0.1] rad)"));
        }
        for (key, p) in
            [("one_light_failed_probability", r.one_light_failed_probability), ("cover_off_probability", r.cover_off_probability)]
        {
            if !(0.0..=1.0).contains(&p) {
                return Err(format!("invalid value for `randomise.{key}`: {p} (a probability in [0, 1])"));
            }
        }
        let s = &self.split;
        if [s.train, s.val, s.test].iter().any(|f| !(0.0..=1.0).contains(f)) || (s.train + s.val + s.test - 1.0).abs() > 1e-4 {
            return Err(format!("invalid `split`: train {} + val {} + test {} must be fractions summing to 1", s.train, s.val, s.test));
        }
        if !(self.bed_length_m >= 1.5 && self.bed_length_m <= 100.0) {
            return Err(format!("invalid value for `bed_length_m`: {} (must be in [1.5, 100] m)", self.bed_length_m));
        }
        if !(1..=MAX_SAMPLES).contains(&self.samples) {
            let c = &self.scene.cameras;
            // Three cameras, RGB and depth PNGs (about 3 and 1.5 bytes a pixel) and the id images.
            let bytes = self.samples as f64 * 3.0 * f64::from(c.width) * f64::from(c.height) * 6.0;
            return Err(format!(
                "invalid value for `samples`: {} (must be in 1..={MAX_SAMPLES}; at {}x{} px that many samples would take about {} on disk)",
                self.samples,
                c.width,
                c.height,
                scenes::human_bytes(bytes)
            ));
        }
        self.scene.validate()
    }
}
