//! `harvest-twin bench render`: milliseconds per three-camera frame set at the
//! standard resolutions, colour only and colour + depth + ids (readback included).

use anyhow::Result;
use glam::Affine3A;
use render::{Outputs, Renderer};
use serde::Serialize;

use crate::scenario::Scenario;

/// One benchmark row.
#[derive(Debug, Serialize)]
pub struct RenderBenchRow {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// "rgb" or "rgb+depth+id".
    pub outputs: &'static str,
    /// Median milliseconds per three-camera frame set.
    pub median_ms: f64,
    /// Fastest frame set, milliseconds.
    pub min_ms: f64,
    /// CPU time of the whole process per frame set (all threads), milliseconds: a
    /// load-independent cost figure; on an idle 2-core machine wall time is about half.
    pub cpu_ms: Option<f64>,
    /// Spears drawn in the bed.
    pub spears: usize,
    /// Median split of a frame set: encoding, rasterising, readback, milliseconds.
    pub split_ms: [f64; 3],
    /// Median GPU time of the passes of a frame set (timestamp queries): the ground
    /// shadows, then each camera's scene pass, milliseconds; empty when the device has
    /// no timestamps.
    pub pass_ms: Vec<f64>,
}

/// The median of `v` (0 for none).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// User + system CPU time of this process so far, seconds (Linux `/proc/self/stat`).
#[must_use]
pub fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name: state is field 3, utime 14, stime 15.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0) // USER_HZ is 100 on Linux
}

/// Renders `frames` frame sets of a moving rig per resolution and output set.
///
/// # Errors
/// Bed generation or renderer failures.
pub fn render_bench(base: &Scenario, resolutions: &[(u32, u32)], frames: usize) -> Result<(String, Vec<RenderBenchRow>)> {
    let bed = scenes::generate(&base.bed, base.run.seed)?;
    let mounts = &bed.enclosure.rig.cameras;
    let rig_from_cameras: Vec<Affine3A> = mounts.iter().map(scenes::CameraMount::rig_from_camera).collect();
    let names: Vec<String> = mounts.iter().map(|c| c.name.clone()).collect();
    let mut rows = Vec::new();
    let mut adapter = String::new();
    for &(width, height) in resolutions {
        let cams = render::CameraParams { width, height, ..base.cameras.clone() };
        let mut r = Renderer::new(&cams, mounts.len())?;
        adapter = r.adapter_name().to_owned();
        r.load_bed(&bed)?;
        for (outputs, label) in [(Outputs::RGB, "rgb"), (Outputs::ALL, "rgb+depth+id")] {
            let mut ms = Vec::with_capacity(frames);
            let mut cpu0 = None;
            let mut splits: Vec<[f64; 3]> = Vec::new();
            let mut passes: Vec<Vec<f64>> = Vec::new();
            for i in 0..frames + 2 {
                if i == 2 {
                    cpu0 = process_cpu_s();
                }
                let t = 1.0 + i as f32 / base.run.camera_rate_hz;
                let t0 = std::time::Instant::now();
                let imgs = r.render(base.tractor.world_from_rig(t), &rig_from_cameras, &names, &base.lighting, outputs, i as u64)?;
                let dt = t0.elapsed().as_secs_f64() * 1e3;
                std::hint::black_box(imgs);
                if i >= 2 {
                    ms.push(dt); // the first two warm up the shader cache
                    let t = r.last_timing();
                    splits.push([t.encode_ms, t.gpu_ms, t.readback_ms]);
                    passes.push(t.shadow_pass_ms.into_iter().chain(t.camera_pass_ms.iter().copied()).collect());
                }
            }
            let cpu_ms = cpu0.zip(process_cpu_s()).map(|(a, b)| (b - a) * 1e3 / frames as f64);
            ms.sort_by(f64::total_cmp);
            let split_ms = [0, 1, 2].map(|k| median(splits.iter().map(|s| s[k]).collect()));
            let n_passes = passes.iter().map(Vec::len).min().unwrap_or(0);
            let pass_ms = (0..n_passes).map(|k| median(passes.iter().map(|p| p[k]).collect())).collect();
            rows.push(RenderBenchRow {
                width,
                height,
                outputs: label,
                median_ms: ms[ms.len() / 2],
                min_ms: ms[0],
                cpu_ms,
                spears: bed.spears.len(),
                split_ms,
                pass_ms,
            });
        }
    }
    Ok((adapter, rows))
}
