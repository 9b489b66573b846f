//! Stage 2, ground projection (thesis §4.1.2.2, Algorithm 2 lines 9–12).
//!
//! Each camera's probability map is backward-warped onto a metric grid on the ground
//! plane (1 px = 1 mm by default) through H_i = [p1 p2 p4]. The grid is viewed from
//! above: column index grows towards -y (to the right of travel), row index grows
//! towards -x (behind), so travel is "up" in the image and the rig's motion makes
//! ground content move down the image.
//!
//! Two implementations: [`project_to_ground`] uses imageproc's `warp_into` with the
//! homography (pinhole only; the reference), and [`GroundWarpMap`] precomputes, once per
//! calibration, the source pixel and bilinear weights of every grid cell (including
//! lens distortion) so that a timestep only gathers. Deliberate difference from the
//! thesis: only the region of interest is warped, not the whole ground plane.

use crate::calib::Camera;
use crate::config::GroundConfig;
use image::{GrayImage, Luma};
use imageproc::geometric_transformations::{Border, Interpolation, Projection};
use nalgebra::{Matrix3, Vector2};

/// Ground projection errors.
#[derive(Debug, thiserror::Error)]
pub enum GroundError {
    /// The region of interest is empty, inverted, too large or not finite.
    #[error("invalid ground region: {0}")]
    BadRegion(String),
    /// The homography is singular.
    #[error("camera {camera}: ground homography is singular")]
    SingularHomography {
        /// Camera name.
        camera: String,
    },
    /// The camera sees too little of the region of interest.
    #[error("camera {camera}: only {fraction_pct:.1} % of the ground region is in view")]
    RegionNotInView {
        /// Camera name.
        camera: String,
        /// Visible share of grid cells.
        fraction_pct: f64,
    },
    /// Image of the wrong size for this camera.
    #[error("camera {camera}: image is {got_w}x{got_h}, calibration says {want_w}x{want_h}")]
    ImageSize {
        /// Camera name.
        camera: String,
        /// Given width.
        got_w: u32,
        /// Given height.
        got_h: u32,
        /// Calibrated width.
        want_w: u32,
        /// Calibrated height.
        want_h: u32,
    },
}

/// Share of the region a camera must see; below it the calibration is unusable.
const MIN_VISIBLE_FRACTION: f64 = 0.5;

/// The metric ground grid of a region of interest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundGrid {
    /// Far edge along travel (m).
    pub x_max_m: f64,
    /// Left edge (m).
    pub y_max_m: f64,
    /// Metres per pixel.
    pub m_per_px: f64,
    /// Columns (across the bed).
    pub width_px: u32,
    /// Rows (along travel).
    pub height_px: u32,
}

impl GroundGrid {
    /// Builds the grid of a region.
    ///
    /// # Errors
    /// [`GroundError::BadRegion`] when the region is empty, inverted, not finite, or
    /// larger than 16 k px a side.
    pub fn new(cfg: &GroundConfig) -> Result<Self, GroundError> {
        Self::from_bounds(cfg.x_min_m, cfg.x_max_m, cfg.y_min_m, cfg.y_max_m, cfg.m_per_px)
    }

    /// Builds a grid from explicit bounds.
    ///
    /// # Errors
    /// See [`GroundGrid::new`].
    pub fn from_bounds(x_min_m: f64, x_max_m: f64, y_min_m: f64, y_max_m: f64, m_per_px: f64) -> Result<Self, GroundError> {
        let vals = [x_min_m, x_max_m, y_min_m, y_max_m, m_per_px];
        if vals.iter().any(|v| !v.is_finite()) || m_per_px <= 0.0 || x_max_m <= x_min_m || y_max_m <= y_min_m {
            return Err(GroundError::BadRegion(format!("x [{x_min_m}, {x_max_m}] m, y [{y_min_m}, {y_max_m}] m, {m_per_px} m/px")));
        }
        let w = ((y_max_m - y_min_m) / m_per_px).round();
        let h = ((x_max_m - x_min_m) / m_per_px).round();
        if !(1.0..=16384.0).contains(&w) || !(1.0..=16384.0).contains(&h) {
            return Err(GroundError::BadRegion(format!("grid of {w}x{h} px")));
        }
        Ok(Self { x_max_m, y_max_m, m_per_px, width_px: w as u32, height_px: h as u32 })
    }

