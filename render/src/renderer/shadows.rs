//! The ground shadow map: spears drawn from each powered LED patch (or from the sun
//! when the cover is off) into one channel each of a coarse rig-relative texture that
//! the scene pass samples.

use glam::Affine3A;

use super::Renderer;
use super::culling::index_range;
use super::gpu_types::ShadowPassGpu;
use super::pipelines::{spear_instance_layout, template_layout};
use super::uniforms::LightPatch;
use crate::lighting::{LightingMode, LightingParams};

/// Ground shadow map: rig-relative region covered (x0, x1, half width), metres, and
/// its texel, metres. Coarse on purpose: the LED patches are large and diffuse, and a
/// bilinear lookup in 6 mm texels gives soft edges at one texture sample per pixel.
pub(super) const SHADOW_REGION_M: [f32; 3] = [-0.6, 1.6, 0.75];
const SHADOW_TEXEL_M: f32 = 0.006;
/// Shadow passes: the four LEDs (or the sun, in channel 0).
const SHADOW_LIGHTS: usize = 4;

pub(super) struct Shadows {
    /// One pipeline per light: each writes only its own channel.
    pipelines: Vec<wgpu::RenderPipeline>,
    pub(super) view: wgpu::TextureView,
    uniforms: Vec<wgpu::Buffer>,
    bind_groups: Vec<wgpu::BindGroup>,
}

impl Shadows {
    /// Creates the shadow pipelines, the shadow map and one uniform per light.
    pub(super) fn new(device: &wgpu::Device, shader: &wgpu::ShaderModule) -> Self {
        let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow pass"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 7,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }],
        });
        let pipelines = shadow_pipelines(device, shader, &bgl);
        let view = shadow_map_view(device);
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
        Self { pipelines, view, uniforms, bind_groups }
    }
}

/// One spear shadow pipeline per light, max-blending into its own channel only.
fn shadow_pipelines(device: &wgpu::Device, shader: &wgpu::ShaderModule, bgl: &wgpu::BindGroupLayout) -> Vec<wgpu::RenderPipeline> {
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("shadow"),
        bind_group_layouts: &[Some(bgl)],
        immediate_size: 0,
    });
    let max = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Max,
    };
    let masks = [wgpu::ColorWrites::RED, wgpu::ColorWrites::GREEN, wgpu::ColorWrites::BLUE, wgpu::ColorWrites::ALPHA];
    masks
        .iter()
        .map(|&write_mask| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("spear shadows"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: shader,
                    entry_point: Some("vs_spear_shadow"),
                    compilation_options: Default::default(),
                    buffers: &[Some(template_layout()), Some(spear_instance_layout())],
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
        .collect()
}

/// The ground shadow map texture covering [`SHADOW_REGION_M`] in [`SHADOW_TEXEL_M`] texels.
fn shadow_map_view(device: &wgpu::Device) -> wgpu::TextureView {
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
    tex.create_view(&Default::default())
}

/// What the ground shadow passes draw this frame.
pub(super) struct ShadowSetup {
    pub(super) passes: [ShadowPassGpu; SHADOW_LIGHTS],
    active: [bool; SHADOW_LIGHTS],
    /// Channel 0 holds the sun's shadow (cover off); the LEDs then cast none.
    pub(super) sun: bool,
}

/// The ground shadow passes: from each powered LED patch, or from the sun when the
/// cover is off (the sun dominates there; the LEDs' faint shadows are left out).
pub(super) fn shadow_passes(patches: &[LightPatch], world_from_rig: Affine3A, l: &LightingParams) -> ShadowSetup {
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

impl Renderer {
    /// Records the ground shadow map pass (shared by the three cameras): the spears
    /// near the rig, once per active light.
    pub(super) fn encode_shadows(&self, encoder: &mut wgpu::CommandEncoder, world_from_rig: Affine3A, shadow: &ShadowSetup) {
        let rig_x = world_from_rig.translation.x;
        let (sa, sb) = index_range(&self.spear_x, rig_x + SHADOW_REGION_M[0] - 1.0, rig_x + SHADOW_REGION_M[1] + 1.0);
        for (i, p) in shadow.passes.iter().enumerate() {
            self.gpu.queue.write_buffer(&self.shadows.uniforms[i], 0, bytemuck::bytes_of(p));
        }
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("ground shadows"),
            timestamp_writes: self.pass_timer.as_ref().and_then(|p| p.writes(0)),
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
}
