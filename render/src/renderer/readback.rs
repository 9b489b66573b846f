//! Reading a frame back: mapping the wanted readback buffers of every camera, waiting
//! for the rasteriser, and converting the padded rows into [`CameraImage`]s (with lens
//! distortion applied when the camera has any).

use std::time::Instant;

use glam::Affine3A;

use super::targets::Targets;
use super::{CameraImage, Outputs, Renderer};
use crate::camera::Intrinsics;
use crate::error::RenderError;

/// Whether readback buffer `k` (colour, depth bits, ids) is read for `outputs`.
fn wanted(outputs: Outputs, k: usize) -> bool {
    k == 0 || (k == 1 && outputs.depth) || (k == 2 && outputs.id)
}

impl Renderer {
    /// Maps the wanted readback buffers of the first `n` cameras and waits for the GPU:
    /// (when the mapping was requested, when the GPU was done).
    pub(super) fn wait_for_readback(&self, n: usize, outputs: Outputs) -> Result<(Instant, Instant), RenderError> {
        let (tx, rx) = std::sync::mpsc::channel();
        for (ci, t) in self.targets.iter().take(n).enumerate() {
            for k in (0..3).filter(|&k| wanted(outputs, k)) {
                let tx = tx.clone();
                t.readback[k].slice(..).map_async(wgpu::MapMode::Read, move |r| {
                    let _ = tx.send((ci, k, r));
                });
            }
        }
        drop(tx);
        let t_submit = Instant::now();
        self.gpu.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Readback(e.to_string()))?;
        let t_done = Instant::now();
        for (ci, k, r) in rx.iter() {
            r.map_err(|e| RenderError::Readback(format!("camera {ci} buffer {k}: {e}")))?;
        }
        Ok((t_submit, t_done))
    }

    /// The mapped images of the cameras at `poses`, unmapping their buffers, and the
    /// time spent applying lens distortion, ms.
    pub(super) fn read_images(
        &self,
        poses: &[Affine3A],
        names: &[String],
        intr: Intrinsics,
        outputs: Outputs,
    ) -> Result<(Vec<CameraImage>, f64), RenderError> {
        let mut distortion_ms = 0.0;
        let n = poses.len();
        let (w, h) = (self.params.width, self.params.height);
        let mut images = Vec::with_capacity(n);
        for (ci, t) in self.targets.iter().take(n).enumerate() {
            let rgb = self.read_rgb(t)?;
            let depth_m = if outputs.depth { Some(self.read_u32(t, 1)?.into_iter().map(f32::from_bits).collect()) } else { None };
            let id = if outputs.id { Some(self.read_u32(t, 2)?) } else { None };
            for k in (0..3).filter(|&k| wanted(outputs, k)) {
                t.readback[k].unmap();
            }
            let mut img = CameraImage {
                name: names.get(ci).cloned().unwrap_or_else(|| format!("cam{ci}")),
                width: w,
                height: h,
                rgb,
                depth_m,
                id,
                intrinsics: intr,
                distortion: self.params.distortion,
                world_from_camera: poses[ci],
            };
            if let Some(map) = &self.distortion_maps {
                let t = Instant::now();
                map.apply(&mut img);
                distortion_ms += t.elapsed().as_secs_f64() * 1e3;
            }
            images.push(img);
        }
        Ok((images, distortion_ms))
    }

    /// Readback buffer `k` of `t` as u32 texels, rows in parallel straight from the
    /// mapped buffer (rows are padded to 256 bytes).
    fn read_u32(&self, t: &Targets, k: usize) -> Result<Vec<u32>, RenderError> {
        use rayon::prelude::*;
        let (w, h) = (self.params.width, self.params.height);
        let row = (w * 4) as usize;
        let padded = self.padded_row as usize;
        let view = t.readback[k].slice(..).get_mapped_range().map_err(|e| RenderError::Readback(e.to_string()))?;
        let mut out = vec![0u32; (w * h) as usize];
        out.par_chunks_mut(w as usize).enumerate().for_each(|(y, o)| {
            for (v, b) in o.iter_mut().zip(view[y * padded..y * padded + row].chunks_exact(4)) {
                *v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            }
        });
        Ok(out)
    }

    /// The colour readback of `t` as RGB8, dropping alpha, rows in parallel.
    fn read_rgb(&self, t: &Targets) -> Result<Vec<u8>, RenderError> {
        use rayon::prelude::*;
        let (w, h) = (self.params.width, self.params.height);
        let row = (w * 4) as usize;
        let padded = self.padded_row as usize;
        let view = t.readback[0].slice(..).get_mapped_range().map_err(|e| RenderError::Readback(e.to_string()))?;
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        rgb.par_chunks_mut((w * 3) as usize).enumerate().for_each(|(y, out)| {
            for (o, px) in out.chunks_exact_mut(3).zip(view[y * padded..y * padded + row].chunks_exact(4)) {
                o.copy_from_slice(&px[..3]);
            }
        });
        Ok(rgb)
    }
}
