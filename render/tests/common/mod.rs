//! Shared set-up of the render tests: the default bed seen from a rig pose.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use glam::Affine3A;
use render::{CameraImage, CameraParams, LightingParams, Outputs, Renderer};
use scenes::{Bed, BedParams};

pub struct Rendered {
    pub bed: Bed,
    pub images: Vec<CameraImage>,
    pub world_from_rig: Affine3A,
}

/// The default bed (generated from `seed`) rendered with frame seed 7.
pub fn render_default(params: &CameraParams, rig_x_m: f32, outputs: Outputs, seed: u64) -> Rendered {
    render_default_frame(params, rig_x_m, outputs, seed, 7)
}

/// The default bed (generated from `seed`) rendered with `frame_seed` seeding the
/// sensor noise.
pub fn render_default_frame(params: &CameraParams, rig_x_m: f32, outputs: Outputs, seed: u64, frame_seed: u64) -> Rendered {
    let bed = scenes::generate(&BedParams::default(), seed).unwrap();
    let mounts = &bed.enclosure.rig.cameras;
    let rig_from_cameras: Vec<Affine3A> = mounts.iter().map(scenes::CameraMount::rig_from_camera).collect();
    let names: Vec<String> = mounts.iter().map(|c| c.name.clone()).collect();
    let mut r = Renderer::new(params, mounts.len()).unwrap();
    r.load_bed(&bed).unwrap();
    let world_from_rig = Affine3A::from_translation(glam::Vec3::new(rig_x_m, 0.0, 0.0));
    let images = r.render(world_from_rig, &rig_from_cameras, &names, &LightingParams::default(), outputs, frame_seed).unwrap();
    Rendered { bed, images, world_from_rig }
}
