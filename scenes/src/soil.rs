//! Soil: a heightfield (rendered as a triangle mesh and ray-cast by tests with the
//! same piecewise-linear interpolation) and the albedo textures the renderer samples.

use glam::{Vec2, Vec3};

/// A regular grid of soil heights, world frame, metres. Each grid cell is split into
/// two triangles along its (0,0)-(1,1) diagonal; [`Heightfield::height_at`] interpolates
/// exactly as the rendered mesh does, so rays cast here hit the rendered surface.
#[derive(Debug, Clone, PartialEq)]
pub struct Heightfield {
    /// World position of grid node (0, 0), metres.
    pub origin_m: Vec2,
    /// Grid spacing, metres.
    pub spacing_m: f32,
    /// Nodes along x.
    pub nx: usize,
    /// Nodes along y.
    pub ny: usize,
    /// Heights, row-major (index = j·nx + i), metres.
    pub heights_m: Vec<f32>,
}

impl Heightfield {
    /// Height of node (i, j), metres; indices are clamped to the grid.
    #[must_use]
    pub fn node(&self, i: usize, j: usize) -> f32 {
        self.heights_m[j.min(self.ny - 1) * self.nx + i.min(self.nx - 1)]
    }

    /// World extent: (min corner, max corner), metres.
    #[must_use]
    pub fn extent_m(&self) -> (Vec2, Vec2) {
        let size = Vec2::new((self.nx - 1) as f32, (self.ny - 1) as f32) * self.spacing_m;
        (self.origin_m, self.origin_m + size)
    }

    /// Soil height at world (x, y), metres; outside the grid the border height holds.
    #[must_use]
    pub fn height_at(&self, x_m: f32, y_m: f32) -> f32 {
        let gx = ((x_m - self.origin_m.x) / self.spacing_m).clamp(0.0, (self.nx - 1) as f32);
        let gy = ((y_m - self.origin_m.y) / self.spacing_m).clamp(0.0, (self.ny - 1) as f32);
        let i = (gx.floor() as usize).min(self.nx - 2);
        let j = (gy.floor() as usize).min(self.ny - 2);
        let (u, v) = (gx - i as f32, gy - j as f32);
        let h00 = self.node(i, j);
        let h10 = self.node(i + 1, j);
        let h01 = self.node(i, j + 1);
        let h11 = self.node(i + 1, j + 1);
        if u >= v { h00 + u * (h10 - h00) + v * (h11 - h10) } else { h00 + v * (h01 - h00) + u * (h11 - h01) }
    }

    /// Surface normal at world (x, y) (central differences over one grid step).
    #[must_use]
    pub fn normal_at(&self, x_m: f32, y_m: f32) -> Vec3 {
        let e = self.spacing_m;
        let dx = self.height_at(x_m + e, y_m) - self.height_at(x_m - e, y_m);
        let dy = self.height_at(x_m, y_m + e) - self.height_at(x_m, y_m - e);
        Vec3::new(-dx, -dy, 2.0 * e).normalize()
    }

    /// Distance along the ray `origin + t·dir` (dir need not be unit) to the first
    /// crossing of the surface, in units of `dir`, or `None` within `max_t`.
    /// Marches in sub-cell steps, then bisects: exact for the piecewise-linear surface
    /// to far below a millimetre.
    #[must_use]
    pub fn raycast(&self, origin: Vec3, dir: Vec3, max_t: f32) -> Option<f32> {
        let len = dir.length();
        if len.is_nan() || len <= 0.0 {
            return None;
        }
        let step = 0.25 * self.spacing_m / len;
        let above = |t: f32| {
            let p = origin + dir * t;
            p.z - self.height_at(p.x, p.y)
        };
        let mut t0 = 0.0;
        let mut f0 = above(t0);
        if f0 <= 0.0 {
            return Some(0.0);
        }
        while t0 < max_t {
            let t1 = (t0 + step).min(max_t);
            let f1 = above(t1);
            if f1 <= 0.0 {
                let (mut lo, mut hi) = (t0, t1);
                for _ in 0..40 {
                    let mid = 0.5 * (lo + hi);
                    if above(mid) > 0.0 { lo = mid } else { hi = mid }
                }
                return Some(0.5 * (lo + hi));
            }
            t0 = t1;
            f0 = f1;
        }
        let _ = f0;
        None
    }
}

/// The soil's appearance: a world-placed macro albedo map (stones, clods, straw,
/// colour and moisture variation) and a periodic millimetre grain tile.
#[derive(Debug, Clone, PartialEq)]
pub struct AlbedoTexture {
    /// World position of texel (0, 0)'s corner, metres.
    pub origin_m: Vec2,
    /// Macro texel size, metres.
    pub texel_m: f32,
    /// Macro texels along x (the whole extent).
    pub width: usize,
    /// Macro texels along y.
    pub height: usize,
    /// Macro albedo, linear RGB quantised to sRGB8, row-major, 4 bytes a texel (RGBA).
    pub macro_srgba8: Vec<u8>,
    /// Grain tile size in texels (square, periodic).
    pub grain_size: usize,
    /// Grain texel size, metres.
    pub grain_texel_m: f32,
    /// Grain: multiplicative brightness around 1, stored as 0..255 for 0..2.
    pub grain_r8: Vec<u8>,
}

/// Linear to sRGB8 (IEC 61966-2-1), exact.
#[must_use]
pub fn srgb8_from_linear(c: f32) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let s = if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0 + 0.5) as u8
}

/// Linear to sRGB8 through a 4096-entry table (millions of texels per bed); differs
/// from [`srgb8_from_linear`] by at most one level in the darkest tones.
pub(crate) struct SrgbLut(Vec<u8>);

impl SrgbLut {
    pub(crate) fn new() -> Self {
        Self((0..4096).map(|i| srgb8_from_linear(i as f32 / 4095.0)).collect())
    }

    #[inline]
    pub(crate) fn encode(&self, c: f32) -> u8 {
        self.0[(c.clamp(0.0, 1.0) * 4095.0 + 0.5) as usize]
    }
}
