//! Deterministic hash-based value noise and fBm for soil relief and albedo.
//!
//! Hand-written (a few lines) instead of a noise crate so that the heightfield the
//! renderer draws and the one the tests ray-cast are the same pure function of the seed.

/// Integer hash to [0, 1).
#[inline]
pub(crate) fn hash2(seed: u32, x: i32, y: i32) -> f32 {
    let mut h = seed ^ (x as u32).wrapping_mul(0x8da6_b343) ^ (y as u32).wrapping_mul(0xd816_3841);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    (h >> 8) as f32 / (1u32 << 24) as f32
}

#[inline]
fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

/// Smooth value noise in [0, 1) with unit feature size.
pub(crate) fn value(seed: u32, x: f32, y: f32) -> f32 {
    let (xf, yf) = (x.floor(), y.floor());
    let (xi, yi) = (xf as i32, yf as i32);
    let (tx, ty) = (smooth(x - xf), smooth(y - yf));
    let a = hash2(seed, xi, yi);
    let b = hash2(seed, xi + 1, yi);
    let c = hash2(seed, xi, yi + 1);
    let d = hash2(seed, xi + 1, yi + 1);
    let ab = a + (b - a) * tx;
    let cd = c + (d - c) * tx;
    ab + (cd - ab) * ty
}

/// Fractional Brownian motion: `octaves` of value noise, each twice the frequency and
/// half the amplitude of the last; result roughly in [-0.5, 0.5].
pub(crate) fn fbm(seed: u32, x: f32, y: f32, octaves: u32) -> f32 {
    let (mut sum, mut amp, mut freq, mut norm) = (0.0, 1.0, 1.0, 0.0);
    for o in 0..octaves {
        sum += amp * (value(seed.wrapping_add(o * 7919), x * freq, y * freq) - 0.5);
        norm += amp;
        amp *= 0.5;
        freq *= 2.0;
    }
    sum / norm
}
