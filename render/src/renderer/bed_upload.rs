//! Uploading a bed: the soil heightfield as a chunked triangle mesh, the weed leaves
//! as x-sorted instances, the enclosure's interior walls, and the macro albedo
//! (sqrt-encoded texture array) and grain textures.

use glam::Vec3;
use scenes::{AlbedoTexture, Bed, Heightfield, Weed};

use super::Renderer;
use super::gpu_types::{LeafGpu, Vertex};
use super::instances::SpearInstance;
use super::targets::make_bind_group;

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

/// A loaded bed's GPU resources and what drawing it needs.
pub(super) struct SceneGpu {
    pub(super) soil_vb: wgpu::Buffer,
    pub(super) soil_ib: wgpu::Buffer,
    /// Per chunk: (x_min, x_max, first index, index count).
    pub(super) soil_chunks: Vec<(f32, f32, u32, u32)>,
    pub(super) wall_vb: wgpu::Buffer,
    pub(super) wall_count: u32,
    pub(super) leaf_ib: Option<wgpu::Buffer>,
    /// Leaf instances sorted by x, with their x for culling.
    pub(super) leaf_x: Vec<f32>,
    pub(super) textures_bind: wgpu::BindGroupLayout,
    pub(super) macro_view: wgpu::TextureView,
    pub(super) grain_view: wgpu::TextureView,
    pub(super) macro_origin: [f32; 2],
    pub(super) macro_inv_texel: f32,
    pub(super) macro_height: u32,
    pub(super) layer_texels: u32,
    pub(super) macro_layers: u32,
    pub(super) enclosure: scenes::Enclosure,
}

impl Renderer {
    /// Uploads a bed: soil mesh and textures, spears (standing), weeds, enclosure.
    pub fn load_bed(&mut self, bed: &Bed) {
        use wgpu::util::DeviceExt;
        let device = &self.gpu.device;
        let soil = SoilMesh::new(&bed.soil);
        let soil_vb = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("soil"),
            contents: bytemuck::cast_slice(&soil.verts),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let soil_ib = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("soil idx"),
            contents: bytemuck::cast_slice(&soil.idx),
            usage: wgpu::BufferUsages::INDEX,
        });
        let walls = wall_mesh(&bed.enclosure);
        let wall_vb = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("walls"),
            contents: bytemuck::cast_slice(&walls),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let (leaf_x, leaf_data) = sorted_leaves(&bed.weeds);
        let leaf_ib = (!leaf_data.is_empty()).then(|| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("leaves"),
                contents: bytemuck::cast_slice(&leaf_data),
                usage: wgpu::BufferUsages::VERTEX,
            })
        });
        let a = &bed.albedo;
        let albedo = AlbedoGpu::upload(device, &self.gpu.queue, a);
        self.scene = Some(SceneGpu {
            soil_vb,
            soil_ib,
            soil_chunks: soil.chunks,
            wall_vb,
            wall_count: u32::try_from(walls.len()).unwrap_or(0),
            leaf_ib,
            leaf_x,
            textures_bind: self.bind_layout.clone(),
            macro_view: albedo.macro_view,
            grain_view: albedo.grain_view,
            macro_origin: a.origin_m.to_array(),
            macro_inv_texel: 1.0 / a.texel_m,
            macro_height: to_u32(a.height),
            layer_texels: to_u32(albedo.layer_w),
            macro_layers: to_u32(albedo.layers),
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
}

fn to_u32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

/// The soil heightfield as triangles, indexed in chunks of [`CHUNK_CELLS`] cells along x.
struct SoilMesh {
    verts: Vec<Vertex>,
    idx: Vec<u32>,
    /// Per chunk: (x_min, x_max, first index, index count).
    chunks: Vec<(f32, f32, u32, u32)>,
}

impl SoilMesh {
    fn new(hf: &Heightfield) -> Self {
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
        let mut chunks = Vec::new();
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
            chunks.push((x0, x1, first, count));
            i0 = i1;
        }
        Self { verts, idx, chunks }
    }
}

/// Every weed's leaves, sorted by their weed's x for culling: (x, instances).
fn sorted_leaves(weeds: &[Weed]) -> (Vec<f32>, Vec<LeafGpu>) {
    let mut leaves: Vec<(f32, LeafGpu)> = Vec::new();
    for w in weeds {
        leaves.extend(leaf_instances(w).into_iter().map(|l| (w.centre_m.x, l)));
    }
    leaves.sort_by(|a, b| a.0.total_cmp(&b.0));
    let leaf_x = leaves.iter().map(|l| l.0).collect();
    let leaf_data: Vec<LeafGpu> = leaves.iter().map(|l| l.1).collect();
    (leaf_x, leaf_data)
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

/// The macro albedo array and grain texture on the GPU, with the array's layout.
struct AlbedoGpu {
    macro_view: wgpu::TextureView,
    grain_view: wgpu::TextureView,
    /// Layer width, texels.
    layer_w: usize,
    layers: usize,
}

impl AlbedoGpu {
    fn upload(device: &wgpu::Device, queue: &wgpu::Queue, a: &AlbedoTexture) -> Self {
        use wgpu::util::DeviceExt;
        let (layer_w, layers, data) = macro_layers(a);
        let macro_tex = device.create_texture_with_data(
            queue,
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
            queue,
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
        Self { macro_view, grain_view, layer_w, layers }
    }
}

/// Macro albedo as [`LAYER_TEXELS`]-wide strips along x, sqrt-encoded:
/// (layer width, layer count, texels layer-major).
fn macro_layers(a: &AlbedoTexture) -> (usize, usize, Vec<u8>) {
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
    (layer_w, layers, data)
}
