//! Stage 1, the 2D probability map (thesis §4.1.2.1, Algorithm 2 lines 5–8).
//!
//! RGB → YCbCr (full range, BT.601 as in JPEG and OpenCV's `COLOR_RGB2YCrCb`), gamma
//! correction `v^(1/gamma)` per channel (gamma = 1.5), PCA over the pixel colours, and
//! the second principal axis as the map. Resolutions of docs/design.md §5.2: the PCA sign is
//! oriented so that a reference plant colour scores high, and the map is normalised to
//! [0, 1] with the image's median colour (soil) at 0 and the plant reference at 1,
//! clamped; maps are stored as `u8` = round(255 p).
//!
//! Because gamma acts per channel and the projection on the axis is linear, the map of
//! a pixel is a sum of three per-channel lookups of its 8-bit Y, Cb, Cr: the
//! [`ColourModel`] evaluates it with three 256-entry tables. The PCA is fitted on a
//! strided sample of the pixels (see [`crate::config::ProbabilityConfig`]).

use crate::config::ProbabilityConfig;
use image::{GrayImage, RgbImage};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Probability-map errors.
#[derive(Debug, thiserror::Error)]
pub enum ProbabilityError {
    /// The image (or crop) holds no pixel to sample.
    #[error("image region {width}x{height} has no pixels to fit the colour model on")]
    Empty {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// A configuration value is out of range.
    #[error("probability config: {0}")]
    BadConfig(String),
    /// The chosen principal axis does not separate the plant reference from the soil.
    #[error("principal axis {axis} does not separate plant from soil colours (difference {difference:.2e})")]
    DegenerateAxis {
        /// The axis index.
        axis: usize,
        /// Projection difference between plant reference and soil level.
        difference: f64,
    },
}

/// Full-range 8-bit YCbCr of an sRGB pixel (integer BT.601, as OpenCV/JPEG).
#[inline]
#[must_use]
pub fn ycbcr_u8(r: u8, g: u8, b: u8) -> [u8; 3] {
    // 14-bit fixed point like OpenCV; chroma centred at 128.
    const HALF: i32 = 1 << 13;
    let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
    let y = (4899 * r + 9617 * g + 1868 * b + HALF) >> 14;
    let cb = ((-2765 * r - 5427 * g + 8192 * b + HALF) >> 14) + 128;
    let cr = ((8192 * r - 6860 * g - 1332 * b + HALF) >> 14) + 128;
    [y.clamp(0, 255) as u8, cb.clamp(0, 255) as u8, cr.clamp(0, 255) as u8]
}

/// The portable conversion loops below, and [`simd`]'s AVX2 versions of them chosen at
/// run time when the CPU has AVX2 (as OpenCV dispatches its kernels). The arithmetic is
/// integer, so both give the same bytes. Measured at 1024x768 on one thread: 2.4 ms for
/// the portable loop on the baseline x86-64 target (SSE2 has no byte shuffle, so the
/// de-interleave stays scalar), 0.7 ms for the same loop compiled for AVX2, 0.47 ms for
/// [`simd`] (docs/performance.md). The bodies spell out [`ycbcr_u8`]'s arithmetic on
/// whole channels rather than calling it per pixel: through its `[u8; 3]` return LLVM
/// vectorises the loop worse (0.82 against 0.39 ms an image, two threads).
#[inline(always)]
fn ycbcr_interleaved_body(src: &[u8], dst: &mut [u8]) {
    const HALF: i32 = 1 << 13;
    for (o, px) in dst.chunks_exact_mut(3).zip(src.chunks_exact(3)) {
        let (r, g, b) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
        o[0] = ((4899 * r + 9617 * g + 1868 * b + HALF) >> 14).clamp(0, 255) as u8;
        o[1] = (((-2765 * r - 5427 * g + 8192 * b + HALF) >> 14) + 128).clamp(0, 255) as u8;
        o[2] = (((8192 * r - 6860 * g - 1332 * b + HALF) >> 14) + 128).clamp(0, 255) as u8;
    }
}

/// As [`ycbcr_interleaved_body`], into three planes.
#[inline(always)]
fn ycbcr_planar_body(src: &[u8], yp: &mut [u8], cbp: &mut [u8], crp: &mut [u8]) {
    const HALF: i32 = 1 << 13;
    for (((px, y), cb), cr) in src.chunks_exact(3).zip(yp.iter_mut()).zip(cbp.iter_mut()).zip(crp.iter_mut()) {
        let (r, g, b) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
        *y = ((4899 * r + 9617 * g + 1868 * b + HALF) >> 14).clamp(0, 255) as u8;
        *cb = (((-2765 * r - 5427 * g + 8192 * b + HALF) >> 14) + 128).clamp(0, 255) as u8;
        *cr = (((8192 * r - 6860 * g - 1332 * b + HALF) >> 14) + 128).clamp(0, 255) as u8;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn ycbcr_interleaved_avx2(src: &[u8], dst: &mut [u8]) {
    simd::interleaved(src, dst);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn ycbcr_planar_avx2(src: &[u8], yp: &mut [u8], cbp: &mut [u8], crp: &mut [u8]) {
    simd::planar(src, yp, cbp, crp);
}

/// The conversion with AVX2 instructions, 32 pixels at a time: the three channels
/// de-interleaved with byte shuffles, widened to 16 bits and multiplied in pairs into
/// 32-bit sums (`vpmaddwd`), the same integer arithmetic as [`ycbcr_u8`]. LLVM
/// vectorises the portable loops with AVX2 too, but keeps the de-interleave and the
/// re-interleave to byte inserts and extracts, which cost more than the arithmetic
/// (two threads, 1024x768: 0.37 against 0.23 ms an image, docs/performance.md).
/// Checked against [`ycbcr_u8`] in `tests/probability.rs` on every value of each
/// channel and every combination of the extremes.
#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::{
        __m128i, __m256i, _mm_loadu_si128, _mm_storeu_si128, _mm256_add_epi32, _mm256_castsi256_si128, _mm256_cvtepu8_epi16,
        _mm256_extracti128_si256, _mm256_madd_epi16, _mm256_or_si256, _mm256_packs_epi32, _mm256_packus_epi16, _mm256_permute4x64_epi64,
        _mm256_set_m128i, _mm256_set1_epi16, _mm256_set1_epi32, _mm256_shuffle_epi8, _mm256_srai_epi32, _mm256_storeu_si256,
        _mm256_unpackhi_epi16, _mm256_unpacklo_epi16,
    };

    /// The byte shuffles between 16 interleaved RGB pixels (three 16-byte blocks) and
    /// their three channels, for each channel c and block k: with `scatter` false, the
    /// mask that takes channel c's bytes out of block k (pixel p from byte (3 p + c) % 16
    /// of the block holding it); with `scatter` true, the mask that puts them back into
    /// block k. -1 (zero) where the block holds none of the channel.
    const fn shuffles(scatter: bool) -> [[[i8; 16]; 3]; 3] {
        let mut m = [[[-1i8; 16]; 3]; 3];
        let mut c = 0;
        while c < 3 {
            let mut p = 0;
            while p < 16 {
                let byte = 3 * p + c;
                let k = byte / 16;
                if scatter {
                    m[c][k][byte % 16] = p as i8;
                } else {
                    m[c][k][p] = (byte % 16) as i8;
                }
                p += 1;
            }
            c += 1;
        }
        m
    }

    /// Per channel c, per input block k: the de-interleave shuffle.
    const GATHER: [[[i8; 16]; 3]; 3] = shuffles(false);
    /// Per channel c, per output block k: the re-interleave shuffle.
    const SCATTER: [[[i8; 16]; 3]; 3] = shuffles(true);

    /// A 16-byte shuffle mask in both 128-bit lanes.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    fn mask(m: &[i8; 16]) -> __m256i {
        // SAFETY: a 16-byte array is 16 readable bytes; the load is unaligned.
        let m = unsafe { _mm_loadu_si128(m.as_ptr().cast::<__m128i>()) };
        _mm256_set_m128i(m, m)
    }

    /// Y, Cb, Cr of 32 pixels (96 bytes of RGB), each as 32 bytes in pixel order.
    ///
    /// Each 128-bit lane de-interleaves 16 pixels (the low lane pixels 0-15, the high
    /// one 16-31) with the same byte shuffles.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    fn convert32(px: &[u8; 96]) -> [__m256i; 3] {
        let load = |at: usize| {
            // SAFETY: `at` + 16 <= 96 for the six loads below; the loads are unaligned.
            unsafe { _mm_loadu_si128(px.as_ptr().add(at).cast::<__m128i>()) }
        };
        let blocks: [__m256i; 3] = std::array::from_fn(|k| _mm256_set_m128i(load(48 + 16 * k), load(16 * k)));
        // Channel c of the 32 pixels as bytes, [pixels 0-15 | 16-31].
        let channel = |c: usize| {
            let part = |k: usize| _mm256_shuffle_epi8(blocks[k], mask(&GATHER[c][k]));
            _mm256_or_si256(_mm256_or_si256(part(0), part(1)), part(2))
        };
        let (r8, g8, b8) = (channel(0), channel(1), channel(2));
        // (r, g) and (b, 128) pairs: the 128 lets one coefficient carry the rounding
        // half (2^13 = 64 x 128) and the chroma offset (128 x 2^14 = 16384 x 128).
        let k128 = _mm256_set1_epi16(128);
        let pair = |a: i16, b: i16| _mm256_set1_epi32(i32::from(a as u16) | (i32::from(b) << 16));
        let coefficients =
            [(pair(4899, 9617), pair(1868, 64)), (pair(-2765, -5427), pair(8192, 16448)), (pair(8192, -6860), pair(-1332, 16448))];
        // Each half of 16 pixels widened to 16 bits, then each channel as 16 i16.
        let half = |h: usize| {
            let widen =
                |v: __m256i| _mm256_cvtepu8_epi16(if h == 0 { _mm256_castsi256_si128(v) } else { _mm256_extracti128_si256::<1>(v) });
            let (r, g, b) = (widen(r8), widen(g8), widen(b8));
            let (rg_lo, rg_hi) = (_mm256_unpacklo_epi16(r, g), _mm256_unpackhi_epi16(r, g));
            let (b_lo, b_hi) = (_mm256_unpacklo_epi16(b, k128), _mm256_unpackhi_epi16(b, k128));
            coefficients.map(|(c0, c1)| {
                let sum = |rg, bk| _mm256_srai_epi32::<14>(_mm256_add_epi32(_mm256_madd_epi16(rg, c0), _mm256_madd_epi16(bk, c1)));
                // Per lane [0-3, 4-7 | 8-11, 12-15]: the 16 pixels in order.
                _mm256_packs_epi32(sum(rg_lo, b_lo), sum(rg_hi, b_hi))
            })
        };
        let (lo, hi) = (half(0), half(1));
        // Saturated to bytes: per lane [0-7, 16-23 | 8-15, 24-31]; the quarters put back
        // in order.
        std::array::from_fn(|c| _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packus_epi16(lo[c], hi[c])))
    }

    /// 32 pixels' channels (each [pixels 0-15 | 16-31]) into 96 interleaved bytes.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    fn store_interleaved(planes: [__m256i; 3], out: &mut [u8; 96]) {
        // Each lane interleaves its 16 pixels (the low lane pixels 0-15, the high one 16-31).
        for (k, at) in [0usize, 16, 32].into_iter().enumerate() {
            let part = |c: usize| _mm256_shuffle_epi8(planes[c], mask(&SCATTER[c][k]));
            let v = _mm256_or_si256(_mm256_or_si256(part(0), part(1)), part(2));
            // SAFETY: bytes at .. at + 16 and 48 + at .. 64 + at (at <= 32) lie inside the
            // 96-byte array; the stores are unaligned.
            unsafe {
                _mm_storeu_si128(out.as_mut_ptr().add(at).cast::<__m128i>(), _mm256_castsi256_si128(v));
                _mm_storeu_si128(out.as_mut_ptr().add(48 + at).cast::<__m128i>(), _mm256_extracti128_si256::<1>(v));
            }
        }
    }

    /// 32 bytes into `out`.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    fn store32(v: __m256i, out: &mut [u8; 32]) {
        // SAFETY: a 32-byte array is 32 writable bytes; the store is unaligned.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast::<__m256i>(), v) };
    }

    /// [`super::ycbcr_interleaved_body`]: blocks of 32 pixels, the rest one at a time.
    #[target_feature(enable = "avx2")]
    pub(super) fn interleaved(src: &[u8], dst: &mut [u8]) {
        let n = src.len().min(dst.len()) / 96 * 96;
        let (head, tail) = src.split_at(n);
        let (dhead, dtail) = dst.split_at_mut(n);
        for (s, d) in head.chunks_exact(96).zip(dhead.chunks_exact_mut(96)) {
            if let (Ok(s), Ok(d)) = (<&[u8; 96]>::try_from(s), <&mut [u8; 96]>::try_from(d)) {
                store_interleaved(convert32(s), d);
            }
        }
        super::ycbcr_interleaved_body(tail, dtail);
    }

    /// [`super::ycbcr_planar_body`]: blocks of 32 pixels, the rest one at a time.
    #[target_feature(enable = "avx2")]
    pub(super) fn planar(src: &[u8], yp: &mut [u8], cbp: &mut [u8], crp: &mut [u8]) {
        let px = (src.len() / 3).min(yp.len()).min(cbp.len()).min(crp.len());
        let n = px / 32 * 32;
        let (head, tail) = src.split_at(3 * n);
        let (y_head, y_tail) = yp.split_at_mut(n);
        let (cb_head, cb_tail) = cbp.split_at_mut(n);
        let (cr_head, cr_tail) = crp.split_at_mut(n);
        let blocks =
            head.chunks_exact(96).zip(y_head.chunks_exact_mut(32)).zip(cb_head.chunks_exact_mut(32)).zip(cr_head.chunks_exact_mut(32));
        for (((s, y), cb), cr) in blocks {
            let (Ok(s), Ok(y), Ok(cb), Ok(cr)) =
                (<&[u8; 96]>::try_from(s), <&mut [u8; 32]>::try_from(y), <&mut [u8; 32]>::try_from(cb), <&mut [u8; 32]>::try_from(cr))
            else {
                continue;
            };
            let [vy, vcb, vcr] = convert32(s);
            store32(vy, y);
            store32(vcb, cb);
            store32(vcr, cr);
        }
        super::ycbcr_planar_body(tail, y_tail, cb_tail, cr_tail);
    }
}

