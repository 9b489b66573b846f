//! The nonlinear scale space (BMVC 2013 §3–4.1).
//!
//! The image L (f32 in [0, 1]) evolves under the Perona–Malik equation
//! dL/dt = div(c(x, y, t) ∇L) (BMVC eq. 1) with the g2 conductivity
//! c = 1 / (1 + |∇L_sigma|² / k²) (eq. 2, OpenCV's default DIFF_PM_G2), where ∇L_sigma is the
//! Scharr gradient of L smoothed with a 5x5 Gaussian of sigma 1 px and k the contrast factor
//! (the 70 % percentile of the gradient histogram of the input, times 0.75 per octave).
//! Level i has scale sigma_i = sigma_0 2^(o + s/S) (eq. 3) and evolution time
//! t_i = sigma_i² / 2 (eq. 4); the time between consecutive levels is covered by one FED
//! cycle ([`super::fed`], eq. 5–6) of explicit steps
//! L^{k+1} = (I + tau_k A(L^k)) L^k (eq. 5), A the 4-neighbour discretisation of
//! div(c ∇·) with conductivities averaged between neighbours and no flux across the border.
//! Each new octave starts from the previous level downsampled 2:1 (2x2 box mean).
//!
//! Per level, first and second derivatives of the level's smoothed image come from Scharr
//! kernels dilated to the level's integer scale sigma_size (taps at -s, 0, +s), as
//! OpenCV's `compute_derivative_kernels`; the detector response is the scale-normalised
//! Hessian determinant L_det = (L_xx L_yy - L_xy²) sigma_size⁴ (eq. 8).
//!
//! As OpenCV, the level's derivatives are taken from its Gaussian-smoothed image *before*
//! the level's own FED cycle (the same image that gives the conductivity), and the base
//! level is the input smoothed with sigma_0 = 1.6 px.

use super::detector::{Candidate, level_maxima};
use super::fed::{TAU_MAX, fed_cycle_for_time};
use rayon::prelude::*;

/// Scale of the base level (px): OpenCV's `soffset`.
pub(crate) const BASE_SIGMA_PX: f32 = 1.6;
/// Integer derivative scale per level = round(sigma_i · 1.5 / 2^o): OpenCV's `derivative_factor`.
pub(crate) const DERIVATIVE_FACTOR: f32 = 1.5;
/// Sigma (px) of the 5x5 Gaussian before the gradients that give k and the conductivity.
const GRADIENT_SIGMA_PX: f32 = 1.0;
/// Percentile of the gradient-magnitude histogram that sets the contrast factor k
/// (BMVC §4.1: "70 % percentile").
const CONTRAST_PERCENTILE: f32 = 0.7;
/// Bins of that histogram (OpenCV's `kcontrast_nbins`).
const CONTRAST_BINS: usize = 300;
/// Contrast factor when the image has no gradient at all (any k gives c = 1 there); OpenCV's
/// 0.03 for Scharr gradients without normalisation, divided by the Scharr gain of 32.
const CONTRAST_FALLBACK: f32 = 0.03 / 32.0;
/// k shrinks by this factor per octave (OpenCV), since downsampling steepens gradients per px.
const CONTRAST_OCTAVE_FACTOR: f32 = 0.75;
/// Octaves stop before a level narrower than this (px) (OpenCV).
const MIN_LEVEL_WIDTH_PX: usize = 80;
/// Octaves stop before a level lower than this (px) (OpenCV).
const MIN_LEVEL_HEIGHT_PX: usize = 40;
/// Half-width of the descriptor's footprint in units of sigma_size: pattern size 10 rotated
/// by any angle, 10 √2. Keypoints are searched at least this far (plus 1 px) from the border.
const DESCRIPTOR_RADIUS_SIGMAS: f32 = 14.142_136;
/// Image rows per rayon task: enough work (≥ 10 µs at the widths used) to amortise the
/// task overhead, few enough to balance two to eight cores on a 40-row level.
const ROWS_PER_TASK: usize = 8;
/// Floats of one band's intermediate rows that stay in a core's L2 cache (192 KiB).
const BAND_FLOATS: usize = 48 * 1024;

