//! Sparse pyramidal Lucas–Kanade (Bouguet's pyramidal LK as in OpenCV's
//! `modules/video/src/lkpyramid.cpp`) on u8 images, written for few points.
//!
//! Why not kornia-imgproc's `calc_optical_flow_pyr_lk`: for the 40 points of the ground
//! flow it converts both images to f32, builds their float pyramids and the Scharr
//! gradients of the *whole* previous image at every level, which is where its time
//! goes. On bench_stages' 1024x768 flow inputs (500 x 300 px, 3 levels) it took 4.7 ms
//! (`1024x768/flow_lk`; 4.4-5.2 ms as bench_flow's `kornia_lk`) against OpenCV 4.14's
//! 0.78 ms (`calcOpticalFlowPyrLK`, 2 threads; 0.45 ms on an idle machine): 6-10x
//! slower. This one takes 0.30-0.37 ms on the same machine at the same time (one thread).
//! Here:
//!
//! * the pyramids are u8, built with the 5-tap [1 4 6 4 1]/16 separable Gaussian and
//!   decimation of `pyrDown` (reflect-101 borders, rounded), into buffers a
//!   [`Pyramid`] keeps across calls;
//! * the Scharr derivatives ([3 10 3] x [-1 0 1], i16) are computed per point and level
//!   only over the window plus the bilinear neighbour (22 x 22 px), from a 24 x 24 px
//!   patch read with replicated borders (as kornia's whole-image Scharr);
//! * bilinear interpolation uses OpenCV's 14-bit fixed-point weights; the window
//!   intensities keep 5 fractional bits (x 32) and the derivatives none, so every
//!   product is 16 x 16 bit, a row of 21 sums fits i32 (8160 * 4080 * 21 < 2^31), and
//!   rows add up in i64, so the sums are exact. Window rows are padded to 24 lanes
//!   (zero derivatives in the padding) and the per-row kernels are kept out of line so
//!   that the baseline x86-64 target (SSE2, no 32-bit vector multiply) vectorises them
//!   with 16-bit multiplies; no `unsafe`, no SIMD intrinsics;
//! * Gauss–Newton per level with kornia's termination (today's criteria, so results do
//!   not shift): at most `max_iter` (30) steps, stop when the step is below `epsilon`
//!   (0.01 px); no OpenCV oscillation halving;
//! * kornia's rejections (`BorderMode::Reject`): at every level the point is dropped when
//!   the window (with its bilinear neighbour) leaves the previous image, when the moving
//!   window leaves the next image, or when the structure tensor's minimum eigenvalue per
//!   window pixel, for intensities in [0, 1], is below `min_eigen_threshold` (or its
//!   determinant is below kornia's 1e-7). (OpenCV instead pads its pyramid and rejects
//!   only at level 0, so it tracks all 40 grid points where this, as kornia, tracks those
//!   whose window fits the 63 x 38 px top level: 12 of 40 on the bench inputs.)
//! * one thread: spreading the points or the two pyramids over rayon did not measurably
//!   help on the 2-core machine (the stage already runs beside stage 3).
//!
//! Units: one unit of our I is 1/32 of a u8 level, one unit of our derivative is 1/32 u8
//! level per px (raw Scharr sums 32 x the derivative), so for intensities in [0, 1] both
//! scale by `UNIT` = 32 * 255 and the structure tensor by `UNIT`^2; the Gauss–Newton
//! step is scale free.

use super::FlowError;

/// Half the window side (the window is 21 x 21 px, as kornia requires and OpenCV's call uses).
pub const HALF_WIN: usize = 10;
/// Window side (px).
pub const WIN: usize = 2 * HALF_WIN + 1;
/// The window plus the bilinear neighbour: where derivatives are needed.
const DW: usize = WIN + 1;
/// The derivative patch plus Scharr's 1 px border on each side.
const SW: usize = DW + 2;
/// A window row padded to a multiple of 8 i16 lanes; the padding's derivatives are 0.
const PW: usize = 24;
/// A source or derivative row of a patch, padded so that lane `PW` + 1 exists.
const SP: usize = 32;
/// Bytes after each level's pixels, so that a window row may be read `PW` + 1 wide
/// wherever the window (`DW` wide) fits.
const SLACK: usize = 32;
/// Bits of the bilinear weights (OpenCV's `W_BITS`).
const W_BITS: u32 = 14;
/// Fractional bits kept in the interpolated intensities (OpenCV keeps 5).
const I_BITS: u32 = 5;
/// Intensity in [0, 1] (and its derivative per px) in our fixed-point units.
const UNIT: f64 = 32.0 * 255.0;
/// kornia's determinant floor of the structure tensor (intensities in [0, 1]).
const MIN_DET: f64 = 1e-7;