/// [`ycbcr_interleaved_body`] with the fastest code the CPU runs.
fn ycbcr_interleaved(src: &[u8], dst: &mut [u8]) {
    avx2_or!(ycbcr_interleaved_avx2, ycbcr_interleaved_body, src, dst);
}

/// [`ycbcr_planar_body`] with the fastest code the CPU runs.
fn ycbcr_planar(src: &[u8], yp: &mut [u8], cbp: &mut [u8], crp: &mut [u8]) {
    avx2_or!(ycbcr_planar_avx2, ycbcr_planar_body, src, yp, cbp, crp);
}

/// Full-range YCbCr ([`ycbcr_u8`], the same values) of a run of RGB8 pixels into three
/// planes of `src.len() / 3` pixels each (the planes are resized to fit).
pub fn ycbcr_planes(src: &[u8], planes: &mut [Vec<u8>; 3]) {
    let n = src.len() / 3;
    for plane in planes.iter_mut() {
        plane.resize(n, 0);
    }
    let [yp, cbp, crp] = planes;
    ycbcr_planar(&src[..3 * n], yp, cbp, crp);
}

/// Full-range YCbCr ([`ycbcr_u8`]) of an RGB8 image into interleaved Y, Cb, Cr bytes
/// (`dst` is resized to the image's), row bands in parallel: the counterpart of OpenCV's
/// `cvtColor(COLOR_RGB2YCrCb)` (which stores Cr before Cb).
pub fn ycbcr_image(img: &RgbImage, dst: &mut Vec<u8>) {
    use rayon::prelude::*;
    const ROWS: usize = 16;
    let raw = img.as_raw();
    dst.resize(raw.len(), 0);
    let row_len = 3 * img.width() as usize;
    if row_len == 0 {
        return;
    }
    dst.par_chunks_mut(row_len * ROWS).zip(raw.par_chunks(row_len * ROWS)).for_each(|(out, src)| ycbcr_interleaved(src, out));
}

