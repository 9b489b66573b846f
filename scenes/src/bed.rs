//! Bed generation: a pure function of (parameters, seed).

use glam::{Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};
use rayon::prelude::*;
use serde::Serialize;

use crate::enclosure::Enclosure;
use crate::error::SceneError;
use crate::noise;
use crate::params::{BedParams, SoilParams};
use crate::soil::{AlbedoTexture, Heightfield, SrgbLut};
use crate::spear::Spear;
use crate::weed::{Leaf, WEED_ID_BASE, Weed};

/// Default soil modelled beyond the planted row at each end, metres
/// (`bed.apron_m`): the rig starts 1 m before the bed and its enclosure reaches
/// 1.2 m either side of the camera bar.
pub const END_APRON_M: f32 = 2.5;
/// Half width of the modelled soil across y, metres (the enclosure is 1.4 m wide).
pub const SOIL_HALF_WIDTH_M: f32 = 0.75;
/// Macro albedo texel, metres: resolves stones and clods of a few millimetres.
pub const MACRO_TEXEL_M: f32 = 0.002;
/// Grain tile: 512 texels of 1 mm (periodic every 0.512 m, broken up by the macro map).
pub const GRAIN_SIZE: usize = 512;

/// A generated bed with its ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Bed {
    /// The parameters it was generated from.
    pub params: BedParams,
    /// The seed it was generated from.
    pub seed: u64,
    /// Soil relief.
    pub soil: Heightfield,
    /// Soil appearance.
    pub albedo: AlbedoTexture,
    /// Spears with ground truth, ids 1..=n in order of x.
    pub spears: Vec<Spear>,
    /// Weeds and fern stubs (ids >= [`WEED_ID_BASE`]).
    pub weeds: Vec<Weed>,
    /// Fern stubs: short brown stems drawn like spears but never harvestable
    /// (ids >= [`WEED_ID_BASE`]).
    pub stubs: Vec<Spear>,
    /// Crown positions, world frame, metres.
    pub crowns_m: Vec<Vec2>,
    /// The harvester's enclosure, lights and camera rig.
    pub enclosure: Enclosure,
}

/// Summary statistics of a bed, for reports and tests.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BedStats {
    /// Number of spears.
    pub spears: usize,
    /// Number of harvestable spears.
    pub harvestable: usize,
    /// Mean crown spacing along x, metres.
    pub mean_crown_spacing_m: f32,
}

impl Bed {
    /// Summary statistics.
    #[must_use]
    pub fn stats(&self) -> BedStats {
        let n = self.crowns_m.len();
        let mean_crown_spacing_m = if n > 1 { (self.crowns_m[n - 1].x - self.crowns_m[0].x) / (n - 1) as f32 } else { 0.0 };
        BedStats { spears: self.spears.len(), harvestable: self.spears.iter().filter(|s| s.harvestable).count(), mean_crown_spacing_m }
    }

    /// The spear with instance id `id`, if any.
    #[must_use]
    pub fn spear(&self, id: u32) -> Option<&Spear> {
        let i = usize::try_from(id).ok()?.checked_sub(1)?;
        self.spears.get(i).filter(|s| s.id == id)
    }
}

/// Generates the bed for `params` and `seed`. Deterministic: the same inputs give the
/// same bed, bit for bit. Soil, spears and weeds draw from separate streams, so that
/// changing the weeds leaves the spears as they were.
///
/// # Errors
/// [`SceneError::OutOfRange`] naming the first invalid parameter.
pub fn generate(params: &BedParams, seed: u64) -> Result<Bed, SceneError> {
    params.validate()?;
    let mut soil_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5011_0000);
    let mut spear_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5bea_0000);
    let mut weed_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x03ed_0000);
    let (soil, clods, stones) = make_soil(params, &mut soil_rng);
    let (crowns_m, spears) = make_spears(params, &soil, &mut spear_rng);
    let (weeds, stubs) = make_weeds(params, &soil, &mut weed_rng);
    let albedo = make_albedo(params, &soil, &clods, &stones, &mut soil_rng);
    Ok(Bed { params: params.clone(), seed, soil, albedo, spears, weeds, stubs, crowns_m, enclosure: Enclosure::nominal() })
}

