//! The plain-data layouts shared with `scene.wgsl`: vertices, instances and uniforms,
//! `#[repr(C)]` and `Pod` so they are uploaded byte for byte.

use bytemuck::{Pod, Zeroable};
use glam::Mat4;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(super) struct SpearGpu {
    pub(super) m: [[f32; 4]; 4],
    pub(super) base_len: [f32; 4],
    pub(super) axis_rad: [f32; 4],
    pub(super) bend_taper: [f32; 4],
    pub(super) colour_purple: [f32; 4],
    pub(super) s_range: [f32; 2],
    pub(super) id: u32,
    pub(super) pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(super) struct LeafGpu {
    pub(super) centre_az: [f32; 4],
    pub(super) shape: [f32; 4],
    pub(super) colour: [f32; 4],
    pub(super) id: u32,
    pub(super) pad: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(super) struct Vertex {
    pub(super) pos: [f32; 3],
    pub(super) normal: [f32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(super) struct LightGpu {
    pub(super) pos_power: [f32; 4],
    pub(super) normal: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(super) struct FrameGpu {
    pub(super) view_proj: [[f32; 4]; 4],
    pub(super) camera_from_world: [[f32; 4]; 4],
    pub(super) world_from_rig: [[f32; 4]; 4],
    pub(super) cam_pos: [f32; 4],
    pub(super) ambient: [f32; 4],
    pub(super) sun: [f32; 4],
    pub(super) sky: [f32; 4],
    pub(super) light_rgb: [f32; 4],
    pub(super) camera: [f32; 4],
    pub(super) intrinsics: [f32; 4],
    pub(super) image: [f32; 4],
    pub(super) macro_map: [f32; 4],
    pub(super) grain: [f32; 4],
    pub(super) lights: [LightGpu; 4],
    pub(super) shadow_region: [f32; 4],
    pub(super) shadow_misc: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(super) struct ShadowPassGpu {
    pub(super) light: [f32; 4],
    pub(super) region: [f32; 4],
}

/// A matrix as the shader's column-major `mat4x4<f32>`.
pub(super) fn mat(m: Mat4) -> [[f32; 4]; 4] {
    m.to_cols_array_2d()
}