/// Gamma-corrected YCbCr in [0, 1] of an sRGB pixel: the colour the PCA works on.
#[must_use]
pub fn gamma_ycbcr(rgb: [u8; 3], gamma: f64) -> Vector3<f64> {
    let ycc = ycbcr_u8(rgb[0], rgb[1], rgb[2]);
    Vector3::from_fn(|i, _| (f64::from(ycc[i]) / 255.0).powf(1.0 / gamma))
}

/// The principal axes of the colour sample (diagnostics of stage 1).
#[derive(Debug, Clone, PartialEq)]
pub struct ColourPca {
    /// Mean gamma-corrected (Y, Cb, Cr).
    pub mean: [f64; 3],
    /// Principal axes, largest variance first (unit vectors, sign oriented per [`ColourModel`]).
    pub axes: [[f64; 3]; 3],
    /// Variances along the axes, largest first.
    pub variances: [f64; 3],
    /// Pixels sampled.
    pub samples: usize,
}

/// The pixel → probability function of one image: axis, normalisation and lookup tables.
#[derive(Debug, Clone)]
pub struct ColourModel {
    /// The PCA it was built from.
    pub pca: ColourPca,
    /// The axis used (index into `pca.axes`), oriented so that plants score high.
    pub axis: [f64; 3],
    /// Projection of the median sample colour (maps to 0).
    pub zero_level: f64,
    /// Projection of the plant reference colour (maps to 1).
    pub one_level: f64,
    /// Fixed-point lookup tables (x 256 x 255) for Y, Cb, Cr.
    lut: [[i32; 256]; 3],
}

