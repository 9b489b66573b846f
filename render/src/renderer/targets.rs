//! One camera's render targets: colour, depth bits and id textures, the depth buffer,
//! the readback buffers (rows padded to 256 bytes), the frame uniform and the bind
//! group joining it to the bed's textures and the shadow map.

use crate::camera::CameraParams;

use super::bed_upload::SceneGpu;
use super::gpu_types::FrameGpu;
use super::shadows::Shadows;

pub(super) struct Targets {
    pub(super) colour: wgpu::Texture,
    pub(super) depth_bits: wgpu::Texture,
    pub(super) id: wgpu::Texture,
    pub(super) colour_view: wgpu::TextureView,
    pub(super) depth_bits_view: wgpu::TextureView,
    pub(super) id_view: wgpu::TextureView,
    pub(super) zbuf_view: wgpu::TextureView,
    /// Colour, depth bits, ids.
    pub(super) readback: [wgpu::Buffer; 3],
    pub(super) uniform: wgpu::Buffer,
    pub(super) bind_group: Option<wgpu::BindGroup>,
}

/// `n` bytes rounded up to the 256-byte row alignment of texture copies.
pub(super) fn align256(n: u32) -> u32 {
    n.div_ceil(256) * 256
}

impl Targets {
    /// Creates one camera's targets at `p`'s resolution; `padded_row` is a readback row, bytes.
    pub(super) fn new(device: &wgpu::Device, p: &CameraParams, padded_row: u32) -> Self {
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
        Self {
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
}

/// The frame bind group of one camera: its uniform, the bed's albedo, its sampler
/// and the ground shadow map.
pub(super) fn make_bind_group(
    device: &wgpu::Device,
    scene: &SceneGpu,
    uniform: &wgpu::Buffer,
    sampler: &wgpu::Sampler,
    shadows: &Shadows,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("frame"),
        layout: &scene.textures_bind,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&scene.macro_view) },
            wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::Sampler(sampler) },
            wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::TextureView(&shadows.view) },
        ],
    })
}

/// Records the copy of a whole `w` x `h` target into its readback buffer.
pub(super) fn copy_to_readback(
    encoder: &mut wgpu::CommandEncoder,
    tex: &wgpu::Texture,
    buf: &wgpu::Buffer,
    padded_row: u32,
    (w, h): (u32, u32),
) {
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo { texture: tex, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
        wgpu::TexelCopyBufferInfo {
            buffer: buf,
            layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded_row), rows_per_image: Some(h) },
        },
        wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
    );
}