struct Blob {
    c: Vec2,
    r: f32,
}

fn make_soil(p: &BedParams, rng: &mut ChaCha8Rng) -> (Heightfield, Vec<Blob>, Vec<Blob>) {
    let s = &p.soil;
    let origin = Vec2::new(-p.apron_m, -SOIL_HALF_WIDTH_M);
    let nx = ((p.length_m + 2.0 * p.apron_m) / s.grid_m).ceil() as usize + 1;
    let ny = (2.0 * SOIL_HALF_WIDTH_M / s.grid_m).ceil() as usize + 1;
    let nseed: u32 = rng.random();
    let half_w = 0.5 * p.width_m;
    let mut h = vec![0.0f32; nx * ny];
    for j in 0..ny {
        let y = origin.y + j as f32 * s.grid_m;
        let a = (y.abs() / half_w).min(1.0);
        // Raised bed: a gentle crown, then the furrow beyond the bed's edge.
        let furrow = ((y.abs() - half_w) / 0.1).clamp(0.0, 1.0);
        let profile = -s.ridge_drop_m * a * a - 0.03 * furrow * furrow * (3.0 - 2.0 * furrow);
        for i in 0..nx {
            let x = origin.x + i as f32 * s.grid_m;
            let relief = 2.0 * s.relief_amplitude_m * noise::fbm(nseed, x / s.relief_scale_m, y / s.relief_scale_m, 4);
            h[j * nx + i] = profile + relief;
        }
    }
    let area = (p.length_m + 2.0 * p.apron_m) * 2.0 * SOIL_HALF_WIDTH_M;
    let blobs = |density: f32, r_mean: f32, rng: &mut ChaCha8Rng| -> Vec<Blob> {
        let n = (density * area).round() as usize;
        (0..n)
            .map(|_| Blob {
                c: origin + Vec2::new(rng.random::<f32>() * (nx - 1) as f32, rng.random::<f32>() * (ny - 1) as f32) * s.grid_m,
                r: r_mean * (0.5 + rng.random::<f32>()),
            })
            .collect()
    };
    let clods = blobs(s.clods_per_m2, s.clod_radius_m, rng);
    let stones = blobs(s.stones_per_m2, 0.005, rng);
    // Clods and stones raise the soil as smooth bumps about half as high as wide.
    for (b, rise) in clods.iter().map(|b| (b, 0.5)).chain(stones.iter().map(|b| (b, 0.4))) {
        if b.r < 1.5 * s.grid_m {
            continue; // finer than the grid: drawn in the albedo texture only
        }
        let reach = 1.5 * b.r;
        let i0 = (((b.c.x - reach - origin.x) / s.grid_m).floor().max(0.0)) as usize;
        let i1 = (((b.c.x + reach - origin.x) / s.grid_m).ceil() as usize).min(nx - 1);
        let j0 = (((b.c.y - reach - origin.y) / s.grid_m).floor().max(0.0)) as usize;
        let j1 = (((b.c.y + reach - origin.y) / s.grid_m).ceil() as usize).min(ny - 1);
        for j in j0..=j1 {
            for i in i0..=i1 {
                let q = origin + Vec2::new(i as f32, j as f32) * s.grid_m;
                let d2 = (q - b.c).length_squared() / (b.r * b.r);
                h[j * nx + i] += rise * b.r * (-d2).exp();
            }
        }
    }
    (Heightfield { origin_m: origin, spacing_m: s.grid_m, nx, ny, heights_m: h }, clods, stones)
}

fn unit_perpendicular(a: Vec3, angle: f32) -> Vec3 {
    let u = a.any_orthonormal_vector();
    let v = a.cross(u);
    u * angle.cos() + v * angle.sin()
}