/// The strided colour sample of an image crop and its principal axes (unoriented), from
/// which [`ColourModel`]s of any axis are built.
struct ColourSample {
    /// Gamma-corrected (Y, Cb, Cr) of the sampled pixels.
    colours: Vec<Vector3<f64>>,
    /// The gamma table over 8-bit values.
    gamma_lut: Vec<f64>,
    gamma: f64,
    pca: ColourPca,
}

impl ColourSample {
    fn of(img: &RgbImage, crop: (u32, u32, u32, u32), cfg: &ProbabilityConfig) -> Result<Self, ProbabilityError> {
        if !(cfg.gamma.is_finite() && cfg.gamma > 0.0) || cfg.principal_axis > 2 || cfg.pca_sample_stride_px == 0 {
            return Err(ProbabilityError::BadConfig(format!(
                "gamma {} (> 0), principal_axis {} (0..=2), pca_sample_stride_px {} (>= 1)",
                cfg.gamma, cfg.principal_axis, cfg.pca_sample_stride_px
            )));
        }
        let (x0, y0) = (crop.0.min(img.width()), crop.1.min(img.height()));
        let x1 = crop.0.saturating_add(crop.2).min(img.width());
        let y1 = crop.1.saturating_add(crop.3).min(img.height());
        // Per-channel gamma table over 8-bit values.
        let g: Vec<f64> = (0..256).map(|v| (f64::from(v) / 255.0).powf(1.0 / cfg.gamma)).collect();
        let mut colours: Vec<Vector3<f64>> = Vec::new();
        let stride = cfg.pca_sample_stride_px;
        for y in (y0..y1).step_by(stride) {
            for x in (x0..x1).step_by(stride) {
                let p = img.get_pixel(x, y).0;
                let c = ycbcr_u8(p[0], p[1], p[2]);
                colours.push(Vector3::new(g[c[0] as usize], g[c[1] as usize], g[c[2] as usize]));
            }
        }
        if colours.len() < 3 {
            return Err(ProbabilityError::Empty { width: x1 - x0, height: y1 - y0 });
        }
        let n = colours.len() as f64;
        let mean = colours.iter().sum::<Vector3<f64>>() / n;
        let cov = colours.iter().fold(Matrix3::zeros(), |acc, c| {
            let d = c - mean;
            acc + d * d.transpose()
        }) / n;
        let eig = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let axes: [[f64; 3]; 3] = std::array::from_fn(|i| {
            let v = eig.eigenvectors.column(order[i]);
            [v[0], v[1], v[2]]
        });
        let variances: [f64; 3] = std::array::from_fn(|i| eig.eigenvalues[order[i]].max(0.0));
        if axes.iter().flatten().chain(variances.iter()).any(|v| !v.is_finite()) {
            return Err(ProbabilityError::DegenerateAxis { axis: cfg.principal_axis, difference: 0.0 });
        }
        let samples = colours.len();
        Ok(Self { colours, gamma_lut: g, gamma: cfg.gamma, pca: ColourPca { mean: [mean.x, mean.y, mean.z], axes, variances, samples } })
    }

