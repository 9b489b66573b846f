//! Uploading a bed: the soil heightfield as a chunked triangle mesh, the weed leaves
//! as x-sorted instances, the enclosure's interior walls, and the macro albedo
//! (macro map times grain, baked into one sqrt-encoded texture array).

use glam::Vec3;
use scenes::{AlbedoTexture, Bed, Heightfield, Weed};

use super::Renderer;
use super::gpu_types::{LeafGpu, Vertex};
use super::instances::SpearInstance;
use super::targets::make_bind_group;
use crate::error::RenderError;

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
    pub(super) macro_origin: [f32; 2],
    pub(super) macro_inv_texel: f32,
    pub(super) macro_height: u32,
    pub(super) layer_texels: u32,
    pub(super) macro_layers: u32,
    pub(super) enclosure: scenes::Enclosure,
}

impl Renderer {
    /// Uploads a bed: soil mesh and albedo, spears (standing), weeds, enclosure.
    ///
    /// # Errors
    /// [`RenderError::InvalidParameter`] naming `bed.length_m` when the bed's soil albedo
    /// would need more texture layers (or rows) than the adapter allows; nothing is
    /// uploaded then.
    pub fn load_bed(&mut self, bed: &Bed) -> Result<(), RenderError> {
        use wgpu::util::DeviceExt;
        let device = &self.gpu.device;
        let baked = BakedAlbedo::new(&bed.albedo);
        baked.check_limits(&device.limits(), bed)?;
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
        let albedo = AlbedoGpu::upload(device, &self.gpu.queue, baked);
        let baked = &albedo.baked;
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
            macro_origin: baked.origin_m,
            macro_inv_texel: BAKED_PER_M,
            macro_height: to_u32(baked.height),
            layer_texels: to_u32(albedo.layer_w),
            macro_layers: to_u32(albedo.layers),
            enclosure: bed.enclosure.clone(),
        });
        if let Some(scene) = &self.scene {
            for t in &mut self.targets {
                t.bind_group = Some(make_bind_group(&self.gpu.device, scene, &t.uniform, &self.albedo_sampler, &self.shadows));
            }
        }
        let mut spears: Vec<SpearInstance> = bed.spears.iter().map(SpearInstance::standing).collect();
        spears.extend(bed.stubs.iter().map(SpearInstance::standing));
        self.set_spears(&spears);
        Ok(())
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

/// The soil albedo array (macro albedo times grain, see [`BakedAlbedo`]) on the GPU,
/// with its layout.
struct AlbedoGpu {
    macro_view: wgpu::TextureView,
    /// Layer width, texels.
    layer_w: usize,
    layers: usize,
    baked: BakedAlbedo,
}

