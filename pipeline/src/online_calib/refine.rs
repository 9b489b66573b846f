//! Photometric refinement of the observations of ground tracks: AKAZE positions carry
//! about half a pixel of error on these images, more than the adjustment's figures allow.
//! For a track on the ground plane, the patch around its first observation is mapped into
//! each other view through the plane (ray of each patch pixel met with the fitted ground,
//! projected with that view's pose, K and distortion) and aligned there by Gauss–Newton on
//! a 2D shift with an affine intensity model (gain and offset: the LEDs light each view
//! differently). The refined observation is where the first observation's point lands.
//!
//! Hand-written: the warp is the plane-induced map of the current poses, which no
//! template-tracking crate takes (imageproc has no sub-pixel alignment).

use image::GrayImage;
use nalgebra::{Matrix4, Point2, Vector2, Vector3, Vector4};
use rayon::prelude::*;

use super::geometry::CamFromWorld;
use super::tracks::Track;
use super::views::normalise;
use crate::calib::Camera;

/// Half side of the aligned patch (px): 19 x 19 pixels. On the rendered soil of
/// `tests/tests/online_calibration.rs` (six timesteps, three default windows), 11 x 11
/// left the final RMSE at 0.26–0.31 px, 15 x 15 at 0.25–0.30 px (0.304 px on one
/// window with lavapipe on an AMD EPYC host, 0.275 px at most on an earlier one),
/// 19 x 19 at 0.24–0.29 px; 23 x 23 gains nothing more (0.24–0.29 px) and costs more.
const HALF_PX: i32 = 9;
/// Gauss–Newton iterations at most.
const ITERATIONS: usize = 12;
/// A refined position further than this from the detected one is not taken (px): AKAZE's
/// error is about 0.5 px, a larger move is a different texture patch.
const MAX_MOVE_PX: f64 = 2.0;
/// Smallest normalised cross-correlation of an accepted alignment (at 0.8 only about a
/// third of the observations passed on the noisy, differently lit soil patches).
const MIN_NCC: f64 = 0.5;

/// Bilinear grey level (0–255) at (x, y) px, None outside the image.
#[inline]
fn bilinear(img: &GrayImage, x: f64, y: f64) -> Option<f64> {
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    if !(x >= 0.0 && y >= 0.0 && x < w - 1.0 && y < h - 1.0) {
        return None;
    }
    Some(Raster::new(img).at(x, y))
}

/// Pixel of undistorted normalised coordinates in `cam`.
fn to_pixel(cam: &Camera, x: f64, y: f64) -> Point2<f64> {
    let (xd, yd) = cam.distortion.apply(x, y);
    let h = cam.k * Vector3::new(xd, yd, 1.0);
    Point2::new(h.x / h.z, h.y / h.z)
}

/// Where pixel `q` of view (`cam`, `pose`) meets the plane n·p = d (world), if in front.
fn on_plane(cam: &Camera, pose: &CamFromWorld, q: &Point2<f64>, n: &Vector3<f64>, d: f64) -> Option<Vector3<f64>> {
    let x = normalise(cam, q);
    let dir = pose.r.transpose() * Vector3::new(x.x, x.y, 1.0);
    let c = pose.centre();
    let denom = n.dot(&dir);
    if denom.abs() < 1e-9 {
        return None;
    }
    let s = (d - n.dot(&c)) / denom;
    (s > 0.0).then(|| c + dir * s)
}

/// Pixel of world point `p` in view (`cam`, `pose`), if in front.
fn project(cam: &Camera, pose: &CamFromWorld, p: &Vector3<f64>) -> Option<Point2<f64>> {
    let y = pose.apply(p);
    (y.z > 1e-9).then(|| to_pixel(cam, y.x / y.z, y.y / y.z))
}

/// An image's grey levels with its size, for sampling that the caller has bounded.
struct Raster<'a> {
    raw: &'a [u8],
    stride: usize,
    /// Width and height less one (px): [`bilinear`]'s bounds.
    x_end: f64,
    y_end: f64,
}

impl<'a> Raster<'a> {
    fn new(img: &'a GrayImage) -> Self {
        Self { raw: img.as_raw(), stride: img.width() as usize, x_end: f64::from(img.width()) - 1.0, y_end: f64::from(img.height()) - 1.0 }
    }

