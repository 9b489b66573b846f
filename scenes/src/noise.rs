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

/// `floor` as an integer, for |v| < 2^31. `f32::floor` is a libm call on the x86-64
/// baseline (no SSE4.1 `roundps`), and was the largest single cost of bed generation.
#[inline]
fn floor_i32(v: f32) -> i32 {
    let t = v as i32;
    t - i32::from((t as f32) > v)
}

/// Smooth value noise in [0, 1) with unit feature size.
pub(crate) fn value(seed: u32, x: f32, y: f32) -> f32 {
    let (xi, yi) = (floor_i32(x), floor_i32(y));
    let (xf, yf) = (xi as f32, yi as f32);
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

/// [`value`] along one row (fixed y, x increasing in small steps): the four corner
/// hashes are kept until x enters the next lattice cell, so a texture whose texels are
/// smaller than the noise's features hashes once per cell instead of four times per
/// texel. Gives exactly the values of [`value`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct ValueRow {
    seed: u32,
    yi: i32,
    ty: f32,
    xi: i32,
    corners: [f32; 4],
}

impl ValueRow {
    pub(crate) fn new(seed: u32, y: f32) -> Self {
        let yi = floor_i32(y);
        Self { seed, yi, ty: smooth(y - yi as f32), xi: i32::MIN, corners: [0.0; 4] }
    }

    #[inline]
    pub(crate) fn at(&mut self, x: f32) -> f32 {
        let xi = floor_i32(x);
        if xi != self.xi || self.xi == i32::MIN {
            let (s, yi) = (self.seed, self.yi);
            self.corners = [hash2(s, xi, yi), hash2(s, xi + 1, yi), hash2(s, xi, yi + 1), hash2(s, xi + 1, yi + 1)];
            self.xi = xi;
        }
        let tx = smooth(x - xi as f32);
        let [a, b, c, d] = self.corners;
        let ab = a + (b - a) * tx;
        let cd = c + (d - c) * tx;
        ab + (cd - ab) * self.ty
    }
}

/// [`fbm`] along one row, each octave a [`ValueRow`]; exactly the values of [`fbm`].
#[derive(Debug, Clone)]
pub(crate) struct FbmRow {
    octaves: Vec<(ValueRow, f32)>,
}

impl FbmRow {
    pub(crate) fn new(seed: u32, y: f32, octaves: u32) -> Self {
        let mut freq = 1.0f32;
        let octaves = (0..octaves)
            .map(|o| {
                let r = (ValueRow::new(seed.wrapping_add(o * 7919), y * freq), freq);
                freq *= 2.0;
                r
            })
            .collect();
        Self { octaves }
    }

    #[inline]
    pub(crate) fn at(&mut self, x: f32) -> f32 {
        let (mut sum, mut amp, mut norm) = (0.0, 1.0, 0.0);
        for (row, freq) in &mut self.octaves {
            sum += amp * (row.at(x * *freq) - 0.5);
            norm += amp;
            amp *= 0.5;
        }
        sum / norm
    }
}

#[cfg(test)]
mod tests {
    use super::{FbmRow, ValueRow, fbm, floor_i32, value};

    #[test]
    fn row_evaluators_give_exactly_the_point_values() {
        for (seed, y) in [(7u32, -3.21f32), (99, 0.0), (12345, 17.77)] {
            let mut v = ValueRow::new(seed, y);
            let mut f = FbmRow::new(seed, y, 4);
            for i in -500..500 {
                let x = i as f32 * 0.037;
                assert_eq!(v.at(x).to_bits(), value(seed, x, y).to_bits(), "value at ({x}, {y})");
                assert_eq!(f.at(x).to_bits(), fbm(seed, x, y, 4).to_bits(), "fbm at ({x}, {y})");
            }
        }
    }

    #[test]
    fn floor_i32_is_floor() {
        for v in [-3.5f32, -3.0, -2.999, -0.5, -0.0, 0.0, 0.25, 1.0, 1.999_999, 2.0, 123_456.7, -98_765.4] {
            assert_eq!(floor_i32(v), v.floor() as i32, "{v}");
        }
        for k in -100_000..100_000 {
            let v = k as f32 * 0.013_7;
            assert_eq!(floor_i32(v), v.floor() as i32, "{v}");
        }
    }
}