/// Parameters of [`track`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LkParams {
    /// Most Gauss–Newton steps per level.
    pub max_iter: usize,
    /// Stop a level when the step is shorter than this (px).
    pub epsilon: f32,
    /// Minimum eigenvalue of the structure tensor per window pixel, intensities in
    /// [0, 1] (kornia's `min_eigen_threshold`).
    pub min_eigen_threshold: f64,
}

impl Default for LkParams {
    /// kornia's defaults (30 steps, 0.01 px, 1e-4).
    fn default() -> Self {
        Self { max_iter: 30, epsilon: 0.01, min_eigen_threshold: 1e-4 }
    }
}

/// One u8 pyramid level, row-major, followed by `SLACK` zero bytes.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
struct Level {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

/// A Gaussian pyramid of a u8 image; level 0 is a copy of the image. Rebuilding
/// reuses the buffers.
#[derive(Debug, Clone, Default)]
pub struct Pyramid {
    levels: Vec<Level>,
    /// Row buffers of `pyr_down`.
    row: Vec<u16>,
}

/// Reflect-101 index (`-1 -> 1`, `n -> n - 2`) clamped into `0..n` (for n < 3).
#[inline]
fn reflect101(i: isize, n: usize) -> usize {
    let n = n as isize;
    let r = if i < 0 {
        -i
    } else if i >= n {
        2 * n - 2 - i
    } else {
        i
    };
    r.clamp(0, n - 1) as usize
}

impl Level {
    /// The pixels without the slack.
    fn pixels(&self) -> &[u8] {
        &self.data[..self.width * self.height]
    }
}

/// `pyrDown`: 5 x 5 Gaussian ([1 4 6 4 1] / 16 each way), every second pixel, rounded.
fn pyr_down(src: &Level, dst: &mut Level, buf: &mut Vec<u16>) {
    let (w, h) = (src.width, src.height);
    let (dw, dh) = (w.div_ceil(2), h.div_ceil(2));
    dst.width = dw;
    dst.height = dh;
    dst.data.clear();
    dst.data.resize(dw * dh + SLACK, 0);
    if dw == 0 || dh == 0 {
        return;
    }
    // The vertically filtered row, then its even and odd columns apart so that the
    // horizontal pass reads contiguous lanes (vectorised) instead of every second one.
    buf.clear();
    buf.resize(w + dw + w / 2, 0);
    let (row, rest) = buf.split_at_mut(w);
    let (even, odd) = rest.split_at_mut(dw);
    // Output columns 1..xe need source columns 2x-2 ..= 2x+2 inside the row.
    let xe = if w >= 3 { (w - 1) / 2 } else { 1 };
    for (y, out) in dst.data[..dw * dh].chunks_exact_mut(dw).enumerate() {
        let line = |k: isize| {
            let r = reflect101(2 * y as isize + k, h);
            &src.data[r * w..(r + 1) * w]
        };
        let (r0, r1, r2, r3, r4) = (line(-2), line(-1), line(0), line(1), line(2));
        for (((((o, &a), &b), &c), &d), &e) in row.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3).zip(r4) {
            *o = u16::from(a) + u16::from(e) + 4 * (u16::from(b) + u16::from(d)) + 6 * u16::from(c);
        }
        for ((e, o), p) in even.iter_mut().zip(odd.iter_mut()).zip(row.chunks_exact(2)) {
            *e = p[0];
            *o = p[1];
        }
        if w % 2 == 1 {
            even[dw - 1] = row[w - 1];
        }
        // Interior: source columns 2x-2 ..= 2x+2 are even[x-1], odd[x-1], even[x],
        // odd[x], even[x+1]. The sum is at most 16 * 4080 + 128 < 2^16.
        if xe > 1 {
            let n = xe - 1;
            for (((((o, &a), &b), &c), &d), &e) in
                out[1..xe].iter_mut().zip(&even[..n]).zip(&odd[..n]).zip(&even[1..=n]).zip(&odd[1..=n]).zip(&even[2..n + 2])
            {
                *o = ((a + e + 4 * (b + d) + 6 * c + 128) >> 8) as u8;
            }
        }
        for x in std::iter::once(0).chain(xe..dw) {
            let t = |k: isize| u32::from(row[reflect101(2 * x as isize + k, w)]);
            let s = t(-2) + t(2) + 4 * (t(-1) + t(1)) + 6 * t(0);
            out[x] = ((s + 128) >> 8) as u8;
        }
    }
}