    /// Near edge along travel (m).
    #[must_use]
    pub fn x_min_m(&self) -> f64 {
        self.x_max_m - f64::from(self.height_px) * self.m_per_px
    }

    /// Right edge (m).
    #[must_use]
    pub fn y_min_m(&self) -> f64 {
        self.y_max_m - f64::from(self.width_px) * self.m_per_px
    }

    /// Ground point (m) of continuous pixel coordinates (col, row); pixel centres at +0.5.
    #[must_use]
    pub fn ground_from_pixel(&self, col: f64, row: f64) -> Vector2<f64> {
        Vector2::new(self.x_max_m - row * self.m_per_px, self.y_max_m - col * self.m_per_px)
    }

    /// Continuous pixel coordinates (col, row) of a ground point.
    #[must_use]
    pub fn pixel_from_ground(&self, p: &Vector2<f64>) -> (f64, f64) {
        ((self.y_max_m - p.y) / self.m_per_px, (self.x_max_m - p.x) / self.m_per_px)
    }

    /// Whether a ground point lies in the region.
    #[must_use]
    pub fn contains(&self, p: &Vector2<f64>) -> bool {
        p.x >= self.x_min_m() && p.x <= self.x_max_m && p.y >= self.y_min_m() && p.y <= self.y_max_m
    }

    /// The affine map from pixel coordinates (col, row, 1), taken at pixel centres, to
    /// ground (x, y, 1).
    #[must_use]
    pub fn ground_from_pixel_matrix(&self) -> Matrix3<f64> {
        let r = self.m_per_px;
        Matrix3::new(0.0, -r, self.x_max_m - 0.5 * r, -r, 0.0, self.y_max_m - 0.5 * r, 0.0, 0.0, 1.0)
    }
}

/// Warps a probability map onto the ground grid with imageproc's homography warp
/// (bilinear, 0 outside the image). Pinhole only: distortion is ignored here.
///
/// # Errors
/// [`GroundError::SingularHomography`] when H is singular, [`GroundError::ImageSize`].
pub fn project_to_ground(map: &GrayImage, camera: &Camera, grid: &GroundGrid) -> Result<GrayImage, GroundError> {
    check_size(camera, map.width(), map.height())?;
    // pixel_of_cell = H * ground_from_pixel; imageproc wants the map input -> output.
    let image_from_cell = camera.ground_homography() * grid.ground_from_pixel_matrix();
    let cell_from_image = image_from_cell.try_inverse().ok_or_else(|| GroundError::SingularHomography { camera: camera.name.clone() })?;
    let scale = cell_from_image[(2, 2)];
    if scale.abs() < 1e-15 {
        return Err(GroundError::SingularHomography { camera: camera.name.clone() });
    }
    let m: [f32; 9] = std::array::from_fn(|i| (cell_from_image[(i / 3, i % 3)] / scale) as f32);
    let proj = Projection::from_matrix(m).ok_or_else(|| GroundError::SingularHomography { camera: camera.name.clone() })?;
    let mut out = GrayImage::new(grid.width_px, grid.height_px);
    imageproc::geometric_transformations::warp_into(map, proj, Interpolation::Bilinear, Border::Constant(Luma([0])), &mut out);
    Ok(out)
}

fn check_size(camera: &Camera, w: u32, h: u32) -> Result<(), GroundError> {
    if w != camera.width || h != camera.height {
        return Err(GroundError::ImageSize {
            camera: camera.name.clone(),
            got_w: w,
            got_h: h,
            want_w: camera.width,
            want_h: camera.height,
        });
    }
    Ok(())
}

/// The RGB8 warps' buffers, as [`GroundWarpMap::cell_chunks`] names them.
const RGB: (&str, usize) = ("rgb warp buffers", 3);

/// Marker of a grid cell the camera does not see.
const OUTSIDE: u32 = u32::MAX;

