//! The threshold and line closing of stage 3: a line structuring element along a
//! camera's toe direction ([`LineElement`]) and [`threshold_and_close`], computed on the
//! thresholded ground image packed one bit a pixel.

use image::{GrayImage, Luma};
use imageproc::morphology::Mask;
use rayon::prelude::*;

/// A line structuring element: the pixel offsets (column, row) from its centre that a
/// line of `length_px` at `angle_rad` covers (image coordinates, from +col towards +row).
///
/// The offsets are those of imageproc's [`Mask`] built from the same drawn line (see
/// [`LineElement::to_mask`]), so the closing below is the one imageproc's
/// `grayscale_close` computes with that mask.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LineElement {
    /// (d_col, d_row) of each covered pixel from the centre, sorted by row then column.
    pub offsets: Vec<(i32, i32)>,
}

/// The line of `length_px` (clamped to 1..=255) at `angle_rad`, drawn into a
/// `length_px`-square image; its centre is that image's centre pixel.
fn drawn_line(length_px: u32, angle_rad: f64) -> (GrayImage, u8) {
    let len = length_px.clamp(1, 255);
    let half = f64::from(len - 1) / 2.0;
    let size = len;
    let mut img = GrayImage::new(size, size);
    let c = half;
    let steps = len * 4;
    for s in 0..=steps {
        let t = -half + f64::from(s) * (2.0 * half) / f64::from(steps.max(1));
        let x = (c + t * angle_rad.cos()).round();
        let y = (c + t * angle_rad.sin()).round();
        if x >= 0.0 && y >= 0.0 && x < f64::from(size) && y < f64::from(size) {
            img.put_pixel(x as u32, y as u32, Luma([255]));
        }
    }
    (img, c.round() as u8)
}

impl LineElement {
    /// The element of a line of `length_px` (clamped to 1..=255) at `angle_rad`.
    #[must_use]
    pub fn new(length_px: u32, angle_rad: f64) -> Self {
        let (img, centre) = drawn_line(length_px, angle_rad);
        let c = i32::from(centre);
        // enumerate_pixels runs in raster order: sorted by row, then column.
        let offsets = img.enumerate_pixels().filter(|(_, _, p)| p.0[0] != 0).map(|(x, y, _)| (x as i32 - c, y as i32 - c)).collect();
        Self { offsets }
    }

    /// The same element as an imageproc mask (the reference implementation's input).
    #[must_use]
    pub fn to_mask(&self) -> Mask {
        let reach = self.reach();
        let size = (2 * reach + 1) as u32;
        let mut img = GrayImage::new(size, size);
        for &(dx, dy) in &self.offsets {
            img.put_pixel((dx + reach) as u32, (dy + reach) as u32, Luma([255]));
        }
        Mask::from_image(&img, reach as u8, reach as u8)
    }

    /// The largest |offset| in either direction, px.
    fn reach(&self) -> i32 {
        self.offsets.iter().map(|&(dx, dy)| dx.abs().max(dy.abs())).max().unwrap_or(0)
    }
}

/// A line structuring element of `length_px` at `angle_rad` (image coordinates, from +col
/// towards +row), as [`LineElement::new`].
#[must_use]
pub fn line_mask(length_px: u32, angle_rad: f64) -> LineElement {
    LineElement::new(length_px, angle_rad)
}