    /// The map of principal axis `index`: the sample's median colour at 0 (or, when that
    /// is as far along the axis as the reference, `fallback_rgb`), `reference_rgb` at 1.
    fn model(&self, index: usize, reference_rgb: [u8; 3], fallback_rgb: Option<[u8; 3]>) -> Result<ColourModel, ProbabilityError> {
        let mut axis = Vector3::from(self.pca.axes[index]);
        let mut proj: Vec<f64> = self.colours.iter().map(|c| axis.dot(c)).collect();
        let mid = proj.len() / 2;
        proj.select_nth_unstable_by(mid, f64::total_cmp);
        let mut zero = proj[mid];
        let mut one = axis.dot(&gamma_ycbcr(reference_rgb, self.gamma));
        // A median as green as the plant reference (a view full of plants): use the soil reference.
        if let Some(soil) = fallback_rgb
            && (one - zero).abs() < 1e-3
        {
            zero = axis.dot(&gamma_ycbcr(soil, self.gamma));
        }
        if (one - zero).abs() < 1e-3 {
            return Err(ProbabilityError::DegenerateAxis { axis: index, difference: (one - zero).abs() });
        }
        // Orient the sign so that the reference scores high.
        if one < zero {
            axis = -axis;
            one = -one;
            zero = -zero;
        }
        let scale = 255.0 * f64::from(1 << LUT_SHIFT) / (one - zero);
        let mut lut = [[0i32; 256]; 3];
        for (ch, table) in lut.iter_mut().enumerate() {
            for (v, entry) in table.iter_mut().enumerate() {
                let mut val = axis[ch] * self.gamma_lut[v] * scale;
                if ch == 0 {
                    val -= zero * scale;
                }
                *entry = val.round() as i32;
            }
        }
        let mut pca = self.pca.clone();
        pca.axes[index] = [axis.x, axis.y, axis.z];
        Ok(ColourModel { pca, axis: [axis.x, axis.y, axis.z], zero_level: zero, one_level: one, lut })
    }
}