/// The fixed-point bilinear blend of a 2x2 neighbourhood `[top-left, top-right,
/// bottom-left, bottom-right]` with weights `(wx, wy)` in 1/256 (towards the right and
/// the bottom), rounded to nearest: the one kernel of every gather of [`GroundWarpMap`].
/// For samples of at most 255 the result is at most 255.
#[inline]
fn bilinear(quad: [u32; 4], w: [u8; 2]) -> u32 {
    let (wx, wy) = (u32::from(w[0]), u32::from(w[1]));
    let top = quad[0] * (256 - wx) + quad[1] * wx;
    let bot = quad[2] * (256 - wx) + quad[3] * wx;
    (top * (256 - wy) + bot * wy + (1 << 15)) >> 16
}

/// A precomputed backward warp of one camera onto a ground grid: for every cell the
/// top-left source pixel (inside a crop rectangle) and 8-bit bilinear weights.
#[derive(Debug, Clone)]
pub struct GroundWarpMap {
    /// The grid warped onto.
    pub grid: GroundGrid,
    /// The crop of the camera image the cells sample: (x0, y0, width, height) px.
    pub crop: (u32, u32, u32, u32),
    /// Per cell: index into the crop of the top-left source pixel, or `u32::MAX`.
    index: Vec<u32>,
    /// Per cell: (wx, wy) bilinear weights in 1/256.
    weights: Vec<[u8; 2]>,
    /// Share of cells the camera sees.
    pub visible_fraction: f64,
    /// Per crop row: the half-open column span [start, end) the cells sample (empty
    /// when start >= end). Pixels outside it need no probability.
    pub row_spans: Vec<(u32, u32)>,
}

impl GroundWarpMap {
    /// Precomputes the warp of `camera` onto `grid` (distortion included).
    ///
    /// # Errors
    /// [`GroundError::RegionNotInView`] when the camera sees less than half the grid.
    pub fn new(camera: &Camera, grid: &GroundGrid) -> Result<Self, GroundError> {
        Self::build(camera, grid, false)
    }

    /// As [`GroundWarpMap::new`] with the crop set to the whole image, so that indices
    /// address the camera image directly (for [`GroundWarpMap::warp_with`] on RGB).
    ///
    /// # Errors
    /// As [`GroundWarpMap::new`].
    pub fn new_full_image(camera: &Camera, grid: &GroundGrid) -> Result<Self, GroundError> {
        Self::build(camera, grid, true)
    }

