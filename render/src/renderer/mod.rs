//! The renderer: uploads a bed once, then renders the three cameras at a rig pose.
//!
//! Geometry: the soil heightfield as a chunked triangle mesh (only chunks a camera can
//! see are drawn), spears as instances of one tube template bent and tapered in the
//! vertex shader exactly as [`scenes::Spear::point_at`] / [`scenes::radius_profile`]
//! describe, weed leaves as instanced strips, and the enclosure's interior. Outputs:
//! sRGB colour, and optionally depth along the optical axis (metres, as f32 bits in
//! an R32Uint target, 0 = no hit) and instance ids (R32Uint), read back per camera.
//!
//! This module holds [`Renderer`] and its output types; the long-lived GPU state is
//! split by concept (`pipelines`, `shadows`, `targets`, `bed_upload`, `instances`)
//! and a frame's work into `frame` (encoding), `uniforms`, `culling` and `readback`.

mod bed_upload;
mod culling;
mod frame;
mod gpu_types;
mod instances;
mod pass_timer;
mod pipelines;
mod readback;
mod shadows;
mod targets;
mod uniforms;

use glam::Affine3A;

use crate::camera::{CameraParams, Intrinsics};
use crate::error::RenderError;
use crate::gpu::Gpu;
use crate::post;
use bed_upload::SceneGpu;
pub use instances::{SpearInstance, SpearShape};
use instances::{leaf_template, spear_template, upload_template};
use pipelines::Pipelines;
use shadows::Shadows;
use targets::{Targets, align256};

/// Which images to produce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outputs {
    /// Depth along the optical axis, metres.
    pub depth: bool,
    /// Instance ids.
    pub id: bool,
}

impl Outputs {
    /// Colour only (the fastest).
    pub const RGB: Self = Self { depth: false, id: false };
    /// Colour, depth and ids.
    pub const ALL: Self = Self { depth: true, id: true };
}

/// One camera's rendered images and the exact model used.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraImage {
    /// Camera name.
    pub name: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// RGB8 (sRGB), row-major, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Depth along the optical axis (camera z), metres; 0 where nothing was hit.
    pub depth_m: Option<Vec<f32>>,
    /// Instance ids (0 = background, spears 1.., clutter >= `scenes::WEED_ID_BASE`).
    pub id: Option<Vec<u32>>,
    /// Intrinsics used.
    pub intrinsics: Intrinsics,
    /// Distortion (k1, k2, p1, p2, k3) applied to the images.
    pub distortion: [f64; 5],
    /// Camera pose in the world (OpenCV axes), metres.
    pub world_from_camera: Affine3A,
}

/// Renders a bed from the three cameras of the rig.
pub struct Renderer {
    gpu: std::sync::Arc<Gpu>,
    params: CameraParams,
    pipelines: Pipelines,
    bind_layout: wgpu::BindGroupLayout,
    albedo_sampler: wgpu::Sampler,
    targets: Vec<Targets>,
    spear_tpl: (wgpu::Buffer, wgpu::Buffer, u32),
    leaf_tpl: (wgpu::Buffer, wgpu::Buffer, u32),
    scene: Option<SceneGpu>,
    spear_ib: Option<wgpu::Buffer>,
    spear_x: Vec<f32>,
    spear_capacity: usize,
    padded_row: u32,
    distortion_maps: Option<post::DistortionMap>,
    shadows: Shadows,
    pass_timer: Option<pass_timer::PassTimer>,
    last_timing: RenderTiming,
}

/// Time spent by one [`Renderer::render`] call, milliseconds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RenderTiming {
    /// Recording and submitting the passes.
    pub encode_ms: f64,
    /// Waiting for the rasteriser to finish (the software GPU's work).
    pub gpu_ms: f64,
    /// Reading back and converting the images, lens distortion included.
    pub readback_ms: f64,
    /// Of `readback_ms`, applying the lens distortion (0 without distortion).
    pub distortion_ms: f64,
    /// GPU time of the ground shadow pass (timestamp queries; `None` when the device
    /// has none).
    pub shadow_pass_ms: Option<f64>,
    /// GPU time of each camera's scene pass, in camera order (empty without timestamps).
    pub camera_pass_ms: Vec<f64>,
}

