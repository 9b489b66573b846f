//! Blobs of one camera's ground image: threshold and closing with a line element along
//! the camera's toe direction, connected components (run-based, [`components_8`]), the split of each
//! component by bearing from the camera's ground foot, and each blob's measures.

use super::{Blob, CameraGeometry, HypothesisError};
use crate::config::HypothesisConfig;
use crate::ground::GroundGrid;
use image::{GrayImage, Luma};
use imageproc::morphology::Mask;
use nalgebra::{Matrix2, SymmetricEigen, Vector2};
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

/// Labels a binary image (8-connectivity) and measures its blobs: area, centroid,
/// eccentricity, TLS line, extent along the line. Blobs below `min_area_px` are dropped.
///
/// A vertical spear's toe lies on a ray from the camera's ground foot point, so toes of
/// neighbouring spears that touch in the image still differ in bearing from the foot:
/// each component is split by the bearing histogram of its pixels (seen from the foot),
/// and thinly spread bearings (a horizontal spear crossing the rays) are dropped.
///
/// # Errors
/// [`HypothesisError::Labelling`] when labelling fails.
pub fn extract_blobs(
    binary: &GrayImage,
    camera: usize,
    geometry: &CameraGeometry,
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
) -> Result<Vec<Blob>, HypothesisError> {
    let (w, h) = (binary.width() as usize, binary.height() as usize);
    if binary.as_raw().len() != w * h {
        return Err(HypothesisError::Labelling(format!("{} bytes for a {w}x{h} image", binary.as_raw().len())));
    }
    // Pixel lists per component (pixel-centre coordinates, raster order), and border flags.
    let mut pixels: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut border: Vec<bool> = Vec::new();
    for runs in components_8(binary.as_raw(), w) {
        let mut list = Vec::with_capacity(runs.iter().map(|r| (r.2 - r.1) as usize).sum());
        let mut at_border = false;
        for &(row, c0, c1) in &runs {
            at_border |= row == 0 || row as usize + 1 == h || c0 == 0 || c1 as usize == w;
            list.extend((c0..c1).map(|col| (f64::from(col) + 0.5, f64::from(row) + 0.5)));
        }
        pixels.push(list);
        border.push(at_border);
    }
    let min_area = cfg.min_blob_area_px.max(3) as usize;
    let mut blobs = Vec::new();
    for (label, px) in pixels.iter().enumerate() {
        if px.len() < min_area {
            continue;
        }
        for part in split_by_bearing(px, geometry, grid, cfg.split_gap_rad) {
            if part.len() < min_area {
                continue;
            }
            if let Some(b) = measure_blob(&part, camera, geometry, grid, cfg, border[label]) {
                blobs.push(b);
            }
        }
    }
    Ok(blobs)
}

/// The 8-connected components of the non-zero pixels of a `w`-wide row-major image,
/// each as its runs (row, first column, end column exclusive) in raster order, the
/// components ordered by their first pixel in raster order (OpenCV's and kornia's label
/// order). Run-based union-find: each row's runs are joined with the runs of the row
/// above that touch them, so the cost follows the runs, not the pixels, and no label
/// image is written (kornia's `connected_components` is the same algorithm but fills a
/// full `i32` label image, which we would then scan again; see docs/performance.md).
#[must_use]
pub fn components_8(pixels: &[u8], w: usize) -> Vec<Vec<(u32, u32, u32)>> {
    if w == 0 {
        return Vec::new();
    }
    let mut runs: Vec<(u32, u32, u32)> = Vec::new();
    let mut parent: Vec<u32> = Vec::new();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            let p = parent[x as usize];
            parent[x as usize] = parent[p as usize];
            x = p;
        }
        x
    }
    let mut prev = 0..0usize;
    for (row, line) in pixels.chunks_exact(w).enumerate() {
        let first = runs.len();
        let mut x = 0usize;
        let mut pi = prev.start;
        while x < w {
            // Skip zeros eight at a time.
            while x + 8 <= w && line[x..x + 8].iter().all(|&v| v == 0) {
                x += 8;
            }
            while x < w && line[x] == 0 {
                x += 1;
            }
            if x >= w {
                break;
            }
            let start = x;
            while x < w && line[x] != 0 {
                x += 1;
            }
            let id = runs.len() as u32;
            runs.push((row as u32, start as u32, x as u32));
            parent.push(id);
            // Runs of the row above touching [start - 1, x] (8-connectivity).
            while pi < prev.end && (runs[pi].2 as usize) < start {
                pi += 1;
            }
            let mut k = pi;
            while k < prev.end && (runs[k].1 as usize) <= x {
                let (a, b) = (find(&mut parent, id), find(&mut parent, k as u32));
                // The smaller id (the earlier run in raster order) becomes the root.
                let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                parent[hi as usize] = lo;
                k += 1;
            }
            // The last touching run may also touch the next run of this row.
            pi = k.saturating_sub(1).max(prev.start);
        }
        prev = first..runs.len();
    }
    let mut label_of_root = vec![u32::MAX; runs.len()];
    let mut out: Vec<Vec<(u32, u32, u32)>> = Vec::new();
    for (id, &run) in runs.iter().enumerate() {
        let root = find(&mut parent, id as u32) as usize;
        if label_of_root[root] == u32::MAX {
            label_of_root[root] = out.len() as u32;
            out.push(Vec::new());
        }
        out[label_of_root[root] as usize].push(run);
    }
    out
}