/// Output rows per band of a separable filter of width `w`: the band's intermediate rows
/// (plus the kernel's reach, at most 4 px above and below) stay in the L2 cache, and the
/// rows the reach adds are recomputed by fewer bands (16-row bands at 1024 px filtered a
/// derivative's rows 1.5 times, 48-row bands 1.17 times).
fn band_rows(w: usize) -> usize {
    (BAND_FLOATS / w.max(1)).clamp(16, 64)
}
/// Pixels per rayon task in per-pixel maps.
const PIXELS_PER_TASK: usize = 16 * 1024;
/// Centre weight of the Scharr smoothing kernel [1, 10/3, 1] (Weickert & Scharr 2002).
const SCHARR_CENTRE: f32 = 10.0 / 3.0;

/// A row-major f32 image.
#[derive(Debug, Clone, Default)]
pub(crate) struct Plane {
    pub w: usize,
    pub h: usize,
    pub data: Vec<f32>,
}

impl Plane {
    pub(crate) fn new(w: usize, h: usize) -> Self {
        Self { w, h, data: vec![0.0; w * h] }
    }

    /// Gives the plane the size w x h, keeping its allocation; the values are unspecified.
    fn reshape(&mut self, w: usize, h: usize) {
        self.data.resize(w * h, 0.0);
        (self.w, self.h) = (w, h);
    }

    /// Value at a pixel clamped into the image.
    #[inline]
    pub(crate) fn at_clamped(&self, x: isize, y: isize) -> f32 {
        let xc = x.clamp(0, self.w as isize - 1) as usize;
        let yc = y.clamp(0, self.h as isize - 1) as usize;
        self.data[yc * self.w + xc]
    }
}

/// One level of the evolution.
#[derive(Debug, Clone)]
pub(crate) struct Level {
    pub octave: u32,
    /// sigma_i (px of the input image), eq. 3.
    pub sigma_px: f32,
    /// Integer scale of the derivative kernels, in px of this level.
    pub sigma_size: usize,
    /// 2^octave: input px per level px.
    pub ratio: f32,
    /// The evolved image L_t.
    pub lt: Plane,
    /// First derivatives at scale sigma_size (per level px).
    pub lx: Plane,
    pub ly: Plane,
    /// Maxima of the scale-normalised Hessian determinant (eq. 8) on this level, before
    /// the comparison with the neighbouring levels.
    pub candidates: Vec<Candidate>,
}

#[derive(Debug, Clone, Copy)]
enum Border {
    Replicate,
    Reflect101,
}

#[inline]
fn border_index(i: isize, n: usize, border: Border) -> usize {
    let last = n as isize - 1;
    if last <= 0 {
        return 0;
    }
    match border {
        Border::Replicate => i.clamp(0, last) as usize,
        Border::Reflect101 => {
            let mut j = i;
            while j < 0 || j > last {
                j = if j < 0 { -j } else { 2 * last - j };
            }
            j as usize
        }
    }
}

/// Correlation of one row with sparse taps (offset px, weight); `buf` is scratch.
#[inline(always)]
fn filter_row(s: &[f32], taps: &[(isize, f32)], border: Border, buf: &mut Vec<f32>, o: &mut [f32]) {
    let w = s.len();
    let pad = taps.iter().map(|t| t.0.unsigned_abs()).max().unwrap_or(0);
    buf.resize(w + 2 * pad, 0.0);
    buf[pad..pad + w].copy_from_slice(s);
    for i in (0..pad).chain(pad + w..w + 2 * pad) {
        buf[i] = s[border_index(i as isize - pad as isize, w, border)];
    }
    for (t, &(off, wt)) in taps.iter().enumerate() {
        let start = (pad as isize + off) as usize;
        let seg = &buf[start..start + w];
        if t == 0 {
            o.iter_mut().zip(seg).for_each(|(d, v)| *d = wt * v);
        } else {
            o.iter_mut().zip(seg).for_each(|(d, v)| *d += wt * v);
        }
    }
}

/// Separable correlation, rows then columns, into `out`. Bands of [`band_rows`] output rows
/// run in parallel; each filters the rows its band needs into a band-local buffer, so the
/// intermediate image stays in cache instead of going through memory.
fn sep_filter(src: &Plane, row_taps: &[(isize, f32)], col_taps: &[(isize, f32)], border: Border, out: &mut Plane) {
    let (w, h) = (src.w, src.h);
    out.reshape(w, h);
    if w == 0 || h == 0 {
        return;
    }
    let pad = col_taps.iter().map(|t| t.0.unsigned_abs()).max().unwrap_or(0);
    let band = band_rows(w);
    out.data.par_chunks_mut(w * band).enumerate().for_each_init(
        || (Vec::new(), Vec::new()),
        |(rows, buf), (b, o)| {
            let f = Filter { src, row_taps, col_taps, border, pad };
            avx2_or!(filter_band_avx2, filter_band, &f, rows, buf, b * band, o);
        },
    );
}

