//! Rotation-invariant Modified Local Difference Binary descriptor, M-LDB (BMVC 2013 §4.3;
//! LDB: Yang & Cheng, ACCV 2012), full length, as OpenCV's `Get_MLDB_Full_Descriptor` with
//! its defaults (3 channels, pattern size 10).
//!
//! A square of ±10 sigma_size around the keypoint, rotated by its orientation, is divided
//! into 2x2, 3x3 and 4x4 grids (cells of 10, 7 and 5 samples a side, samples
//! sigma_size apart, nearest pixel of the level). Per cell: the mean of L_t and of the
//! derivatives rotated into the keypoint's frame. Each pair (i < j) of cells of a grid gives
//! one bit per channel: value_i > value_j. 3 · (6 + 36 + 120) = 486 bits, 61 bytes; bit b
//! is bit b % 8 of byte b / 8, grids in order 2x2, 3x3, 4x4 and per grid the channels
//! (intensity, x derivative, y derivative) in turn.

use super::scale_space::Level;

/// Bytes of a descriptor.
pub const DESCRIPTOR_BYTES: usize = 61;
/// Half-side of the pattern in sigma_size steps (OpenCV's `descriptor_pattern_size`).
const PATTERN_SIZE: i32 = 10;
/// Cell sides (samples) of the 2x2, 3x3, 4x4 grids: ceil(2 · 10 / g).
const CELL_SIDES: [i32; 3] = [PATTERN_SIZE, (2 * PATTERN_SIZE + 2) / 3, (PATTERN_SIZE + 1) / 2];
const CHANNELS: usize = 3;
/// Bits of the full descriptor.
const BITS: usize = 486;

/// The keypoint's sampling frame on its level.
#[derive(Clone, Copy)]
struct Frame {
    /// Centre (level px).
    xf: f32,
    yf: f32,
    /// cos, sin of the orientation.
    co: f32,
    si: f32,
    /// Sample spacing (level px): sigma_size.
    scale: f32,
}

/// Samples a side of the lattice that all three grids share: steps -10..=10 (the 3x3
/// grid's cells of 7 reach one step past the others' 20).
const LATTICE: usize = (2 * PATTERN_SIZE + 1) as usize;

/// `x.round() as i32` (half away from zero) without a libm call: x86-64's baseline has no
/// rounding instruction, and `f32::round` there is a call per sample. The fraction
/// `x - trunc(x)` of an f32 is exact, so the result is the same for every x.
#[inline]
fn round_i32(x: f32) -> i32 {
    let i = x as i32;
    let f = x - i as f32;
    if f >= 0.5 {
        i + 1
    } else if f <= -0.5 {
        i - 1
    } else {
        i
    }
}

/// One lattice sample: L_t and the derivatives rotated into the keypoint's frame, or None
/// outside the level.
type Sample = Option<[f32; CHANNELS]>;

/// The samples at steps (k, l) in -10..=10 of the rotated frame, k-major: every grid's
/// cells are sums over this lattice, so each position is read once instead of once per
/// grid (OpenCV samples it three times).
fn lattice(level: &Level, f: &Frame, out: &mut [Sample; LATTICE * LATTICE]) {
    let Frame { xf, yf, co, si, scale } = *f;
    let (w, h) = (level.lt.w as i32, level.lt.h as i32);
    for (a, k) in (-PATTERN_SIZE..=PATTERN_SIZE).enumerate() {
        for (b, l) in (-PATTERN_SIZE..=PATTERN_SIZE).enumerate() {
            let (kf, lf) = (k as f32 * scale, l as f32 * scale);
            let sy = yf + (lf * co + kf * si);
            let sx = xf + (-lf * si + kf * co);
            let (x1, y1) = (round_i32(sx), round_i32(sy));
            out[a * LATTICE + b] = if x1 < 0 || y1 < 0 || x1 >= w || y1 >= h {
                None
            } else {
                let idx = (y1 * w + x1) as usize;
                let (rx, ry) = (level.lx.data[idx], level.ly.data[idx]);
                Some([level.lt.data[idx], -rx * si + ry * co, rx * co + ry * si])
            };
        }
    }
}

/// Cell means of one grid: [intensity, rotated d/dx, rotated d/dy] per cell, cells row by
/// row of the rotated frame; each cell's sum runs over its samples in raster order.
fn cell_values(samples: &[Sample; LATTICE * LATTICE], side: i32, out: &mut Vec<[f32; CHANNELS]>) {
    out.clear();
    let mut i = -PATTERN_SIZE;
    while i < PATTERN_SIZE {
        let mut j = -PATTERN_SIZE;
        while j < PATTERN_SIZE {
            let (mut di, mut dx, mut dy, mut n) = (0.0f32, 0.0f32, 0.0f32, 0u32);
            for k in i..i + side {
                let row = &samples[(k + PATTERN_SIZE) as usize * LATTICE..][..LATTICE];
                for l in j..j + side {
                    if let Some([v, sx, sy]) = row[(l + PATTERN_SIZE) as usize] {
                        di += v;
                        dx += sx;
                        dy += sy;
                        n += 1;
                    }
                }
            }
            if n > 0 {
                let inv = 1.0 / n as f32;
                di *= inv;
                dx *= inv;
                dy *= inv;
            }
            out.push([di, dx, dy]);
            j += side;
        }
        i += side;
    }
}

/// The 61-byte M-LDB descriptor of a keypoint at (x_px, y_px) input pixels on `level`, with
/// orientation `angle_rad`.
pub(crate) fn mldb(level: &Level, x_px: f32, y_px: f32, angle_rad: f32) -> [u8; DESCRIPTOR_BYTES] {
    let mut desc = [0u8; DESCRIPTOR_BYTES];
    let (si, co) = angle_rad.sin_cos();
    let frame = Frame { xf: x_px / level.ratio, yf: y_px / level.ratio, co, si, scale: level.sigma_size as f32 };
    let mut samples = [None; LATTICE * LATTICE];
    lattice(level, &frame, &mut samples);
    let mut values = Vec::with_capacity(16);
    let mut bit = 0usize;
    for side in CELL_SIDES {
        cell_values(&samples, side, &mut values);
        for ch in 0..CHANNELS {
            for a in 0..values.len() {
                for b in a + 1..values.len() {
                    // total_cmp orders -0 below +0 like OpenCV's integer comparison of floats.
                    if values[a][ch].total_cmp(&values[b][ch]).is_gt() {
                        desc[bit / 8] |= 1 << (bit % 8);
                    }
                    bit += 1;
                }
            }
        }
    }
    debug_assert_eq!(bit, BITS);
    desc
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inline rounding is `f32::round` (half away from zero) on halves, near-halves,
    /// negatives and values past f32's integer range.
    #[test]
    fn round_i32_is_round_half_away_from_zero() {
        let mut values = vec![0.0f32, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, -2.5, 0.499_999_97, -0.499_999_97, 8_388_607.5, 1e8, -1e8];
        values.extend((-4000..4000).map(|i| i as f32 * 0.0625 + 0.001 * (i % 7) as f32));
        values.extend([0.5f32, 1.5, 2.5, 100.5].iter().flat_map(|v| [v.next_up(), v.next_down(), -v.next_up(), -v.next_down()]));
        for v in values {
            assert_eq!(round_i32(v), v.round() as i32, "{v}");
        }
    }
}