    /// [`bilinear`] at a point its bounds test passes (0 <= x < w - 1, 0 <= y < h - 1).
    #[inline(always)]
    fn at(&self, x: f64, y: f64) -> f64 {
        let (i, j) = (x as usize, y as usize);
        let (fx, fy) = (x - i as f64, y - j as f64);
        let k = j * self.stride + i;
        let p = |k: usize| f64::from(self.raw[k]);
        (p(k) * (1.0 - fx) + p(k + 1) * fx) * (1.0 - fy) + (p(k + self.stride) * (1.0 - fx) + p(k + self.stride + 1) * fx) * fy
    }
}

/// Aligns the template `t` (grey levels at the reference patch) in `img` at the warped
/// patch positions `q` shifted by δ, starting from `delta`; the final δ and the NCC.
///
/// Each iteration samples every patch pixel and the four points half a pixel either side;
/// when any of them falls outside the image the alignment fails. The shifted positions'
/// bounding box decides that once per iteration (addition is monotone, so the box is
/// inside exactly when every sample is), and the samples are then read unchecked.
fn align(img: &GrayImage, t: &[f64], q: &[Point2<f64>], mut delta: Vector2<f64>) -> Option<(Vector2<f64>, f64)> {
    let raster = Raster::new(img);
    let (mut gain, mut offset) = (1.0, 0.0);
    let mut shifted: Vec<(f64, f64)> = Vec::with_capacity(q.len());
    for _ in 0..ITERATIONS {
        shifted.clear();
        let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
        for p in q {
            let (x, y) = (p.x + delta.x, p.y + delta.y);
            if !(x.is_finite() && y.is_finite()) {
                return None;
            }
            (lo, hi) = ((lo.0.min(x), lo.1.min(y)), (hi.0.max(x), hi.1.max(y)));
            shifted.push((x, y));
        }
        let inside = |x: f64, y: f64| x >= 0.0 && y >= 0.0 && x < raster.x_end && y < raster.y_end;
        if !(inside(lo.0 - 0.5, lo.1 - 0.5) && inside(hi.0 + 0.5, hi.1 + 0.5)) {
            return None;
        }
        let mut jtj = Matrix4::<f64>::zeros();
        let mut jtr = Vector4::<f64>::zeros();
        for (tv, &(x, y)) in t.iter().zip(&shifted) {
            // Central differences half a pixel either side: the bilinear surface's own
            // derivative jumps at pixel borders, and Gauss–Newton with it stops short.
            let v = raster.at(x, y);
            let gx = raster.at(x + 0.5, y) - raster.at(x - 0.5, y);
            let gy = raster.at(x, y + 0.5) - raster.at(x, y - 0.5);
            let r = gain * v + offset - tv;
            let j = [gain * gx, gain * gy, v, 1.0];
            // The upper triangle (J^T J is symmetric; a product is the same either way
            // round, so the mirrored sums are the full ones bit for bit).
            for a in 0..4 {
                for b in a..4 {
                    jtj[(a, b)] += j[a] * j[b];
                }
                jtr[a] += j[a] * r;
            }
        }
        for a in 0..4 {
            for b in 0..a {
                jtj[(a, b)] = jtj[(b, a)];
            }
        }
        let step = jtj.cholesky()?.solve(&(-jtr));
        delta += Vector2::new(step[0], step[1]);
        gain += step[2];
        offset += step[3];
        if !(delta.x.is_finite() && delta.y.is_finite() && gain.is_finite() && gain > 0.1) {
            return None;
        }
        if step[0].hypot(step[1]) < 1e-3 {
            break;
        }
    }
    let vals: Vec<f64> = q.iter().map(|p| bilinear(img, p.x + delta.x, p.y + delta.y)).collect::<Option<_>>()?;
    Some((delta, ncc(t, &vals)))
}

fn ncc(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().max(1) as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa <= 0.0 || sbb <= 0.0 { 0.0 } else { sab / (saa * sbb).sqrt() }
}