fn make_spears(p: &BedParams, soil: &Heightfield, rng: &mut ChaCha8Rng) -> (Vec<Vec2>, Vec<Spear>) {
    let sp = &p.spears;
    let half_w = 0.5 * p.width_m;
    let mut crowns = Vec::new();
    let mut x = p.margin_m + rng.random::<f32>() * sp.crown_spacing_min_m;
    let offset = Normal::new(0.0, sp.crown_offset_sd_m.max(1e-9)).ok();
    while x <= p.length_m - p.margin_m {
        let y = offset.map_or(0.0, |d| d.sample(rng)).clamp(-half_w + 0.1, half_w - 0.1);
        crowns.push(Vec2::new(x, y));
        x += sp.crown_spacing_min_m + rng.random::<f32>() * (sp.crown_spacing_max_m - sp.crown_spacing_min_m);
    }
    let per_crown = Poisson::new(f64::from(sp.spears_per_crown.max(1e-6))).ok();
    let diameter = Normal::new(sp.diameter_mean_m, sp.diameter_sd_m.max(1e-9)).ok();
    let tilt = Normal::new(0.0, sp.tilt_sd_rad.max(1e-9)).ok();
    let mut spears: Vec<Spear> = Vec::new();
    for &c in &crowns {
        let n = per_crown.map_or(1.0, |d| d.sample(rng)).max(1.0) as usize;
        let mut placed: Vec<(Vec2, f32)> = Vec::new();
        for _ in 0..n {
            let d = diameter.map_or(sp.diameter_mean_m, |g| g.sample(rng)).clamp(sp.diameter_min_m, sp.diameter_max_m);
            // Rejection-sample a base that does not overlap its cluster neighbours.
            let mut base2 = None;
            for _ in 0..20 {
                let r = sp.cluster_radius_m * rng.random::<f32>().sqrt();
                let a = rng.random::<f32>() * std::f32::consts::TAU;
                let q = c + Vec2::new(a.cos(), a.sin()) * r;
                if placed.iter().all(|&(o, od)| (o - q).length() > 0.5 * (d + od) + 0.004) && q.y.abs() < half_w {
                    base2 = Some(q);
                    break;
                }
            }
            let Some(q) = base2 else { continue };
            placed.push((q, d));
            let u: f32 = rng.random();
            let azimuth = rng.random::<f32>() * std::f32::consts::TAU;
            let bend_mag = sp.curvature_max_per_m * rng.random::<f32>();
            let bend_angle = rng.random::<f32>() * std::f32::consts::TAU;
            let height_target = if rng.random::<f32>() < sp.ready_fraction {
                sp.harvest_min_m + (sp.harvest_max_m - sp.harvest_min_m) * rng.random::<f32>()
            } else {
                sp.height_min_m + (sp.height_max_m - sp.height_min_m) * rng.random::<f32>()
            };
            let (tilt_rad, fallen) = if u < sp.fallen_fraction {
                (std::f32::consts::FRAC_PI_2, true)
            } else if u < sp.fallen_fraction + sp.leaning_fraction {
                ((15.0 + 30.0 * rng.random::<f32>()).to_radians(), false)
            } else {
                (tilt.map_or(0.0, |g| g.sample(rng)).abs().min(12f32.to_radians()), false)
            };
            let horizontal = Vec3::new(azimuth.cos(), azimuth.sin(), 0.0);
            let axis = (Vec3::Z * tilt_rad.cos() + horizontal * tilt_rad.sin()).normalize();
            let (bend, length, z0) = if fallen {
                // Lying on the soil: bends only sideways, centreline one radius up.
                (Vec3::Z.cross(axis) * (bend_mag * bend_angle.cos()), height_target, soil.height_at(q.x, q.y) + 0.5 * d)
            } else {
                (unit_perpendicular(axis, bend_angle) * bend_mag, height_target / tilt_rad.cos().max(0.2), soil.height_at(q.x, q.y))
            };
            let mut s = Spear {
                id: 0,
                base_m: Vec3::new(q.x, q.y, z0),
                axis,
                bend_per_m: bend,
                length_m: length,
                diameter_m: d,
                taper: sp.taper,
                tip_m: Vec3::ZERO,
                height_m: 0.0,
                tilt_rad: 0.0,
                harvestable: false,
                colour_rgb: jitter_colour(sp.colour_rgb, rng),
                purple: if rng.random::<f32>() < sp.purple_fraction { 0.3 + 0.7 * rng.random::<f32>() } else { 0.0 },
            };
            s.tip_m = s.point_at(1.0);
            s.height_m = s.tip_m.z - s.base_m.z;
            let chord = s.tip_m - s.base_m;
            s.tilt_rad = chord.normalize_or(Vec3::Z).dot(Vec3::Z).clamp(-1.0, 1.0).acos();
            s.harvestable = s.tilt_rad <= sp.upright_tolerance_rad && s.height_m > sp.harvest_min_m && s.height_m < sp.harvest_max_m;
            spears.push(s);
        }
    }
    spears.sort_by(|a, b| a.base_m.x.total_cmp(&b.base_m.x));
    for (i, s) in spears.iter_mut().enumerate() {
        s.id = u32::try_from(i + 1).unwrap_or(u32::MAX).min(WEED_ID_BASE - 1);
    }
    spears.truncate((WEED_ID_BASE - 1) as usize);
    (crowns, spears)
}

