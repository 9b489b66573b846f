//! `harvest-twin render`: a pass of the rig along the bed, every camera frame written
//! as images (RGB, depth, ids) with the ground truth and the true calibration.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use glam::Affine3A;
use image::ImageEncoder;
use render::{CameraImage, Outputs, Renderer};
use scenes::Bed;
use serde::Serialize;

use crate::scenario::Scenario;

/// Ground truth of one spear as written to `ground_truth.json`.
#[derive(Debug, Serialize, serde::Deserialize)]
pub struct SpearTruth {
    /// Instance id (as in the id images).
    pub id: u32,
    /// Base centre, world frame, metres.
    pub base_m: [f32; 3],
    /// Tip, world frame, metres.
    pub tip_m: [f32; 3],
    /// Vertical tip height above the base, metres.
    pub height_m: f32,
    /// Base diameter, metres.
    pub diameter_m: f32,
    /// Tilt from vertical, radians.
    pub tilt_rad: f32,
    /// In the harvest window and upright.
    pub harvestable: bool,
    /// Centreline length L, metres.
    pub length_m: f32,
    /// Unit stem direction at the base.
    pub axis: [f32; 3],
    /// Curvature vector c (perpendicular to `axis`), 1/m: the centreline is
    /// base + axis·(L s) + c·(L s)²/2 for s in [0, 1].
    pub bend_per_m: [f32; 3],
}

#[derive(Debug, Serialize)]
struct CameraTruth {
    name: String,
    width: u32,
    height: u32,
    #[serde(rename = "K")]
    k: [[f64; 3]; 3],
    distortion: [f64; 5],
    rig_from_camera: [[f64; 4]; 4],
}

#[derive(Debug, Serialize)]
struct FrameTruth {
    index: usize,
    t_s: f64,
    world_from_rig: [[f64; 4]; 4],
    world_from_camera: Vec<[[f64; 4]; 4]>,
}

#[derive(Debug, Serialize)]
struct WeedTruth {
    id: u32,
    centre_m: [f32; 3],
    radius_m: f32,
}

#[derive(Debug, Serialize)]
struct GroundTruth<'a> {
    scenario: &'a str,
    seed: u64,
    spears: Vec<SpearTruth>,
    weeds: Vec<WeedTruth>,
    cameras: Vec<CameraTruth>,
    frames: Vec<FrameTruth>,
}

/// Row-major 4x4 of an affine transform.
#[must_use]
pub fn rows4(a: &Affine3A) -> [[f64; 4]; 4] {
    let m = glam::Mat4::from(*a).transpose().to_cols_array_2d();
    m.map(|r| r.map(f64::from))
}

/// The spears' ground truth in file form.
#[must_use]
pub fn spear_truth(bed: &Bed) -> Vec<SpearTruth> {
    bed.spears
        .iter()
        .map(|s| SpearTruth {
            id: s.id,
            base_m: s.base_m.to_array(),
            tip_m: s.tip_m.to_array(),
            height_m: s.height_m,
            diameter_m: s.diameter_m,
            tilt_rad: s.tilt_rad,
            harvestable: s.harvestable,
            length_m: s.length_m,
            axis: s.axis.to_array(),
            bend_per_m: s.bend_per_m.to_array(),
        })
        .collect()
}

/// The perception crate's calibration file with the true values.
#[must_use]
pub fn calibration_toml(scenario: &Scenario, bed: &Bed) -> String {
    let k = scenario.cameras.intrinsics().matrix();
    let mut s = String::from(
        "# True calibration of the rendered cameras (harvest-twin render).\n# Rig frame = ground frame: z = 0 on the nominal ground, x along travel, y across (left +).\n\n",
    );
    let rig = &bed.enclosure.rig;
    let ys: Vec<f32> = rig.cameras.iter().map(|c| c.position_m.y).collect();
    let baseline = ys.iter().copied().fold(f32::MIN, f32::max) - ys.iter().copied().fold(f32::MAX, f32::min);
    s.push_str(&format!("[rig]\nbar_height_m = {}\nbaseline_m = {}\n\n", rig.bar_height_m, baseline));
    for c in &rig.cameras {
        let m = rows4(&c.rig_from_camera());
        s.push_str("[[camera]]\n");
        s.push_str(&format!("name = \"{}\"\nwidth = {}\nheight = {}\n", c.name, scenario.cameras.width, scenario.cameras.height));
        s.push_str(&format!("k = [{}]\n", k.iter().map(|r| format!("[{}, {}, {}]", r[0], r[1], r[2])).collect::<Vec<_>>().join(", ")));
        let d = scenario.cameras.distortion;
        s.push_str(&format!("distortion = [{}, {}, {}, {}, {}]\n", d[0], d[1], d[2], d[3], d[4]));
        s.push_str(&format!(
            "rig_from_camera = [{}]\n\n",
            m.iter().map(|r| format!("[{}, {}, {}, {}]", r[0], r[1], r[2], r[3])).collect::<Vec<_>>().join(", ")
        ));
    }
    s
}

