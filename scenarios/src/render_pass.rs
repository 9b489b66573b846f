//! `harvest-twin render`: a pass of the rig along the bed, every camera frame written
//! as images (RGB, depth, ids) with the ground truth and the true calibration.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use glam::Affine3A;
use render::{CameraImage, Outputs, Renderer};
use serde::Serialize;

use crate::io::calibration::calibration_toml;
use crate::io::ground_truth::{FrameTruth, rows4, write_ground_truth};
use crate::io::png::write_camera_images;
use crate::scenario::Scenario;

/// Options of a render pass.
pub struct RenderPass<'a> {
    /// The scenario.
    pub scenario: &'a Scenario,
    /// Output folder.
    pub out: &'a Path,
    /// Frames to render (`None`: the whole pass).
    pub frames: Option<usize>,
    /// Show a progress bar.
    pub progress: bool,
}

/// Summary of a finished pass.
#[derive(Debug, Serialize)]
pub struct RenderSummary {
    /// Frames written.
    pub frames: usize,
    /// Adapter used.
    pub adapter: String,
    /// Median render time per three-camera frame set (GPU + readback), milliseconds.
    pub render_ms_median: f64,
    /// Wall time of the pass, seconds.
    pub wall_s: f64,
}

/// Renders a pass and writes all outputs.
///
/// # Errors
/// Bed generation, renderer creation or any file write; errors name the file.
pub fn run(opts: &RenderPass<'_>) -> Result<RenderSummary> {
    let t0 = std::time::Instant::now();
    let sc = opts.scenario;
    let bed = scenes::generate(&sc.bed, sc.run.seed).context("generating the bed")?;
    let n_frames = opts.frames.unwrap_or_else(|| sc.frame_count());
    let mounts = &bed.enclosure.rig.cameras;
    let mut renderer = Renderer::new(&sc.cameras, mounts.len())?;
    renderer.load_bed(&bed)?;
    let frames_dir = opts.out.join("frames");
    std::fs::create_dir_all(&frames_dir).with_context(|| format!("cannot create {}", frames_dir.display()))?;
    std::fs::write(opts.out.join("calibration.toml"), calibration_toml(sc, &bed)?)
        .with_context(|| format!("cannot write {}", opts.out.join("calibration.toml").display()))?;
    let bar = crate::progress::bar(opts.progress, n_frames as u64, "rendering");
    let (frames, times_csv, mut render_ms) = render_frames(sc, &bed, &mut renderer, &frames_dir, n_frames, &bar)?;
    bar.finish_and_clear();
    std::fs::write(frames_dir.join("times.csv"), times_csv)
        .with_context(|| format!("cannot write {}", frames_dir.join("times.csv").display()))?;
    write_ground_truth(&opts.out.join("ground_truth.json"), sc, &bed, frames)?;
    render_ms.sort_by(f64::total_cmp);
    Ok(RenderSummary {
        frames: n_frames,
        adapter: renderer.adapter_name().to_owned(),
        render_ms_median: render_ms.get(render_ms.len() / 2).copied().unwrap_or(0.0),
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// Renders the frames of the pass, their images written into `frames_dir/NNNNNN/` on a
/// second thread; returns each frame's poses, `times.csv` and each render's time, ms.
fn render_frames(
    sc: &Scenario,
    bed: &scenes::Bed,
    renderer: &mut Renderer,
    frames_dir: &Path,
    n_frames: usize,
    bar: &indicatif::ProgressBar,
) -> Result<(Vec<FrameTruth>, String, Vec<f64>)> {
    let mounts = &bed.enclosure.rig.cameras;
    let rig_from_cameras: Vec<Affine3A> = mounts.iter().map(scenes::CameraMount::rig_from_camera).collect();
    let names: Vec<String> = mounts.iter().map(|c| c.name.clone()).collect();
    let mut frames = Vec::with_capacity(n_frames);
    let mut times_csv = String::from("index,t_s\n");
    let mut render_ms = Vec::with_capacity(n_frames);
    let dt = 1.0 / f64::from(sc.run.camera_rate_hz);
    std::thread::scope(|scope| -> Result<()> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(PathBuf, Vec<CameraImage>)>(2);
        let writer = scope.spawn(move || -> Result<()> {
            for (dir, images) in rx {
                std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
                for img in &images {
                    write_camera_images(&dir, img)?;
                }
            }
            Ok(())
        });
        for index in 0..n_frames {
            let t_s = index as f64 * dt;
            let world_from_rig = sc.tractor.world_from_rig(t_s as f32);
            let r0 = std::time::Instant::now();
            let images = renderer.render(
                world_from_rig,
                &rig_from_cameras,
                &names,
                &sc.lighting,
                Outputs::ALL,
                sc.run.seed.wrapping_mul(1_000_003).wrapping_add(index as u64),
            )?;
            render_ms.push(r0.elapsed().as_secs_f64() * 1000.0);
            frames.push(FrameTruth {
                index,
                t_s,
                world_from_rig: rows4(&world_from_rig),
                world_from_camera: images.iter().map(|i| rows4(&i.world_from_camera)).collect(),
            });
            times_csv.push_str(&format!("{index},{t_s}\n"));
            if tx.send((frames_dir.join(format!("{index:06}")), images)).is_err() {
                break;
            }
            bar.inc(1);
        }
        drop(tx);
        writer.join().map_err(|_| anyhow::anyhow!("the image writer thread panicked"))??;
        Ok(())
    })?;
    Ok((frames, times_csv, render_ms))
}
