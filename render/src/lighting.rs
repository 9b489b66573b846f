//! Lighting of the bed: the enclosure's four LEDs bounced off its interior (diffuse,
//! even light), a dim / failed-light variant, and a cover-off daylight mode (sun + sky).
//!
//! Each LED points outwards at the wall or roof panel nearest to it; that lit panel
//! re-emits diffusely, so it is modelled as a Lambertian virtual point light on the
//! panel, plus an ambient term for the further bounces. Radiometric scale is relative:
//! 1.0 puts soil of albedo 0.15 at about a quarter of full scale at nominal exposure.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::error::RenderError;

/// Which light reaches the bed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LightingMode {
    /// The darkened enclosure lit by its LEDs (the harvester's design).
    Enclosure,
    /// The cover is off: sun and sky, plus the LEDs if they are on.
    CoverOff,
}

/// Lighting settings (`[lighting]` in a scenario file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LightingParams {
    /// Enclosure or cover-off daylight.
    pub mode: LightingMode,
    /// Relative LED power (1 = nominal; 0.3-0.5 is a dim enclosure).
    pub led_intensity: f32,
    /// Indices (0-3: front, left, rear, right) of LEDs that have failed.
    pub failed_lights: Vec<usize>,
    /// LED colour temperature, kelvin (COOLON machine LEDs: about 5600 K).
    pub colour_temperature_k: f32,
    /// Sun elevation above the horizon, radians (cover-off mode).
    pub sun_elevation_rad: f32,
    /// Sun azimuth from +x towards +y, radians (cover-off mode).
    pub sun_azimuth_rad: f32,
    /// Relative sun irradiance (cover-off mode).
    pub sun_intensity: f32,
    /// Relative sky irradiance (cover-off mode).
    pub sky_intensity: f32,
    /// Daylight leaking into the closed enclosure, relative to the sky.
    pub daylight_leakage: f32,
}

impl Default for LightingParams {
    fn default() -> Self {
        Self {
            mode: LightingMode::Enclosure,
            led_intensity: 1.0,
            failed_lights: Vec::new(),
            colour_temperature_k: 5600.0,
            sun_elevation_rad: 50f32.to_radians(),
            sun_azimuth_rad: 30f32.to_radians(),
            sun_intensity: 3.0,
            sky_intensity: 1.0,
            daylight_leakage: 0.0,
        }
    }
}

impl LightingParams {
    /// Checks every value; errors name the key (`lighting.…`).
    ///
    /// # Errors
    /// [`RenderError::InvalidParameter`] for the first invalid value.
    pub fn validate(&self) -> Result<(), RenderError> {
        let bad = |key: &str, value: String, reason: &str| {
            Err(RenderError::InvalidParameter { key: format!("lighting.{key}"), value, reason: reason.into() })
        };
        if !(self.led_intensity >= 0.0 && self.led_intensity <= 100.0) {
            return bad("led_intensity", self.led_intensity.to_string(), "must be in [0, 100]");
        }
        if let Some(i) = self.failed_lights.iter().find(|&&i| i > 3) {
            return bad("failed_lights", i.to_string(), "light indices are 0-3");
        }
        if !(1000.0..=20000.0).contains(&self.colour_temperature_k) {
            return bad("colour_temperature_k", self.colour_temperature_k.to_string(), "must be in [1000, 20000] K");
        }
        if !(self.sun_elevation_rad >= 0.0 && self.sun_elevation_rad <= std::f32::consts::FRAC_PI_2) {
            return bad("sun_elevation_rad", self.sun_elevation_rad.to_string(), "must be in [0, pi/2]");
        }
        if !self.sun_azimuth_rad.is_finite() {
            return bad("sun_azimuth_rad", self.sun_azimuth_rad.to_string(), "must be finite");
        }
        for (k, v) in
            [("sun_intensity", self.sun_intensity), ("sky_intensity", self.sky_intensity), ("daylight_leakage", self.daylight_leakage)]
        {
            if !(0.0..=100.0).contains(&v) {
                return bad(k, v.to_string(), "must be in [0, 100]");
            }
        }
        Ok(())
    }

    /// Linear-RGB tint of a black body at the colour temperature, normalised to unit
    /// luminance (Tanner Helland's fit, good to a few percent over 1000-20000 K).
    #[must_use]
    pub fn led_rgb(&self) -> Vec3 {
        let t = self.colour_temperature_k / 100.0;
        let r = if t <= 66.0 { 255.0 } else { 329.7 * (t - 60.0).powf(-0.1332) };
        let g = if t <= 66.0 { 99.47 * t.ln() - 161.1 } else { 288.1 * (t - 60.0).powf(-0.0755) };
        let b = if t >= 66.0 {
            255.0
        } else if t <= 19.0 {
            0.0
        } else {
            138.5 * (t - 10.0).ln() - 305.0
        };
        let srgb = Vec3::new(r, g, b).clamp(Vec3::ZERO, Vec3::splat(255.0)) / 255.0;
        let lin = srgb.map(|c| if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) });
        let lum = 0.2126 * lin.x + 0.7152 * lin.y + 0.0722 * lin.z;
        lin / lum.max(1e-6)
    }

    /// Unit vector towards the sun, world frame.
    #[must_use]
    pub fn sun_direction(&self) -> Vec3 {
        let (e, a) = (self.sun_elevation_rad, self.sun_azimuth_rad);
        Vec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
    }
}
