//! The per-camera frame uniform: projection from the OpenCV intrinsics, the lit wall
//! patches of the LEDs, sun and sky, sensor settings and the macro albedo mapping.

use bytemuck::Zeroable;
use glam::{Affine3A, Mat4, Vec3, Vec4};

use super::Renderer;
use super::bed_upload::SceneGpu;
use super::gpu_types::{FrameGpu, LightGpu, mat};
use super::shadows::ShadowSetup;
use crate::camera::Intrinsics;
use crate::lighting::{LightingMode, LightingParams};

/// Near and far clip distances, metres.
const NEAR_M: f32 = 0.02;
pub(super) const FAR_M: f32 = 30.0;

/// Irradiance scales (relative radiometry: nominal soil at about a quarter of full scale).
const POWER_SCALE: f32 = 0.38;
const AMBIENT_SCALE: f32 = 0.8;
const SUN_SCALE: f32 = 1.0;
const SKY_SCALE: f32 = 0.6;

impl Renderer {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn frame_uniform(
        &self,
        scene: &SceneGpu,
        world_from_rig: Affine3A,
        world_from_camera: Affine3A,
        k: &Intrinsics,
        l: &LightingParams,
        frame_seed: u64,
        camera_index: usize,
        shadow: &ShadowSetup,
    ) -> FrameGpu {
        let (w, h) = (self.params.width as f32, self.params.height as f32);
        let camera_from_world = Mat4::from(world_from_camera.inverse());
        // OpenCV K to clip space; +0.5 maps OpenCV pixel centres to framebuffer centres.
        let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32 + 0.5, k.cy as f32 + 0.5);
        let a = FAR_M / (FAR_M - NEAR_M);
        let proj = Mat4::from_cols(
            Vec4::new(2.0 * fx / w, 0.0, 0.0, 0.0),
            Vec4::new(0.0, -2.0 * fy / h, 0.0, 0.0),
            Vec4::new(2.0 * cx / w - 1.0, 1.0 - 2.0 * cy / h, a, 1.0),
            Vec4::new(0.0, 0.0, -a * NEAR_M, 0.0),
        );
        let led = l.led_rgb();
        let enclosure_on = l.mode == LightingMode::Enclosure;
        let patches = light_patches(&scene.enclosure, world_from_rig, l);
        let mut lights = [LightGpu::zeroed(); 4];
        let mut total_power = 0.0;
        for (i, p) in patches.iter().enumerate() {
            total_power += p.power;
            lights[i] = LightGpu {
                pos_power: [p.position.x, p.position.y, p.position.z, POWER_SCALE * p.power],
                normal: [p.normal.x, p.normal.y, p.normal.z, 0.0],
            };
        }
        let ambient = AMBIENT_SCALE * total_power * 0.25 * scene.enclosure.interior_albedo;
        let (sun, sky) = if enclosure_on {
            (0.0, l.sky_intensity * l.daylight_leakage * SKY_SCALE)
        } else {
            (l.sun_intensity * SUN_SCALE, l.sky_intensity * SKY_SCALE)
        };
        let sun_dir = l.sun_direction();
        let noise_seed =
            (frame_seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (camera_index as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f)) as u32;
        let cam_pos = world_from_camera.translation;
        FrameGpu {
            view_proj: mat(proj * camera_from_world),
            camera_from_world: mat(camera_from_world),
            world_from_rig: mat(Mat4::from(world_from_rig)),
            cam_pos: [cam_pos.x, cam_pos.y, cam_pos.z, 1.0],
            ambient: [ambient * led.x, ambient * led.y, ambient * led.z, if enclosure_on || total_power > 0.0 { 4.0 } else { 0.0 }],
            sun: [sun_dir.x, sun_dir.y, sun_dir.z, sun],
            sky: [sky * 0.9, sky * 0.95, sky * 1.1, 0.0],
            light_rgb: [led.x, led.y, led.z, 0.0],
            camera: [self.params.exposure * self.params.gain(), self.params.vignetting, self.params.shot_noise, self.params.read_noise],
            intrinsics: [fx, fy, cx, cy],
            image: [w, h, f32::from_bits(noise_seed), if enclosure_on { 1.0 } else { 0.0 }],
            macro_map: [scene.macro_origin[0], scene.macro_origin[1], scene.macro_inv_texel, scene.layer_texels as f32],
            grain: [0.0, 0.0, scene.macro_height as f32, scene.macro_layers.saturating_sub(1) as f32],
            lights,
            shadow_region: shadow.passes[0].region,
            shadow_misc: [if shadow.sun { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0],
        }
    }
}

/// A lit wall patch: where an LED's beam meets the enclosure, re-emitting diffusely.
pub(super) struct LightPatch {
    pub(super) position: Vec3,
    normal: Vec3,
    pub(super) power: f32,
}

pub(super) fn light_patches(e: &scenes::Enclosure, world_from_rig: Affine3A, l: &LightingParams) -> Vec<LightPatch> {
    e.lights
        .iter()
        .take(4)
        .enumerate()
        .map(|(i, light)| {
            let power = if l.failed_lights.contains(&i) { 0.0 } else { light.power * l.led_intensity };
            let d = light.direction;
            let p = light.position_m;
            let t_wall = if d.x.abs() > 0.5 {
                ((if d.x > 0.0 { e.x_range_m[1] } else { e.x_range_m[0] }) - p.x) / d.x
            } else {
                (d.y.signum() * e.half_width_m - p.y) / d.y
            };
            let patch = p + d * t_wall.max(0.0) - Vec3::Z * 0.3;
            LightPatch { position: world_from_rig.transform_point3(patch), normal: world_from_rig.transform_vector3(-d), power }
        })
        .collect()
}
