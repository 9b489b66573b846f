//! The scene's render pipelines — soil, spears, leaves and walls, each colour-only or
//! with the depth and id targets — with the frame bind group layout, the vertex
//! layouts and the texture samplers they share.

use super::gpu_types::{LeafGpu, SpearGpu, Vertex};

/// One pipeline pair per drawn kind: `[colour only, colour + depth + id]`.
pub(super) struct Pipelines {
    pub(super) soil: [wgpu::RenderPipeline; 2],
    pub(super) spear: [wgpu::RenderPipeline; 2],
    pub(super) leaf: [wgpu::RenderPipeline; 2],
    pub(super) wall: [wgpu::RenderPipeline; 2],
}

const MESH_ATTRIBUTES: [wgpu::VertexAttribute; 2] = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
const TEMPLATE_ATTRIBUTES: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![0 => Float32x2];
const SPEAR_INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 10] = wgpu::vertex_attr_array![
    2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
    6 => Float32x4, 7 => Float32x4, 8 => Float32x4, 9 => Float32x4,
    10 => Float32x2, 11 => Uint32
];
const LEAF_INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 4] =
    wgpu::vertex_attr_array![2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Uint32];

/// Soil and wall vertices: position and normal.
fn mesh_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<Vertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &MESH_ATTRIBUTES,
    }
}

/// Spear and leaf template vertices: two floats each.
pub(super) fn template_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout { array_stride: 8, step_mode: wgpu::VertexStepMode::Vertex, attributes: &TEMPLATE_ATTRIBUTES }
}

/// One [`SpearGpu`] per instance.
pub(super) fn spear_instance_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<SpearGpu>() as u64,
        step_mode: wgpu::VertexStepMode::Instance,
        attributes: &SPEAR_INSTANCE_ATTRIBUTES,
    }
}

/// One [`LeafGpu`] per instance.
fn leaf_instance_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<LeafGpu>() as u64,
        step_mode: wgpu::VertexStepMode::Instance,
        attributes: &LEAF_INSTANCE_ATTRIBUTES,
    }
}

/// The frame bind group's layout: uniform, soil albedo, its sampler and the ground
/// shadow map.
pub(super) fn frame_bind_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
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
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("frame"),
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            },
            texture(1, wgpu::TextureViewDimension::D2Array), // macro albedo
            sampler(3),
            texture(5, wgpu::TextureViewDimension::D2), // ground shadow map
        ],
    })
}

impl Pipelines {
    /// Creates the eight scene pipelines over `shader` and the frame bind group.
    pub(super) fn new(device: &wgpu::Device, shader: &wgpu::ShaderModule, bind_layout: &wgpu::BindGroupLayout) -> Self {
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(bind_layout)],
            immediate_size: 0,
        });
        let builder = PipelineBuilder { device, layout: &layout, shader };
        let pair = |vs: &str, fs: &str, buffers: &[Option<wgpu::VertexBufferLayout>], cull: Option<wgpu::Face>| {
            [builder.build(vs, fs, buffers, false, cull), builder.build(vs, &format!("{fs}_full"), buffers, true, cull)]
        };
        Self {
            soil: pair("vs_soil", "fs_soil", &[Some(mesh_layout())], None),
            spear: pair("vs_spear", "fs_spear", &[Some(template_layout()), Some(spear_instance_layout())], Some(wgpu::Face::Back)),
            leaf: pair("vs_leaf", "fs_leaf", &[Some(template_layout()), Some(leaf_instance_layout())], None),
            wall: pair("vs_wall", "fs_wall", &[Some(mesh_layout())], None),
        }
    }
}

/// What every scene pipeline shares.
struct PipelineBuilder<'a> {
    device: &'a wgpu::Device,
    layout: &'a wgpu::PipelineLayout,
    shader: &'a wgpu::ShaderModule,
}

impl PipelineBuilder<'_> {
    /// A depth-tested pipeline writing colour, and with `full` also depth bits and ids.
    fn build(
        &self,
        vs: &str,
        fs: &str,
        buffers: &[Option<wgpu::VertexBufferLayout>],
        full: bool,
        cull: Option<wgpu::Face>,
    ) -> wgpu::RenderPipeline {
        let colour =
            Some(wgpu::ColorTargetState { format: wgpu::TextureFormat::Rgba8UnormSrgb, blend: None, write_mask: wgpu::ColorWrites::ALL });
        let u32t = Some(wgpu::ColorTargetState { format: wgpu::TextureFormat::R32Uint, blend: None, write_mask: wgpu::ColorWrites::ALL });
        let targets_full = [colour.clone(), u32t.clone(), u32t];
        let targets_rgb = [colour];
        self.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(fs),
            layout: Some(self.layout),
            vertex: wgpu::VertexState { module: self.shader, entry_point: Some(vs), compilation_options: Default::default(), buffers },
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
                module: self.shader,
                entry_point: Some(fs),
                compilation_options: Default::default(),
                targets: if full { &targets_full } else { &targets_rgb },
            }),
            multiview_mask: None,
            cache: None,
        })
    }
}

/// The soil albedo's sampler: bilinear, clamped at the edges.
pub(super) fn albedo_sampler(device: &wgpu::Device) -> wgpu::Sampler {
    device.create_sampler(&wgpu::SamplerDescriptor {
        address_mode_u: wgpu::AddressMode::ClampToEdge,
        address_mode_v: wgpu::AddressMode::ClampToEdge,
        address_mode_w: wgpu::AddressMode::ClampToEdge,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        ..Default::default()
    })
}