/// Fixed-point scale of the lookup tables.
const LUT_SHIFT: i32 = 8;

impl ColourModel {
    /// Fits the model on a strided sample of `img` restricted to `crop` (x, y, w, h).
    ///
    /// # Errors
    /// [`ProbabilityError::Empty`], [`ProbabilityError::BadConfig`],
    /// [`ProbabilityError::DegenerateAxis`].
    pub fn fit(img: &RgbImage, crop: (u32, u32, u32, u32), cfg: &ProbabilityConfig) -> Result<Self, ProbabilityError> {
        let sample = ColourSample::of(img, crop, cfg)?;
        sample.model(cfg.principal_axis, cfg.plant_reference_rgb, Some(cfg.soil_reference_rgb))
    }

    /// [`ColourModel::fit`] and, from the same sample, the bract-head model: the map of
    /// the remaining principal axis (the third when the plant map is the second),
    /// oriented and scaled so that the image's median colour maps to 0 and
    /// `head_reference_rgb` to 1. A purple-tinted head sits near the soil on the plant
    /// axis (its probability is 0) and apart from it on this one; the toe-end walk reads
    /// it (`HypothesisConfig::toe_end_head_threshold`). `None` for the head when the
    /// reference does not stand apart from the median on that axis.
    ///
    /// # Errors
    /// As [`ColourModel::fit`].
    pub fn fit_with_head(
        img: &RgbImage,
        crop: (u32, u32, u32, u32),
        cfg: &ProbabilityConfig,
    ) -> Result<(Self, Option<Self>), ProbabilityError> {
        let sample = ColourSample::of(img, crop, cfg)?;
        let model = sample.model(cfg.principal_axis, cfg.plant_reference_rgb, Some(cfg.soil_reference_rgb))?;
        let head_axis = if cfg.principal_axis == 2 { 1 } else { 2 };
        Ok((model, sample.model(head_axis, cfg.head_reference_rgb, None).ok()))
    }

