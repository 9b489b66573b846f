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

/// Cell means of one grid: [intensity, rotated d/dx, rotated d/dy] per cell, cells row by
/// row of the rotated frame.
fn cell_values(level: &Level, f: &Frame, side: i32, out: &mut Vec<[f32; CHANNELS]>) {
    out.clear();
    let Frame { xf, yf, co, si, scale } = *f;
    let (w, h) = (level.lt.w as i32, level.lt.h as i32);
    let mut i = -PATTERN_SIZE;
    while i < PATTERN_SIZE {
        let mut j = -PATTERN_SIZE;
        while j < PATTERN_SIZE {
            let (mut di, mut dx, mut dy, mut n) = (0.0f32, 0.0f32, 0.0f32, 0u32);
            for k in i..i + side {
                for l in j..j + side {
                    let (kf, lf) = (k as f32 * scale, l as f32 * scale);
                    let sy = yf + (lf * co + kf * si);
                    let sx = xf + (-lf * si + kf * co);
                    let (x1, y1) = (sx.round() as i32, sy.round() as i32);
                    if x1 < 0 || y1 < 0 || x1 >= w || y1 >= h {
                        continue;
                    }
                    let idx = (y1 * w + x1) as usize;
                    di += level.lt.data[idx];
                    let (rx, ry) = (level.lx.data[idx], level.ly.data[idx]);
                    dx += -rx * si + ry * co;
                    dy += rx * co + ry * si;
                    n += 1;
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
    let mut values = Vec::with_capacity(16);
    let mut bit = 0usize;
    for side in CELL_SIDES {
        cell_values(level, &frame, side, &mut values);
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
