//! One sample's draw: its seed and split from the dataset seed and its index, every
//! randomised value drawn from the configured ranges, and the scenario those values
//! make of the base scene.

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use render::LightingMode;
use serde::{Deserialize, Serialize};

use crate::dataset::config::{DatasetConfig, Range, Split};
use crate::scenario::Scenario;

/// Every value drawn for one sample (written to the manifest).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleParams {
    /// Lighting mode drawn ("enclosure" or "cover_off").
    pub lighting_mode: LightingMode,
    /// Relative LED power.
    pub led_intensity: f32,
    /// LED colour temperature, kelvin.
    pub colour_temperature_k: f32,
    /// Failed LED, if any (0-3).
    pub failed_light: Option<usize>,
    /// Sun elevation (cover-off samples), radians.
    pub sun_elevation_rad: f32,
    /// Soil albedo scale.
    pub soil_albedo_scale: f32,
    /// Soil texture contrast.
    pub soil_texture_variation: f32,
    /// Soil moisture.
    pub soil_moisture: f32,
    /// Clods per square metre.
    pub clods_per_m2: f32,
    /// Straw per square metre.
    pub straw_per_m2: f32,
    /// Weeds per square metre.
    pub weeds_per_m2: f32,
    /// Spear colour scale.
    pub spear_colour_scale: f32,
    /// Mean spear diameter, metres.
    pub diameter_mean_m: f32,
    /// Shortest spear, metres.
    pub height_min_m: f32,
    /// Tallest spear, metres.
    pub height_max_m: f32,
    /// Tilt spread, radians.
    pub tilt_sd_rad: f32,
    /// Largest curvature, 1/m.
    pub curvature_max_per_m: f32,
    /// Exposure.
    pub exposure: f32,
    /// Gain, dB.
    pub gain_db: f32,
    /// Shot noise.
    pub shot_noise: f32,
    /// Read noise.
    pub read_noise: f32,
    /// Blur, pixels.
    pub blur_px: f32,
    /// Vignetting.
    pub vignetting: f32,
    /// Rig position along the bed, metres.
    pub rig_x_m: f32,
    /// Rig pitch, radians.
    pub rig_pitch_rad: f32,
    /// Rig roll, radians.
    pub rig_roll_rad: f32,
    /// Rig heave, metres.
    pub rig_heave_m: f32,
    /// Per-camera drift rotation (axis-angle vector), radians.
    pub camera_drift_rad: Vec<[f32; 3]>,
}