/// What every band of one [`sep_filter`] shares.
struct Filter<'a> {
    src: &'a Plane,
    row_taps: &'a [(isize, f32)],
    col_taps: &'a [(isize, f32)],
    border: Border,
    /// Reach of the column taps (rows).
    pad: usize,
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn filter_band_avx2(f: &Filter<'_>, rows: &mut Vec<f32>, buf: &mut Vec<f32>, y0: usize, o: &mut [f32]) {
    filter_band(f, rows, buf, y0, o);
}

/// One band of [`sep_filter`]: output rows from `y0` into `o` (compiled for AVX2 when the
/// CPU has it: eight lanes per instruction instead of four; no FMA, so the sums are
/// rounded as in the baseline build).
#[inline(always)]
fn filter_band(f: &Filter<'_>, rows: &mut Vec<f32>, buf: &mut Vec<f32>, y0: usize, o: &mut [f32]) {
    let Filter { src, row_taps, col_taps, border, pad } = *f;
    let (w, h) = (src.w, src.h);
    let y1 = y0 + o.len() / w;
    // Every row a tap of the band reaches, after the border mapping, is in [r0, r1).
    let (r0, r1) = (y0.saturating_sub(pad), (y1 + pad).min(h));
    rows.resize((r1 - r0) * w, 0.0);
    for (r, dst) in (r0..r1).zip(rows.chunks_mut(w)) {
        filter_row(&src.data[r * w..(r + 1) * w], row_taps, border, buf, dst);
    }
    for (y, orow) in (y0..y1).zip(o.chunks_mut(w)) {
        for (t, &(off, wt)) in col_taps.iter().enumerate() {
            let r = border_index(y as isize + off, h, border) - r0;
            let row = &rows[r * w..(r + 1) * w];
            if t == 0 {
                orow.iter_mut().zip(row).for_each(|(d, v)| *d = wt * v);
            } else {
                orow.iter_mut().zip(row).for_each(|(d, v)| *d += wt * v);
            }
        }
    }
}

/// Normalised Gaussian taps of odd size `ksize` (OpenCV `getGaussianKernel`).
fn gaussian_taps(ksize: usize, sigma: f32) -> Vec<(isize, f32)> {
    let half = (ksize / 2) as isize;
    let s2 = 2.0 * f64::from(sigma) * f64::from(sigma);
    let raw: Vec<f64> = (-half..=half).map(|i| (-((i * i) as f64) / s2).exp()).collect();
    let sum: f64 = raw.iter().sum();
    (-half..=half).zip(raw).map(|(i, v)| (i, (v / sum) as f32)).collect()
}

/// OpenCV's kernel size for a Gaussian of `sigma`: ceil(2 (1 + (sigma - 0.8) / 0.3)) made odd.
fn gaussian_ksize(sigma: f32) -> usize {
    let k = (2.0 * (1.0 + (sigma - 0.8) / 0.3)).ceil().max(1.0) as usize;
    k | 1
}

fn gaussian_blur(src: &Plane, ksize: usize, sigma: f32, out: &mut Plane) {
    let taps = gaussian_taps(ksize, sigma);
    sep_filter(src, &taps, &taps, Border::Replicate, out);
}

/// Derivative taps at scale s: (L(x+s) - L(x-s)) / (2s), a derivative per px.
fn derivative_taps(s: usize) -> [(isize, f32); 2] {
    let s = s.max(1);
    let v = 1.0 / (2.0 * s as f32);
    [(-(s as isize), -v), (s as isize, v)]
}

/// Scharr smoothing taps [1, 10/3, 1] / (2 + 10/3) at -s, 0, +s.
fn smoothing_taps(s: usize) -> [(isize, f32); 3] {
    let s = s.max(1) as isize;
    let n = 1.0 / (2.0 + SCHARR_CENTRE);
    [(-s, n), (0, SCHARR_CENTRE * n), (s, n)]
}