impl Renderer {
    /// Creates a renderer for `cameras` (their settings; one target set per camera
    /// mount of the bed loaded later).
    ///
    /// # Errors
    /// No adapter, a device failure or invalid camera parameters.
    pub fn new(params: &CameraParams, camera_count: usize) -> Result<Self, RenderError> {
        params.validate()?;
        let gpu = Gpu::shared()?;
        check_resolution(params, &gpu)?;
        let device = &gpu.device;
        // Validation errors (a bad shader, a bad pipeline) become errors, not panics.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/scene.wgsl").into()),
        });
        let bind_layout = pipelines::frame_bind_layout(device);
        let pipelines = Pipelines::new(device, &shader, &bind_layout);
        let shadows = Shadows::new(device, &shader);
        let albedo_sampler = pipelines::albedo_sampler(device);
        let padded_row = align256(params.width * 4);
        let targets = (0..camera_count).map(|_| Targets::new(device, params, padded_row)).collect();
        let spear_tpl = upload_template(device, &spear_template());
        let leaf_tpl = upload_template(device, &leaf_template());
        let distortion_maps = params.has_distortion().then(|| post::DistortionMap::new(params));
        let pass_timer = pass_timer::PassTimer::new(&gpu, 1 + camera_count as u32);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(e.to_string()));
        }
        Ok(Self {
            gpu,
            params: params.clone(),
            pipelines,
            bind_layout,
            albedo_sampler,
            targets,
            spear_tpl,
            leaf_tpl,
            scene: None,
            spear_ib: None,
            spear_x: Vec::new(),
            spear_capacity: 0,
            padded_row,
            distortion_maps,
            shadows,
            pass_timer,
            last_timing: RenderTiming::default(),
        })
    }

    /// The adapter in use, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)".
    #[must_use]
    pub fn adapter_name(&self) -> &str {
        &self.gpu.adapter_name
    }

    /// The camera settings.
    #[must_use]
    pub fn camera_params(&self) -> &CameraParams {
        &self.params
    }

    /// Changes the sensor settings (exposure, gain, noise, vignetting, lens) between
    /// frames, e.g. for domain randomisation. The resolution is fixed at creation.
    ///
    /// # Errors
    /// Invalid parameters, or a resolution other than the renderer's.
    pub fn set_camera_params(&mut self, params: &CameraParams) -> Result<(), RenderError> {
        params.validate()?;
        if (params.width, params.height) != (self.params.width, self.params.height) {
            return Err(RenderError::InvalidParameter {
                key: "cameras.width".into(),
                value: format!("{}x{}", params.width, params.height),
                reason: format!("this renderer was created for {}x{}", self.params.width, self.params.height),
            });
        }
        if params.distortion != self.params.distortion
            || params.focal_length_m != self.params.focal_length_m
            || params.pixel_pitch_m != self.params.pixel_pitch_m
        {
            self.distortion_maps = params.has_distortion().then(|| post::DistortionMap::new(params));
        }
        self.params = params.clone();
        Ok(())
    }

    /// Where the last [`Renderer::render`] call spent its time.
    #[must_use]
    pub fn last_timing(&self) -> RenderTiming {
        self.last_timing.clone()
    }
}

/// Fails if the adapter cannot hold a `params`-sized target.
fn check_resolution(params: &CameraParams, gpu: &Gpu) -> Result<(), RenderError> {
    if params.width > gpu.max_texture_dimension || params.height > gpu.max_texture_dimension {
        return Err(RenderError::InvalidParameter {
            key: "cameras.width".into(),
            value: format!("{}x{}", params.width, params.height),
            reason: format!("the adapter allows at most {} pixels a side", gpu.max_texture_dimension),
        });
    }
    Ok(())
}
