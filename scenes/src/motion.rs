//! The tractor's motion along the row: constant speed plus optional vibration
//! (pitch, roll, heave), the reason the cameras are calibrated online (docs/design.md §4).

use glam::{Affine3A, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// Vibration of the towed enclosure: each channel is the sum of two sinusoids at
/// `frequency_hz` and 1.618·`frequency_hz`, so the motion never repeats exactly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VibrationParams {
    /// Peak pitch (rotation about y), radians.
    pub pitch_amplitude_rad: f32,
    /// Peak roll (rotation about x), radians.
    pub roll_amplitude_rad: f32,
    /// Peak heave (vertical displacement), metres.
    pub heave_amplitude_m: f32,
    /// Base frequency, hertz.
    pub frequency_hz: f32,
}

impl Default for VibrationParams {
    fn default() -> Self {
        Self { pitch_amplitude_rad: 0.0, roll_amplitude_rad: 0.0, heave_amplitude_m: 0.0, frequency_hz: 2.0 }
    }
}

/// The tractor pulling the enclosure along +x.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TractorParams {
    /// Travel speed, metres per second (1-2 m/s is the target band).
    pub speed_m_per_s: f32,
    /// Rig x position at t = 0, world frame, metres.
    pub start_x_m: f32,
    /// Vibration of the enclosure.
    pub vibration: VibrationParams,
}

impl Default for TractorParams {
    fn default() -> Self {
        Self { speed_m_per_s: 1.0, start_x_m: -1.0, vibration: VibrationParams::default() }
    }
}

fn wobble(amplitude: f32, f_hz: f32, t_s: f32, phase: f32) -> f32 {
    let w = std::f32::consts::TAU * f_hz * t_s;
    amplitude * (0.7 * (w + phase).sin() + 0.3 * (1.618 * w + 2.0 * phase).sin())
}

impl TractorParams {
    /// Rig pose in the world at time `t_s` (seconds), including vibration.
    #[must_use]
    pub fn world_from_rig(&self, t_s: f32) -> Affine3A {
        let v = &self.vibration;
        let heave = wobble(v.heave_amplitude_m, v.frequency_hz, t_s, 0.0);
        let pitch = wobble(v.pitch_amplitude_rad, v.frequency_hz, t_s, 1.3);
        let roll = wobble(v.roll_amplitude_rad, v.frequency_hz, t_s, 2.9);
        let rot = Quat::from_rotation_y(pitch) * Quat::from_rotation_x(roll);
        Affine3A::from_rotation_translation(rot, Vec3::new(self.start_x_m + self.speed_m_per_s * t_s, 0.0, heave))
    }

    /// Nominal rig pose (no vibration) at time `t_s`.
    #[must_use]
    pub fn nominal_world_from_rig(&self, t_s: f32) -> Affine3A {
        Affine3A::from_translation(Vec3::new(self.start_x_m + self.speed_m_per_s * t_s, 0.0, 0.0))
    }
}
