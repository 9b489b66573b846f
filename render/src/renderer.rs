//! The renderer: uploads a bed once, then renders the three cameras at a rig pose.
//!
//! Geometry: the soil heightfield as a chunked triangle mesh (only chunks a camera can
//! see are drawn), spears as instances of one tube template bent and tapered in the
//! vertex shader exactly as [`scenes::Spear::point_at`] / [`scenes::radius_profile`]
//! describe, weed leaves as instanced strips, and the enclosure's interior. Outputs:
//! sRGB colour, and optionally depth along the optical axis (metres, as f32 bits in
//! an R32Uint target, 0 = no hit) and instance ids (R32Uint), read back per camera.

use bytemuck::{Pod, Zeroable};
use glam::{Affine3A, Mat4, Vec3, Vec4};
use scenes::{Bed, Spear, Weed};

use crate::camera::{CameraParams, Intrinsics};
use crate::error::RenderError;
use crate::gpu::Gpu;
use crate::lighting::{LightingMode, LightingParams};
use crate::post;

/// Soil mesh chunk length along x, grid cells.
const CHUNK_CELLS: usize = 8;
/// Macro albedo is stored as sqrt(linear) in plain Rgba8Unorm and squared in the
/// shader: decoding sRGB textures per texel is a large part of llvmpipe's sampling cost.
const SQRT_FROM_SRGB: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        t[i] = sqrt_code(i as f64 / 255.0);
        i += 1;
    }
    t
};

const fn sqrt_code(srgb: f64) -> u8 {
    // sRGB decode, then sqrt, in const-evaluable arithmetic (Newton iterations).
    let x = if srgb <= 0.04045 { srgb / 12.92 } else { pow24((srgb + 0.055) / 1.055) };
    let mut r = 1.0;
    let mut k = 0;
    while k < 40 {
        r = 0.5 * (r + x / r);
        k += 1;
    }
    (r * 255.0 + 0.5) as u8
}

/// x^2.4 for x in [0, 1] (exp/ln are not const): x^2 · x^0.4 with x^0.4 by bisection.
const fn pow24(x: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut k = 0;
    while k < 60 {
        let m = 0.5 * (lo + hi);
        // m^5 vs x^2  <=>  m vs x^0.4
        if m * m * m * m * m < x * x {
            lo = m
        } else {
            hi = m
        }
        k += 1;
    }
    x * x * 0.5 * (lo + hi)
}

/// Macro albedo texture layer width, texels (keeps every layer within GPU limits).
const LAYER_TEXELS: usize = 4096;
/// Near and far clip distances, metres.
const NEAR_M: f32 = 0.02;
const FAR_M: f32 = 30.0;
/// Ground shadow map: rig-relative region covered (x0, x1, half width), metres, and
/// its texel, metres. Coarse on purpose: the LED patches are large and diffuse, and a
/// bilinear lookup in 6 mm texels gives soft edges at one texture sample per pixel.
const SHADOW_REGION_M: [f32; 3] = [-0.6, 1.6, 0.75];
const SHADOW_TEXEL_M: f32 = 0.006;
/// Shadow passes: the four LEDs (or the sun, in channel 0).
const SHADOW_LIGHTS: usize = 4;
/// How far beyond its base a spear can reach along x (fallen spears), metres.
const SPEAR_REACH_M: f32 = 0.45;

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

/// A spear as the renderer draws it: its shape in its own frame, a rigid transform
/// into the world (identity while it stands), and the part of it drawn (s range), so
/// that a cut spear is a stump [0, s_cut] plus a moving piece [s_cut, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpearInstance {
    /// The shape (centreline, radius profile, colour) in its own frame.
    pub shape: SpearShape,
    /// Rigid transform applied to the shape, world frame.
    pub world_from_shape: Affine3A,
    /// Drawn part of the centreline, [s0, s1] within [0, 1].
    pub s_range: [f32; 2],
    /// Instance id written to the id image.
    pub id: u32,
}

/// The geometric and colour description of a spear (see [`scenes::Spear`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpearShape {
    /// Base centre, metres.
    pub base_m: Vec3,
    /// Unit axis at the base.
    pub axis: Vec3,
    /// Curvature vector, 1/m.
    pub bend_per_m: Vec3,
    /// Centreline length, metres.
    pub length_m: f32,
    /// Base radius, metres.
    pub radius_m: f32,
    /// Tip/base radius ratio.
    pub taper: f32,
    /// Linear-RGB colour.
    pub colour_rgb: [f32; 3],
    /// Purple tint.
    pub purple: f32,
}

impl SpearInstance {
    /// A standing spear, drawn whole.
    #[must_use]
    pub fn standing(s: &Spear) -> Self {
        Self {
            shape: SpearShape {
                base_m: s.base_m,
                axis: s.axis,
                bend_per_m: s.bend_per_m,
                length_m: s.length_m,
                radius_m: 0.5 * s.diameter_m,
                taper: s.taper,
                colour_rgb: s.colour_rgb,
                purple: s.purple,
            },
            world_from_shape: Affine3A::IDENTITY,
            s_range: [0.0, 1.0],
            id: s.id,
        }
    }