impl AlbedoGpu {
    fn upload(device: &wgpu::Device, queue: &wgpu::Queue, mut baked: BakedAlbedo) -> Self {
        use wgpu::util::DeviceExt;
        let (layer_w, layers, data) = (baked.layer_w, baked.layers, std::mem::take(&mut baked.texels));
        let macro_tex = device.create_texture_with_data(
            queue,
            &wgpu::TextureDescriptor {
                label: Some("soil albedo"),
                size: wgpu::Extent3d { width: to_u32(layer_w), height: to_u32(baked.height), depth_or_array_layers: to_u32(layers) },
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
        let macro_view = macro_tex
            .create_view(&wgpu::TextureViewDescriptor { dimension: Some(wgpu::TextureViewDimension::D2Array), ..Default::default() });
        Self { macro_view, layer_w, layers, baked }
    }
}

/// Texel of the baked soil albedo: the grain's, metres (grain texel k is centred on
/// world (k + 0.5) mm, so baked texels on a whole-millimetre origin coincide with them).
const BAKED_TEXEL_M: f32 = 0.001;
/// Baked texels a metre.
const BAKED_PER_M: f32 = 1000.0;
/// How strongly the grain modulates the macro albedo: albedo = macro · mix(1, grain, strength).
const GRAIN_STRENGTH: f32 = 0.6;

/// Macro albedo times grain, baked once per bed at the grain's 1 mm texels and stored as
/// sqrt(linear albedo) in RGBA8: one filtered fetch per soil fragment instead of two
/// (each fetch is ~10 % of a camera pass on llvmpipe). Texel values are what the
/// two-texture shader computed at the texel centres: the macro map filtered bilinearly
/// in its sqrt encoding and squared, times mix(1, grain, strength). Stored directly as
/// [`LAYER_TEXELS`]-wide strips along x (the last strip padded with its edge texels).
struct BakedAlbedo {
    /// World position of texel (0, 0)'s corner, metres (whole millimetres).
    origin_m: [f32; 2],
    /// Texels along x (the strips hold `layer_w · layers`, the last padded).
    width: usize,
    height: usize,
    /// Strip width, texels.
    layer_w: usize,
    layers: usize,
    /// sqrt-encoded RGBA8, layer-major, then row-major.
    texels: Vec<u8>,
}

impl BakedAlbedo {
    /// The baked array against the adapter's texture limits.
    fn check_limits(&self, limits: &wgpu::Limits, bed: &Bed) -> Result<(), RenderError> {
        let (layers, rows) = (to_u32(self.layers), to_u32(self.height));
        if layers <= limits.max_texture_array_layers && rows <= limits.max_texture_dimension_2d {
            return Ok(());
        }
        Err(RenderError::InvalidParameter {
            key: "bed.length_m".into(),
            value: format!("{} m", bed.params.length_m),
            reason: format!(
                "the soil albedo, {} x {rows} texels of {BAKED_TEXEL_M} m, needs {layers} layers of {} texels, the adapter allows {} layers and {} rows",
                self.width, self.layer_w, limits.max_texture_array_layers, limits.max_texture_dimension_2d
            ),
        })
    }

    fn new(a: &AlbedoTexture) -> Self {
        use rayon::prelude::*;
        let mm = |m: f32| (m / BAKED_TEXEL_M).floor() as i64;
        let (x0, y0) = (mm(a.origin_m.x), mm(a.origin_m.y));
        let x1 = ((a.origin_m.x + a.width as f32 * a.texel_m) / BAKED_TEXEL_M).ceil() as i64;
        let y1 = ((a.origin_m.y + a.height as f32 * a.texel_m) / BAKED_TEXEL_M).ceil() as i64;
        let (width, height) = (usize::try_from(x1 - x0).unwrap_or(1).max(1), usize::try_from(y1 - y0).unwrap_or(1).max(1));
        let layer_w = width.min(LAYER_TEXELS);
        let layers = width.div_ceil(layer_w);
        let g = a.grain_size as i64;
        // Bilinear taps of the macro map (clamped at its edges) along one axis for the
        // baked texel centred on world millimetre k + 0.5: (index0, index1, weight of 1).
        let taps = |k: i64, origin: f32, n: usize| {
            let u = ((k as f32 + 0.5) * BAKED_TEXEL_M - origin) / a.texel_m - 0.5;
            let f = u.floor();
            let last = n.saturating_sub(1) as f32;
            let (i0, i1) = (f.clamp(0.0, last) as usize, (f + 1.0).clamp(0.0, last) as usize);
            (i0, i1, u - f)
        };
        let xt: Vec<(usize, usize, f32)> = (0..width).map(|i| taps(x0 + i as i64, a.origin_m.x, a.width)).collect();
        let sq = |i: usize, j: usize, c: usize| f32::from(SQRT_FROM_SRGB[usize::from(a.macro_srgba8[(j * a.width + i) * 4 + c])]) / 255.0;
        let mut texels = vec![0u8; layer_w * height * layers * 4];
        texels.par_chunks_mut(layer_w * 4).enumerate().for_each(|(r, row)| {
            let (l, jj) = (r / height, r % height);
            let ky = y0 + jj as i64;
            let (j0, j1, fy) = taps(ky, a.origin_m.y, a.height);
            let gj = usize::try_from(ky.rem_euclid(g)).unwrap_or(0);
            for (i, px) in row.chunks_exact_mut(4).enumerate() {
                let ii = (l * layer_w + i).min(width - 1);
                let kx = x0 + ii as i64;
                let (i0, i1, fx) = xt[ii];
                let gi = usize::try_from(kx.rem_euclid(g)).unwrap_or(0);
                let grain = f32::from(a.grain_r8[gj * a.grain_size + gi]) / 255.0 * 2.0;
                let k = 1.0 + GRAIN_STRENGTH * (grain - 1.0);
                for (c, out) in px.iter_mut().enumerate().take(3) {
                    let top = sq(i0, j0, c) + (sq(i1, j0, c) - sq(i0, j0, c)) * fx;
                    let bottom = sq(i0, j1, c) + (sq(i1, j1, c) - sq(i0, j1, c)) * fx;
                    let q = top + (bottom - top) * fy;
                    *out = ((q * q * k).clamp(0.0, 1.0).sqrt() * 255.0 + 0.5) as u8;
                }
                px[3] = 255;
            }
        });
        Self { origin_m: [x0 as f32 * BAKED_TEXEL_M, y0 as f32 * BAKED_TEXEL_M], width, height, layer_w, layers, texels }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn short_bed() -> Bed {
        let params = scenes::BedParams { length_m: 1.0, ..scenes::BedParams::default() };
        scenes::generate(&params, 5).unwrap()
    }

    /// Every sampled baked texel is what the two-texture shader computed at its centre:
    /// the macro map filtered bilinearly (clamped) in its sqrt encoding and squared, times
    /// mix(1, grain, strength) of the grain texel under it, evaluated here in f64 from the
    /// world position; within one level of the 8-bit encoding. The samples cover the
    /// extent's corners, the strip boundaries and the interior.
    #[test]
    fn baked_texels_are_the_two_texture_albedo_at_their_centres() {
        let bed = short_bed();
        let a = &bed.albedo;
        assert!((a.grain_texel_m - BAKED_TEXEL_M).abs() < 1e-9, "the bake assumes the grain's texel");
        let b = BakedAlbedo::new(a);
        let width = b.width;
        assert!(b.layer_w * b.layers >= width);
        assert!(b.layers >= 2, "a 1 m bed spans more than one strip: {}", b.layers);
        let mut xs: Vec<usize> = (0..width).step_by(97).collect();
        xs.extend([0, 1, b.layer_w - 1, b.layer_w, b.layer_w + 1, width - 1]);
        let ys: Vec<usize> = (0..b.height).step_by(53).chain([b.height - 1]).collect();
        let macro_sqrt =
            |i: usize, j: usize, c: usize| f64::from(SQRT_FROM_SRGB[usize::from(a.macro_srgba8[(j * a.width + i) * 4 + c])]) / 255.0;
        let mut checked = 0;
        for &kx in &xs {
            for &ky in &ys {
                let (x, y) = (f64::from(b.origin_m[0]) + (kx as f64 + 0.5) * 1e-3, f64::from(b.origin_m[1]) + (ky as f64 + 0.5) * 1e-3);
                // Macro texel coordinates (texel centres at integers), clamped bilinear.
                let u = (x - f64::from(a.origin_m.x)) / f64::from(a.texel_m) - 0.5;
                let v = (y - f64::from(a.origin_m.y)) / f64::from(a.texel_m) - 0.5;
                let clamp_i = |t: f64, n: usize| (t.max(0.0) as usize).min(n - 1);
                let (i0, j0) = (clamp_i(u.floor(), a.width), clamp_i(v.floor(), a.height));
                let (i1, j1) = (clamp_i(u.floor() + 1.0, a.width), clamp_i(v.floor() + 1.0, a.height));
                let (fx, fy) = (u - u.floor(), v - v.floor());
                let (gx, gy) = (
                    ((x * 1e3).floor() as i64).rem_euclid(a.grain_size as i64),
                    ((y * 1e3).floor() as i64).rem_euclid(a.grain_size as i64),
                );
                let grain = f64::from(a.grain_r8[gy as usize * a.grain_size + gx as usize]) / 255.0 * 2.0;
                let k = 1.0 + f64::from(GRAIN_STRENGTH) * (grain - 1.0);
                let (l, i) = (kx / b.layer_w, kx % b.layer_w);
                let src_kx = (l * b.layer_w + i).min(width - 1);
                assert_eq!(src_kx, kx);
                for c in 0..3 {
                    let q = (macro_sqrt(i0, j0, c) * (1.0 - fx) + macro_sqrt(i1, j0, c) * fx) * (1.0 - fy)
                        + (macro_sqrt(i0, j1, c) * (1.0 - fx) + macro_sqrt(i1, j1, c) * fx) * fy;
                    let want = ((q * q * k).clamp(0.0, 1.0)).sqrt() * 255.0;
                    let got = b.texels[((l * b.height + ky) * b.layer_w + i) * 4 + c];
                    assert!((f64::from(got) - want).abs() <= 1.0, "texel ({kx}, {ky}) channel {c}: baked {got}, want {want:.2}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000, "{checked}");
    }

    /// A bed whose baked albedo would need more layers than the adapter allows is refused
    /// with an error naming `bed.length_m`; within the limits it passes.
    #[test]
    fn texture_limits_are_checked_against_the_bed_length() {
        let bed = short_bed();
        let b = BakedAlbedo::new(&bed.albedo);
        let limits = wgpu::Limits::downlevel_defaults();
        assert!(b.check_limits(&limits, &bed).is_ok());
        let tight = wgpu::Limits { max_texture_array_layers: to_u32(b.layers) - 1, ..limits };
        let err = b.check_limits(&tight, &bed).unwrap_err().to_string();
        assert!(err.contains("bed.length_m") && err.contains("layers"), "{err}");
    }
}
