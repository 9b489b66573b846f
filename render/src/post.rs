//! Lens distortion applied after rasterisation: each pixel of the distorted image
//! looks up where its ray lands in the ideal pinhole render (Brown-Conrady model,
//! OpenCV's coefficient order). Colour is sampled bilinearly; depth and ids take the
//! nearest pixel so that no id or depth is invented at edges.

use crate::camera::{CameraParams, undistort};
use crate::renderer::CameraImage;

/// Precomputed source positions for every output pixel.
#[derive(Debug, Clone)]
pub struct DistortionMap {
    width: usize,
    height: usize,
    src: Vec<[f32; 2]>,
}

impl DistortionMap {
    /// Builds the map for a camera model.
    #[must_use]
    pub fn new(p: &CameraParams) -> Self {
        let k = p.intrinsics();
        let (width, height) = (p.width as usize, p.height as usize);
        let mut src = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                let xd = (u as f64 - k.cx) / k.fx;
                let yd = (v as f64 - k.cy) / k.fy;
                let (xu, yu) = undistort(&p.distortion, xd, yd);
                src.push([(k.fx * xu + k.cx) as f32, (k.fy * yu + k.cy) as f32]);
            }
        }
        Self { width, height, src }
    }

    /// Distorts a rendered image in place.
    pub fn apply(&self, img: &mut CameraImage) {
        let (w, h) = (self.width, self.height);
        let rgb = &img.rgb;
        let mut out = vec![0u8; rgb.len()];
        for (i, s) in self.src.iter().enumerate() {
            let (x, y) = (s[0].clamp(0.0, (w - 1) as f32), s[1].clamp(0.0, (h - 1) as f32));
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (fx, fy) = (x - x0 as f32, y - y0 as f32);
            for c in 0..3 {
                let p = |xx: usize, yy: usize| f32::from(rgb[(yy * w + xx) * 3 + c]);
                let top = p(x0, y0) + (p(x1, y0) - p(x0, y0)) * fx;
                let bot = p(x0, y1) + (p(x1, y1) - p(x0, y1)) * fx;
                out[i * 3 + c] = (top + (bot - top) * fy + 0.5) as u8;
            }
        }
        img.rgb = out;
        let nearest = |s: &[f32; 2]| -> Option<usize> {
            let (x, y) = (s[0].round(), s[1].round());
            (x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h).then(|| y as usize * w + x as usize)
        };
        if let Some(d) = &img.depth_m {
            img.depth_m = Some(self.src.iter().map(|s| nearest(s).map_or(0.0, |i| d[i])).collect());
        }
        if let Some(ids) = &img.id {
            img.id = Some(self.src.iter().map(|s| nearest(s).map_or(0, |i| ids[i])).collect());
        }
    }
}