/// The seed of sample `index`.
#[must_use]
pub fn sample_seed(dataset_seed: u64, index: usize) -> u64 {
    let mut z = dataset_seed ^ (index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The split a sample belongs to, from its seed (stable when samples are added).
#[must_use]
pub fn split_of(split: &Split, seed: u64) -> &'static str {
    let u = (seed >> 11) as f64 / (1u64 << 53) as f64;
    if u < f64::from(split.train) {
        "train"
    } else if u < f64::from(split.train + split.val) {
        "val"
    } else {
        "test"
    }
}

/// Draws every randomised value of one sample; unrandomised values keep the base's.
#[must_use]
pub fn draw(cfg: &DatasetConfig, seed: u64) -> SampleParams {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0da7_a5e7);
    let r = &cfg.randomise;
    let b = &cfg.scene;
    let mut u = |range: Option<Range>, base: f32| range.map_or(base, |[a, c]| a + (c - a) * rng.random::<f32>());
    let led_intensity = u(r.led_intensity, b.lighting.led_intensity);
    let colour_temperature_k = u(r.colour_temperature_k, b.lighting.colour_temperature_k);
    let sun_elevation_rad = u(r.sun_elevation_rad, b.lighting.sun_elevation_rad);
    let soil_albedo_scale = u(r.soil_albedo_scale, 1.0);
    let soil_texture_variation = u(r.soil_texture_variation, b.bed.soil.albedo_variation);
    let soil_moisture = u(r.soil_moisture, b.bed.soil.moisture);
    let clods_per_m2 = u(r.clods_per_m2, b.bed.soil.clods_per_m2);
    let straw_per_m2 = u(r.straw_per_m2, b.bed.soil.straw_per_m2);
    let weeds_per_m2 = u(r.weeds_per_m2, b.bed.weeds.per_m2);
    let spear_colour_scale = u(r.spear_colour_scale, 1.0);
    let diameter_mean_m = u(r.diameter_mean_m, b.bed.spears.diameter_mean_m);
    let height_min_m = u(r.height_min_m, b.bed.spears.height_min_m);
    let height_max_m = u(r.height_max_m, b.bed.spears.height_max_m).max(height_min_m);
    let tilt_sd_rad = u(r.tilt_sd_rad, b.bed.spears.tilt_sd_rad);
    let curvature_max_per_m = u(r.curvature_max_per_m, b.bed.spears.curvature_max_per_m);
    let exposure = u(r.exposure, b.cameras.exposure);
    let gain_db = u(r.gain_db, b.cameras.gain_db);
    let shot_noise = u(r.shot_noise, b.cameras.shot_noise);
    let read_noise = u(r.read_noise, b.cameras.read_noise);
    let blur_px = u(r.blur_px, 0.0);
    let vignetting = u(r.vignetting, b.cameras.vignetting);
    let tilt = r.rig_tilt_rad.unwrap_or(0.0);
    let heave = r.rig_heave_m.unwrap_or(0.0);
    let rig_pitch_rad = u(Some([-tilt, tilt]), 0.0);
    let rig_roll_rad = u(Some([-tilt, tilt]), 0.0);
    let rig_heave_m = u(Some([-heave, heave]), 0.0);
    let rig_x_m = u(Some([0.1, cfg.bed_length_m - 1.0]), 0.0);
    let drift = r.camera_drift_rad.unwrap_or(0.0);
    let camera_drift_rad = (0..3)
        .map(|_| {
            let axis = Vec3::new(rng.random::<f32>() - 0.5, rng.random::<f32>() - 0.5, rng.random::<f32>() - 0.5).normalize_or(Vec3::X);
            (axis * drift * rng.random::<f32>()).to_array()
        })
        .collect();
    let cover_off = rng.random::<f32>() < r.cover_off_probability;
    let failed_light = (rng.random::<f32>() < r.one_light_failed_probability).then(|| rng.random_range(0..4usize));
    SampleParams {
        lighting_mode: if cover_off { LightingMode::CoverOff } else { b.lighting.mode },
        led_intensity,
        colour_temperature_k,
        failed_light,
        sun_elevation_rad,
        soil_albedo_scale,
        soil_texture_variation,
        soil_moisture,
        clods_per_m2,
        straw_per_m2,
        weeds_per_m2,
        spear_colour_scale,
        diameter_mean_m,
        height_min_m,
        height_max_m,
        tilt_sd_rad,
        curvature_max_per_m,
        exposure,
        gain_db,
        shot_noise,
        read_noise,
        blur_px,
        vignetting,
        rig_x_m,
        rig_pitch_rad,
        rig_roll_rad,
        rig_heave_m,
        camera_drift_rad,
    }
}

/// The scenario of one sample: the base with the drawn values applied.
#[must_use]
pub fn sample_scenario(cfg: &DatasetConfig, p: &SampleParams) -> Scenario {
    let mut s = cfg.scene.clone();
    s.bed.length_m = cfg.bed_length_m;
    // The rig stands within [0.1, L - 1] m: soil from 1.3 m before to 1.3 m after the row
    // covers the enclosure; the default apron is sized for a pass that starts earlier.
    s.bed.apron_m = s.bed.apron_m.min(1.3);
    s.bed.margin_m = s.bed.margin_m.min(0.3 * cfg.bed_length_m);
    s.lighting.mode = p.lighting_mode;
    s.lighting.led_intensity = p.led_intensity;
    s.lighting.colour_temperature_k = p.colour_temperature_k;
    s.lighting.failed_lights = p.failed_light.into_iter().collect();
    s.lighting.sun_elevation_rad = p.sun_elevation_rad;
    s.bed.soil.albedo_rgb = s.bed.soil.albedo_rgb.map(|c| (c * p.soil_albedo_scale).clamp(0.0, 1.0));
    s.bed.soil.albedo_variation = p.soil_texture_variation;
    s.bed.soil.moisture = p.soil_moisture;
    s.bed.soil.clods_per_m2 = p.clods_per_m2;
    s.bed.soil.straw_per_m2 = p.straw_per_m2;
    s.bed.weeds.per_m2 = p.weeds_per_m2;
    s.bed.spears.colour_rgb = s.bed.spears.colour_rgb.map(|c| (c * p.spear_colour_scale).clamp(0.0, 1.0));
    s.bed.spears.diameter_mean_m = p.diameter_mean_m;
    s.bed.spears.height_min_m = p.height_min_m;
    s.bed.spears.height_max_m = p.height_max_m;
    s.bed.spears.tilt_sd_rad = p.tilt_sd_rad;
    s.bed.spears.curvature_max_per_m = p.curvature_max_per_m;
    s.cameras.exposure = p.exposure;
    s.cameras.gain_db = p.gain_db;
    s.cameras.shot_noise = p.shot_noise;
    s.cameras.read_noise = p.read_noise;
    s.cameras.vignetting = p.vignetting;
    s
}