    fn build(camera: &Camera, grid: &GroundGrid, full_image: bool) -> Result<Self, GroundError> {
        let (gw, gh) = (grid.width_px as usize, grid.height_px as usize);
        let mut src = vec![(f64::NAN, f64::NAN); gw * gh];
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0u32, 0u32);
        let (wmax, hmax) = (f64::from(camera.width) - 1.0, f64::from(camera.height) - 1.0);
        for row in 0..gh {
            for col in 0..gw {
                let g = grid.ground_from_pixel(col as f64 + 0.5, row as f64 + 0.5);
                if let Some(p) = camera.project_ground(g.x, g.y) {
                    // Bilinear needs the 2x2 neighbourhood inside the image.
                    if p.x >= 0.0 && p.y >= 0.0 && p.x < wmax && p.y < hmax {
                        src[row * gw + col] = (p.x, p.y);
                        let (ix, iy) = (p.x.floor() as u32, p.y.floor() as u32);
                        x0 = x0.min(ix);
                        y0 = y0.min(iy);
                        x1 = x1.max(ix + 1);
                        y1 = y1.max(iy + 1);
                    }
                }
            }
        }
        let visible = src.iter().filter(|p| p.0.is_finite()).count();
        let visible_fraction = visible as f64 / (gw * gh) as f64;
        if visible_fraction < MIN_VISIBLE_FRACTION {
            return Err(GroundError::RegionNotInView { camera: camera.name.clone(), fraction_pct: 100.0 * visible_fraction });
        }
        let crop = if full_image { (0, 0, camera.width, camera.height) } else { (x0, y0, x1 - x0 + 1, y1 - y0 + 1) };
        let (x0, y0) = (crop.0, crop.1);
        let cw = crop.2;
        let mut row_spans = vec![(u32::MAX, 0u32); crop.3 as usize];
        let mut index = vec![OUTSIDE; gw * gh];
        let mut weights = vec![[0u8; 2]; gw * gh];
        for (i, &(px, py)) in src.iter().enumerate() {
            if px.is_finite() {
                let (fx, fy) = (px.floor(), py.floor());
                let (ix, iy) = (fx as u32 - x0, fy as u32 - y0);
                index[i] = iy * cw + ix;
                for r in [iy as usize, iy as usize + 1] {
                    if let Some(span) = row_spans.get_mut(r) {
                        span.0 = span.0.min(ix);
                        span.1 = span.1.max(ix + 2);
                    }
                }
                // Weights rounded to 1/256; 255 at most so that the 4 weights stay in u8 arithmetic.
                weights[i] = [((px - fx) * 256.0).round().min(255.0) as u8, ((py - fy) * 256.0).round().min(255.0) as u8];
            }
        }
        Ok(Self { grid: *grid, crop, index, weights, visible_fraction, row_spans })
    }

    /// Whether a cell is seen by the camera.
    #[must_use]
    pub fn sees(&self, col: u32, row: u32) -> bool {
        self.index.get((row * self.grid.width_px + col) as usize).is_some_and(|&i| i != OUTSIDE)
    }

    /// The bilinear blend at cell (col, row) of an RGB8 image (`raw`, row-major, 3 bytes
    /// a pixel, `image_width` px wide) that holds the map's crop: the colour
    /// [`GroundWarpMap::warp_rgb_with`] gives the cell when the map's crop is the whole
    /// image. `None` for a cell the camera does not see, outside the grid, or whose
    /// pixels `raw` does not hold.
    #[must_use]
    pub fn rgb_at_cell(&self, raw: &[u8], image_width: u32, col: u32, row: u32) -> Option<[u8; 3]> {
        if col >= self.grid.width_px || row >= self.grid.height_px {
            return None;
        }
        let cell = row as usize * self.grid.width_px as usize + col as usize;
        let i = *self.index.get(cell)?;
        if i == OUTSIDE {
            return None;
        }
        let cw = self.crop.2 as usize;
        let (cx, cy) = (i as usize % cw.max(1), i as usize / cw.max(1));
        let iw = image_width as usize;
        let top = 3 * ((self.crop.1 as usize + cy) * iw + self.crop.0 as usize + cx);
        let bot = top + 3 * iw;
        let (p0, p1) = (raw.get(top..top + 6)?, raw.get(bot..bot + 6)?);
        let w = self.weights[cell];
        let mut rgb = [0u8; 3];
        for (c, v) in rgb.iter_mut().enumerate() {
            *v = bilinear([p0[c], p0[3 + c], p1[c], p1[3 + c]].map(u32::from), w).min(255) as u8;
        }
        Some(rgb)
    }

    /// Gathers a single-channel crop (row-major, `crop.2` wide) into the grid with
    /// bilinear interpolation; unseen cells get 0. Rows run in parallel.
    ///
    /// # Errors
    /// [`GroundError::BadRegion`] when `src` is smaller than the crop or `dst` is not the grid's size.
    pub fn warp_into(&self, src: &[u8], dst: &mut [u8]) -> Result<(), GroundError> {
        let cw = self.crop.2 as usize;
        self.cell_chunks(("warp buffers", 1), src.len(), dst, 64, |idx, wts, out| gather_cells(Source::Gray(src), cw, idx, wts, out))
    }

    /// Gathers with a caller-supplied sampler: `sample(i)` returns the value (0..=255) at
    /// crop index `i`; the result is the bilinear blend of the 2x2 neighbourhood.
    pub fn warp_with<F: Fn(usize) -> u32 + Sync>(&self, sample: F, dst: &mut [u8]) {
        let cw = self.crop.2 as usize;
        for ((d, &i), w) in dst.iter_mut().zip(&self.index).zip(&self.weights) {
            if i == OUTSIDE {
                *d = 0;
                continue;
            }
            let i = i as usize;
            let quad = [sample(i), sample(i + 1), sample(i + cw), sample(i + cw + 1)];
            *d = bilinear(quad, *w).min(255) as u8;
        }
    }

    /// Bilinearly interpolates an RGB8 image (row-major, 3 bytes a pixel, `crop.2` wide:
    /// build the map with [`GroundWarpMap::new_full_image`]) at every cell and writes
    /// `colour(rgb)` into `dst`; unseen cells get 0. Rows run in parallel.
    ///
    /// This fuses stages 1 and 2 for per-pixel maps: the probability of the interpolated
    /// colour instead of the interpolation of probabilities (they differ only by the
    /// gamma's curvature between neighbouring pixels).
    ///
    /// # Errors
    /// [`GroundError::BadRegion`] when `raw` is smaller than the crop or `dst` is not the grid's size.
    pub fn warp_rgb_with<F: Fn([u8; 3]) -> u8 + Sync>(&self, raw: &[u8], colour: F, dst: &mut [u8]) -> Result<(), GroundError> {
        let cw = self.crop.2 as usize;
        self.cell_chunks(RGB, raw.len(), dst, 32, |idx, wts, out| rgb_cells_scalar(raw, cw, idx, wts, out, &colour))
    }

    /// [`GroundWarpMap::warp_rgb_with`] with [`luma_u8`], the same bytes: the flow's
    /// luminance image, with AVX2 gathers when the CPU has them.
    ///
    /// # Errors
    /// As [`GroundWarpMap::warp_rgb_with`].
    pub fn warp_luma(&self, raw: &[u8], dst: &mut [u8]) -> Result<(), GroundError> {
        let cw = self.crop.2 as usize;
        self.cell_chunks(RGB, raw.len(), dst, 32, |idx, wts, out| gather_cells(Source::Luma(raw), cw, idx, wts, out))
    }

    /// Checks a source of `src_len` bytes against the crop's size (`kind`: the buffers'
    /// name in the error, bytes a pixel) and a destination of the grid's, then runs
    /// `cells(index, weights, out)` on bands of `rows_per_chunk` grid rows in parallel.
    fn cell_chunks<F: Fn(&[u32], &[[u8; 2]], &mut [u8]) + Sync>(
        &self,
        kind: (&str, usize),
        src_len: usize,
        dst: &mut [u8],
        rows_per_chunk: usize,
        cells: F,
    ) -> Result<(), GroundError> {
        use rayon::prelude::*;
        let (name, bytes_per_px) = kind;
        let need = bytes_per_px * self.crop.2 as usize * self.crop.3 as usize;
        if src_len < need || dst.len() != self.index.len() {
            return Err(GroundError::BadRegion(format!(
                "{name}: src {src_len} (need {need}), dst {} (need {})",
                dst.len(),
                self.index.len()
            )));
        }
        let gw = self.grid.width_px as usize;
        dst.par_chunks_mut(gw * rows_per_chunk).enumerate().for_each(|(chunk, out)| {
            let start = chunk * gw * rows_per_chunk;
            cells(&self.index[start..start + out.len()], &self.weights[start..start + out.len()], out);
        });
        Ok(())
    }
}