/// Splits a component's pixels by their bearing from the camera foot: a histogram in
/// bins of `bin_rad`; bins holding fewer than a fifth of the fullest bin's pixels (and
/// at least [`MIN_TOE_BIN_PX`]) are not toe (a horizontal spear or a leaf crossing the
/// rays spreads thinly over many bins) and their pixels are dropped; each run of the
/// remaining bins is one toe.
fn split_by_bearing(px: &[(f64, f64)], geometry: &CameraGeometry, grid: &GroundGrid, bin_rad: f64) -> Vec<Vec<(f64, f64)>> {
    if bin_rad.is_nan() || bin_rad <= 0.0 || px.len() < 2 {
        return vec![px.to_vec()];
    }
    let bearing = |p: &(f64, f64)| {
        let g = grid.ground_from_pixel(p.0, p.1) - geometry.foot_m;
        g.y.atan2(g.x)
    };
    let tagged: Vec<(f64, (f64, f64))> = px.iter().map(|p| (bearing(p), *p)).collect();
    let lo = tagged.iter().map(|t| t.0).fold(f64::INFINITY, f64::min);
    let hi = tagged.iter().map(|t| t.0).fold(f64::NEG_INFINITY, f64::max);
    let nbins = (((hi - lo) / bin_rad).floor() as usize + 1).min(100_000);
    let bin_of = |b: f64| (((b - lo) / bin_rad).floor() as usize).min(nbins - 1);
    let mut counts = vec![0usize; nbins];
    for t in &tagged {
        counts[bin_of(t.0)] += 1;
    }
    let peak = counts.iter().copied().max().unwrap_or(0);
    let keep_min = (peak / 5).max(MIN_TOE_BIN_PX);
    // Run id per bin (usize::MAX: dropped).
    let mut run_of = vec![usize::MAX; nbins];
    let mut runs = 0usize;
    let mut in_run = false;
    for (i, &c) in counts.iter().enumerate() {
        if c >= keep_min {
            if !in_run {
                runs += 1;
                in_run = true;
            }
            run_of[i] = runs - 1;
        } else {
            in_run = false;
        }
    }
    let mut parts = vec![Vec::new(); runs];
    for (b, p) in tagged {
        let r = run_of[bin_of(b)];
        if let Some(part) = parts.get_mut(r) {
            part.push(p);
        }
    }
    parts
}

/// Fewest pixels a bearing bin of a toe holds (see `split_by_bearing`).
const MIN_TOE_BIN_PX: usize = 8;