    /// Probability (0..=255) of one sRGB pixel.
    #[inline]
    #[must_use]
    pub fn probability_u8(&self, r: u8, g: u8, b: u8) -> u8 {
        let c = ycbcr_u8(r, g, b);
        let acc = self.lut[0][c[0] as usize] + self.lut[1][c[1] as usize] + self.lut[2][c[2] as usize];
        ((acc + (1 << (LUT_SHIFT - 1))) >> LUT_SHIFT).clamp(0, 255) as u8
    }

    /// Maps a run of RGB8 pixels (3 bytes each) into `dst` (one byte each): the same
    /// values as [`ColourModel::probability_u8`], as a conversion pass the compiler
    /// vectorises into the scratch planes `ycc` (3 x the run length) and a lookup pass.
    pub fn map_row(&self, src: &[u8], dst: &mut [u8], ycc: &mut [Vec<u8>; 3]) {
        let n = dst.len().min(src.len() / 3);
        ycbcr_planes(&src[..3 * n], ycc);
        let [yp, cbp, crp] = ycc;
        let (l0, l1, l2) = (&self.lut[0], &self.lut[1], &self.lut[2]);
        for (((o, &y), &cb), &cr) in dst.iter_mut().zip(yp.iter()).zip(cbp.iter()).zip(crp.iter()) {
            let acc = l0[y as usize] + l1[cb as usize] + l2[cr as usize];
            *o = ((acc + (1 << (LUT_SHIFT - 1))) >> LUT_SHIFT).clamp(0, 255) as u8;
        }
    }

    /// Probability in [0, 1] of one sRGB pixel, in floating point (the reference the
    /// lookup tables approximate to within 1/255).
    #[must_use]
    pub fn probability(&self, rgb: [u8; 3], gamma: f64) -> f64 {
        let v = gamma_ycbcr(rgb, gamma);
        ((Vector3::from(self.axis).dot(&v) - self.zero_level) / (self.one_level - self.zero_level)).clamp(0.0, 1.0)
    }

    /// Writes the map of the crop (x, y, w, h) of `img` into `dst` (row-major, w wide).
    ///
    /// # Errors
    /// [`ProbabilityError::BadConfig`] when the crop leaves the image or `dst` has the wrong length.
    pub fn map_crop(&self, img: &RgbImage, crop: (u32, u32, u32, u32), dst: &mut [u8]) -> Result<(), ProbabilityError> {
        let (x0, y0, w, h) = crop;
        if x0.saturating_add(w) > img.width() || y0.saturating_add(h) > img.height() || dst.len() != (w as usize) * (h as usize) {
            return Err(ProbabilityError::BadConfig(format!(
                "crop {crop:?} of a {}x{} image into {} px",
                img.width(),
                img.height(),
                dst.len()
            )));
        }
        let raw = img.as_raw();
        let iw = img.width() as usize;
        for (r, out_row) in dst.chunks_exact_mut(w as usize).enumerate() {
            let start = ((y0 as usize + r) * iw + x0 as usize) * 3;
            let src_row = &raw[start..start + 3 * w as usize];
            for (o, px) in out_row.iter_mut().zip(src_row.chunks_exact(3)) {
                *o = self.probability_u8(px[0], px[1], px[2]);
            }
        }
        Ok(())
    }
}