/// 8-bit luma (BT.601, weights 77/150/29 in 1/256) of an sRGB pixel.
#[inline]
#[must_use]
pub fn luma_u8(c: [u8; 3]) -> u8 {
    ((77 * u32::from(c[0]) + 150 * u32::from(c[1]) + 29 * u32::from(c[2]) + 128) >> 8) as u8
}

/// What a run of cells samples: a single-channel crop (the blend of its 2x2
/// neighbourhood) or an RGB8 image (the luma of the blended colour).
#[derive(Clone, Copy)]
enum Source<'a> {
    Gray(&'a [u8]),
    Luma(&'a [u8]),
}

/// The gather of [`GroundWarpMap::warp_into`] or [`GroundWarpMap::warp_luma`] for a run
/// of cells: `idx` and `wts` the cells' source index (into the `cw`-wide source) and
/// weights, `out` their values. With AVX2, [`simd`] takes the leading cells it can.
fn gather_cells(src: Source<'_>, cw: usize, idx: &[u32], wts: &[[u8; 2]], out: &mut [u8]) {
    #[allow(unused_mut)]
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        #[allow(unsafe_code)]
        // SAFETY: the CPU supports AVX2 (checked just above).
        let gathered = unsafe {
            match src {
                Source::Gray(s) => simd::warp_cells(s, cw, idx, wts, out),
                Source::Luma(raw) => simd::warp_luma_cells(raw, cw, idx, wts, out),
            }
        };
        done = gathered;
    }
    let (idx, wts, out) = (&idx[done..], &wts[done..], &mut out[done..]);
    match src {
        Source::Gray(s) => gray_cells_scalar(s, cw, idx, wts, out),
        Source::Luma(raw) => rgb_cells_scalar(raw, cw, idx, wts, out, &luma_u8),
    }
}