/// d/dx at scale s (Scharr dilated to s), reflect-101 borders as OpenCV's sepFilter2D.
fn dx(src: &Plane, s: usize, out: &mut Plane) {
    sep_filter(src, &derivative_taps(s), &smoothing_taps(s), Border::Reflect101, out);
}

/// d/dy at scale s.
fn dy(src: &Plane, s: usize, out: &mut Plane) {
    sep_filter(src, &smoothing_taps(s), &derivative_taps(s), Border::Reflect101, out);
}

/// Reusable intermediate planes.
#[derive(Default)]
struct Scratch {
    a: Plane,
    b: Plane,
    c: Plane,
}

/// Contrast factor k: the `CONTRAST_PERCENTILE` of the histogram of non-zero gradient
/// magnitudes (interior pixels), as OpenCV's `compute_kcontrast`.
fn contrast_factor(lx: &Plane, ly: &Plane) -> f32 {
    let (w, h) = (lx.w, lx.h);
    if w < 3 || h < 3 {
        return CONTRAST_FALLBACK;
    }
    let mut mags = Vec::with_capacity((w - 2) * (h - 2));
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let (gx, gy) = (lx.data[y * w + x], ly.data[y * w + x]);
            mags.push((gx * gx + gy * gy).sqrt());
        }
    }
    let hmax = mags.iter().copied().fold(0.0f32, f32::max);
    if !(hmax > 0.0 && hmax.is_finite()) {
        return CONTRAST_FALLBACK;
    }
    let mut hist = vec![0usize; CONTRAST_BINS];
    let to_bin = (CONTRAST_BINS - 1) as f32 / hmax;
    for m in &mags {
        hist[((m * to_bin) as usize).min(CONTRAST_BINS - 1)] += 1;
    }
    // Bin 0 is flat background and does not count.
    let threshold = ((mags.len() - hist[0]) as f32 * CONTRAST_PERCENTILE) as usize;
    let mut count = 0usize;
    for (k, &n) in hist.iter().enumerate().skip(1) {
        if count >= threshold {
            return hmax * k as f32 / CONTRAST_BINS as f32;
        }
        count += n;
    }
    CONTRAST_FALLBACK
}

/// Perona–Malik g2 conductivity from the Scharr gradient of `smooth` (BMVC eq. 2), in `sc.c`.
fn conductivity_g2(smooth: &Plane, k: f32, sc: &mut Scratch) {
    dx(smooth, 1, &mut sc.a);
    dy(smooth, 1, &mut sc.b);
    let inv_k2 = 1.0 / (k * k);
    sc.c.reshape(smooth.w, smooth.h);
    sc.c.data.par_iter_mut().zip(sc.a.data.par_iter().zip(sc.b.data.par_iter())).with_min_len(PIXELS_PER_TASK).for_each(|(c, (gx, gy))| {
        *c = 1.0 / (1.0 + (gx * gx + gy * gy) * inv_k2);
    });
}