impl ColourModel {
    /// As [`ColourModel::map_crop`] but only inside per-row column spans `[start, end)`
    /// (crop coordinates; other pixels are left untouched), rows in parallel: the pixels a
    /// ground warp actually samples (see `GroundWarpMap::row_spans`).
    ///
    /// # Errors
    /// [`ProbabilityError::BadConfig`] when the crop leaves the image, `dst` has the wrong
    /// length or there is not one span per crop row.
    pub fn map_crop_spans(
        &self,
        img: &RgbImage,
        crop: (u32, u32, u32, u32),
        spans: &[(u32, u32)],
        dst: &mut [u8],
    ) -> Result<(), ProbabilityError> {
        use rayon::prelude::*;
        let (x0, y0, w, h) = crop;
        if x0.saturating_add(w) > img.width()
            || y0.saturating_add(h) > img.height()
            || dst.len() != (w as usize) * (h as usize)
            || spans.len() != h as usize
        {
            return Err(ProbabilityError::BadConfig(format!(
                "crop {crop:?} of a {}x{} image into {} px with {} spans",
                img.width(),
                img.height(),
                dst.len(),
                spans.len()
            )));
        }
        let raw = img.as_raw();
        let iw = img.width() as usize;
        const ROWS: usize = 32;
        dst.par_chunks_mut(w as usize * ROWS).zip(spans.par_chunks(ROWS)).enumerate().for_each(|(chunk, (rows, spans))| {
            let mut ycc: [Vec<u8>; 3] = Default::default();
            for (k, (out_row, &(s0, s1))) in rows.chunks_mut(w as usize).zip(spans).enumerate() {
                let (s0, s1) = (s0.min(w) as usize, s1.min(w) as usize);
                if s0 >= s1 {
                    continue;
                }
                let start = ((y0 as usize + chunk * ROWS + k) * iw + x0 as usize + s0) * 3;
                self.map_row(&raw[start..start + 3 * (s1 - s0)], &mut out_row[s0..s1], &mut ycc);
            }
        });
        Ok(())
    }
}

/// The probability map of a whole image with its colour model (stage 1 output).
#[derive(Debug, Clone)]
pub struct ProbabilityMap {
    /// p in [0, 1] as u8 = round(255 p), same size as the input.
    pub map: GrayImage,
    /// The colour model (PCA diagnostics, normalisation levels).
    pub model: ColourModel,
}

/// Stage 1 on a whole image: fits the colour PCA and maps every pixel.
///
/// # Errors
/// As [`ColourModel::fit`].
///
/// # Example
/// ```
/// use image::{Rgb, RgbImage};
/// use pipeline::{config::ProbabilityConfig, probability::probability_map};
/// // Soil of two brightnesses (the first principal axis), a green spear (the second).
/// let mut img = RgbImage::from_fn(64, 64, |x, y| {
///     if (x / 3 + y / 3) % 2 == 0 { Rgb([110, 85, 60]) } else { Rgb([55, 43, 30]) }
/// });
/// for y in 20..44 { for x in 28..36 { img.put_pixel(x, y, Rgb([70, 140, 50])); } }
/// let m = probability_map(&img, &ProbabilityConfig::default()).unwrap();
/// assert!(m.map.get_pixel(31, 30).0[0] > 200);
/// assert!(m.map.get_pixel(5, 5).0[0] < 20);
/// ```
pub fn probability_map(img: &RgbImage, cfg: &ProbabilityConfig) -> Result<ProbabilityMap, ProbabilityError> {
    let crop = (0, 0, img.width(), img.height());
    let model = ColourModel::fit(img, crop, cfg)?;
    let mut map = GrayImage::new(img.width(), img.height());
    model.map_crop(img, crop, &mut map)?;
    Ok(ProbabilityMap { map, model })
}