fn jitter_colour(c: [f32; 3], rng: &mut ChaCha8Rng) -> [f32; 3] {
    let k = 0.8 + 0.4 * rng.random::<f32>();
    let g = 0.9 + 0.2 * rng.random::<f32>();
    [c[0] * k, c[1] * k * g, c[2] * k]
}

fn make_weeds(p: &BedParams, soil: &Heightfield, rng: &mut ChaCha8Rng) -> (Vec<Weed>, Vec<Spear>) {
    let area = p.length_m * p.width_m;
    let n = (p.weeds.per_m2 * area).round() as usize;
    let mut id = WEED_ID_BASE;
    let mut weeds = Vec::with_capacity(n);
    let place = |rng: &mut ChaCha8Rng| {
        let x = rng.random::<f32>() * p.length_m;
        let y = (rng.random::<f32>() - 0.5) * p.width_m;
        Vec3::new(x, y, soil.height_at(x, y))
    };
    for _ in 0..n {
        let c = place(rng);
        let radius = p.weeds.radius_max_m * (0.3 + 0.7 * rng.random::<f32>());
        let k = 3 + (rng.random::<f32>() * 5.0) as usize;
        let a0 = rng.random::<f32>() * std::f32::consts::TAU;
        let leaves = (0..k)
            .map(|i| Leaf {
                azimuth_rad: a0 + i as f32 * std::f32::consts::TAU / k as f32 + 0.3 * (rng.random::<f32>() - 0.5),
                lift_rad: (10.0 + 40.0 * rng.random::<f32>()).to_radians(),
                length_m: radius * (0.7 + 0.3 * rng.random::<f32>()),
                width_m: radius * (0.25 + 0.2 * rng.random::<f32>()),
            })
            .collect();
        let colour_rgb = jitter_colour([0.08, 0.22, 0.03], rng);
        weeds.push(Weed { id, centre_m: c, radius_m: radius, leaves, colour_rgb });
        id += 1;
    }
    let m = (p.weeds.stubs_per_m2 * area).round() as usize;
    let mut stubs = Vec::with_capacity(m);
    for _ in 0..m {
        let c = place(rng);
        let d = 0.006 + 0.006 * rng.random::<f32>();
        let len = 0.02 + 0.04 * rng.random::<f32>();
        let mut s = Spear {
            id,
            base_m: c,
            axis: Vec3::Z,
            bend_per_m: Vec3::ZERO,
            length_m: len,
            diameter_m: d,
            taper: 1.0,
            tip_m: c + Vec3::Z * len,
            height_m: len,
            tilt_rad: 0.0,
            harvestable: false,
            colour_rgb: [0.22, 0.16, 0.07],
            purple: 0.0,
        };
        s.taper = 0.95;
        stubs.push(s);
        id += 1;
    }
    (weeds, stubs)
}