/// [`GroundWarpMap::warp_into`]'s cells one at a time.
fn gray_cells_scalar(src: &[u8], cw: usize, idx: &[u32], wts: &[[u8; 2]], out: &mut [u8]) {
    for ((d, &i), w) in out.iter_mut().zip(idx).zip(wts) {
        if i == OUTSIDE {
            *d = 0;
            continue;
        }
        let i = i as usize;
        let (Some(top_row), Some(bot_row)) = (src.get(i..i + 2), src.get(i + cw..i + cw + 2)) else {
            *d = 0;
            continue;
        };
        let quad = [top_row[0], top_row[1], bot_row[0], bot_row[1]].map(u32::from);
        *d = bilinear(quad, *w) as u8;
    }
}

/// [`GroundWarpMap::warp_rgb_with`]'s cells one at a time: `colour` of the blended RGB.
fn rgb_cells_scalar<F: Fn([u8; 3]) -> u8>(raw: &[u8], cw: usize, idx: &[u32], wts: &[[u8; 2]], out: &mut [u8], colour: &F) {
    for ((d, &i), w) in out.iter_mut().zip(idx).zip(wts) {
        if i == OUTSIDE {
            *d = 0;
            continue;
        }
        let i = 3 * i as usize;
        let j = i + 3 * cw;
        // Fixed-length windows: the compiler drops the per-channel bounds checks.
        let (Some(p0), Some(p1)) = (raw.get(i..i + 6), raw.get(j..j + 6)) else {
            *d = 0;
            continue;
        };
        let mut rgb = [0u8; 3];
        for (c, v) in rgb.iter_mut().enumerate() {
            let quad = [p0[c], p0[3 + c], p1[c], p1[3 + c]].map(u32::from);
            *v = bilinear(quad, *w).min(255) as u8;
        }
        *d = colour(rgb);
    }
}

/// The gathers with AVX2, eight cells at a time: the four (for RGB, eight) source bytes
/// of each cell are fetched with `vpgatherdd` and blended in 32-bit lanes with the same
/// integer arithmetic as [`bilinear`], so the bytes equal the scalar loops' (checked in
/// `tests/ground_projection.rs`). Scalar, each cell costs about a dozen dependent loads
/// and multiplies; this is what dominated stage 2 (docs/performance.md).
///
/// A gather reads 4 bytes from each address, up to 2 (RGB: 1) past the ones the blend
/// uses; a group of eight whose cells are not all either unseen or far enough from the
/// end of the source for that is left to the scalar loop, as is the run's last partial
/// group: each function returns how many cells it wrote.
#[cfg(target_arch = "x86_64")]
mod simd {
    use super::OUTSIDE;
    use std::arch::x86_64::{
        __m128i, __m256i, _mm_loadu_si128, _mm_packus_epi16, _mm_setr_epi8, _mm_shuffle_epi8, _mm_storel_epi64, _mm256_add_epi32,
        _mm256_and_si256, _mm256_castsi256_si128, _mm256_cmpeq_epi32, _mm256_cvtepu8_epi32, _mm256_loadu_si256,
        _mm256_mask_i32gather_epi32, _mm256_min_epu32, _mm256_movemask_epi8, _mm256_mullo_epi32, _mm256_or_si256, _mm256_packus_epi32,
        _mm256_permute4x64_epi64, _mm256_set1_epi32, _mm256_setzero_si256, _mm256_srli_epi32, _mm256_sub_epi32,
    };