    fn world_x(&self) -> f32 {
        self.world_from_shape.transform_point3(self.shape.base_m).x
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SpearGpu {
    m: [[f32; 4]; 4],
    base_len: [f32; 4],
    axis_rad: [f32; 4],
    bend_taper: [f32; 4],
    colour_purple: [f32; 4],
    s_range: [f32; 2],
    id: u32,
    pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct LeafGpu {
    centre_az: [f32; 4],
    shape: [f32; 4],
    colour: [f32; 4],
    id: u32,
    pad: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Vertex {
    pos: [f32; 3],
    normal: [f32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct LightGpu {
    pos_power: [f32; 4],
    normal: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct FrameGpu {
    view_proj: [[f32; 4]; 4],
    camera_from_world: [[f32; 4]; 4],
    world_from_rig: [[f32; 4]; 4],
    cam_pos: [f32; 4],
    ambient: [f32; 4],
    sun: [f32; 4],
    sky: [f32; 4],
    light_rgb: [f32; 4],
    camera: [f32; 4],
    intrinsics: [f32; 4],
    image: [f32; 4],
    macro_map: [f32; 4],
    grain: [f32; 4],
    lights: [LightGpu; 4],
    shadow_region: [f32; 4],
    shadow_misc: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ShadowPassGpu {
    light: [f32; 4],
    region: [f32; 4],
}

struct Targets {
    colour: wgpu::Texture,
    depth_bits: wgpu::Texture,
    id: wgpu::Texture,
    colour_view: wgpu::TextureView,
    depth_bits_view: wgpu::TextureView,
    id_view: wgpu::TextureView,
    zbuf_view: wgpu::TextureView,
    readback: [wgpu::Buffer; 3],
    uniform: wgpu::Buffer,
    bind_group: Option<wgpu::BindGroup>,
}

struct Pipelines {
    soil: [wgpu::RenderPipeline; 2],
    spear: [wgpu::RenderPipeline; 2],
    leaf: [wgpu::RenderPipeline; 2],
    wall: [wgpu::RenderPipeline; 2],
}

struct SceneGpu {
    soil_vb: wgpu::Buffer,
    soil_ib: wgpu::Buffer,
    /// Per chunk: (x_min, x_max, first index, index count).
    soil_chunks: Vec<(f32, f32, u32, u32)>,
    wall_vb: wgpu::Buffer,
    wall_count: u32,
    leaf_ib: Option<wgpu::Buffer>,
    /// Leaf instances sorted by x, with their x for culling.
    leaf_x: Vec<f32>,
    textures_bind: wgpu::BindGroupLayout,
    macro_view: wgpu::TextureView,
    grain_view: wgpu::TextureView,
    macro_origin: [f32; 2],
    macro_inv_texel: f32,
    macro_height: u32,
    layer_texels: u32,
    macro_layers: u32,
    enclosure: scenes::Enclosure,
}

/// Renders a bed from the three cameras of the rig.
pub struct Renderer {
    gpu: std::sync::Arc<Gpu>,
    params: CameraParams,
    pipelines: Pipelines,
    bind_layout: wgpu::BindGroupLayout,
    samplers: (wgpu::Sampler, wgpu::Sampler),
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
    last_timing: RenderTiming,
}

/// Time spent by one [`Renderer::render`] call, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct RenderTiming {
    /// Recording and submitting the passes.
    pub encode_ms: f64,
    /// Waiting for the rasteriser to finish (the software GPU's work).
    pub gpu_ms: f64,
    /// Reading back and converting the images (and lens distortion, if any).
    pub readback_ms: f64,
}

struct Shadows {
    /// One pipeline per light: each writes only its own channel.
    pipelines: Vec<wgpu::RenderPipeline>,
    view: wgpu::TextureView,
    uniforms: Vec<wgpu::Buffer>,
    bind_groups: Vec<wgpu::BindGroup>,
}

fn align256(n: u32) -> u32 {
    n.div_ceil(256) * 256
}

fn mat(m: Mat4) -> [[f32; 4]; 4] {
    m.to_cols_array_2d()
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
        if params.width > gpu.max_texture_dimension || params.height > gpu.max_texture_dimension {
            return Err(RenderError::InvalidParameter {
                key: "cameras.width".into(),
                value: format!("{}x{}", params.width, params.height),
                reason: format!("the adapter allows at most {} pixels a side", gpu.max_texture_dimension),
            });
        }
        let device = &gpu.device;
        // Validation errors (a bad shader, a bad pipeline) become errors, not panics.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../shaders/scene.wgsl").into()),
        });
        let texture = |binding, view_dimension| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: true },
                view_dimension,
                multisampled: false,
            },
            count: None,
        };
        let sampler = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
            count: None,
        };
        let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                texture(1, wgpu::TextureViewDimension::D2Array), // macro albedo
                texture(2, wgpu::TextureViewDimension::D2),      // grain
                sampler(3),
                sampler(4),
                texture(5, wgpu::TextureViewDimension::D2), // ground shadow map
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
        };
        let tpl_layout = wgpu::VertexBufferLayout {
            array_stride: 8,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x2],
        };
        let spear_inst = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<SpearGpu>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &wgpu::vertex_attr_array![
                2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
                6 => Float32x4, 7 => Float32x4, 8 => Float32x4, 9 => Float32x4,
                10 => Float32x2, 11 => Uint32
            ],
        };
        let leaf_inst = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<LeafGpu>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &wgpu::vertex_attr_array![2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Uint32],
        };
        let make = |vs: &str, fs: &str, buffers: &[Option<wgpu::VertexBufferLayout>], full: bool, cull: Option<wgpu::Face>| {
            let colour = Some(wgpu::ColorTargetState {
                format: wgpu::TextureFormat::Rgba8UnormSrgb,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            });
            let u32t =
                Some(wgpu::ColorTargetState { format: wgpu::TextureFormat::R32Uint, blend: None, write_mask: wgpu::ColorWrites::ALL });
            let targets_full = [colour.clone(), u32t.clone(), u32t];
            let targets_rgb = [colour];
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(fs),
                layout: Some(&layout),
                vertex: wgpu::VertexState { module: &shader, entry_point: Some(vs), compilation_options: Default::default(), buffers },
                primitive: wgpu::PrimitiveState { cull_mode: cull, ..Default::default() },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: wgpu::TextureFormat::Depth32Float,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: wgpu::StencilState::default(),
                    bias: wgpu::DepthBiasState::default(),
                }),
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: if full { &targets_full } else { &targets_rgb },
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let pair = |vs: &str, fs: &str, buffers: &[Option<wgpu::VertexBufferLayout>], cull: Option<wgpu::Face>| {
            [make(vs, fs, buffers, false, cull), make(vs, &format!("{fs}_full"), buffers, true, cull)]
        };
        let pipelines = Pipelines {
            soil: pair("vs_soil", "fs_soil", &[Some(vertex_layout.clone())], None),
            spear: pair("vs_spear", "fs_spear", &[Some(tpl_layout.clone()), Some(spear_inst.clone())], Some(wgpu::Face::Back)),
            leaf: pair("vs_leaf", "fs_leaf", &[Some(tpl_layout.clone()), Some(leaf_inst)], None),
            wall: pair("vs_wall", "fs_wall", &[Some(vertex_layout)], None),
        };
        let shadows = Self::make_shadows(device, &shader, &tpl_layout, &spear_inst);
        let sampler = |mode| {
            device.create_sampler(&wgpu::SamplerDescriptor {
                address_mode_u: mode,
                address_mode_v: mode,
                address_mode_w: mode,
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                ..Default::default()
            })
        };
        let samplers = (sampler(wgpu::AddressMode::ClampToEdge), sampler(wgpu::AddressMode::Repeat));
        let padded_row = align256(params.width * 4);
        let targets = (0..camera_count).map(|_| Self::make_targets(device, params, padded_row)).collect();
        let spear_tpl = Self::upload_template(device, &spear_template());
        let leaf_tpl = Self::upload_template(device, &leaf_template());
        let distortion_maps = params.has_distortion().then(|| post::DistortionMap::new(params));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(e.to_string()));
        }
        Ok(Self {
            gpu,
            params: params.clone(),
            pipelines,
            bind_layout,
            samplers,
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
            last_timing: RenderTiming::default(),
        })
    }

    fn make_shadows(
        device: &wgpu::Device,
        shader: &wgpu::ShaderModule,
        tpl: &wgpu::VertexBufferLayout,
        inst: &wgpu::VertexBufferLayout,
    ) -> Shadows {
        let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow pass"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 7,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow"),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        let max = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Max,
        };
        let masks = [wgpu::ColorWrites::RED, wgpu::ColorWrites::GREEN, wgpu::ColorWrites::BLUE, wgpu::ColorWrites::ALPHA];
        let pipelines = masks
            .iter()
            .map(|&write_mask| {
                device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                    label: Some("spear shadows"),
                    layout: Some(&layout),
                    vertex: wgpu::VertexState {
                        module: shader,
                        entry_point: Some("vs_spear_shadow"),
                        compilation_options: Default::default(),
                        buffers: &[Some(tpl.clone()), Some(inst.clone())],
                    },
                    primitive: wgpu::PrimitiveState::default(),
                    depth_stencil: None,
                    multisample: wgpu::MultisampleState::default(),
                    fragment: Some(wgpu::FragmentState {
                        module: shader,
                        entry_point: Some("fs_shadow"),
                        compilation_options: Default::default(),
                        targets: &[Some(wgpu::ColorTargetState {
                            format: wgpu::TextureFormat::Rgba8Unorm,
                            blend: Some(wgpu::BlendState { color: max, alpha: max }),
                            write_mask,
                        })],
                    }),
                    multiview_mask: None,
                    cache: None,
                })
            })
            .collect();
        let size = (
            ((SHADOW_REGION_M[1] - SHADOW_REGION_M[0]) / SHADOW_TEXEL_M).ceil() as u32,
            (2.0 * SHADOW_REGION_M[2] / SHADOW_TEXEL_M).ceil() as u32,
        );
        let tex = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("ground shadow map"),
            size: wgpu::Extent3d { width: size.0, height: size.1, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let view = tex.create_view(&Default::default());
        let uniforms: Vec<wgpu::Buffer> = (0..SHADOW_LIGHTS)
            .map(|_| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("shadow pass"),
                    size: std::mem::size_of::<ShadowPassGpu>() as u64,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            })
            .collect();
        let bind_groups = uniforms
            .iter()
            .map(|u| {
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("shadow pass"),
                    layout: &bgl,
                    entries: &[wgpu::BindGroupEntry { binding: 7, resource: u.as_entire_binding() }],
                })
            })
            .collect();
        Shadows { pipelines, view, uniforms, bind_groups }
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

    fn make_targets(device: &wgpu::Device, p: &CameraParams, padded_row: u32) -> Targets {
        let size = wgpu::Extent3d { width: p.width, height: p.height, depth_or_array_layers: 1 };
        let tex = |format, label| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            })
        };
        let colour = tex(wgpu::TextureFormat::Rgba8UnormSrgb, "colour");
        let depth_bits = tex(wgpu::TextureFormat::R32Uint, "depth bits");
        let id = tex(wgpu::TextureFormat::R32Uint, "id");
        let zbuf = tex(wgpu::TextureFormat::Depth32Float, "zbuf");
        let rb = || {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: u64::from(padded_row) * u64::from(p.height),
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            })
        };
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame uniform"),
            size: std::mem::size_of::<FrameGpu>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Targets {
            colour_view: colour.create_view(&Default::default()),
            depth_bits_view: depth_bits.create_view(&Default::default()),
            id_view: id.create_view(&Default::default()),
            zbuf_view: zbuf.create_view(&Default::default()),
            colour,
            depth_bits,
            id,
            readback: [rb(), rb(), rb()],
            uniform,
            bind_group: None,
        }
    }

    fn upload_template(device: &wgpu::Device, (verts, idx): &(Vec<[f32; 2]>, Vec<u32>)) -> (wgpu::Buffer, wgpu::Buffer, u32) {
        use wgpu::util::DeviceExt;
        let vb = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("template"),
            contents: bytemuck::cast_slice(verts),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let ib = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("template idx"),
            contents: bytemuck::cast_slice(idx),
            usage: wgpu::BufferUsages::INDEX,
        });
        (vb, ib, u32::try_from(idx.len()).unwrap_or(u32::MAX))
    }

    /// Uploads a bed: soil mesh and textures, spears (standing), weeds, enclosure.
    pub fn load_bed(&mut self, bed: &Bed) {
        use wgpu::util::DeviceExt;
        let device = &self.gpu.device;
        let hf = &bed.soil;
        let mut verts = Vec::with_capacity(hf.nx * hf.ny);
        for j in 0..hf.ny {
            for i in 0..hf.nx {
                let x = hf.origin_m.x + i as f32 * hf.spacing_m;
                let y = hf.origin_m.y + j as f32 * hf.spacing_m;
                let n = hf.normal_at(x, y);
                verts.push(Vertex { pos: [x, y, hf.node(i, j)], normal: n.to_array() });
            }
        }
        let mut idx: Vec<u32> = Vec::with_capacity((hf.nx - 1) * (hf.ny - 1) * 6);
        let mut soil_chunks = Vec::new();
        let v = |i: usize, j: usize| u32::try_from(j * hf.nx + i).unwrap_or(u32::MAX);
        let mut i0 = 0;
        while i0 < hf.nx - 1 {
            let i1 = (i0 + CHUNK_CELLS).min(hf.nx - 1);
            let first = u32::try_from(idx.len()).unwrap_or(u32::MAX);
            for j in 0..hf.ny - 1 {
                for i in i0..i1 {
                    // The (0,0)-(1,1) diagonal split of `Heightfield::height_at`.
                    idx.extend_from_slice(&[v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j), v(i + 1, j + 1), v(i, j + 1)]);
                }
            }
            let count = u32::try_from(idx.len()).unwrap_or(u32::MAX) - first;
            let x0 = hf.origin_m.x + i0 as f32 * hf.spacing_m;
            let x1 = hf.origin_m.x + i1 as f32 * hf.spacing_m;
            soil_chunks.push((x0, x1, first, count));
            i0 = i1;
        }
        let soil_vb = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("soil"),
            contents: bytemuck::cast_slice(&verts),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let soil_ib = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("soil idx"),
            contents: bytemuck::cast_slice(&idx),
            usage: wgpu::BufferUsages::INDEX,
        });
        let walls = wall_mesh(&bed.enclosure);
        let wall_vb = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("walls"),
            contents: bytemuck::cast_slice(&walls),
            usage: wgpu::BufferUsages::VERTEX,
        });
        // Leaves, sorted by x for culling.
        let mut leaves: Vec<(f32, LeafGpu)> = Vec::new();
        for w in &bed.weeds {
            leaves.extend(leaf_instances(w).into_iter().map(|l| (w.centre_m.x, l)));
        }
        leaves.sort_by(|a, b| a.0.total_cmp(&b.0));
        let leaf_x = leaves.iter().map(|l| l.0).collect();
        let leaf_data: Vec<LeafGpu> = leaves.iter().map(|l| l.1).collect();
        let leaf_ib = (!leaf_data.is_empty()).then(|| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("leaves"),
                contents: bytemuck::cast_slice(&leaf_data),
                usage: wgpu::BufferUsages::VERTEX,
            })
        });
        // Macro albedo as a texture array of LAYER_TEXELS-wide strips along x.
        let a = &bed.albedo;
        let layer_w = a.width.min(LAYER_TEXELS);
        let layers = a.width.div_ceil(layer_w);
        let mut data = vec![0u8; layer_w * a.height * layers * 4];
        for l in 0..layers {
            for j in 0..a.height {
                for i in 0..layer_w {
                    let src_i = (l * layer_w + i).min(a.width - 1);
                    let s = (j * a.width + src_i) * 4;
                    let d = ((l * a.height + j) * layer_w + i) * 4;
                    for c in 0..4 {
                        data[d + c] = SQRT_FROM_SRGB[usize::from(a.macro_srgba8[s + c])];
                    }
                }
            }
        }
        let to_u32 = |n: usize| u32::try_from(n).unwrap_or(u32::MAX);
        let macro_tex = device.create_texture_with_data(
            &self.gpu.queue,
            &wgpu::TextureDescriptor {
                label: Some("macro albedo"),
                size: wgpu::Extent3d { width: to_u32(layer_w), height: to_u32(a.height), depth_or_array_layers: to_u32(layers) },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &data,
        );
        let grain_tex = device.create_texture_with_data(
            &self.gpu.queue,
            &wgpu::TextureDescriptor {
                label: Some("grain"),
                size: wgpu::Extent3d { width: to_u32(a.grain_size), height: to_u32(a.grain_size), depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::R8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &a.grain_r8,
        );
        let macro_view = macro_tex
            .create_view(&wgpu::TextureViewDescriptor { dimension: Some(wgpu::TextureViewDimension::D2Array), ..Default::default() });
        let grain_view = grain_tex.create_view(&Default::default());
        self.scene = Some(SceneGpu {
            soil_vb,
            soil_ib,
            soil_chunks,
            wall_vb,
            wall_count: u32::try_from(walls.len()).unwrap_or(0),
            leaf_ib,
            leaf_x,
            textures_bind: self.bind_layout.clone(),
            macro_view,
            grain_view,
            macro_origin: a.origin_m.to_array(),
            macro_inv_texel: 1.0 / a.texel_m,
            macro_height: to_u32(a.height),
            layer_texels: to_u32(layer_w),
            macro_layers: to_u32(layers),
            enclosure: bed.enclosure.clone(),
        });
        if let Some(scene) = &self.scene {
            for t in &mut self.targets {
                t.bind_group = Some(make_bind_group(&self.gpu.device, scene, &t.uniform, &self.samplers, &self.shadows));
            }
        }
        let mut spears: Vec<SpearInstance> = bed.spears.iter().map(SpearInstance::standing).collect();
        spears.extend(bed.stubs.iter().map(SpearInstance::standing));
        self.set_spears(&spears);
    }

    /// Replaces the drawn spears (e.g. with stumps and flying cut pieces from the
    /// physics). Instances are sorted by x internally for culling.
    pub fn set_spears(&mut self, spears: &[SpearInstance]) {
        let mut sorted: Vec<&SpearInstance> = spears.iter().collect();
        sorted.sort_by(|a, b| a.world_x().total_cmp(&b.world_x()));
        self.spear_x = sorted.iter().map(|s| s.world_x()).collect();
        let data: Vec<SpearGpu> = sorted
            .iter()
            .map(|s| {
                let sh = &s.shape;
                SpearGpu {
                    m: mat(Mat4::from(s.world_from_shape)),
                    base_len: [sh.base_m.x, sh.base_m.y, sh.base_m.z, sh.length_m],
                    axis_rad: [sh.axis.x, sh.axis.y, sh.axis.z, sh.radius_m],
                    bend_taper: [sh.bend_per_m.x, sh.bend_per_m.y, sh.bend_per_m.z, sh.taper],
                    colour_purple: [sh.colour_rgb[0], sh.colour_rgb[1], sh.colour_rgb[2], sh.purple],
                    s_range: s.s_range,
                    id: s.id,
                    pad: 0,
                }
            })
            .collect();
        if data.is_empty() {
            return;
        }
        if self.spear_capacity < data.len() || self.spear_ib.is_none() {
            self.spear_capacity = data.len().next_power_of_two();
            self.spear_ib = Some(self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("spears"),
                size: (self.spear_capacity * std::mem::size_of::<SpearGpu>()) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        if let Some(b) = &self.spear_ib {
            self.gpu.queue.write_buffer(b, 0, bytemuck::cast_slice(&data));
        }
    }

    /// Renders every camera of the rig at `world_from_rig`. `rig_from_cameras` gives
    /// each camera's pose on the rig (OpenCV axes); `frame_seed` seeds the sensor noise.
    ///
    /// # Errors
    /// No bed loaded, more cameras than targets, GPU errors or a failed readback.
    pub fn render(
        &mut self,
        world_from_rig: Affine3A,
        rig_from_cameras: &[Affine3A],
        names: &[String],
        lighting: &LightingParams,
        outputs: Outputs,
        frame_seed: u64,
    ) -> Result<Vec<CameraImage>, RenderError> {
        let t_start = std::time::Instant::now();
        let Some(scene) = &self.scene else { return Err(RenderError::Gpu("no bed loaded".into())) };
        if rig_from_cameras.len() > self.targets.len() {
            return Err(RenderError::Gpu(format!("{} cameras but {} render targets", rig_from_cameras.len(), self.targets.len())));
        }
        lighting.validate()?;
        let intr = self.params.intrinsics();
        let (w, h) = (self.params.width, self.params.height);
        let full = outputs.depth || outputs.id;
        let vi = usize::from(full);
        let walls_on = lighting.mode == LightingMode::Enclosure;
        // The background where no geometry is hit: the sky, as bright as the scene's sky
        // (nominal at sky_intensity >= 1, black at night).
        let sky_level = if walls_on { 1.0 } else { f64::from(lighting.sky_intensity.clamp(0.0, 1.0)) };
        let device = &self.gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        // The ground shadow map first: shared by the three cameras.
        let shadow = shadow_passes(&light_patches(&scene.enclosure, world_from_rig, lighting), world_from_rig, lighting);
        {
            let rig_x = world_from_rig.translation.x;
            let (sa, sb) = index_range(&self.spear_x, rig_x + SHADOW_REGION_M[0] - 1.0, rig_x + SHADOW_REGION_M[1] + 1.0);
            for (i, p) in shadow.passes.iter().enumerate() {
                self.gpu.queue.write_buffer(&self.shadows.uniforms[i], 0, bytemuck::bytes_of(p));
            }
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("ground shadows"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.shadows.view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
                })],
                ..Default::default()
            });
            if let (Some(ib), true) = (&self.spear_ib, sb > sa) {
                pass.set_vertex_buffer(0, self.spear_tpl.0.slice(..));
                pass.set_vertex_buffer(1, ib.slice(..));
                pass.set_index_buffer(self.spear_tpl.1.slice(..), wgpu::IndexFormat::Uint32);
                for (i, on) in shadow.active.iter().enumerate() {
                    if *on {
                        pass.set_pipeline(&self.shadows.pipelines[i]);
                        pass.set_bind_group(0, &self.shadows.bind_groups[i], &[]);
                        pass.draw_indexed(0..self.spear_tpl.2, 0, sa..sb);
                    }
                }
            }
        }
        let mut poses = Vec::with_capacity(rig_from_cameras.len());
        for (ci, rig_from_camera) in rig_from_cameras.iter().enumerate() {
            let world_from_camera = world_from_rig * *rig_from_camera;
            poses.push(world_from_camera);
            let uniform = self.frame_uniform(scene, world_from_rig, world_from_camera, &intr, lighting, frame_seed, ci, &shadow);
            let t = &self.targets[ci];
            self.gpu.queue.write_buffer(&t.uniform, 0, bytemuck::bytes_of(&uniform));
            let (x_lo, x_hi) = visible_x_range(world_from_rig, world_from_camera, &intr, w, h, &scene.enclosure, walls_on);
            {
                let clear_u = wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store };
                let attach = |view| Some(wgpu::RenderPassColorAttachment { view, depth_slice: None, resolve_target: None, ops: clear_u });
                let colour_att = Some(wgpu::RenderPassColorAttachment {
                    view: &t.colour_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r: 0.35 * sky_level, g: 0.45 * sky_level, b: 0.6 * sky_level, a: 1.0 }),
                        store: wgpu::StoreOp::Store,
                    },
                });
                let atts_full = [colour_att.clone(), attach(&t.depth_bits_view), attach(&t.id_view)];
                let atts_rgb = [colour_att];
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("scene"),
                    color_attachments: if full { &atts_full } else { &atts_rgb },
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &t.zbuf_view,
                        depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                        stencil_ops: None,
                    }),
                    ..Default::default()
                });
                let Some(bg) = &t.bind_group else { return Err(RenderError::Gpu("bind group missing".into())) };
                pass.set_bind_group(0, bg, &[]);
                // Front to back: spears and leaves occlude soil, so draw them first
                // and let the depth test reject the hidden soil fragments early.
                if let Some(ib) = &self.spear_ib {
                    let (a, b) = index_range(&self.spear_x, x_lo - SPEAR_REACH_M, x_hi + SPEAR_REACH_M);
                    if b > a {
                        pass.set_pipeline(&self.pipelines.spear[vi]);
                        pass.set_vertex_buffer(0, self.spear_tpl.0.slice(..));
                        pass.set_vertex_buffer(1, ib.slice(..));
                        pass.set_index_buffer(self.spear_tpl.1.slice(..), wgpu::IndexFormat::Uint32);
                        pass.draw_indexed(0..self.spear_tpl.2, 0, a..b);
                    }
                }
                if let Some(ib) = &scene.leaf_ib {
                    let (a, b) = index_range(&scene.leaf_x, x_lo - 0.2, x_hi + 0.2);
                    if b > a {
                        pass.set_pipeline(&self.pipelines.leaf[vi]);
                        pass.set_vertex_buffer(0, self.leaf_tpl.0.slice(..));
                        pass.set_vertex_buffer(1, ib.slice(..));
                        pass.set_index_buffer(self.leaf_tpl.1.slice(..), wgpu::IndexFormat::Uint32);
                        pass.draw_indexed(0..self.leaf_tpl.2, 0, a..b);
                    }
                }
                pass.set_pipeline(&self.pipelines.soil[vi]);
                pass.set_vertex_buffer(0, scene.soil_vb.slice(..));
                pass.set_index_buffer(scene.soil_ib.slice(..), wgpu::IndexFormat::Uint32);
                for &(c0, c1, first, count) in &scene.soil_chunks {
                    if c1 >= x_lo && c0 <= x_hi {
                        pass.draw_indexed(first..first + count, 0, 0..1);
                    }
                }
                if walls_on {
                    pass.set_pipeline(&self.pipelines.wall[vi]);
                    pass.set_vertex_buffer(0, scene.wall_vb.slice(..));
                    pass.draw(0..scene.wall_count, 0..1);
                }
            }
            let copy = |tex: &wgpu::Texture, buf: &wgpu::Buffer, enc: &mut wgpu::CommandEncoder| {
                enc.copy_texture_to_buffer(
                    wgpu::TexelCopyTextureInfo {
                        texture: tex,
                        mip_level: 0,
                        origin: wgpu::Origin3d::ZERO,
                        aspect: wgpu::TextureAspect::All,
                    },
                    wgpu::TexelCopyBufferInfo {
                        buffer: buf,
                        layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(self.padded_row), rows_per_image: Some(h) },
                    },
                    wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
                );
            };
            copy(&t.colour, &t.readback[0], &mut encoder);
            if outputs.depth {
                copy(&t.depth_bits, &t.readback[1], &mut encoder);
            }
            if outputs.id {
                copy(&t.id, &t.readback[2], &mut encoder);
            }
        }
        self.gpu.queue.submit(Some(encoder.finish()));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(e.to_string()));
        }
        let n = rig_from_cameras.len();
        let wanted = |k: usize| k == 0 || (k == 1 && outputs.depth) || (k == 2 && outputs.id);
        let (tx, rx) = std::sync::mpsc::channel();
        for (ci, t) in self.targets.iter().take(n).enumerate() {
            for k in (0..3).filter(|&k| wanted(k)) {
                let tx = tx.clone();
                t.readback[k].slice(..).map_async(wgpu::MapMode::Read, move |r| {
                    let _ = tx.send((ci, k, r));
                });
            }
        }
        drop(tx);
        let t_submit = std::time::Instant::now();
        self.gpu.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Readback(e.to_string()))?;
        let t_done = std::time::Instant::now();
        for (ci, k, r) in rx.iter() {
            r.map_err(|e| RenderError::Readback(format!("camera {ci} buffer {k}: {e}")))?;
        }
        let mut images = Vec::with_capacity(n);
        let row = (w * 4) as usize;
        let padded = self.padded_row as usize;
        for (ci, t) in self.targets.iter().take(n).enumerate() {
            // Rows in parallel straight from the mapped buffer (rows are padded to 256 bytes).
            let read_u32 = |k: usize| -> Result<Vec<u32>, RenderError> {
                use rayon::prelude::*;
                let view = t.readback[k].slice(..).get_mapped_range().map_err(|e| RenderError::Readback(e.to_string()))?;
                let mut out = vec![0u32; (w * h) as usize];
                out.par_chunks_mut(w as usize).enumerate().for_each(|(y, o)| {
                    for (v, b) in o.iter_mut().zip(view[y * padded..y * padded + row].chunks_exact(4)) {
                        *v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                    }
                });
                Ok(out)
            };
            let rgb = {
                use rayon::prelude::*;
                let view = t.readback[0].slice(..).get_mapped_range().map_err(|e| RenderError::Readback(e.to_string()))?;
                let mut rgb = vec![0u8; (w * h * 3) as usize];
                rgb.par_chunks_mut((w * 3) as usize).enumerate().for_each(|(y, out)| {
                    for (o, px) in out.chunks_exact_mut(3).zip(view[y * padded..y * padded + row].chunks_exact(4)) {
                        o.copy_from_slice(&px[..3]);
                    }
                });
                rgb
            };
            let depth_m = if outputs.depth { Some(read_u32(1)?.into_iter().map(f32::from_bits).collect()) } else { None };
            let id = if outputs.id { Some(read_u32(2)?) } else { None };
            for k in (0..3).filter(|&k| wanted(k)) {
                t.readback[k].unmap();
            }
            let mut img = CameraImage {
                name: names.get(ci).cloned().unwrap_or_else(|| format!("cam{ci}")),
                width: w,
                height: h,
                rgb,
                depth_m,
                id,
                intrinsics: intr,
                distortion: self.params.distortion,
                world_from_camera: poses[ci],
            };
            if let Some(map) = &self.distortion_maps {
                map.apply(&mut img);
            }
            images.push(img);
        }
        self.last_timing = RenderTiming {
            encode_ms: (t_submit - t_start).as_secs_f64() * 1e3,
            gpu_ms: (t_done - t_submit).as_secs_f64() * 1e3,
            readback_ms: t_done.elapsed().as_secs_f64() * 1e3,
        };
        Ok(images)
    }

    /// Where the last [`Renderer::render`] call spent its time.
    #[must_use]
    pub fn last_timing(&self) -> RenderTiming {
        self.last_timing
    }

    #[allow(clippy::too_many_arguments)]
    fn frame_uniform(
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
            grain: [1000.0, 0.6, scene.macro_height as f32, scene.macro_layers.saturating_sub(1) as f32],
            lights,
            shadow_region: shadow.passes[0].region,
            shadow_misc: [if shadow.sun { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0],
        }
    }
}

