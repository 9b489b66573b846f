//! The harvester's darkened enclosure, its LED lights and the camera bar (thesis §3.3.3).
//!
//! All positions are in the rig frame: origin on the ground under the camera bar, x in
//! the direction of travel, y across the bed (left positive), z up, metres.

use glam::{Affine3A, Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// One of the four LED lights on the roof perimeter bars.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Light {
    /// Position, rig frame, metres.
    pub position_m: Vec3,
    /// Unit direction the LED points to (outwards, at the enclosure's wall).
    pub direction: Vec3,
    /// Relative power (1 = nominal COOLON machine LED); 0 for a failed light.
    pub power: f32,
}

/// A camera on the camera bar: where it is and where its optical axis points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraMount {
    /// Camera name (`cam0`, `cam1`, `cam2`): file names follow it.
    pub name: String,
    /// Optical centre, rig frame, metres.
    pub position_m: Vec3,
    /// Ground point the optical axis goes through, rig frame, metres.
    pub look_at_m: Vec3,
}

impl CameraMount {
    /// The camera's pose in the rig frame, OpenCV axes (x right, y down, z along the
    /// optical axis), with no roll about the optical axis.
    #[must_use]
    pub fn rig_from_camera(&self) -> Affine3A {
        let z = (self.look_at_m - self.position_m).normalize_or(Vec3::NEG_Z);
        let x = z.cross(Vec3::Z).normalize_or(Vec3::NEG_Y);
        let y = z.cross(x);
        Affine3A::from_mat3_translation(Mat3::from_cols(x, y, z), self.position_m)
    }
}

/// The camera bar with its cameras.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rig {
    /// Height of the camera bar above the ground, metres (2/3 of the enclosure height).
    pub bar_height_m: f32,
    /// The three cameras, right to left.
    pub cameras: Vec<CameraMount>,
}

/// The darkened box towed over the bed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Enclosure {
    /// Rear and front wall positions along x, rig frame, metres.
    pub x_range_m: [f32; 2],
    /// Half width across y, metres.
    pub half_width_m: f32,
    /// Roof height, metres.
    pub height_m: f32,
    /// Diffuse reflectance of the interior walls and roof (they bounce the LED light).
    pub interior_albedo: f32,
    /// The four lights, one on each roof perimeter bar.
    pub lights: Vec<Light>,
    /// The camera bar.
    pub rig: Rig,
}

impl Enclosure {
    /// The nominal harvester: a 2.4 m x 1.4 m x 1.2 m box, the camera bar 0.8 m up
    /// (two thirds of the height), cameras at y = -0.45, 0, +0.45 m whose axes meet at
    /// (0.55, 0, 0) ahead of the bar, so that the toes of the three views meet at
    /// 35-40 degrees (docs/design.md §1).
    #[must_use]
    pub fn nominal() -> Self {
        let height_m = 1.2;
        let bar = height_m * 2.0 / 3.0;
        let (x0, x1, hw) = (-1.2f32, 1.2f32, 0.7f32);
        let look = Vec3::new(0.55, 0.0, 0.0);
        let cameras = [-0.45f32, 0.0, 0.45]
            .iter()
            .enumerate()
            .map(|(i, &y)| CameraMount { name: format!("cam{i}"), position_m: Vec3::new(0.0, y, bar), look_at_m: look })
            .collect();
        let lights = vec![
            Light { position_m: Vec3::new(x1 - 0.05, 0.0, height_m - 0.03), direction: Vec3::X, power: 1.0 },
            Light { position_m: Vec3::new(0.0, hw - 0.05, height_m - 0.03), direction: Vec3::Y, power: 1.0 },
            Light { position_m: Vec3::new(x0 + 0.05, 0.0, height_m - 0.03), direction: Vec3::NEG_X, power: 1.0 },
            Light { position_m: Vec3::new(0.0, -hw + 0.05, height_m - 0.03), direction: Vec3::NEG_Y, power: 1.0 },
        ];
        Self { x_range_m: [x0, x1], half_width_m: hw, height_m, interior_albedo: 0.8, lights, rig: Rig { bar_height_m: bar, cameras } }
    }
}
