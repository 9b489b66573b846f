//! `harvest-twin dataset`: domain-randomised synthetic training data (DESIGN §7).
//!
//! Every sample is a short bed drawn with its own seed, seen by the three cameras at a
//! randomised rig pose, under randomised light, soil, spears and sensor. Each drawn
//! value is recorded in `manifest.jsonl`, so a model's failure can be traced to the
//! conditions that caused it. Outputs:
//! - COCO instance segmentation with keypoints: `coco/images/*.png`,
//!   `coco/annotations.json` (categories `asparagus_spear` with keypoints base and
//!   tip, and `weed`; uncompressed RLE masks from the id images; bboxes; areas; every
//!   image's intrinsics and extrinsics in a `camera` field), plus the 16-bit instance
//!   id images the masks come from (`coco/ids/*.png`);
//! - depth pairs in the NYU-style layout: `depth/rgb/*.png`, `depth/depth/*.png`
//!   (16-bit millimetres along the optical axis), `depth/intrinsics.json`;
//! - `manifest.jsonl`: one line per finished sample (id, seed, split, drawn
//!   parameters, files, per-spear ground truth). It is the resume log (a
//!   [`JsonlLog`]): a re-run skips the samples it lists, so an interruption loses at
//!   most the sample in flight, and a line torn by a crash is cut away.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use glam::{Affine3A, Quat, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use render::{CameraImage, LightingMode, Outputs, Renderer};
use serde::{Deserialize, Serialize};

use crate::io::jsonl::JsonlLog;
use crate::render_cmd::{depth_mm_png, rows4, write_png};
use crate::scenario::Scenario;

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
            ("clods_per_m2", r.clods_per_m2, 0.0, 1e4),
            ("straw_per_m2", r.straw_per_m2, 0.0, 1e4),
            ("weeds_per_m2", r.weeds_per_m2, 0.0, 1e3),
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
        if self.samples == 0 {
            return Err("invalid value for `samples`: 0 (must be >= 1)".into());
        }
        self.scene.validate()
    }
}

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