    /// The 8 cells' indices, and the lanes to gather: `None` when a lane is seen but too
    /// close to the source's end (`limit` the largest index a gather may start from).
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    fn lanes(idx: &[u32; 8], limit: u32) -> Option<(__m256i, __m256i)> {
        // SAFETY: an 8-element u32 array is 32 readable bytes; the load is unaligned.
        let v = unsafe { _mm256_loadu_si256(idx.as_ptr().cast::<__m256i>()) };
        let in_range = _mm256_cmpeq_epi32(_mm256_min_epu32(v, _mm256_set1_epi32(limit as i32)), v);
        let unseen = _mm256_cmpeq_epi32(v, _mm256_set1_epi32(OUTSIDE as i32));
        (_mm256_movemask_epi8(_mm256_or_si256(in_range, unseen)) == -1).then_some((v, in_range))
    }

    /// The 8 cells' weights (wx, wy) in 1/256 as 32-bit lanes.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    fn weights(wts: &[[u8; 2]; 8]) -> (__m256i, __m256i) {
        // SAFETY: eight 2-byte arrays are 16 readable bytes; the load is unaligned.
        let w = unsafe { _mm_loadu_si128(wts.as_ptr().cast::<__m128i>()) };
        let wx = _mm_shuffle_epi8(w, _mm_setr_epi8(0, 2, 4, 6, 8, 10, 12, 14, -1, -1, -1, -1, -1, -1, -1, -1));
        let wy = _mm_shuffle_epi8(w, _mm_setr_epi8(1, 3, 5, 7, 9, 11, 13, 15, -1, -1, -1, -1, -1, -1, -1, -1));
        (_mm256_cvtepu8_epi32(wx), _mm256_cvtepu8_epi32(wy))
    }

    /// [`super::bilinear`] in 32-bit lanes: samples top-left, top-right, bottom-left,
    /// bottom-right and the weights.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn blend(q: [__m256i; 4], wx: __m256i, wy: __m256i) -> __m256i {
        let k256 = _mm256_set1_epi32(256);
        let (ax, ay) = (_mm256_sub_epi32(k256, wx), _mm256_sub_epi32(k256, wy));
        let top = _mm256_add_epi32(_mm256_mullo_epi32(q[0], ax), _mm256_mullo_epi32(q[1], wx));
        let bot = _mm256_add_epi32(_mm256_mullo_epi32(q[2], ax), _mm256_mullo_epi32(q[3], wx));
        let sum = _mm256_add_epi32(_mm256_add_epi32(_mm256_mullo_epi32(top, ay), _mm256_mullo_epi32(bot, wy)), _mm256_set1_epi32(1 << 15));
        _mm256_srli_epi32::<16>(sum)
    }

    /// Byte `k` of each 32-bit lane.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn byte<const SHIFT: i32>(v: __m256i) -> __m256i {
        _mm256_and_si256(_mm256_srli_epi32::<SHIFT>(v), _mm256_set1_epi32(0xFF))
    }

    /// Eight lanes of 0..=255 into eight bytes of `out`.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    fn store8(v: __m256i, out: &mut [u8; 8]) {
        // Per 128-bit lane [v0-3, 0 | v4-7, 0] as u16; the quarters reordered to
        // [v0-3, v4-7, 0, 0]; then to bytes.
        let p16 = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packus_epi32(v, _mm256_setzero_si256()));
        let p8 = _mm_packus_epi16(_mm256_castsi256_si128(p16), _mm256_castsi256_si128(p16));
        // SAFETY: an 8-byte array is 8 writable bytes; the store is unaligned.
        unsafe { _mm_storel_epi64(out.as_mut_ptr().cast::<__m128i>(), p8) };
    }

    /// Runs `cell_values(indices, gather mask, weights)` on the leading groups of eight
    /// cells whose lanes [`lanes`] accepts and stores its eight values (0..=255 each);
    /// returns how many cells were written.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn groups<F: FnMut(__m256i, __m256i, (__m256i, __m256i)) -> __m256i>(
        idx: &[u32],
        wts: &[[u8; 2]],
        out: &mut [u8],
        limit: u32,
        mut cell_values: F,
    ) -> usize {
        let mut done = 0;
        for ((i8s, w8s), o8s) in idx.chunks_exact(8).zip(wts.chunks_exact(8)).zip(out.chunks_exact_mut(8)) {
            let (Ok(i8s), Ok(w8s), Ok(o8s)) = (<&[u32; 8]>::try_from(i8s), <&[[u8; 2]; 8]>::try_from(w8s), <&mut [u8; 8]>::try_from(o8s))
            else {
                break;
            };
            let Some((v, mask)) = lanes(i8s, limit) else { break };
            store8(cell_values(v, mask, weights(w8s)), o8s);
            done += 8;
        }
        done
    }

    /// Gathers the 32-bit words at byte offsets `offset` + `v` of `base` in the lanes of
    /// `mask` (0 elsewhere).
    ///
    /// # Safety
    /// Every masked lane's 4 bytes from `offset` + its index lie inside `base`.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    unsafe fn gather(base: &[u8], offset: usize, v: __m256i, mask: __m256i) -> __m256i {
        // SAFETY: the caller's; masked-off lanes are not read.
        unsafe { _mm256_mask_i32gather_epi32::<1>(_mm256_setzero_si256(), base.as_ptr().add(offset).cast::<i32>(), v, mask) }
    }

    /// [`super::gray_cells_scalar`] on the leading groups of eight cells that can be
    /// gathered; returns how many cells were written.
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    pub(super) fn warp_cells(src: &[u8], cw: usize, idx: &[u32], wts: &[[u8; 2]], out: &mut [u8]) -> usize {
        // A gather from i + cw reads bytes up to i + cw + 3.
        let Some(limit) = src.len().checked_sub(cw + 4).map(|l| l.min(OUTSIDE as usize - 1) as u32) else { return 0 };
        if src.len() > i32::MAX as usize {
            return 0;
        }
        groups(idx, wts, out, limit, |v, mask, (wx, wy)| {
            // SAFETY: the masked lanes' indices are at most `limit`, so their 4 bytes
            // from i and from i + cw lie inside `src`.
            let (top, bot) = unsafe { (gather(src, 0, v, mask), gather(src, cw, v, mask)) };
            blend([byte::<0>(top), byte::<8>(top), byte::<0>(bot), byte::<8>(bot)], wx, wy)
        })
    }

    /// [`super::rgb_cells_scalar`] with [`super::luma_u8`] on the leading groups of
    /// eight cells that can be gathered; returns how many cells were written.
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    pub(super) fn warp_luma_cells(raw: &[u8], cw: usize, idx: &[u32], wts: &[[u8; 2]], out: &mut [u8]) -> usize {
        // Pixel i's neighbourhood starts at byte 3 i; the gathers read from 3 i, 3 i + 3,
        // 3 (i + cw) and 3 (i + cw) + 3, up to byte 3 (i + cw) + 6.
        let Some(limit) = raw.len().checked_sub(3 * cw + 7).map(|l| (l / 3).min(OUTSIDE as usize - 1) as u32) else { return 0 };
        if raw.len() > i32::MAX as usize {
            return 0;
        }
        let k3 = _mm256_set1_epi32(3);
        groups(idx, wts, out, limit, |v, mask, (wx, wy)| {
            let v3 = _mm256_mullo_epi32(v, k3);
            let row = 3 * cw;
            // SAFETY: the masked lanes' indices are at most `limit`, so the 4 bytes from
            // each of the four offsets lie inside `raw`.
            let (tl, tr, bl, br) =
                unsafe { (gather(raw, 0, v3, mask), gather(raw, 3, v3, mask), gather(raw, row, v3, mask), gather(raw, row + 3, v3, mask)) };
            let r = blend([byte::<0>(tl), byte::<0>(tr), byte::<0>(bl), byte::<0>(br)], wx, wy);
            let g = blend([byte::<8>(tl), byte::<8>(tr), byte::<8>(bl), byte::<8>(br)], wx, wy);
            let b = blend([byte::<16>(tl), byte::<16>(tr), byte::<16>(bl), byte::<16>(br)], wx, wy);
            // luma_u8: (77 r + 150 g + 29 b + 128) >> 8 (each channel is at most 255).
            let y = _mm256_add_epi32(
                _mm256_add_epi32(_mm256_mullo_epi32(r, _mm256_set1_epi32(77)), _mm256_mullo_epi32(g, _mm256_set1_epi32(150))),
                _mm256_add_epi32(_mm256_mullo_epi32(b, _mm256_set1_epi32(29)), _mm256_set1_epi32(128)),
            );
            _mm256_srli_epi32::<8>(y)
        })
    }
}