fn make_albedo(p: &BedParams, soil: &Heightfield, clods: &[Blob], stones: &[Blob], rng: &mut ChaCha8Rng) -> AlbedoTexture {
    let s = &p.soil;
    let (lo, hi) = soil.extent_m();
    let width = ((hi.x - lo.x) / MACRO_TEXEL_M).ceil() as usize;
    let height = ((hi.y - lo.y) / MACRO_TEXEL_M).ceil() as usize;
    let nseed: u32 = rng.random();
    let lin = soil_colour(s, lo, width, height, nseed);
    let mut canvas = MacroCanvas { origin_m: lo, width, height, lin };
    stamp_clods(&mut canvas, clods);
    stamp_stones(&mut canvas, stones, rng);
    stamp_straw(&mut canvas, s.straw_per_m2, hi, rng);
    let lut = SrgbLut::new();
    let macro_srgba8 = canvas.lin.iter().flat_map(|c| [lut.encode(c[0]), lut.encode(c[1]), lut.encode(c[2]), 255]).collect();
    let gseed: u32 = rng.random();
    let grain_r8 = grain_tile(gseed, s.albedo_variation);
    AlbedoTexture {
        origin_m: lo,
        texel_m: MACRO_TEXEL_M,
        width,
        height,
        macro_srgba8,
        grain_size: GRAIN_SIZE,
        grain_texel_m: 0.001,
        grain_r8,
    }
}

/// The bare soil's linear-RGB macro texels (`width` x `height` from `lo`, row-major):
/// colour variation at 5 cm, moisture patches at 30 cm, speckle at 4 mm.
fn soil_colour(s: &SoilParams, lo: Vec2, width: usize, height: usize, nseed: u32) -> Vec<[f32; 3]> {
    let wet = 1.0 - 0.5 * s.moisture;
    let mut lin = vec![[0.0f32; 3]; width * height];
    // Rows in parallel: every texel is a pure function of its position and the seed.
    lin.par_chunks_mut(width).enumerate().for_each(|(j, row)| {
        let y = lo.y + (j as f32 + 0.5) * MACRO_TEXEL_M;
        // Colour variation at 5 cm, moisture patches at 30 cm, speckle at 4 mm.
        let mut v_row = noise::FbmRow::new(nseed, y / 0.05, 3);
        let mut patch_row = noise::ValueRow::new(nseed ^ 0x77, y / 0.3);
        let mut speck_row = noise::ValueRow::new(nseed ^ 0x99, y / 0.004);
        for (i, px) in row.iter_mut().enumerate() {
            let x = lo.x + (i as f32 + 0.5) * MACRO_TEXEL_M;
            let v = v_row.at(x / 0.05);
            let patch = patch_row.at(x / 0.3);
            let speck = speck_row.at(x / 0.004) - 0.5;
            let k = (1.0 + s.albedo_variation * (1.2 * v + 0.8 * speck)) * (wet + 0.3 * s.moisture * patch);
            let warm = 1.0 + 0.1 * v;
            *px = [s.albedo_rgb[0] * k * warm, s.albedo_rgb[1] * k, s.albedo_rgb[2] * k / warm];
        }
    });
    lin
}

/// The macro albedo while it is drawn: linear-RGB texels of [`MACRO_TEXEL_M`] from
/// `origin_m`, row-major.
struct MacroCanvas {
    origin_m: Vec2,
    width: usize,
    height: usize,
    lin: Vec<[f32; 3]>,
}

impl MacroCanvas {
    /// Calls `f` on every texel whose centre lies within `r` of `c`, with its distance
    /// from `c` in units of `r` and its offset from `c` divided by `r`.
    fn stamp(&mut self, c: Vec2, r: f32, f: &mut dyn FnMut(&mut [f32; 3], f32, Vec2)) {
        let lo = self.origin_m;
        let i0 = ((c.x - r - lo.x) / MACRO_TEXEL_M).floor().max(0.0) as usize;
        let i1 = (((c.x + r - lo.x) / MACRO_TEXEL_M).ceil() as usize).min(self.width.saturating_sub(1));
        let j0 = ((c.y - r - lo.y) / MACRO_TEXEL_M).floor().max(0.0) as usize;
        let j1 = (((c.y + r - lo.y) / MACRO_TEXEL_M).ceil() as usize).min(self.height.saturating_sub(1));
        for j in j0..=j1 {
            for i in i0..=i1 {
                let q = Vec2::new(lo.x + (i as f32 + 0.5) * MACRO_TEXEL_M, lo.y + (j as f32 + 0.5) * MACRO_TEXEL_M);
                let d = (q - c).length() / r;
                if d < 1.0 {
                    f(&mut self.lin[j * self.width + i], d, (q - c) / r);
                }
            }
        }
    }
}