/// A lit wall patch: where an LED's beam meets the enclosure, re-emitting diffusely.
struct LightPatch {
    position: Vec3,
    normal: Vec3,
    power: f32,
}

fn light_patches(e: &scenes::Enclosure, world_from_rig: Affine3A, l: &LightingParams) -> Vec<LightPatch> {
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

/// What the ground shadow passes draw this frame.
struct ShadowSetup {
    passes: [ShadowPassGpu; SHADOW_LIGHTS],
    active: [bool; SHADOW_LIGHTS],
    /// Channel 0 holds the sun's shadow (cover off); the LEDs then cast none.
    sun: bool,
}

/// The ground shadow passes: from each powered LED patch, or from the sun when the
/// cover is off (the sun dominates there; the LEDs' faint shadows are left out).
fn shadow_passes(patches: &[LightPatch], world_from_rig: Affine3A, l: &LightingParams) -> ShadowSetup {
    let o = world_from_rig.translation;
    let region = [
        o.x + SHADOW_REGION_M[0],
        o.y - SHADOW_REGION_M[2],
        1.0 / (SHADOW_REGION_M[1] - SHADOW_REGION_M[0]),
        1.0 / (2.0 * SHADOW_REGION_M[2]),
    ];
    let mut setup =
        ShadowSetup { passes: [ShadowPassGpu { light: [0.0; 4], region }; SHADOW_LIGHTS], active: [false; SHADOW_LIGHTS], sun: false };
    if l.mode == LightingMode::CoverOff && l.sun_intensity > 0.0 {
        let d = l.sun_direction();
        setup.passes[0].light = [d.x, d.y, d.z, 0.0];
        setup.active[0] = true;
        setup.sun = true;
        return setup;
    }
    for (i, p) in patches.iter().enumerate().take(SHADOW_LIGHTS) {
        if p.power > 0.0 {
            setup.passes[i].light = [p.position.x, p.position.y, p.position.z, 1.0];
            setup.active[i] = true;
        }
    }
    setup
}

/// Irradiance scales (relative radiometry: nominal soil at about a quarter of full scale).
const POWER_SCALE: f32 = 0.38;
const AMBIENT_SCALE: f32 = 0.8;
const SUN_SCALE: f32 = 1.0;
const SKY_SCALE: f32 = 0.6;

fn make_bind_group(
    device: &wgpu::Device,
    scene: &SceneGpu,
    uniform: &wgpu::Buffer,
    samplers: &(wgpu::Sampler, wgpu::Sampler),
    shadows: &Shadows,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("frame"),
        layout: &scene.textures_bind,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&scene.macro_view) },
            wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(&scene.grain_view) },
            wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::Sampler(&samplers.0) },
            wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::Sampler(&samplers.1) },
            wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::TextureView(&shadows.view) },
        ],
    })
}

