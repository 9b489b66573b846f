//! Augmentation of the rendered images: a separable Gaussian blur (defocus, motion) of
//! the RGB images, in bands of rows in parallel.

/// Rows of output per band of [`blur_rgb`].
const BLUR_BAND_ROWS: usize = 64;

/// Separable Gaussian blur of an RGB8 image (sigma in pixels), clamped borders.
///
/// Bands of rows in parallel, each with its own small f32 buffers (the band and its
/// kernel-radius halo): whole-image f32 planes are 38 MB at 2048x1536, above glibc's
/// largest mmap threshold, and mapping and unmapping them every image cost more kernel
/// time than the blur itself.
pub fn blur_rgb(rgb: &mut [u8], w: usize, h: usize, sigma: f32) {
    use rayon::prelude::*;
    if sigma < 0.3 || w == 0 || h == 0 {
        return;
    }
    let r = (3.0 * sigma).ceil() as usize;
    let k: Vec<f32> = (0..=2 * r).map(|i| (-((i as f32 - r as f32).powi(2)) / (2.0 * sigma * sigma)).exp()).collect();
    let norm: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / norm).collect();
    let w3 = w * 3;
    let src: &[u8] = rgb;
    let mut out = vec![0u8; src.len()];
    out.par_chunks_mut(BLUR_BAND_ROWS * w3).enumerate().for_each(|(band, out_band)| {
        let y0 = band * BLUR_BAND_ROWS;
        let rows = out_band.len() / w3;
        // Along x, for the band's rows and the halo (rows clamped at the image's edges).
        let mut tmp = vec![0.0f32; (rows + 2 * r) * w3];
        let mut line = vec![0.0f32; w3];
        for (t, trow) in tmp.chunks_mut(w3).enumerate() {
            let yy = (y0 + t).saturating_sub(r).min(h - 1);
            for (l, &v) in line.iter_mut().zip(&src[yy * w3..(yy + 1) * w3]) {
                *l = f32::from(v);
            }
            convolve_row(&line, trow, w, &k);
        }
        // Along y: output row i reads halo rows i ..= i + 2r.
        let mut acc = vec![0.0f32; w3];
        for (i, orow) in out_band.chunks_mut(w3).enumerate() {
            acc.fill(0.0);
            for (j, &kv) in k.iter().enumerate() {
                for (a, v) in acc.iter_mut().zip(&tmp[(i + j) * w3..(i + j + 1) * w3]) {
                    *a += kv * v;
                }
            }
            for (o, a) in orow.iter_mut().zip(&acc) {
                *o = (a + 0.5).clamp(0.0, 255.0) as u8;
            }
        }
    });
    rgb.copy_from_slice(&out);
}

/// One RGB row filtered along x by the normalised, centred kernel `k`, clamped at the
/// ends: one multiply-add of a shifted row per tap over the interior (which the compiler
/// vectorises), clamped taps only in the border columns.
fn convolve_row(s: &[f32], row: &mut [f32], w: usize, k: &[f32]) {
    let r = k.len() / 2;
    row.fill(0.0);
    if w > 2 * r {
        let (lo, hi) = (r * 3, (w - r) * 3);
        for (j, &kv) in k.iter().enumerate() {
            for (o, v) in row[lo..hi].iter_mut().zip(&s[j * 3..hi - lo + j * 3]) {
                *o += kv * v;
            }
        }
    }
    for x in (0..w).filter(|&x| x < r || x + r >= w) {
        for c in 0..3 {
            row[x * 3 + c] = k
                .iter()
                .enumerate()
                .map(|(j, kv)| {
                    let xx = (x + j).saturating_sub(r).min(w - 1);
                    kv * s[xx * 3 + c]
                })
                .sum();
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::blur_rgb;

    #[test]
    fn the_banded_blur_equals_a_direct_clamped_convolution() {
        // Direct reference: every tap clamped, one output value at a time, along x then y.
        fn direct(src: &[f32], w: usize, h: usize, k: &[f32], along_x: bool) -> Vec<f32> {
            let r = (k.len() / 2) as i64;
            let mut out = vec![0.0f32; src.len()];
            for y in 0..h {
                for x in 0..w {
                    for c in 0..3 {
                        out[(y * w + x) * 3 + c] = k
                            .iter()
                            .enumerate()
                            .map(|(j, kv)| {
                                let o = j as i64 - r;
                                let (xx, yy) = if along_x {
                                    ((x as i64 + o).clamp(0, w as i64 - 1) as usize, y)
                                } else {
                                    (x, (y as i64 + o).clamp(0, h as i64 - 1) as usize)
                                };
                                kv * src[(yy * w + xx) * 3 + c]
                            })
                            .sum();
                    }
                }
            }
            out
        }
        let sigma = 1.2f32;
        let r = (3.0 * sigma).ceil() as i64;
        let k: Vec<f32> = (-r..=r).map(|i| (-((i * i) as f32) / (2.0 * sigma * sigma)).exp()).collect();
        let norm: f32 = k.iter().sum();
        let k: Vec<f32> = k.iter().map(|v| v / norm).collect();
        // Several bands with a partial last one, and an image narrower than the kernel.
        for (w, h) in [(37usize, 150usize), (5, 4)] {
            let img: Vec<u8> = (0..w * h * 3).map(|i| ((i * 7919) % 251) as u8).collect();
            let f: Vec<f32> = img.iter().map(|&v| f32::from(v)).collect();
            let want: Vec<u8> =
                direct(&direct(&f, w, h, &k, true), w, h, &k, false).iter().map(|v| (v + 0.5).clamp(0.0, 255.0) as u8).collect();
            let mut got = img.clone();
            blur_rgb(&mut got, w, h, sigma);
            // Summation order differs: a value on a rounding boundary may go either way.
            let worst = got.iter().zip(&want).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0);
            let off = got.iter().zip(&want).filter(|(a, b)| a != b).count();
            assert!(worst <= 1 && off * 100 <= got.len(), "{w}x{h}: worst {worst}, {off} of {} differ", got.len());
        }
    }

    #[test]
    fn blur_keeps_flat_images_flat_and_spreads_an_impulse_symmetrically() {
        let (w, h) = (21, 15);
        let mut flat = vec![100u8; w * h * 3];
        blur_rgb(&mut flat, w, h, 1.5);
        assert!(flat.iter().all(|&v| v == 100));
        let mut img = vec![0u8; w * h * 3];
        img[(7 * w + 10) * 3 + 1] = 255;
        blur_rgb(&mut img, w, h, 1.0);
        let g = |x: usize, y: usize| img[(y * w + x) * 3 + 1];
        assert!(g(10, 7) > g(11, 7) && g(11, 7) > g(12, 7) && g(12, 7) > 0);
        assert_eq!((g(9, 7), g(10, 6)), (g(11, 7), g(10, 8)));
        // A 2-D Gaussian of sigma 1 puts 1/(2 pi) of its mass at the centre.
        assert!((f32::from(g(10, 7)) - 255.0 / std::f32::consts::TAU).abs() < 3.0);
    }
}