/// Refines every observation but the first of each track, the tracks lying on the plane
/// n·p = d (world, unit n): `images`, `cams` and `poses` per view. Returns how many
/// observations moved; the others keep their detected positions.
pub(super) fn refine_ground_observations(
    tracks: &mut [Track],
    images: &[&GrayImage],
    cams: &[Camera],
    poses: &[CamFromWorld],
    n: &Vector3<f64>,
    d: f64,
) -> usize {
    // The plane-induced map is smooth over a patch: it is computed exactly at the 3 x 3
    // nodes (offsets -H, 0, H) and interpolated biquadratically (Lagrange) between them.
    let lagrange = |s: f64| [0.5 * s * (s - 1.0), 1.0 - s * s, 0.5 * s * (s + 1.0)];
    let h = f64::from(HALF_PX);
    let weights: Vec<[f64; 9]> = (-HALF_PX..=HALF_PX)
        .flat_map(|dy| (-HALF_PX..=HALF_PX).map(move |dx| (dx, dy)))
        .map(|(dx, dy)| {
            let (wx, wy) = (lagrange(f64::from(dx) / h), lagrange(f64::from(dy) / h));
            let mut w = [0.0; 9];
            for (b, wyb) in wy.iter().enumerate() {
                for (a, wxa) in wx.iter().enumerate() {
                    w[3 * b + a] = wyb * wxa;
                }
            }
            w
        })
        .collect();
    let nodes: Vec<(f64, f64)> = [-h, 0.0, h].iter().flat_map(|&y| [-h, 0.0, h].map(|x| (x, y))).collect();
    tracks
        .par_iter_mut()
        .map(|t| {
            let Some(&(rv, rx)) = t.obs.first() else { return 0 };
            let centre = to_pixel(&cams[rv], rx.x, rx.y);
            let mut template = Vec::with_capacity(weights.len());
            for dy in -HALF_PX..=HALF_PX {
                for dx in -HALF_PX..=HALF_PX {
                    let Some(v) = bilinear(images[rv], centre.x + f64::from(dx), centre.y + f64::from(dy)) else { return 0 };
                    template.push(v);
                }
            }
            let Some(ground) = nodes
                .iter()
                .map(|(dx, dy)| on_plane(&cams[rv], &poses[rv], &Point2::new(centre.x + dx, centre.y + dy), n, d))
                .collect::<Option<Vec<_>>>()
            else {
                return 0;
            };
            let mut moved = 0;
            for (v, x) in t.obs.iter_mut().skip(1) {
                let Some(qn) = ground.iter().map(|p| project(&cams[*v], &poses[*v], p)).collect::<Option<Vec<_>>>() else { continue };
                let q: Vec<Point2<f64>> = weights
                    .iter()
                    .map(|w| {
                        let (mut px, mut py) = (0.0, 0.0);
                        for (wk, node) in w.iter().zip(&qn) {
                            px += wk * node.x;
                            py += wk * node.y;
                        }
                        Point2::new(px, py)
                    })
                    .collect();
                let centre_q = qn[4];
                let detected = to_pixel(&cams[*v], x.x, x.y);
                let start = detected - centre_q;
                if let Some((delta, score)) = align(images[*v], &template, &q, start)
                    && score >= MIN_NCC
                    && (delta - start).norm() <= MAX_MOVE_PX
                {
                    *x = normalise(&cams[*v], &(centre_q + delta));
                    moved += 1;
                }
            }
            moved
        })
        .sum()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A smooth texture shifted by a known sub-pixel amount is found at that shift.
    #[test]
    fn alignment_finds_a_known_subpixel_shift_under_gain_and_offset() {
        let f = |x: f64, y: f64| 120.0 + 60.0 * (0.35 * x).sin() * (0.27 * y + 0.4).cos() + 30.0 * (0.11 * (x + 2.0 * y)).sin();
        let a = GrayImage::from_fn(64, 64, |x, y| image::Luma([f(f64::from(x), f64::from(y)).round() as u8]));
        let (sx, sy) = (0.37, -0.61);
        let b = GrayImage::from_fn(64, 64, |x, y| {
            image::Luma([(0.8 * f(f64::from(x) - sx, f64::from(y) - sy) + 12.0).clamp(0.0, 255.0).round() as u8])
        });
        let mut t = Vec::new();
        let mut q = Vec::new();
        for dy in -HALF_PX..=HALF_PX {
            for dx in -HALF_PX..=HALF_PX {
                let p = Point2::new(30.0 + f64::from(dx), 31.0 + f64::from(dy));
                t.push(bilinear(&a, p.x, p.y).unwrap());
                q.push(p);
            }
        }
        let (delta, score) = align(&b, &t, &q, Vector2::new(0.0, 0.0)).unwrap();
        assert!((delta.x - sx).abs() < 0.05 && (delta.y - sy).abs() < 0.05, "{delta}");
        assert!(score > 0.99, "{score}");
    }
}