/// Writes a PNG fast (the default zlib level is 5-10x slower and the files are only
/// ~15 % smaller).
///
/// # Errors
/// The file cannot be created or written; the error names it.
pub fn write_png(path: &Path, w: u32, h: u32, data: &[u8], colour: image::ExtendedColorType) -> Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut buf = std::io::BufWriter::new(f);
    image::codecs::png::PngEncoder::new_with_quality(
        &mut buf,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(data, w, h, colour)
    .with_context(|| format!("cannot encode {}", path.display()))?;
    buf.flush().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Depth (metres) as 16-bit millimetres, 0 = no hit, in the native-endian byte
/// layout the PNG encoder takes for 16-bit samples (it writes them big-endian).
#[must_use]
pub fn depth_mm_png(depth_m: &[f32]) -> Vec<u8> {
    depth_m.iter().flat_map(|&d| ((d * 1000.0).round().clamp(0.0, 65535.0) as u16).to_ne_bytes()).collect()
}

/// Ids as 16-bit samples for the PNG encoder (native-endian bytes; ids are below
/// 65536 by construction).
#[must_use]
pub fn id16_png(ids: &[u32]) -> Vec<u8> {
    ids.iter().flat_map(|&i| (i.min(65535) as u16).to_ne_bytes()).collect()
}

/// Writes one camera's images into `dir` (cam0.png, cam0_depth.png, cam0_id.png).
///
/// # Errors
/// A file that cannot be written.
pub fn write_camera_images(dir: &Path, img: &CameraImage) -> Result<()> {
    use rayon::prelude::*;
    let jobs: Vec<(PathBuf, Vec<u8>, image::ExtendedColorType)> = [
        Some((dir.join(format!("{}.png", img.name)), img.rgb.clone(), image::ExtendedColorType::Rgb8)),
        img.depth_m.as_ref().map(|d| (dir.join(format!("{}_depth.png", img.name)), depth_mm_png(d), image::ExtendedColorType::L16)),
        img.id.as_ref().map(|d| (dir.join(format!("{}_id.png", img.name)), id16_png(d), image::ExtendedColorType::L16)),
    ]
    .into_iter()
    .flatten()
    .collect();
    jobs.par_iter().try_for_each(|(p, data, c)| write_png(p, img.width, img.height, data, *c))
}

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
    let rig_from_cameras: Vec<Affine3A> = mounts.iter().map(scenes::CameraMount::rig_from_camera).collect();
    let names: Vec<String> = mounts.iter().map(|c| c.name.clone()).collect();
    let mut renderer = Renderer::new(&sc.cameras, mounts.len())?;
    renderer.load_bed(&bed);
    let frames_dir = opts.out.join("frames");
    std::fs::create_dir_all(&frames_dir).with_context(|| format!("cannot create {}", frames_dir.display()))?;
    std::fs::write(opts.out.join("calibration.toml"), calibration_toml(sc, &bed))
        .with_context(|| format!("cannot write {}", opts.out.join("calibration.toml").display()))?;
    let bar = crate::progress::bar(opts.progress, n_frames as u64, "rendering");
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
    bar.finish_and_clear();
    std::fs::write(frames_dir.join("times.csv"), times_csv)
        .with_context(|| format!("cannot write {}", frames_dir.join("times.csv").display()))?;
    let k = sc.cameras.intrinsics().matrix();
    let gt = GroundTruth {
        scenario: &sc.name,
        seed: sc.run.seed,
        spears: spear_truth(&bed),
        weeds: bed.weeds.iter().map(|w| WeedTruth { id: w.id, centre_m: w.centre_m.to_array(), radius_m: w.radius_m }).collect(),
        cameras: mounts
            .iter()
            .map(|c| CameraTruth {
                name: c.name.clone(),
                width: sc.cameras.width,
                height: sc.cameras.height,
                k,
                distortion: sc.cameras.distortion,
                rig_from_camera: rows4(&c.rig_from_camera()),
            })
            .collect(),
        frames,
    };
    let gt_path = opts.out.join("ground_truth.json");
    let f = std::fs::File::create(&gt_path).with_context(|| format!("cannot create {}", gt_path.display()))?;
    serde_json::to_writer(std::io::BufWriter::new(f), &gt).with_context(|| format!("cannot write {}", gt_path.display()))?;
    render_ms.sort_by(f64::total_cmp);
    Ok(RenderSummary {
        frames: n_frames,
        adapter: renderer.adapter_name().to_owned(),
        render_ms_median: render_ms.get(render_ms.len() / 2).copied().unwrap_or(0.0),
        wall_s: t0.elapsed().as_secs_f64(),
    })
}