impl Pyramid {
    /// An empty pyramid.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Builds the pyramid of `img` (`width` x `height`, row-major) with `max_level`
    /// levels above the base, reusing this pyramid's buffers.
    ///
    /// # Errors
    /// [`FlowError::BadInput`] when `img` is not `width * height` long.
    pub fn build(&mut self, img: &[u8], width: usize, height: usize, max_level: usize) -> Result<(), FlowError> {
        if width.checked_mul(height) != Some(img.len()) {
            return Err(FlowError::BadInput(format!("{} px for a {width}x{height} image", img.len())));
        }
        self.levels.resize_with(max_level + 1, Level::default);
        let base = &mut self.levels[0];
        base.width = width;
        base.height = height;
        base.data.clear();
        base.data.extend_from_slice(img);
        base.data.resize(img.len() + SLACK, 0);
        for l in 1..=max_level {
            let (lower, upper) = self.levels.split_at_mut(l);
            pyr_down(&lower[l - 1], &mut upper[0], &mut self.row);
        }
        Ok(())
    }

    /// Levels above the base (`None` when never built).
    #[must_use]
    pub fn max_level(&self) -> Option<usize> {
        self.levels.len().checked_sub(1)
    }

    /// The base image (level 0), empty when never built.
    #[must_use]
    pub fn base(&self) -> &[u8] {
        self.levels.first().map_or(&[], Level::pixels)
    }

    /// Level `l` as (width, height, row-major pixels).
    #[must_use]
    pub fn level(&self, l: usize) -> Option<(usize, usize, &[u8])> {
        self.levels.get(l).map(|v| (v.width, v.height, v.pixels()))
    }

    /// Same number of levels with the same sizes.
    fn same_shape(&self, other: &Self) -> bool {
        self.levels.len() == other.levels.len()
            && self.levels.iter().zip(&other.levels).all(|(a, b)| a.width == b.width && a.height == b.height)
    }
}

/// Integer origin of a window whose first sample is at `(x, y)` and the four 14-bit
/// bilinear weights (w00, w01, w10, w11), or `None` when the window and its bilinear
/// neighbour (`DW` x `DW` px) are not inside `width` x `height` (or `x`, `y` not finite).
#[inline]
fn window_origin(x: f32, y: f32, width: usize, height: usize) -> Option<(usize, usize, [i16; 4])> {
    let (fx, fy) = (x.floor(), y.floor());
    // `!(a >= b)` also rejects NaN.
    if !(fx >= 0.0 && fy >= 0.0 && fx + DW as f32 <= width as f32 && fy + DW as f32 <= height as f32) {
        return None;
    }
    let (a, b) = (x - fx, y - fy);
    let one = (1 << W_BITS) as f32;
    let w00 = ((1.0 - a) * (1.0 - b) * one).round() as i32;
    let w01 = (a * (1.0 - b) * one).round() as i32;
    let w10 = ((1.0 - a) * b * one).round() as i32;
    let w11 = (1 << W_BITS) - w00 - w01 - w10;
    // The weights are i16 (|w| <= 2^14) so that, widened, the compiler knows the
    // products are 16 x 16 bit (SSE2 has no 32-bit vector multiply).
    Some((fx as usize, fy as usize, [w00, w01, w10, w11].map(|v| v as i16)))
}

/// Descale with rounding (OpenCV's `CV_DESCALE`).
#[inline(always)]
fn descale(v: i32, bits: u32) -> i32 {
    (v + (1 << (bits - 1))) >> bits
}

/// The previous image's window at one level: interpolated intensities (x 32) and
/// derivatives, rows padded to `PW` lanes (padding 0), and the structure tensor.
struct Patch {
    i: [[i16; PW]; WIN],
    ix: [[i16; PW]; WIN],
    iy: [[i16; PW]; WIN],
    /// Structure tensor sums (A11, A12, A22) in our units.
    a: [i64; 3],
}

