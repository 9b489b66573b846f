//! Instanced geometry: the spears as the renderer draws them (shape, rigid transform,
//! drawn part), their upload sorted by x for culling, and the small spear and leaf
//! templates that the vertex shader bends and places.

use glam::{Affine3A, Mat4, Vec3};
use scenes::Spear;

use super::Renderer;
use super::gpu_types::{SpearGpu, mat};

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

    fn gpu(&self) -> SpearGpu {
        let sh = &self.shape;
        SpearGpu {
            m: mat(Mat4::from(self.world_from_shape)),
            base_len: [sh.base_m.x, sh.base_m.y, sh.base_m.z, sh.length_m],
            axis_rad: [sh.axis.x, sh.axis.y, sh.axis.z, sh.radius_m],
            bend_taper: [sh.bend_per_m.x, sh.bend_per_m.y, sh.bend_per_m.z, sh.taper],
            colour_purple: [sh.colour_rgb[0], sh.colour_rgb[1], sh.colour_rgb[2], sh.purple],
            s_range: self.s_range,
            id: self.id,
            pad: 0,
        }
    }
}

impl Renderer {
    /// Replaces the drawn spears (e.g. with stumps and flying cut pieces from the
    /// physics). Instances are sorted by x internally for culling.
    pub fn set_spears(&mut self, spears: &[SpearInstance]) {
        let mut sorted: Vec<&SpearInstance> = spears.iter().collect();
        sorted.sort_by(|a, b| a.world_x().total_cmp(&b.world_x()));
        self.spear_x = sorted.iter().map(|s| s.world_x()).collect();
        let data: Vec<SpearGpu> = sorted.iter().map(|s| s.gpu()).collect();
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
}

/// Spear template: rings along s (one buried ring at x = -1), 8 segments around.
pub(super) fn spear_template() -> (Vec<[f32; 2]>, Vec<u32>) {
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
pub(super) fn leaf_template() -> (Vec<[f32; 2]>, Vec<u32>) {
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

/// Uploads a template: (vertex buffer, index buffer, index count).
pub(super) fn upload_template(device: &wgpu::Device, (verts, idx): &(Vec<[f32; 2]>, Vec<u32>)) -> (wgpu::Buffer, wgpu::Buffer, u32) {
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