/// Instances [a, b) whose sorted x lies within [lo, hi].
fn index_range(xs: &[f32], lo: f32, hi: f32) -> (u32, u32) {
    let a = xs.partition_point(|&x| x < lo);
    let b = xs.partition_point(|&x| x <= hi);
    (u32::try_from(a).unwrap_or(0), u32::try_from(b).unwrap_or(0))
}

/// The x range of the world that a camera can see: its frustum corners cast onto the
/// ground, limited by the enclosure's walls when the cover is on.
fn visible_x_range(
    world_from_rig: Affine3A,
    world_from_camera: Affine3A,
    k: &Intrinsics,
    w: u32,
    h: u32,
    e: &scenes::Enclosure,
    walls: bool,
) -> (f32, f32) {
    let c = world_from_camera.translation;
    let (mut lo, mut hi) = (c.x, c.x);
    for (u, v) in [(0.0, 0.0), (f64::from(w), 0.0), (0.0, f64::from(h)), (f64::from(w), f64::from(h))] {
        let dir_c = Vec3::new(((u - k.cx) / k.fx) as f32, ((v - k.cy) / k.fy) as f32, 1.0);
        let d = world_from_camera.transform_vector3(dir_c);
        let t = if d.z < -1e-3 { (c.z / -d.z).min(FAR_M) } else { FAR_M };
        let x = c.x + d.x * t;
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if walls {
        let rig_x = world_from_rig.translation.x;
        lo = lo.max(rig_x + e.x_range_m[0] - 0.1);
        hi = hi.min(rig_x + e.x_range_m[1] + 0.1);
    }
    (lo - 0.1, hi + 0.1)
}

/// Spear template: rings along s (one buried ring at x = -1), 8 segments around.
fn spear_template() -> (Vec<[f32; 2]>, Vec<u32>) {
    // Vertex work is single-threaded in llvmpipe: keep the template small.
    const AROUND: usize = 8;
    let rings: [f32; 12] = [-1.0, 0.0, 0.2, 0.4, 0.6, 0.75, 0.83, 0.9, 0.95, 0.98, 0.995, 1.0];
    let mut v = Vec::new();
    for &s in &rings {
        for k in 0..=AROUND {
            v.push([s, k as f32 * std::f32::consts::TAU / AROUND as f32]);
        }
    }
    let mut idx = Vec::new();
    let stride = (AROUND + 1) as u32;
    for a in 0..(rings.len() - 1) as u32 {
        for k in 0..AROUND as u32 {
            let (p00, p01, p10, p11) = (a * stride + k, a * stride + k + 1, (a + 1) * stride + k, (a + 1) * stride + k + 1);
            // Counter-clockwise seen from outside (outward normals).
            idx.extend_from_slice(&[p00, p01, p10, p01, p11, p10]);
        }
    }
    (v, idx)
}

/// Leaf template: a strip along x in [0, 1], y in {-1, 1}.
fn leaf_template() -> (Vec<[f32; 2]>, Vec<u32>) {
    const N: u32 = 6;
    let mut v = Vec::new();
    for i in 0..=N {
        let x = i as f32 / N as f32;
        v.push([x, -1.0]);
        v.push([x, 1.0]);
    }
    let mut idx = Vec::new();
    for i in 0..N {
        let a = 2 * i;
        idx.extend_from_slice(&[a, a + 2, a + 1, a + 1, a + 2, a + 3]);
    }
    (v, idx)
}

fn leaf_instances(w: &Weed) -> Vec<LeafGpu> {
    w.leaves
        .iter()
        .map(|l| LeafGpu {
            centre_az: [w.centre_m.x, w.centre_m.y, w.centre_m.z, l.azimuth_rad],
            shape: [l.lift_rad, l.length_m, l.width_m, 0.0],
            colour: [w.colour_rgb[0], w.colour_rgb[1], w.colour_rgb[2], 1.0],
            id: w.id,
            pad: [0; 3],
        })
        .collect()
}

/// The enclosure's interior: four walls and the roof, rig frame, as triangles.
fn wall_mesh(e: &scenes::Enclosure) -> Vec<Vertex> {
    let (x0, x1, y, z) = (e.x_range_m[0], e.x_range_m[1], e.half_width_m, e.height_m);
    let zb = -0.2; // walls reach a little below the nominal ground
    let quad = |a: Vec3, b: Vec3, c: Vec3, d: Vec3, n: Vec3| [a, b, c, a, c, d].map(|p| Vertex { pos: p.to_array(), normal: n.to_array() });
    let mut v = Vec::new();
    v.extend(quad(Vec3::new(x1, -y, zb), Vec3::new(x1, y, zb), Vec3::new(x1, y, z), Vec3::new(x1, -y, z), Vec3::NEG_X));
    v.extend(quad(Vec3::new(x0, -y, zb), Vec3::new(x0, y, zb), Vec3::new(x0, y, z), Vec3::new(x0, -y, z), Vec3::X));
    v.extend(quad(Vec3::new(x0, y, zb), Vec3::new(x1, y, zb), Vec3::new(x1, y, z), Vec3::new(x0, y, z), Vec3::NEG_Y));
    v.extend(quad(Vec3::new(x0, -y, zb), Vec3::new(x1, -y, zb), Vec3::new(x1, -y, z), Vec3::new(x0, -y, z), Vec3::Y));
    v.extend(quad(Vec3::new(x0, -y, z), Vec3::new(x1, -y, z), Vec3::new(x1, y, z), Vec3::new(x0, y, z), Vec3::NEG_Z));
    v
}