/// One explicit step L + tau · div(c ∇L) (BMVC eq. 5), written into `out`.
fn diffusion_step(lt: &Plane, c: &Plane, tau: f32, out: &mut Plane) {
    let w = lt.w;
    out.data.par_chunks_mut(w).enumerate().with_min_len(ROWS_PER_TASK).for_each(|(y, o)| {
        avx2_or!(diffusion_row_avx2, diffusion_row, lt, c, tau, y, o);
    });
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn diffusion_row_avx2(lt: &Plane, c: &Plane, tau: f32, y: usize, o: &mut [f32]) {
    diffusion_row(lt, c, tau, y, o);
}

/// Row `y` of [`diffusion_step`] (compiled for AVX2 when the CPU has it, without FMA).
#[inline(always)]
fn diffusion_row(lt: &Plane, c: &Plane, tau: f32, y: usize, o: &mut [f32]) {
    let (w, h) = (lt.w, lt.h);
    let half_tau = 0.5 * tau;
    let l = &lt.data[y * w..(y + 1) * w];
    let cc = &c.data[y * w..(y + 1) * w];
    // Horizontal fluxes (no flux across the left/right border).
    if w == 1 {
        o[0] = 0.0;
    } else {
        o[0] = (cc[0] + cc[1]) * (l[1] - l[0]);
        for x in 1..w - 1 {
            o[x] = (cc[x] + cc[x + 1]) * (l[x + 1] - l[x]) + (cc[x] + cc[x - 1]) * (l[x - 1] - l[x]);
        }
        o[w - 1] = (cc[w - 1] + cc[w - 2]) * (l[w - 2] - l[w - 1]);
    }
    // Vertical fluxes.
    for yy in [y.wrapping_sub(1), y + 1] {
        if yy < h {
            let ln = &lt.data[yy * w..(yy + 1) * w];
            let cn = &c.data[yy * w..(yy + 1) * w];
            for x in 0..w {
                o[x] += (cc[x] + cn[x]) * (ln[x] - l[x]);
            }
        }
    }
    for x in 0..w {
        o[x] = l[x] + half_tau * o[x];
    }
}

/// 2:1 downsampling by the mean of each 2x2 block (OpenCV's INTER_AREA for an exact
/// factor 2; with an odd size the last row/column is dropped instead of area-weighted).
fn downsample(src: &Plane) -> Plane {
    let (w, h) = (src.w / 2, src.h / 2);
    let mut out = Plane::new(w, h);
    out.data.par_chunks_mut(w.max(1)).enumerate().with_min_len(ROWS_PER_TASK).for_each(|(y, o)| {
        let r0 = &src.data[2 * y * src.w..];
        let r1 = &src.data[(2 * y + 1) * src.w..];
        for (x, v) in o.iter_mut().enumerate() {
            *v = 0.25 * (r0[2 * x] + r0[2 * x + 1] + r1[2 * x] + r1[2 * x + 1]);
        }
    });
    out
}

/// First derivatives at the level's scale, and the scale-normalised Hessian determinant
/// (eq. 8) in `sc.a`.
fn derivatives(smooth: &Plane, s: usize, sc: &mut Scratch) -> (Plane, Plane) {
    let (mut lx, mut ly) = (Plane::default(), Plane::default());
    dx(smooth, s, &mut lx);
    dy(smooth, s, &mut ly);
    dx(&lx, s, &mut sc.a);
    dy(&lx, s, &mut sc.b);
    dy(&ly, s, &mut sc.c);
    let norm = (s * s * s * s) as f32;
    let (lxy, lyy) = (&sc.b.data, &sc.c.data);
    sc.a.data.par_iter_mut().zip(lyy.par_iter().zip(lxy.par_iter())).with_min_len(PIXELS_PER_TASK).for_each(|(xx, (yy, xy))| {
        *xx = (*xx * yy - xy * xy) * norm;
    });
    (lx, ly)
}

struct LevelSpec {
    octave: u32,
    sigma_px: f32,
    sigma_size: usize,
    time: f32,
    border: usize,
    w: usize,
    h: usize,
}

fn level_specs(w: usize, h: usize, octaves: u32, sublevels: u32) -> Vec<LevelSpec> {
    let mut specs = Vec::new();
    for o in 0..octaves {
        let power = 1usize << o;
        let (lw, lh) = (w / power, h / power);
        if o != 0 && (lw < MIN_LEVEL_WIDTH_PX || lh < MIN_LEVEL_HEIGHT_PX) {
            break;
        }
        for s in 0..sublevels {
            let sigma_px = BASE_SIGMA_PX * 2f32.powf(s as f32 / sublevels as f32 + o as f32);
            let sigma_size = ((sigma_px * DERIVATIVE_FACTOR / power as f32).round_ties_even() as usize).max(1);
            specs.push(LevelSpec {
                octave: o,
                sigma_px,
                sigma_size,
                time: 0.5 * sigma_px * sigma_px,
                border: (DESCRIPTOR_RADIUS_SIGMAS * sigma_size as f32).round_ties_even() as usize + 1,
                w: lw,
                h: lh,
            });
        }
    }
    specs
}

/// Builds the evolution of `img` (f32 in [0, 1]) with `octaves` x `sublevels` levels (fewer
/// octaves when the image gets too small), with each level's response maxima above
/// `threshold`.
pub(crate) fn build(img: &Plane, octaves: u32, sublevels: u32, threshold: f32) -> Vec<Level> {
    let specs = level_specs(img.w, img.h, octaves, sublevels);
    let mut levels: Vec<Level> = Vec::with_capacity(specs.len());
    let mut sc = Scratch::default();
    let mut smooth = Plane::default();
    gaussian_blur(img, 5, GRADIENT_SIGMA_PX, &mut smooth);
    dx(&smooth, 1, &mut sc.a);
    dy(&smooth, 1, &mut sc.b);
    let mut k = contrast_factor(&sc.a, &sc.b);
    let mut scratch = Plane::default();
    for (i, spec) in specs.iter().enumerate() {
        let lt = match levels.last() {
            None => {
                gaussian_blur(img, gaussian_ksize(BASE_SIGMA_PX), BASE_SIGMA_PX, &mut smooth);
                smooth.clone()
            }
            Some(prev) => {
                let mut lt = if spec.octave > prev.octave {
                    k *= CONTRAST_OCTAVE_FACTOR;
                    downsample(&prev.lt)
                } else {
                    prev.lt.clone()
                };
                gaussian_blur(&lt, 5, GRADIENT_SIGMA_PX, &mut smooth);
                conductivity_g2(&smooth, k, &mut sc);
                scratch.reshape(lt.w, lt.h);
                for tau in fed_cycle_for_time(spec.time - specs[i - 1].time, TAU_MAX) {
                    diffusion_step(&lt, &sc.c, tau, &mut scratch);
                    std::mem::swap(&mut lt, &mut scratch);
                }
                lt
            }
        };
        debug_assert_eq!((lt.w, lt.h), (spec.w, spec.h));
        let (lx, ly) = derivatives(&smooth, spec.sigma_size, &mut sc);
        let candidates = level_maxima(&sc.a, spec.border, spec.sigma_size, threshold);
        levels.push(Level {
            octave: spec.octave,
            sigma_px: spec.sigma_px,
            sigma_size: spec.sigma_size,
            ratio: (1u32 << spec.octave) as f32,
            lt,
            lx,
            ly,
            candidates,
        });
    }
    levels
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn ramp(w: usize, h: usize) -> Plane {
        let mut p = Plane::new(w, h);
        for y in 0..h {
            for x in 0..w {
                p.data[y * w + x] = 0.01 * x as f32 + 0.02 * y as f32;
            }
        }
        p
    }

    #[test]
    fn derivatives_of_a_ramp_are_its_slopes_at_every_scale() {
        let p = ramp(40, 30);
        let (mut gx, mut gy) = (Plane::default(), Plane::default());
        for s in 1..5 {
            dx(&p, s, &mut gx);
            dy(&p, s, &mut gy);
            // Away from the border (reflection flips the slope there).
            for y in 6..24 {
                for x in 6..34 {
                    assert!((gx.data[y * 40 + x] - 0.01).abs() < 1e-6);
                    assert!((gy.data[y * 40 + x] - 0.02).abs() < 1e-6);
                }
            }
        }
    }

    #[test]
    fn diffusion_conserves_the_mean_and_leaves_a_constant_image_alone() {
        let mut p = ramp(33, 17);
        p.data[200] = 3.0;
        let c = Plane { w: 33, h: 17, data: (0..33 * 17).map(|i| 0.2 + 0.8 * ((i % 7) as f32 / 7.0)).collect() };
        let mut out = Plane::new(33, 17);
        diffusion_step(&p, &c, 0.25, &mut out);
        let (m0, m1) = (p.data.iter().sum::<f32>(), out.data.iter().sum::<f32>());
        assert!((m0 - m1).abs() < 1e-3, "{m0} {m1}");
        let flat = Plane { w: 33, h: 17, data: vec![0.4; 33 * 17] };
        diffusion_step(&flat, &c, 0.25, &mut out);
        assert!(out.data.iter().all(|v| (v - 0.4).abs() < 1e-7));
    }

    #[test]
    fn opencv_level_layout() {
        let specs = level_specs(1024, 768, 4, 4);
        assert_eq!(specs.len(), 16);
        let sizes: Vec<usize> = specs.iter().take(4).map(|s| s.sigma_size).collect();
        assert_eq!(sizes, [2, 3, 3, 4]);
        let borders: Vec<usize> = specs.iter().take(4).map(|s| s.border).collect();
        assert_eq!(borders, [29, 43, 43, 58]);
        assert_eq!((specs[15].w, specs[15].h), (128, 96));
        // A 300x200 image has no room for a third octave of width >= 80.
        assert_eq!(level_specs(300, 200, 4, 4).len(), 8);
    }
}
