//! Soil: a heightfield (rendered as a triangle mesh and ray-cast by tests with the
//! same piecewise-linear interpolation) and the albedo textures the renderer samples.

use glam::{DVec2, Vec2, Vec3};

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
    /// crossing of the surface, in units of `dir`, or `None` within `max_t`; `Some(0.0)`
    /// when the origin is not above the surface.
    ///
    /// Exact for the piecewise-linear surface of [`Heightfield::height_at`], grazing
    /// rays included: the ray is cut where it crosses grid lines and cell diagonals
    /// (beyond the grid, where the border height holds, the cuts are a superset of the
    /// surface's creases), the height above the surface is linear between consecutive
    /// cuts, and the first piece that reaches the surface is solved in closed form (f64).
    #[must_use]
    pub fn raycast(&self, origin: Vec3, dir: Vec3, max_t: f32) -> Option<f32> {
        let len = dir.length();
        if !len.is_finite() || len <= 0.0 {
            return None;
        }
        let (o, d) = (origin.as_dvec3(), dir.as_dvec3());
        let s = f64::from(self.spacing_m);
        // Grid coordinates along the ray: g(t) = g0 + dg·t.
        let g0 = DVec2::new((o.x - f64::from(self.origin_m.x)) / s, (o.y - f64::from(self.origin_m.y)) / s);
        let dg = DVec2::new(d.x / s, d.y / s);
        let above = |t: f64| {
            let g = g0 + dg * t;
            o.z + d.z * t - self.height_at_grid(g.x, g.y)
        };
        let (mut t0, mut f0) = (0.0, above(0.0));
        if f0 <= 0.0 {
            return Some(0.0);
        }
        let max_t = f64::from(max_t);
        if max_t.is_nan() || max_t <= 0.0 {
            return None;
        }
        let (nx, ny) = ((self.nx - 1) as f64, (self.ny - 1) as f64);
        let mut cuts = [Cuts::new(g0.x, dg.x, 0.0, nx), Cuts::new(g0.y, dg.y, 0.0, ny), Cuts::new(g0.x - g0.y, dg.x - dg.y, -ny, nx)];
        loop {
            let t1 = cuts.iter().map(Cuts::next_t).fold(max_t, f64::min);
            if t1.is_infinite() {
                // No cut left and no end: one linear piece, met only if it descends.
                let f = above(t0 + 1.0);
                return (f < f0).then(|| (t0 + f0 / (f0 - f)) as f32);
            }
            let f1 = above(t1);
            if f1 <= 0.0 {
                // Linear between the cuts: the crossing is where the line reaches zero.
                return Some((t0 + (t1 - t0) * f0 / (f0 - f1)) as f32);
            }
            if t1 >= max_t {
                return None;
            }
            for c in &mut cuts {
                c.pass(t1);
            }
            (t0, f0) = (t1, f1);
        }
    }

    /// [`Heightfield::height_at`] in grid coordinates and f64.
    fn height_at_grid(&self, gx: f64, gy: f64) -> f64 {
        let gx = gx.clamp(0.0, (self.nx - 1) as f64);
        let gy = gy.clamp(0.0, (self.ny - 1) as f64);
        let i = (gx.floor() as usize).min(self.nx - 2);
        let j = (gy.floor() as usize).min(self.ny - 2);
        let (u, v) = (gx - i as f64, gy - j as f64);
        let h = |i, j| f64::from(self.node(i, j));
        let (h00, h10, h01, h11) = (h(i, j), h(i + 1, j), h(i, j + 1), h(i + 1, j + 1));
        if u >= v { h00 + u * (h10 - h00) + v * (h11 - h10) } else { h00 + v * (h01 - h00) + u * (h11 - h01) }
    }
}

/// The ray parameters, in increasing order, at which a linear function `v0 + dv·t`
/// of the ray passes the integers from `lo` to `hi`.
struct Cuts {
    v0: f64,
    dv: f64,
    /// The next integer to pass; past the range when there is none.
    k: f64,
    lo: f64,
    hi: f64,
}

impl Cuts {
    fn new(v0: f64, dv: f64, lo: f64, hi: f64) -> Self {
        let k = if dv > 0.0 {
            (v0.floor() + 1.0).max(lo)
        } else if dv < 0.0 {
            (v0.ceil() - 1.0).min(hi)
        } else {
            f64::INFINITY
        };
        Self { v0, dv, k, lo, hi }
    }

    /// Ray parameter of the next cut (infinite when none is left).
    fn next_t(&self) -> f64 {
        if self.k >= self.lo && self.k <= self.hi { (self.k - self.v0) / self.dv } else { f64::INFINITY }
    }

    /// Steps past every cut at or before `t`.
    fn pass(&mut self, t: f64) {
        while self.next_t() <= t {
            self.k += self.dv.signum();
        }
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