/// Bilinear interpolation of 16-bit rows `t0`, `t1` (lanes `k`, `k + 1`) into `out`,
/// descaled by `bits`.
///
/// Not inlined, on purpose (measured): inlined into the row loop, the widened weights
/// are hoisted out of it and the instruction selector, which sees one block at a time,
/// no longer knows they are 16-bit, so it emulates 32-bit vector multiplies (SSE2 has
/// none) instead of using 16-bit ones.
#[inline(never)]
fn interpolate_row(t0: &[i16; SP], t1: &[i16; SP], w: [i16; 4], bits: u32, out: &mut [i16; PW]) {
    let [w00, w01, w10, w11] = w.map(i32::from);
    for (k, o) in out.iter_mut().enumerate() {
        let v = i32::from(t0[k]) * w00 + i32::from(t0[k + 1]) * w01 + i32::from(t1[k]) * w10 + i32::from(t1[k + 1]) * w11;
        *o = descale(v, bits) as i16;
    }
}

/// One row of [`Patch::mismatch`]: (sum (J - I) Ix, sum (J - I) Iy) with J
/// interpolated from u8 rows `r0`, `r1`. Not inlined, as [`interpolate_row`].
#[inline(never)]
fn mismatch_row(r0: &[u8; PW + 1], r1: &[u8; PW + 1], w: [i16; 4], i: &[i16; PW], ix: &[i16; PW], iy: &[i16; PW]) -> (i32, i32) {
    let [w00, w01, w10, w11] = w.map(i32::from);
    let mut diff = [0i16; PW];
    for (k, d) in diff.iter_mut().enumerate() {
        let j = i32::from(r0[k]) * w00 + i32::from(r0[k + 1]) * w01 + i32::from(r1[k]) * w10 + i32::from(r1[k + 1]) * w11;
        // |J - I| <= 8160 fits i16.
        *d = (descale(j, W_BITS - I_BITS) as i16).wrapping_sub(i[k]);
    }
    // 21 * 8160 * 4080 < 2^31 (lanes WIN.. meet zero derivatives).
    (dot(&diff, ix), dot(&diff, iy))
}

/// Sum of `a[k] * b[k]` (16 x 16 bit products; |sum| < 2^31 for our rows).
#[inline(always)]
fn dot(a: &[i16; PW], b: &[i16; PW]) -> i32 {
    a.iter().zip(b).map(|(&x, &y)| i32::from(x) * i32::from(y)).sum()
}

/// [`dot`], not inlined, for the structure tensor: with the three sums of a row
/// inlined together the compiler computed the products one by one (measured).
#[inline(never)]
fn dot_row(a: &[i16; PW], b: &[i16; PW]) -> i32 {
    dot(a, b)
}

impl Patch {
    fn new() -> Self {
        Self { i: [[0; PW]; WIN], ix: [[0; PW]; WIN], iy: [[0; PW]; WIN], a: [0; 3] }
    }