/// Threshold (p >= threshold → 255) and closing with a line element.
///
/// The closing is imageproc's `grayscale_close` (dilation then erosion with the same
/// offsets, pixels outside the image ignored), computed on the thresholded image packed
/// one bit a pixel: a dilation is the OR, an erosion the AND, of the element's shifted
/// rows, and a shift of a packed row by dx pixels is two word shifts, so each offset
/// costs a few instructions per 64 pixels instead of one per 32 (a byte per pixel).
/// Rows are stored with whole words of the reduction's neutral value at each side
/// (0 for the OR, all ones for the AND), and the bits past the image's last column hold
/// it too, which is what ignoring outside pixels means; offsets whose row lies outside
/// the image are skipped. Three passes over row bands, in parallel: threshold and pack
/// (a byte compare and a mask move), dilate, and erode and unpack. On the
/// bench's 1000 x 600 ground image this is 0.09-0.10 ms on two threads against 0.24 ms
/// for the same reductions on bytes and 0.23 ms for OpenCV's `threshold` and
/// `morphologyEx` (docs/performance.md). A van Herk/Gil-Werman scheme would make the cost
/// independent of the element's length; at the default 9 px the packed rows are cheaper.
#[must_use]
pub fn threshold_and_close(ground: &GrayImage, threshold: f64, element: &LineElement) -> GrayImage {
    let t = (threshold.clamp(0.0, 1.0) * 255.0).round().max(1.0) as u8;
    let (w, h) = (ground.width() as usize, ground.height() as usize);
    if w == 0 || h == 0 || element.offsets.is_empty() {
        let mut bin = ground.clone();
        for p in bin.iter_mut() {
            *p = if *p >= t { 255 } else { 0 };
        }
        return bin;
    }
    let layout = BitLayout::new(w, h, element.reach() as usize);
    let mut out = vec![0u8; w * h];
    // The two packed images live in per-thread scratch buffers reused across calls,
    // their frames written only when the layout changes. They are taken out for the call
    // and put back after it, so a nested call on the same thread (rayon may run another
    // camera's closing while this one waits for its row bands) gets buffers of its own.
    let mut scratch = CLOSING_SCRATCH.take();
    if scratch.layout != Some(layout) {
        let n = layout.stride * h;
        scratch = ClosingScratch { layout: Some(layout), packed: vec![0; n], dilated: vec![!0; n] };
    }
    let ClosingScratch { packed, dilated, .. } = &mut scratch;
    let offsets: Vec<WordShift> = element.offsets.iter().map(|&(dx, dy)| WordShift::new(dx, dy, layout)).collect();
    bands(packed, layout, |first_row, rows| pack_band(ground.as_raw(), rows, first_row, t, layout));
    bands(dilated, layout, |first_row, rows| reduce_band(packed, rows, first_row, &offsets, layout, Reduce::Or));
    out.par_chunks_mut(w * ROWS).enumerate().for_each(|(band, rows)| {
        let mut eroded = vec![!0u64; layout.stride * (rows.len() / w)];
        reduce_band(dilated, &mut eroded, band * ROWS, &offsets, layout, Reduce::And);
        unpack_band(&eroded, rows, layout);
    });
    CLOSING_SCRATCH.set(scratch);
    GrayImage::from_raw(w as u32, h as u32, out).unwrap_or_else(|| GrayImage::new(w as u32, h as u32))
}

/// Rows of a band of the closing's passes.
const ROWS: usize = 64;

/// How a packed binary image is stored: rows of `stride` words, the image's `words`
/// words starting at word `frame` (bit j of word k is column 64 k + j), `frame` words of
/// the neutral value at each side.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
struct BitLayout {
    w: usize,
    h: usize,
    words: usize,
    frame: usize,
    stride: usize,
}

impl BitLayout {
    /// The layout of a `w` x `h` image for an element reaching `r` px: a frame of
    /// ceil(r / 64) + 1 words keeps every shifted read inside the row.
    fn new(w: usize, h: usize, r: usize) -> Self {
        let words = w.div_ceil(64);
        let frame = r.div_ceil(64) + 1;
        Self { w, h, words, frame, stride: words + 2 * frame }
    }

    /// The bits of the last word past the image's last column.
    fn tail_mask(self) -> u64 {
        match self.w % 64 {
            0 => 0,
            used => !0u64 << used,
        }
    }
}

/// One offset of the element on packed rows: output word k of row y is made of the
/// input words `base + k` and `base + k + 1` of row y + dy, shifted right by `shift` bits.
#[derive(Clone, Copy)]
struct WordShift {
    dy: isize,
    /// The first input word (from the framed row's start) for output word 0.
    base: usize,
    /// Bits, 0..64.
    shift: u32,
}

