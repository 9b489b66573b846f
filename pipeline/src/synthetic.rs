//! A tiny ray caster of the pipeline's world for tests and benchmarks: vertical green
//! cylinders (spears) on textured brown soil, seen by calibrated pinhole cameras.
//!
//! It is deliberately independent of the twin's `scenes`/`render` crates (the pipeline
//! may not depend on them): it gives the tests ground truth with no GPU, and the
//! benchmarks images of the real size. Shading is a fixed diffuse term; no shadows.

use crate::calib::Camera;
use image::{Rgb, RgbImage};
use nalgebra::{Vector2, Vector3};

/// A vertical spear of `diameter_m` at the base and `height_m`, with the shape of the
/// twin's spears: a linear taper to `taper` of the base radius, then a bract head over
/// the top 20 % that bulges by 25 % and closes to a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticSpear {
    /// Base centre (x, y) in the world frame, m.
    pub base_m: [f64; 2],
    /// Height, m.
    pub height_m: f64,
    /// Diameter, m.
    pub diameter_m: f64,
    /// Tip radius before the head as a fraction of the base radius (1: cylinder).
    pub taper: f64,
}

/// Radius at parameter s in [0, 1] (0 = base, 1 = tip), m.
#[must_use]
pub fn radius_profile(base_radius_m: f64, taper: f64, s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    let stem = base_radius_m * (1.0 - (1.0 - taper) * s);
    let u = ((s - 0.8) / 0.2).max(0.0);
    let head = (1.0 + 0.25 * (std::f64::consts::PI * u).sin()) * (1.0 - u.powi(4)).max(0.0).sqrt();
    stem * head
}

/// First hit of a ray with a spear by marching through its bounding cylinder in
/// 0.25 mm steps, refined by bisection; returns (t, diffuse shade).
fn hit_spear(origin: &Vector3<f64>, d: &Vector3<f64>, sp: &SyntheticSpear, light: &Vector3<f64>) -> Option<(f64, f64)> {
    let rmax = 0.5 * sp.diameter_m * 1.3;
    let o2 = Vector2::new(origin.x - sp.base_m[0], origin.y - sp.base_m[1]);
    let d2 = Vector2::new(d.x, d.y);
    let a = d2.norm_squared();
    if a < 1e-15 {
        return None;
    }
    let b = 2.0 * o2.dot(&d2);
    let c = o2.norm_squared() - rmax * rmax;
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return None;
    }
    let (t0, t1) = ((-b - disc.sqrt()) / (2.0 * a), (-b + disc.sqrt()) / (2.0 * a));
    let inside = |t: f64| {
        let p = origin + d * t;
        if p.z < 0.0 || p.z > sp.height_m {
            return false;
        }
        let rr = radius_profile(0.5 * sp.diameter_m, sp.taper, p.z / sp.height_m);
        (o2 + d2 * t).norm() <= rr
    };
    let step = 0.00025 / d.norm();
    let mut t = t0.max(0.0);
    let mut prev = t;
    while t <= t1 {
        if inside(t) {
            let (mut lo, mut hi) = (prev, t);
            for _ in 0..20 {
                let mid = 0.5 * (lo + hi);
                if inside(mid) { hi = mid } else { lo = mid }
            }
            let q = o2 + d2 * hi;
            let n = Vector3::new(q.x, q.y, 0.0).try_normalize(1e-12).unwrap_or_else(Vector3::z);
            return Some((hi, 0.65 + 0.35 * n.dot(light).max(0.0)));
        }
        prev = t;
        t += step;
    }
    None
}

fn hash(x: i64, y: i64, seed: u64) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ seed;
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1] at `cell_m` scale (bilinear between hashed lattice values).
#[must_use]
pub fn value_noise(x: f64, y: f64, cell_m: f64, seed: u64) -> f64 {
    let (gx, gy) = (x / cell_m, y / cell_m);
    let (fx, fy) = (gx.floor(), gy.floor());
    let (tx, ty) = (gx - fx, gy - fy);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let (ix, iy) = (fx as i64, fy as i64);
    let a = hash(ix, iy, seed);
    let b = hash(ix + 1, iy, seed);
    let c = hash(ix, iy + 1, seed);
    let d = hash(ix + 1, iy + 1, seed);
    (a * (1.0 - sx) + b * sx) * (1.0 - sy) + (c * (1.0 - sx) + d * sx) * sy
}

/// Soil colour at a world ground point: brown with brightness texture at 3, 12 and 40 mm.
#[must_use]
pub fn soil_rgb(x: f64, y: f64) -> [u8; 3] {
    let n = 0.4 * value_noise(x, y, 0.003, 1) + 0.35 * value_noise(x, y, 0.012, 2) + 0.25 * value_noise(x, y, 0.04, 3);
    let k = 0.55 + 0.9 * n;
    [(110.0 * k).min(255.0) as u8, (84.0 * k).min(255.0) as u8, (60.0 * k).min(255.0) as u8]
}

/// Renders one camera at rig offset `rig_x_m` along the world x axis (world_from_rig
/// is a pure translation), with the given spears (world frame).
#[must_use]
pub fn render(camera: &Camera, rig_x_m: f64, spears: &[SyntheticSpear]) -> RgbImage {
    let k = camera.k;
    let r = camera.rig_from_camera.fixed_view::<3, 3>(0, 0).into_owned();
    let c_rig = camera.centre_m();
    let origin = Vector3::new(c_rig.x + rig_x_m, c_rig.y, c_rig.z);
    let (fx, fy, cx, cy, s) = (k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)], k[(0, 1)]);
    let light = Vector3::new(-0.3, 0.4, 0.87).normalize();
    RgbImage::from_fn(camera.width, camera.height, |u, v| {
        let yn = (f64::from(v) + 0.5 - cy) / fy;
        let xn = (f64::from(u) + 0.5 - cx - s * yn) / fx;
        let d = r * Vector3::new(xn, yn, 1.0);
        let mut best = f64::INFINITY;
        let mut colour = [0u8, 0, 0];
        if d.z < 0.0 {
            let t = -origin.z / d.z;
            best = t;
            let p = origin + d * t;
            colour = soil_rgb(p.x, p.y);
        }
        for sp in spears {
            if let Some((t, shade)) = hit_spear(&origin, &d, sp, &light)
                && t < best
            {
                best = t;
                colour = [(70.0 * shade) as u8, (145.0 * shade) as u8, (50.0 * shade) as u8];
            }
        }
        Rgb(colour)
    })
}