    /// Samples the window centred at `(xc, yc)` of `lvl`; `None` when it leaves the level.
    fn build(&mut self, lvl: &Level, xc: f32, yc: f32) -> Option<()> {
        let (w, h) = (lvl.width, lvl.height);
        let (x0, y0, wts) = window_origin(xc - HALF_WIN as f32, yc - HALF_WIN as f32, w, h)?;
        // Source pixels x0-1 ..= x0+DW, y0-1 ..= y0+DW (lanes 0..SW), replicated at the
        // image border; lanes SW.. stay 0.
        let mut src = [[0i16; SP]; SW];
        for (j, row) in src.iter_mut().enumerate() {
            let y = (y0 + j).saturating_sub(1).min(h - 1);
            let line = &lvl.data[y * w..(y + 1) * w];
            if x0 >= 1 && x0 + SW - 1 <= w {
                for (o, &v) in row.iter_mut().zip(&line[x0 - 1..x0 - 1 + SW]) {
                    *o = i16::from(v);
                }
            } else {
                for (i, o) in row.iter_mut().take(SW).enumerate() {
                    *o = i16::from(line[(x0 + i).saturating_sub(1).min(w - 1)]);
                }
            }
        }
        // Separable Scharr: horizontal difference and [3 10 3] smoothing per row, then
        // the vertical pass. |values| <= 16 * 255. Lanes DW.. are junk, zeroed below.
        let mut hd = [[0i16; SP]; SW];
        let mut hs = [[0i16; SP]; SW];
        for ((s, d), m) in src.iter().zip(hd.iter_mut()).zip(hs.iter_mut()) {
            for k in 0..PW {
                let (a, b, c) = (s[k], s[k + 1], s[k + 2]);
                d[k] = c - a;
                m[k] = 3 * (a + c) + 10 * b;
            }
        }
        let mut dx = [[0i16; SP]; DW];
        let mut dy = [[0i16; SP]; DW];
        for j in 0..DW {
            let (d0, d1, d2) = (&hd[j], &hd[j + 1], &hd[j + 2]);
            let (m0, m2) = (&hs[j], &hs[j + 2]);
            for k in 0..PW {
                dx[j][k] = 3 * (d0[k] + d2[k]) + 10 * d1[k];
                dy[j][k] = m2[k] - m0[k];
            }
        }
        // The window's first pixel is source lane 1 of row y + 1.
        let mut shifted = [[0i16; SP]; DW];
        for (o, s) in shifted.iter_mut().zip(&src[1..]) {
            o[..SP - 1].copy_from_slice(&s[1..]);
        }
        for y in 0..WIN {
            // |I| <= 8160 and |Ix|, |Iy| <= 4080 fit i16.
            interpolate_row(&shifted[y], &shifted[y + 1], wts, W_BITS - I_BITS, &mut self.i[y]);
            interpolate_row(&dx[y], &dx[y + 1], wts, W_BITS, &mut self.ix[y]);
            interpolate_row(&dy[y], &dy[y + 1], wts, W_BITS, &mut self.iy[y]);
            for r in [&mut self.i[y], &mut self.ix[y], &mut self.iy[y]] {
                r[WIN..].fill(0);
            }
        }
        let mut a = [0i64; 3];
        for (gx, gy) in self.ix.iter().zip(&self.iy) {
            // A row of 21: 21 * 4080^2 < 2^31.
            for (s, r) in a.iter_mut().zip([dot_row(gx, gx), dot_row(gx, gy), dot_row(gy, gy)]) {
                *s += i64::from(r);
            }
        }
        self.a = a;
        Some(())
    }

    /// Sums (b1, b2) = sum (J - I) (Ix, Iy) over the window centred at `(xc, yc)` of
    /// the next image's `lvl`; `None` when the window leaves it.
    fn mismatch(&self, lvl: &Level, xc: f32, yc: f32) -> Option<(i64, i64)> {
        let (w, h) = (lvl.width, lvl.height);
        let (x0, y0, wts) = window_origin(xc - HALF_WIN as f32, yc - HALF_WIN as f32, w, h)?;
        let (mut b1, mut b2) = (0i64, 0i64);
        for y in 0..WIN {
            // PW + 1 bytes from the window's row: in bounds thanks to the slack.
            let o = (y0 + y) * w + x0;
            let r0: &[u8; PW + 1] = lvl.data.get(o..o + PW + 1)?.try_into().ok()?;
            let r1: &[u8; PW + 1] = lvl.data.get(o + w..o + w + PW + 1)?.try_into().ok()?;
            let (s1, s2) = mismatch_row(r0, r1, wts, &self.i[y], &self.ix[y], &self.iy[y]);
            b1 += i64::from(s1);
            b2 += i64::from(s2);
        }
        Some((b1, b2))
    }
}