impl WordShift {
    fn new(dx: i32, dy: i32, layout: BitLayout) -> Self {
        // Output bit b of word k is input column 64 k + b + dx = 64 (k + q) + (b + s).
        let (q, s) = (dx.div_euclid(64), dx.rem_euclid(64));
        Self { dy: dy as isize, base: (layout.frame as isize + q as isize) as usize, shift: s as u32 }
    }
}

/// The two reductions of the closing.
#[derive(Clone, Copy)]
enum Reduce {
    /// Dilation: OR, neutral 0.
    Or,
    /// Erosion: AND, neutral all ones.
    And,
}

/// Runs `f(first_row, rows)` on bands of ROWS rows of a packed image, in parallel.
fn bands<F: Fn(usize, &mut [u64]) + Sync>(data: &mut [u64], layout: BitLayout, f: F) {
    data.par_chunks_mut(layout.stride * ROWS).enumerate().for_each(|(band, rows)| f(band * ROWS, rows));
}

/// Thresholds rows of a `w`-wide byte image into packed rows (from `first_row`), with
/// the fastest code the CPU runs (the same loop compiled for AVX2 when the CPU has it).
fn pack_band(src: &[u8], rows: &mut [u64], first_row: usize, t: u8, layout: BitLayout) {
    avx2_or!(pack_band_avx2, pack_band_scalar, src, rows, first_row, t, layout);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn pack_band_avx2(src: &[u8], rows: &mut [u64], first_row: usize, t: u8, layout: BitLayout) {
    pack_band_body(src, rows, first_row, t, layout, |c, t| simd::pack64(c, t));
}

fn pack_band_scalar(src: &[u8], rows: &mut [u64], first_row: usize, t: u8, layout: BitLayout) {
    pack_band_body(src, rows, first_row, t, layout, pack64);
}

#[inline(always)]
fn pack_band_body(src: &[u8], rows: &mut [u64], first_row: usize, t: u8, layout: BitLayout, pack64: impl Fn(&[u8; 64], u8) -> u64) {
    let BitLayout { w, frame, words, stride, .. } = layout;
    for (k, row) in rows.chunks_exact_mut(stride).enumerate() {
        let y = first_row + k;
        let Some(line) = src.get(y * w..(y + 1) * w) else { continue };
        let dst = &mut row[frame..frame + words];
        let mut chunks = line.chunks_exact(64);
        for (d, c) in dst.iter_mut().zip(&mut chunks) {
            if let Ok(c) = <&[u8; 64]>::try_from(c) {
                *d = pack64(c, t);
            }
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            // Past the last column: 0 < t, so those bits are 0 (the OR's neutral).
            let mut c = [0u8; 64];
            c[..rest.len()].copy_from_slice(rest);
            dst[words - 1] = pack64(&c, t);
        }
    }
}

/// Bit j set where `px[j] >= t` ([`simd::pack64`] with AVX2).
#[inline(always)]
fn pack64(px: &[u8; 64], t: u8) -> u64 {
    px.iter().enumerate().fold(0u64, |m, (j, &p)| m | (u64::from(p >= t) << j))
}

/// Output rows from `first_row` of a reduction of packed rows, with the fastest code
/// the CPU runs.
fn reduce_band(src: &[u64], rows: &mut [u64], first_row: usize, offsets: &[WordShift], layout: BitLayout, op: Reduce) {
    avx2_or!(reduce_band_avx2, reduce_band_body, src, rows, first_row, offsets, layout, op);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn reduce_band_avx2(src: &[u64], rows: &mut [u64], first_row: usize, offsets: &[WordShift], layout: BitLayout, op: Reduce) {
    reduce_band_body(src, rows, first_row, offsets, layout, op);
}

/// `rows` (packed, framed, from `first_row`): for each row y the `op` of the offsets'
/// shifted rows y + dy that lie inside the image. Only the image's words are written;
/// the bits past its last column are set to the AND's neutral (ones), so an erosion of
/// the result reads them as outside pixels.
#[inline(always)]
fn reduce_band_body(src: &[u64], rows: &mut [u64], first_row: usize, offsets: &[WordShift], layout: BitLayout, op: Reduce) {
    let BitLayout { h, frame, words, stride, .. } = layout;
    let tail = layout.tail_mask();
    for (k, row) in rows.chunks_exact_mut(stride).enumerate() {
        let y = first_row + k;
        let acc = &mut row[frame..frame + words];
        acc.fill(match op {
            Reduce::Or => 0,
            Reduce::And => !0,
        });
        for o in offsets {
            let Some(sy) = y.checked_add_signed(o.dy).filter(|&sy| sy < h) else { continue };
            let start = sy * stride + o.base;
            // frame >= ceil(r / 64) + 1 words: both words of every output word are inside the row.
            let Some(input) = src.get(start..start + words + 1) else { continue };
            match (op, o.shift) {
                (Reduce::Or, 0) => acc.iter_mut().zip(input).for_each(|(a, &i)| *a |= i),
                (Reduce::And, 0) => acc.iter_mut().zip(input).for_each(|(a, &i)| *a &= i),
                (Reduce::Or, s) => acc.iter_mut().zip(input.windows(2)).for_each(|(a, i)| *a |= (i[0] >> s) | (i[1] << (64 - s))),
                (Reduce::And, s) => acc.iter_mut().zip(input.windows(2)).for_each(|(a, i)| *a &= (i[0] >> s) | (i[1] << (64 - s))),
            }
        }
        if let Some(last) = acc.last_mut() {
            *last |= tail;
        }
    }
}

/// Unpacks packed rows (framed) into byte rows of 0 and 255, with the fastest code the
/// CPU runs.
fn unpack_band(src: &[u64], rows: &mut [u8], layout: BitLayout) {
    avx2_or!(unpack_band_avx2, unpack_band_scalar, src, rows, layout);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn unpack_band_avx2(src: &[u64], rows: &mut [u8], layout: BitLayout) {
    unpack_band_body(src, rows, layout, |m, out| simd::unpack64(m, out));
}

fn unpack_band_scalar(src: &[u64], rows: &mut [u8], layout: BitLayout) {
    unpack_band_body(src, rows, layout, unpack64);
}

#[inline(always)]
fn unpack_band_body(src: &[u64], rows: &mut [u8], layout: BitLayout, unpack64: impl Fn(u64, &mut [u8; 64])) {
    let BitLayout { w, frame, words, stride, .. } = layout;
    for (line, packed) in rows.chunks_exact_mut(w).zip(src.chunks_exact(stride)) {
        let packed = &packed[frame..frame + words];
        let mut chunks = line.chunks_exact_mut(64);
        for (c, &m) in (&mut chunks).zip(packed) {
            if let Ok(c) = <&mut [u8; 64]>::try_from(c) {
                unpack64(m, c);
            }
        }
        let rest = chunks.into_remainder();
        if !rest.is_empty() {
            let mut c = [0u8; 64];
            unpack64(packed[words - 1], &mut c);
            rest.copy_from_slice(&c[..rest.len()]);
        }
    }
}

/// `out[j]` = 255 where bit j of `m` is set, else 0 ([`simd::unpack64`] with AVX2).
#[inline(always)]
fn unpack64(m: u64, out: &mut [u8; 64]) {
    for (j, o) in out.iter_mut().enumerate() {
        *o = if (m >> j) & 1 == 1 { 255 } else { 0 };
    }
}

/// [`pack64`] and [`unpack64`] with AVX2 instructions: LLVM does not turn the portable
/// loops into a byte compare with a mask move (`vpmovmskb`) and a byte shuffle, and
/// without them the packing cost more than the closing itself. The two are checked
/// against the portable ones in this module's tests.
#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::{
        __m256i, _mm256_and_si256, _mm256_cmpeq_epi8, _mm256_loadu_si256, _mm256_max_epu8, _mm256_movemask_epi8, _mm256_set1_epi8,
        _mm256_set1_epi32, _mm256_set1_epi64x, _mm256_setr_epi8, _mm256_shuffle_epi8, _mm256_storeu_si256,
    };

    /// Bit j set where `px[j] >= t`.
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    pub(super) fn pack64(px: &[u8; 64], t: u8) -> u64 {
        let tv = _mm256_set1_epi8(t as i8);
        let half = |k: usize| {
            // SAFETY: bytes 32 k .. 32 k + 32 lie inside the 64-byte array (k < 2);
            // the load is unaligned.
            let v = unsafe { _mm256_loadu_si256(px.as_ptr().add(32 * k).cast::<__m256i>()) };
            // v >= t exactly where max(v, t) == v (unsigned bytes).
            _mm256_movemask_epi8(_mm256_cmpeq_epi8(_mm256_max_epu8(v, tv), v)) as u32
        };
        u64::from(half(0)) | (u64::from(half(1)) << 32)
    }

    /// `out[j]` = 255 where bit j of `m` is set, else 0.
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    pub(super) fn unpack64(m: u64, out: &mut [u8; 64]) {
        // Byte i of each half takes the mask byte i / 8 (the low 128-bit lane bytes 0
        // and 1 of the 32 bits, the high lane bytes 2 and 3), then keeps bit i % 8.
        let shuffle = _mm256_setr_epi8(0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2, 2, 2, 3, 3, 3, 3, 3, 3, 3, 3);
        let bits = _mm256_set1_epi64x(0x8040_2010_0804_0201_u64 as i64);
        for k in 0..2 {
            let word = _mm256_set1_epi32((m >> (32 * k)) as u32 as i32);
            let set = _mm256_and_si256(_mm256_shuffle_epi8(word, shuffle), bits);
            let bytes = _mm256_cmpeq_epi8(set, bits);
            // SAFETY: bytes 32 k .. 32 k + 32 lie inside the 64-byte array (k < 2);
            // the store is unaligned.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(32 * k).cast::<__m256i>(), bytes) };
        }
    }
}

/// The packed images of [`threshold_and_close`] for one layout.
#[derive(Default)]
struct ClosingScratch {
    layout: Option<BitLayout>,
    /// The thresholded input, neutral frame 0.
    packed: Vec<u64>,
    /// The dilation, neutral frame all ones.
    dilated: Vec<u64>,
}

thread_local! {
    static CLOSING_SCRATCH: std::cell::Cell<ClosingScratch> = std::cell::Cell::new(ClosingScratch::default());
}

#[cfg(test)]
mod tests {
    use super::{pack64, unpack64};

    /// A deterministic byte sequence covering every value (xorshift).
    fn bytes(seed: u64) -> [u8; 64] {
        let mut x = seed | 1;
        std::array::from_fn(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
    }

    #[test]
    fn packing_is_bit_j_for_byte_j_and_unpacking_inverts_it() {
        let px = bytes(3);
        for t in [1u8, 77, 128, 254, 255] {
            let m = pack64(&px, t);
            for (j, &p) in px.iter().enumerate() {
                assert_eq!((m >> j) & 1 == 1, p >= t, "t {t}, byte {j} = {p}");
            }
            let mut out = [7u8; 64];
            unpack64(m, &mut out);
            for (j, &o) in out.iter().enumerate() {
                assert_eq!(o, if px[j] >= t { 255 } else { 0 });
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    #[allow(unsafe_code)]
    fn avx2_packing_equals_the_portable_one() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        for seed in 0..200u64 {
            let px = bytes(seed);
            let t = px[0].max(1);
            // SAFETY: the CPU has AVX2 (checked above).
            let m = unsafe { super::simd::pack64(&px, t) };
            assert_eq!(m, pack64(&px, t), "seed {seed}");
            let word = m ^ seed.rotate_left(17);
            let (mut a, mut b) = ([0u8; 64], [0u8; 64]);
            // SAFETY: as above.
            unsafe { super::simd::unpack64(word, &mut a) };
            unpack64(word, &mut b);
            assert_eq!(a, b, "seed {seed}");
        }
    }
}