/// Clods: drier (lighter) tops, shaded undersides facing away from the bar.
fn stamp_clods(canvas: &mut MacroCanvas, clods: &[Blob]) {
    for b in clods {
        canvas.stamp(b.c, 1.3 * b.r, &mut |px, d, rel| {
            let k = 1.0 + 0.35 * (1.0 - d) - 0.25 * (d * d) * (0.5 - 0.5 * rel.x);
            px.iter_mut().for_each(|v| *v *= k);
        });
    }
}

/// Stones: light grey, a darker rim (three draws per stone: grey, then the ellipse's
/// two axes).
fn stamp_stones(canvas: &mut MacroCanvas, stones: &[Blob], rng: &mut ChaCha8Rng) {
    for b in stones {
        let grey = 0.07 + 0.1 * rng.random::<f32>();
        let tint = [grey * 1.05, grey, grey * 0.92];
        let (ex, ey) = (0.7 + 0.6 * rng.random::<f32>(), 0.7 + 0.6 * rng.random::<f32>());
        canvas.stamp(b.c, 1.4 * b.r, &mut |px, _d, rel| {
            let e = (rel.x * rel.x * ex * ex + rel.y * rel.y * ey * ey).sqrt();
            if e < 0.7 {
                let shade = 1.0 - 0.4 * e;
                *px = [tint[0] * shade, tint[1] * shade, tint[2] * shade];
            } else if e < 0.85 {
                px.iter_mut().for_each(|v| *v *= 0.6);
            }
        });
    }
}

/// Straw mulch: thin pale yellow strokes, `per_m2` of them over the canvas from its
/// origin to `hi`.
fn stamp_straw(canvas: &mut MacroCanvas, per_m2: f32, hi: Vec2, rng: &mut ChaCha8Rng) {
    let lo = canvas.origin_m;
    let area = (hi.x - lo.x) * (hi.y - lo.y);
    let n_straw = (per_m2 * area).round() as usize;
    for _ in 0..n_straw {
        let c = lo + Vec2::new(rng.random::<f32>() * (hi.x - lo.x), rng.random::<f32>() * (hi.y - lo.y));
        let a = rng.random::<f32>() * std::f32::consts::PI;
        let half_len = 0.015 + 0.03 * rng.random::<f32>();
        let dir = Vec2::new(a.cos(), a.sin());
        let half_w = 0.0008 + 0.0008 * rng.random::<f32>();
        let col = [0.22 + 0.06 * rng.random::<f32>(), 0.17, 0.07];
        canvas.stamp(c, half_len, &mut |px, _d, rel| {
            let q = rel * half_len;
            let along = q.dot(dir);
            let across = (q - dir * along).length();
            if across < half_w {
                *px = col;
            }
        });
    }
}

/// The periodic grain tile ([`GRAIN_SIZE`] texels a side, one byte each, 127.5 = 1).
fn grain_tile(gseed: u32, albedo_variation: f32) -> Vec<u8> {
    let mut grain_r8 = vec![0u8; GRAIN_SIZE * GRAIN_SIZE];
    for j in 0..GRAIN_SIZE {
        for i in 0..GRAIN_SIZE {
            // Periodic grain: hash the wrapped lattice so the tile repeats seamlessly.
            let g = noise::hash2(gseed, i as i32, j as i32) - 0.5;
            let g2 = noise::hash2(gseed ^ 0x55, (i / 3) as i32, (j / 3) as i32) - 0.5;
            let k = 1.0 + albedo_variation * (0.9 * g + 0.7 * g2);
            grain_r8[j * GRAIN_SIZE + i] = (k * 127.5).clamp(0.0, 255.0) as u8;
        }
    }
    grain_r8
}