/// Tracks one point from `prev` to `next`; `init` is the guess of its position in `next`.
fn track_point(prev: &Pyramid, next: &Pyramid, pt: [f32; 2], init: [f32; 2], p: &LkParams, patch: &mut Patch) -> Option<[f32; 2]> {
    let top = prev.levels.len().checked_sub(1)?;
    let s = 0.5f32.powi(top as i32);
    let mut d = [(init[0] - pt[0]) * s, (init[1] - pt[1]) * s];
    let eps2 = p.epsilon * p.epsilon;
    let units2 = UNIT * UNIT;
    let min_eig = p.min_eigen_threshold * (WIN * WIN) as f64 * units2;
    for lvl in (0..=top).rev() {
        if lvl < top {
            d = [2.0 * d[0], 2.0 * d[1]];
        }
        let sc = 0.5f32.powi(lvl as i32);
        let (xc, yc) = (pt[0] * sc, pt[1] * sc);
        patch.build(&prev.levels[lvl], xc, yc)?;
        let [a11, a12, a22] = patch.a.map(|v| v as f64);
        let det = a11 * a22 - a12 * a12;
        let lambda_min = 0.5 * (a11 + a22 - ((a11 - a22) * (a11 - a22) + 4.0 * a12 * a12).sqrt());
        // `!(x >= t)` also rejects NaN.
        if !(lambda_min >= min_eig && det >= MIN_DET * units2 * units2) {
            return None;
        }
        let next_lvl = &next.levels[lvl];
        for _ in 0..p.max_iter {
            let (b1, b2) = patch.mismatch(next_lvl, xc + d[0], yc + d[1])?;
            let (b1, b2) = (b1 as f64, b2 as f64);
            let step_x = ((a12 * b2 - a22 * b1) / det) as f32;
            let step_y = ((a12 * b1 - a11 * b2) / det) as f32;
            d = [d[0] + step_x, d[1] + step_y];
            if step_x * step_x + step_y * step_y < eps2 {
                break;
            }
        }
    }
    let out = [pt[0] + d[0], pt[1] + d[1]];
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// Tracks `pts` from `prev` to `next` (pyramids of the same shape); `init[i]` is the
/// guess of `pts[i]` in `next` (pass `pts` for none). `None` marks a rejected point;
/// every returned position is finite.
///
/// # Errors
/// [`FlowError::BadInput`] when the pyramids differ in shape, are empty, or `init`
/// and `pts` differ in length.
pub fn track(
    prev: &Pyramid,
    next: &Pyramid,
    pts: &[[f32; 2]],
    init: &[[f32; 2]],
    params: &LkParams,
) -> Result<Vec<Option<[f32; 2]>>, FlowError> {
    if !prev.same_shape(next) || prev.levels.is_empty() {
        return Err(FlowError::BadInput("the two pyramids differ in shape or are empty".into()));
    }
    if pts.len() != init.len() {
        return Err(FlowError::BadInput(format!("{} points and {} initial guesses", pts.len(), init.len())));
    }
    let mut patch = Patch::new();
    Ok(pts.iter().zip(init).map(|(&p, &q)| track_point(prev, next, p, q, params, &mut patch)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect101_matches_opencv() {
        assert_eq!([-2, -1, 0, 4, 5, 6].map(|i| reflect101(i, 5)), [2, 1, 0, 4, 3, 2]);
        assert_eq!(reflect101(-1, 1), 0);
        assert_eq!(reflect101(1, 2), 1);
        assert_eq!(reflect101(2, 2), 0);
    }

    #[test]
    fn pyr_down_of_constant_is_constant_and_sizes_round_up() {
        for (w, h) in [(1, 1), (2, 3), (5, 4), (7, 9), (500, 300)] {
            let mut p = Pyramid::new();
            assert!(p.build(&vec![77u8; w * h], w, h, 3).is_ok());
            for l in 1..=3 {
                let Some((lw, lh, d)) = p.level(l) else { panic!("level {l}") };
                let Some((pw, ph, _)) = p.level(l - 1) else { panic!("level {l}") };
                assert_eq!((lw, lh), (pw.div_ceil(2), ph.div_ceil(2)));
                assert!(d.iter().all(|&v| v == 77), "{w}x{h} level {l}");
            }
        }
    }

    #[test]
    fn window_origin_rejects_outside_and_nan() {
        assert!(window_origin(0.0, 0.0, 22, 22).is_some());
        // 22 px (the window and the bilinear neighbour) fit from a fractional origin,
        // one more px to the right does not.
        assert!(window_origin(0.5, 0.0, 22, 22).is_some());
        assert!(window_origin(1.0, 0.0, 22, 22).is_none());
        assert!(window_origin(0.0, 0.5, 22, 22).is_some());
        assert!(window_origin(0.0, 1.0, 22, 22).is_none());
        assert!(window_origin(-0.1, 0.0, 40, 40).is_none());
        assert!(window_origin(f32::NAN, 0.0, 40, 40).is_none());
        assert!(window_origin(f32::INFINITY, 0.0, 40, 40).is_none());
        let Some((_, _, w)) = window_origin(3.25, 4.75, 40, 40) else { panic!() };
        assert_eq!(w.iter().map(|&v| i32::from(v)).sum::<i32>(), 1 << W_BITS);
    }
}