#[derive(Debug, Serialize, Deserialize)]
struct ManifestLine {
    id: usize,
    seed: u64,
    split: String,
    params: SampleParams,
    files: Vec<String>,
    spears: Vec<crate::render_cmd::SpearTruth>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct CocoImage {
    id: u64,
    file_name: String,
    width: u32,
    height: u32,
    sample: usize,
    split: String,
    camera: CocoCamera,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct CocoCamera {
    name: String,
    #[serde(rename = "K")]
    k: [[f64; 3]; 3],
    distortion: [f64; 5],
    world_from_camera: [[f64; 4]; 4],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Rle {
    counts: Vec<u64>,
    size: [u32; 2],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct CocoAnnotation {
    id: u64,
    image_id: u64,
    category_id: u32,
    instance_id: u32,
    segmentation: Rle,
    area: u64,
    bbox: [f64; 4],
    iscrowd: u8,
    #[serde(skip_serializing_if = "Option::is_none")]
    keypoints: Option<[f64; 6]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    num_keypoints: Option<u32>,
}

#[derive(Debug, Serialize, Deserialize)]
struct SampleCoco {
    images: Vec<CocoImage>,
    annotations: Vec<CocoAnnotation>,
}

/// Per instance id: column-major (COCO) uncompressed run-length counts (starting with
/// a run of zeros), bbox corners and area, all in one pass over the id image: the mask
/// of an id toggles only where the id changes, so runs are differences of toggles.
fn instance_runs(ids: &[u32], w: usize, h: usize) -> std::collections::BTreeMap<u32, (Vec<u64>, [usize; 4], u64)> {
    use std::collections::BTreeMap;
    let mut toggles: BTreeMap<u32, Vec<u64>> = BTreeMap::new();
    let mut boxes: BTreeMap<u32, ([usize; 4], u64)> = BTreeMap::new();
    let mut prev = 0u32;
    let mut pos = 0u64;
    for x in 0..w {
        for y in 0..h {
            let id = ids[y * w + x];
            if id != prev {
                if prev != 0 {
                    toggles.entry(prev).or_default().push(pos);
                }
                if id != 0 {
                    toggles.entry(id).or_default().push(pos);
                }
                prev = id;
            }
            if id != 0 {
                let e = boxes.entry(id).or_insert(([usize::MAX, usize::MAX, 0, 0], 0));
                e.0 = [e.0[0].min(x), e.0[1].min(y), e.0[2].max(x), e.0[3].max(y)];
                e.1 += 1;
            }
            pos += 1;
        }
    }
    let total = pos;
    toggles
        .into_iter()
        .filter_map(|(id, t)| {
            let mut counts = Vec::with_capacity(t.len() + 2);
            let mut last = 0u64;
            for &p in &t {
                counts.push(p - last);
                last = p;
            }
            counts.push(total - last);
            boxes.get(&id).map(|&(bb, area)| (id, (counts, bb, area)))
        })
        .collect()
}

/// Rows of output per band of [`blur_rgb`].
const BLUR_BAND_ROWS: usize = 64;

/// Separable Gaussian blur of an RGB8 image (sigma in pixels), clamped borders.
///
/// Bands of rows in parallel, each with its own small f32 buffers (the band and its
/// kernel-radius halo): whole-image f32 planes are 38 MB at 2048x1536, above glibc's
/// largest mmap threshold, and mapping and unmapping them every image cost more kernel
/// time than the blur itself.
fn blur_rgb(rgb: &mut [u8], w: usize, h: usize, sigma: f32) {
    use rayon::prelude::*;
    if sigma < 0.3 || w == 0 || h == 0 {
        return;
    }
    let r = (3.0 * sigma).ceil() as usize;
    let k: Vec<f32> = (0..=2 * r).map(|i| (-((i as f32 - r as f32).powi(2)) / (2.0 * sigma * sigma)).exp()).collect();
    let norm: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / norm).collect();
    let w3 = w * 3;
    let src: &[u8] = rgb;
    let mut out = vec![0u8; src.len()];
    out.par_chunks_mut(BLUR_BAND_ROWS * w3).enumerate().for_each(|(band, out_band)| {
        let y0 = band * BLUR_BAND_ROWS;
        let rows = out_band.len() / w3;
        // Along x, for the band's rows and the halo (rows clamped at the image's edges).
        let mut tmp = vec![0.0f32; (rows + 2 * r) * w3];
        let mut line = vec![0.0f32; w3];
        for (t, trow) in tmp.chunks_mut(w3).enumerate() {
            let yy = (y0 + t).saturating_sub(r).min(h - 1);
            for (l, &v) in line.iter_mut().zip(&src[yy * w3..(yy + 1) * w3]) {
                *l = f32::from(v);
            }
            convolve_row(&line, trow, w, &k);
        }
        // Along y: output row i reads halo rows i ..= i + 2r.
        let mut acc = vec![0.0f32; w3];
        for (i, orow) in out_band.chunks_mut(w3).enumerate() {
            acc.fill(0.0);
            for (j, &kv) in k.iter().enumerate() {
                for (a, v) in acc.iter_mut().zip(&tmp[(i + j) * w3..(i + j + 1) * w3]) {
                    *a += kv * v;
                }
            }
            for (o, a) in orow.iter_mut().zip(&acc) {
                *o = (a + 0.5).clamp(0.0, 255.0) as u8;
            }
        }
    });
    rgb.copy_from_slice(&out);
}

/// One RGB row filtered along x by the normalised, centred kernel `k`, clamped at the
/// ends: one multiply-add of a shifted row per tap over the interior (which the compiler
/// vectorises), clamped taps only in the border columns.
fn convolve_row(s: &[f32], row: &mut [f32], w: usize, k: &[f32]) {
    let r = k.len() / 2;
    row.fill(0.0);
    if w > 2 * r {
        let (lo, hi) = (r * 3, (w - r) * 3);
        for (j, &kv) in k.iter().enumerate() {
            for (o, v) in row[lo..hi].iter_mut().zip(&s[j * 3..hi - lo + j * 3]) {
                *o += kv * v;
            }
        }
    }
    for x in (0..w).filter(|&x| x < r || x + r >= w) {
        for c in 0..3 {
            row[x * 3 + c] = k
                .iter()
                .enumerate()
                .map(|(j, kv)| {
                    let xx = (x + j).saturating_sub(r).min(w - 1);
                    kv * s[xx * 3 + c]
                })
                .sum();
        }
    }
}

/// Instance annotations of one camera image from its id and depth images.
fn annotate(img: &CameraImage, bed: &scenes::Bed, image_id: u64, next_id: &mut u64) -> Vec<CocoAnnotation> {
    let (w, h) = (img.width as usize, img.height as usize);
    let (Some(ids), Some(depth)) = (&img.id, &img.depth_m) else { return Vec::new() };
    let runs = instance_runs(ids, w, h);
    let cfw = img.world_from_camera.inverse();
    let k = img.intrinsics;
    let mut out = Vec::new();
    for (inst, (counts, [x0, y0, x1, y1], area)) in runs {
        let spear = (inst < scenes::WEED_ID_BASE).then(|| bed.spear(inst)).flatten();
        let is_weed = inst >= scenes::WEED_ID_BASE && bed.weeds.iter().any(|wd| wd.id == inst);
        if spear.is_none() && !is_weed {
            continue; // fern stubs are clutter without a category
        }
        let keypoints = spear.map(|s| {
            let mut kp = [0.0; 6];
            for (j, p) in [s.base_m, s.tip_m].iter().enumerate() {
                let q = cfw.transform_point3(*p);
                let Some([u, v]) = k.project([f64::from(q.x), f64::from(q.y), f64::from(q.z)]) else { continue };
                let (u, v) = if img.distortion.iter().any(|d| *d != 0.0) {
                    let (xd, yd) = render::distort(&img.distortion, f64::from(q.x / q.z), f64::from(q.y / q.z));
                    (k.fx * xd + k.cx, k.fy * yd + k.cy)
                } else {
                    (u, v)
                };
                let (ui, vi) = (u.round(), v.round());
                if ui < 0.0 || vi < 0.0 || ui >= w as f64 || vi >= h as f64 {
                    continue; // outside the image: v = 0
                }
                let i = vi as usize * w + ui as usize;
                // Visible (2) when the depth there reaches the keypoint, else occluded (1).
                let visible = ids[i] == inst || depth[i] >= q.z - 0.5 * s.diameter_m - 0.004;
                kp[3 * j] = u;
                kp[3 * j + 1] = v;
                kp[3 * j + 2] = if visible { 2.0 } else { 1.0 };
            }
            kp
        });
        out.push(CocoAnnotation {
            id: *next_id,
            image_id,
            category_id: if spear.is_some() { 1 } else { 2 },
            instance_id: inst,
            segmentation: Rle { counts, size: [img.height, img.width] },
            area,
            bbox: [x0 as f64, y0 as f64, (x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64],
            iscrowd: 0,
            num_keypoints: keypoints.map(|kp| u32::from(kp[2] > 0.0) + u32::from(kp[5] > 0.0)),
            keypoints,
        });
        *next_id += 1;
    }
    out
}

/// Options of a dataset run.
pub struct DatasetRun<'a> {
    /// The configuration.
    pub config: &'a DatasetConfig,
    /// Output folder.
    pub out: &'a Path,
    /// This shard (k, n): samples with index % n == k.
    pub shard: (usize, usize),
    /// Show a progress bar.
    pub progress: bool,
    /// Stop after this many newly written samples (for tests of resumption).
    pub limit: Option<usize>,
}

/// What a dataset run did.
#[derive(Debug, Serialize)]
pub struct DatasetSummary {
    /// Samples written by this run.
    pub written: usize,
    /// Samples found finished and skipped.
    pub skipped: usize,
    /// Wall time, seconds.
    pub wall_s: f64,
    /// Samples (three-camera frame sets with all labels) per second.
    pub samples_per_s: f64,
}

/// Generates (or resumes) a dataset.
///
/// # Errors
/// Renderer creation, bed generation or file writes; errors name the file.
pub fn run(opts: &DatasetRun<'_>) -> Result<DatasetSummary> {
    let t0 = std::time::Instant::now();
    let cfg = opts.config;
    let (k, n) = opts.shard;
    if n == 0 || k >= n {
        bail!("invalid shard {k}/{n}: K must be in 0..N");
    }
    let out = opts.out;
    let dirs = [
        out.join("coco/images"),
        out.join("coco/ids"),
        out.join("coco/samples"),
        out.join("depth/rgb"),
        out.join("depth/depth"),
        out.join("mcap"),
    ];
    for d in &dirs {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let manifest_path = out.join(if n == 1 { "manifest.jsonl".to_owned() } else { format!("manifest.shard{k}of{n}.jsonl") });
    let (manifest, finished) = JsonlLog::<ManifestLine>::open(&manifest_path)?;
    let done: BTreeSet<usize> = finished.iter().map(|m| m.id).collect();
    let todo: Vec<usize> = (0..cfg.samples).filter(|i| i % n == k && !done.contains(i)).collect();
    let skipped = (0..cfg.samples).filter(|i| i % n == k && done.contains(i)).count();
    let mut renderer = Renderer::new(&cfg.scene.cameras, 3)?;
    let bar = crate::progress::bar(opts.progress, todo.len() as u64, "samples");
    let mut written = 0;
    let todo: Vec<usize> = todo.into_iter().take(opts.limit.unwrap_or(usize::MAX)).collect();
    // The next sample's bed is generated on a second thread while this one renders and
    // encodes (the render and the encoders leave about half a core idle).
    let (beds_tx, beds_rx) = std::sync::mpsc::sync_channel::<Result<(usize, u64, SampleParams, Scenario, scenes::Bed)>>(1);
    std::thread::scope(|scope| -> Result<()> {
        scope.spawn(|| {
            for &index in &todo {
                let seed = sample_seed(cfg.seed, index);
                let params = draw(cfg, seed);
                let sc = sample_scenario(cfg, &params);
                let bed = scenes::generate(&sc.bed, seed).with_context(|| format!("sample {index}: generating the bed"));
                // A closed channel means the writer stopped (an error): nothing more to do.
                if beds_tx.send(bed.map(|b| (index, seed, params, sc, b))).is_err() {
                    break;
                }
            }
            drop(beds_tx);
        });
        for item in &beds_rx {
            let (index, seed, params, sc, bed) = item?;
            write_sample(cfg, out, &manifest, &mut renderer, index, seed, params, &sc, &bed)?;
            written += 1;
            bar.inc(1);
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    finalise(cfg, out)?;
    let wall_s = t0.elapsed().as_secs_f64();
    Ok(DatasetSummary { written, skipped, wall_s, samples_per_s: if wall_s > 0.0 { written as f64 / wall_s } else { 0.0 } })
}

/// Renders, labels and writes one sample; its manifest line is appended last (the
/// commit point).
#[allow(clippy::too_many_arguments)]
fn write_sample(
    cfg: &DatasetConfig,
    out: &Path,
    manifest: &JsonlLog<ManifestLine>,
    renderer: &mut Renderer,
    index: usize,
    seed: u64,
    params: SampleParams,
    sc: &Scenario,
    bed: &scenes::Bed,
) -> Result<()> {
    renderer.set_camera_params(&sc.cameras)?;
    renderer.load_bed(bed);
    let mounts = &bed.enclosure.rig.cameras;
    let rig_from_cameras: Vec<Affine3A> = mounts
        .iter()
        .zip(&params.camera_drift_rad)
        .map(|(m, d)| {
            let base = m.rig_from_camera();
            let drift = Quat::from_scaled_axis(Vec3::from_array(*d));
            Affine3A::from_mat3_translation(glam::Mat3::from_quat(drift) * glam::Mat3::from(base.matrix3), base.translation.into())
        })
        .collect();
    let names: Vec<String> = mounts.iter().map(|c| c.name.clone()).collect();
    let world_from_rig = Affine3A::from_rotation_translation(
        Quat::from_rotation_y(params.rig_pitch_rad) * Quat::from_rotation_x(params.rig_roll_rad),
        Vec3::new(params.rig_x_m, 0.0, params.rig_heave_m),
    );
    let mut images = renderer.render(world_from_rig, &rig_from_cameras, &names, &sc.lighting, Outputs::ALL, seed)?;
    let split = split_of(&cfg.split, seed).to_owned();
    let mut files = Vec::new();
    let mut coco = SampleCoco { images: Vec::new(), annotations: Vec::new() };
    let mut next_ann = (index as u64) * 100_000 + 1;
    {
        use rayon::prelude::*;
        images.par_iter_mut().for_each(|img| blur_rgb(&mut img.rgb, img.width as usize, img.height as usize, params.blur_px));
    }
    // PNG jobs: (relative path, samples, colour type); encoded in parallel below.
    let mut jobs: Vec<(String, Vec<u8>, image::ExtendedColorType, u32, u32)> = Vec::new();
    let mut links: Vec<(String, String)> = Vec::new();
    for (ci, img) in images.iter().enumerate() {
        let stem = format!("{index:06}_{}", img.name);
        let rgb_rel = format!("coco/images/{stem}.png");
        let depth_rgb_rel = format!("depth/rgb/{stem}.png");
        if cfg.formats.coco || cfg.formats.depth {
            let first = if cfg.formats.coco { &rgb_rel } else { &depth_rgb_rel };
            jobs.push((first.clone(), img.rgb.clone(), image::ExtendedColorType::Rgb8, img.width, img.height));
            files.push(first.clone());
            if cfg.formats.coco && cfg.formats.depth {
                links.push((rgb_rel.clone(), depth_rgb_rel.clone()));
                files.push(depth_rgb_rel.clone());
            }
        }
        if cfg.formats.coco {
            if let Some(ids) = &img.id {
                let id_rel = format!("coco/ids/{stem}.png");
                jobs.push((id_rel.clone(), crate::render_cmd::id16_png(ids), image::ExtendedColorType::L16, img.width, img.height));
                files.push(id_rel);
            }
            let image_id = (index as u64) * 10 + ci as u64 + 1;
            coco.annotations.extend(annotate(img, bed, image_id, &mut next_ann));
            coco.images.push(CocoImage {
                id: image_id,
                file_name: format!("images/{stem}.png"),
                width: img.width,
                height: img.height,
                sample: index,
                split: split.clone(),
                camera: CocoCamera {
                    name: img.name.clone(),
                    k: img.intrinsics.matrix(),
                    distortion: img.distortion,
                    world_from_camera: rows4(&img.world_from_camera),
                },
            });
        }
        if cfg.formats.depth
            && let Some(d) = &img.depth_m
        {
            let d_rel = format!("depth/depth/{stem}.png");
            jobs.push((d_rel.clone(), depth_mm_png(d), image::ExtendedColorType::L16, img.width, img.height));
            files.push(d_rel);
        }
    }
    {
        use rayon::prelude::*;
        jobs.par_iter().try_for_each(|(rel, data, colour, w, h)| write_png(&out.join(rel), *w, *h, data, *colour))?;
    }
    if cfg.formats.mcap {
        let rel = format!("mcap/{index:06}.mcap");
        let path = out.join(&rel);
        let f = std::fs::File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut rec = crate::mcap_out::Recorder::new(std::io::BufWriter::new(f))?;
        let t_ns = index as u64 * 1_000_000_000;
        rec.transforms(&world_from_rig, &images.iter().map(|i| (i.name.clone(), i.world_from_camera)).collect::<Vec<_>>(), &[], t_ns)?;
        for (img, first) in images.iter().zip(jobs.iter().filter(|j| j.2 == image::ExtendedColorType::Rgb8)) {
            let png = std::fs::read(out.join(&first.0)).with_context(|| format!("cannot read {}", first.0))?;
            rec.camera(img, &png, t_ns)?;
        }
        rec.spears(&bed.spears, t_ns)?;
        rec.finish().with_context(|| format!("writing {}", path.display()))?;
        files.push(rel);
    }
    // The same RGB image in both layouts: a hard link where the file system has them.
    for (src, dst) in &links {
        let (src, dst) = (out.join(src), out.join(dst));
        let _ = std::fs::remove_file(&dst);
        if std::fs::hard_link(&src, &dst).is_err() {
            std::fs::copy(&src, &dst).with_context(|| format!("cannot write {}", dst.display()))?;
        }
    }
    if cfg.formats.coco {
        let p = out.join(format!("coco/samples/{index:06}.json"));
        std::fs::write(&p, serde_json::to_vec(&coco)?).with_context(|| format!("cannot write {}", p.display()))?;
    }
    // The manifest line is the commit point of the sample: appended in one write.
    let line = ManifestLine { id: index, seed, split, params, files, spears: crate::render_cmd::spear_truth(bed) };
    manifest.append(&line)
}

/// Writes `coco/annotations.json` and `depth/intrinsics.json` from every finished
/// sample found in the output folder (all shards), in sample order. Called after each
/// run; `dataset-merge` is the same step for shards written on other machines.
///
/// # Errors
/// Unreadable per-sample files or a failed write.
pub fn finalise(cfg: &DatasetConfig, out: &Path) -> Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(out.join("coco/samples"))
        .with_context(|| format!("cannot list {}", out.join("coco/samples").display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    entries.sort();
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for p in &entries {
        let s: SampleCoco = serde_json::from_slice(&std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?)
            .with_context(|| format!("cannot parse {}", p.display()))?;
        images.extend(s.images);
        annotations.extend(s.annotations);
    }
    if cfg.formats.coco {
        let coco = serde_json::json!({
            "info": {"description": "harvest-twin synthetic asparagus dataset", "version": env!("CARGO_PKG_VERSION")},
            "licenses": [],
            "categories": [
                {"id": 1, "name": "asparagus_spear", "supercategory": "plant", "keypoints": ["base", "tip"], "skeleton": [[1, 2]]},
                {"id": 2, "name": "weed", "supercategory": "plant"}
            ],
            "images": images,
            "annotations": annotations,
        });
        let p = out.join("coco/annotations.json");
        std::fs::write(&p, serde_json::to_vec(&coco)?).with_context(|| format!("cannot write {}", p.display()))?;
    }
    if cfg.formats.depth {
        let k = cfg.scene.cameras.intrinsics();
        let intr = serde_json::json!({
            "width": cfg.scene.cameras.width,
            "height": cfg.scene.cameras.height,
            "K": k.matrix(),
            "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
            "distortion": cfg.scene.cameras.distortion,
            "depth_unit_m": 0.001,
            "depth_along": "optical axis (camera z); 0 = no surface",
        });
        let p = out.join("depth/intrinsics.json");
        std::fs::write(&p, serde_json::to_vec_pretty(&intr)?).with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::{blur_rgb, instance_runs};

    #[test]
    fn the_banded_blur_equals_a_direct_clamped_convolution() {
        // Direct reference: every tap clamped, one output value at a time, along x then y.
        fn direct(src: &[f32], w: usize, h: usize, k: &[f32], along_x: bool) -> Vec<f32> {
            let r = (k.len() / 2) as i64;
            let mut out = vec![0.0f32; src.len()];
            for y in 0..h {
                for x in 0..w {
                    for c in 0..3 {
                        out[(y * w + x) * 3 + c] = k
                            .iter()
                            .enumerate()
                            .map(|(j, kv)| {
                                let o = j as i64 - r;
                                let (xx, yy) = if along_x {
                                    ((x as i64 + o).clamp(0, w as i64 - 1) as usize, y)
                                } else {
                                    (x, (y as i64 + o).clamp(0, h as i64 - 1) as usize)
                                };
                                kv * src[(yy * w + xx) * 3 + c]
                            })
                            .sum();
                    }
                }
            }
            out
        }
        let sigma = 1.2f32;
        let r = (3.0 * sigma).ceil() as i64;
        let k: Vec<f32> = (-r..=r).map(|i| (-((i * i) as f32) / (2.0 * sigma * sigma)).exp()).collect();
        let norm: f32 = k.iter().sum();
        let k: Vec<f32> = k.iter().map(|v| v / norm).collect();
        // Several bands with a partial last one, and an image narrower than the kernel.
        for (w, h) in [(37usize, 150usize), (5, 4)] {
            let img: Vec<u8> = (0..w * h * 3).map(|i| ((i * 7919) % 251) as u8).collect();
            let f: Vec<f32> = img.iter().map(|&v| f32::from(v)).collect();
            let want: Vec<u8> =
                direct(&direct(&f, w, h, &k, true), w, h, &k, false).iter().map(|v| (v + 0.5).clamp(0.0, 255.0) as u8).collect();
            let mut got = img.clone();
            blur_rgb(&mut got, w, h, sigma);
            // Summation order differs: a value on a rounding boundary may go either way.
            let worst = got.iter().zip(&want).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0);
            let off = got.iter().zip(&want).filter(|(a, b)| a != b).count();
            assert!(worst <= 1 && off * 100 <= got.len(), "{w}x{h}: worst {worst}, {off} of {} differ", got.len());
        }
    }

    #[test]
    fn blur_keeps_flat_images_flat_and_spreads_an_impulse_symmetrically() {
        let (w, h) = (21, 15);
        let mut flat = vec![100u8; w * h * 3];
        blur_rgb(&mut flat, w, h, 1.5);
        assert!(flat.iter().all(|&v| v == 100));
        let mut img = vec![0u8; w * h * 3];
        img[(7 * w + 10) * 3 + 1] = 255;
        blur_rgb(&mut img, w, h, 1.0);
        let g = |x: usize, y: usize| img[(y * w + x) * 3 + 1];
        assert!(g(10, 7) > g(11, 7) && g(11, 7) > g(12, 7) && g(12, 7) > 0);
        assert_eq!((g(9, 7), g(10, 6)), (g(11, 7), g(10, 8)));
        // A 2-D Gaussian of sigma 1 puts 1/(2 pi) of its mass at the centre.
        assert!((f32::from(g(10, 7)) - 255.0 / std::f32::consts::TAU).abs() < 3.0);
    }

    #[test]
    fn instance_runs_match_a_direct_column_major_encoding() {
        let (w, h) = (5, 4);
        let ids: Vec<u32> = vec![0, 1, 1, 0, 2, 0, 1, 0, 0, 2, 3, 3, 0, 0, 2, 0, 0, 0, 1, 2];
        let runs = instance_runs(&ids, w, h);
        for (&id, (counts, bbox, area)) in &runs {
            let mut direct = Vec::new();
            let (mut cur, mut run) = (false, 0u64);
            for x in 0..w {
                for y in 0..h {
                    let v = ids[y * w + x] == id;
                    if v != cur {
                        direct.push(run);
                        (cur, run) = (v, 0);
                    }
                    run += 1;
                }
            }
            direct.push(run);
            assert_eq!(counts, &direct, "id {id}");
            assert_eq!(*area, ids.iter().filter(|&&i| i == id).count() as u64);
            let xs: Vec<usize> = (0..w * h).filter(|&i| ids[i] == id).map(|i| i % w).collect();
            assert_eq!((bbox[0], bbox[2]), (*xs.iter().min().unwrap(), *xs.iter().max().unwrap()));
        }
        assert_eq!(runs.keys().copied().collect::<Vec<_>>(), vec![1, 2, 3]);
    }
}