/// Moments, eccentricity, TLS line, extent and score of one blob's pixels.
fn measure_blob(
    px: &[(f64, f64)],
    camera: usize,
    geometry: &CameraGeometry,
    grid: &GroundGrid,
    cfg: &HypothesisConfig,
    truncated: bool,
) -> Option<Blob> {
    let cnt = px.len() as f64;
    let (cx, cy) = px.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (cx, cy) = (cx / cnt, cy / cnt);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in px {
        let (dx, dy) = (p.0 - cx, p.1 - cy);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    // Second central moments, plus 1/12 for the pixel's own extent.
    let cov = Matrix2::new(sxx / cnt + 1.0 / 12.0, sxy / cnt, sxy / cnt, syy / cnt + 1.0 / 12.0);
    let eig = SymmetricEigen::new(cov);
    let (i_max, i_min) = if eig.eigenvalues[0] >= eig.eigenvalues[1] { (0, 1) } else { (1, 0) };
    let (l1, l2) = (eig.eigenvalues[i_max].max(0.0), eig.eigenvalues[i_min].max(0.0));
    if l1 <= 0.0 || !l1.is_finite() {
        return None;
    }
    let ecc = (1.0 - l2 / l1).max(0.0).sqrt();
    if ecc < cfg.min_eccentricity {
        return None;
    }
    let v = eig.eigenvectors.column(i_max);
    let centroid_m = grid.ground_from_pixel(cx, cy);
    // Pixel (dcol, drow) -> ground (dx, dy) = (-drow, -dcol).
    let direction = Vector2::new(-v[1], -v[0]).try_normalize(1e-12)?;
    let direction = if direction.dot(&(centroid_m - geometry.foot_m)) < 0.0 { -direction } else { direction };
    let res = grid.m_per_px;
    let mut extent_m = (0.0f64, 0.0f64);
    for p in px {
        let s = (grid.ground_from_pixel(p.0, p.1) - centroid_m).dot(&direction);
        // Half a pixel for the pixel's own extent.
        if s < 0.0 {
            extent_m.0 = extent_m.0.max(-s + 0.5 * res);
        } else {
            extent_m.1 = extent_m.1.max(s + 0.5 * res);
        }
    }
    let score = (1.0 - (ecc + cnt / cfg.typical_blob_area_px.max(1.0)) / 2.0).abs();
    Some(Blob {
        camera,
        area_px: u32::try_from(px.len()).unwrap_or(u32::MAX),
        centroid_m,
        eccentricity: ecc,
        direction,
        extent_m,
        truncated,
        score,
        pixels_m: px.iter().map(|p| grid.ground_from_pixel(p.0, p.1)).collect(),
    })
}

/// How far (m) a blob's toe goes on beyond its far end on the camera's probability
/// ground image `ground`, and whether it runs into the grid's border: the hysteresis of
/// `toe_end_threshold` (see [`HypothesisConfig::toe_end_threshold`]). Steps of one grid
/// pixel along the blob's line from its far end; a step is on when a pixel of the
/// corridor across the line (half width `toe_end_halfwidth_m`) is at least the
/// threshold; the walk stops after a run of off steps longer than `toe_end_max_gap_m`,
/// or at `toe_end_max_m`. `(0, false)` when the hysteresis is off (its threshold at or
/// above `probability_threshold`).
///
/// Hand-written: a 1-D walk along one line per blob; imageproc's hysteresis is Canny's
/// (gradient magnitudes over the whole image), not a line's continuation.
#[must_use]
pub fn toe_end_extension(blob: &Blob, ground: &GrayImage, grid: &GroundGrid, cfg: &HypothesisConfig) -> (f64, bool) {
    if cfg.toe_end_threshold >= cfg.probability_threshold {
        return (0.0, false);
    }
    let on = (cfg.toe_end_threshold * 255.0).ceil().clamp(0.0, 255.0) as u8;
    let res = grid.m_per_px;
    let d = blob.direction;
    let n = Vector2::new(-d.y, d.x);
    let end = blob.centroid_m + d * blob.extent_m.1;
    let across = (cfg.toe_end_halfwidth_m / res).round() as i32;
    let steps = (cfg.toe_end_max_m / res).round() as i32;
    let max_gap = (cfg.toe_end_max_gap_m / res).round() as i32;
    let (mut last_on, mut gap) = (0, 0);
    for k in 1..=steps {
        let mut hit = false;
        for t in -across..=across {
            let q = end + d * (f64::from(k) * res) + n * (f64::from(t) * res);
            let (c, r) = grid.pixel_from_ground(&q);
            if c < 0.0 || r < 0.0 || c >= f64::from(ground.width()) || r >= f64::from(ground.height()) {
                // The toe reaches the border while it is still on: its end is not seen.
                return (f64::from(last_on) * res, gap == 0);
            }
            hit |= ground.get_pixel(c as u32, r as u32).0[0] >= on;
        }
        if hit {
            last_on = k;
            gap = 0;
        } else {
            gap += 1;
            if gap > max_gap {
                break;
            }
        }
    }
    (f64::from(last_on) * res, false)
}

/// Direction (image angle, rad) of the toes of a camera at the region's centre: the
/// orientation of its line structuring element.
#[must_use]
pub fn toe_angle_px(geometry: &CameraGeometry, grid: &GroundGrid) -> f64 {
    let centre = grid.ground_from_pixel(f64::from(grid.width_px) / 2.0, f64::from(grid.height_px) / 2.0);
    let d = centre - geometry.foot_m;
    // Ground (dx, dy) -> pixel (dcol, drow) = (-dy, -dx).
    (-d.x).atan2(-d.y)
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
