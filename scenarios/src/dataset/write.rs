//! Rendering, labelling and writing one sample: the three cameras at the drawn rig pose
//! and camera drift, the blur, every image as PNG in the COCO and depth layouts (one
//! file and a hard link where both want it), the optional MCAP recording, the COCO
//! labels, and last the sample's manifest line, its commit point.

use std::path::Path;

use anyhow::{Context, Result};
use glam::{Affine3A, Quat, Vec3};
use render::{CameraImage, Outputs, Renderer};
use serde::{Deserialize, Serialize};

use crate::dataset::blur::blur_rgb;
use crate::dataset::coco::SampleCoco;
use crate::dataset::config::DatasetConfig;
use crate::dataset::sample::{SampleParams, split_of};
use crate::io::ground_truth::{SpearTruth, WeedTruth, spear_truth, weed_truth};
use crate::io::jsonl::JsonlLog;
use crate::io::mcap_out::Recorder;
use crate::io::png::{depth_mm_png, id16_png, write_png};
use crate::scenario::Scenario;

/// One line of `manifest.jsonl`: a finished sample.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct ManifestLine {
    /// Sample index.
    pub(crate) id: usize,
    seed: u64,
    split: String,
    params: SampleParams,
    files: Vec<String>,
    spears: Vec<SpearTruth>,
    /// The weeds (absent in manifests written before weeds were listed).
    #[serde(default)]
    weeds: Vec<WeedTruth>,
}

/// A PNG to encode: path relative to the output folder, samples, colour type, width
/// and height.
type PngJob = (String, Vec<u8>, image::ExtendedColorType, u32, u32);

/// What one sample writes besides its PNGs.
struct SamplePlan {
    /// The PNGs, encoded in parallel.
    jobs: Vec<PngJob>,
    /// (written file, its copy in the other layout), both relative.
    links: Vec<(String, String)>,
    /// Every file of the sample, relative, in the manifest's order.
    files: Vec<String>,
    /// The sample's COCO labels.
    coco: SampleCoco,
}

/// Renders, labels and writes one sample; its manifest line is appended last (the
/// commit point).
#[allow(clippy::too_many_arguments)]
pub(crate) fn write_sample(
    cfg: &DatasetConfig,
    out: &Path,
    manifest: &JsonlLog<ManifestLine>,
    renderer: &mut Renderer,
    index: usize,
    seed: u64,
    params: SampleParams,
    sc: &Scenario,
    bed: &scenes::Bed,
) -> Result<()> {
    let (world_from_rig, mut images) = render_sample(renderer, &params, sc, bed, seed)?;
    let split = split_of(&cfg.split, seed).to_owned();
    {
        use rayon::prelude::*;
        images.par_iter_mut().for_each(|img| blur_rgb(&mut img.rgb, img.width as usize, img.height as usize, params.blur_px));
    }
    let SamplePlan { jobs, links, mut files, coco } = plan_files(cfg, &images, bed, index, &split);
    {
        use rayon::prelude::*;
        jobs.par_iter().try_for_each(|(rel, data, colour, w, h)| write_png(&out.join(rel), *w, *h, data, *colour))?;
    }
    if cfg.formats.mcap {
        files.push(write_mcap(out, index, &world_from_rig, &images, &jobs, bed)?);
    }
    link_copies(out, &links)?;
    if cfg.formats.coco {
        coco.write(out, index)?;
    }
    // The manifest line is the commit point of the sample: appended in one write.
    manifest.append(&ManifestLine { id: index, seed, split, params, files, spears: spear_truth(bed), weeds: weed_truth(bed) })
}

/// Renders the three cameras at the sample's rig pose, each mount turned by its drift.
fn render_sample(
    renderer: &mut Renderer,
    params: &SampleParams,
    sc: &Scenario,
    bed: &scenes::Bed,
    seed: u64,
) -> Result<(Affine3A, Vec<CameraImage>)> {
    renderer.set_camera_params(&sc.cameras)?;
    renderer.load_bed(bed)?;
    let mounts = &bed.enclosure.rig.cameras;
    let rig_from_cameras: Vec<Affine3A> = mounts
        .iter()
        .zip(&params.camera_drift_rad)
        .map(|(m, d)| {
            let base = m.rig_from_camera();
            let drift = Quat::from_scaled_axis(Vec3::from_array(*d));
            Affine3A::from_mat3_translation(glam::Mat3::from_quat(drift) * glam::Mat3::from(base.matrix3), base.translation.into())
        })
        .collect();
    let names: Vec<String> = mounts.iter().map(|c| c.name.clone()).collect();
    let world_from_rig = Affine3A::from_rotation_translation(
        Quat::from_rotation_y(params.rig_pitch_rad) * Quat::from_rotation_x(params.rig_roll_rad),
        Vec3::new(params.rig_x_m, 0.0, params.rig_heave_m),
    );
    let images = renderer.render(world_from_rig, &rig_from_cameras, &names, &sc.lighting, Outputs::ALL, seed)?;
    Ok((world_from_rig, images))
}

/// The sample's PNGs, links and files in the configured layouts, and its COCO labels.
fn plan_files(cfg: &DatasetConfig, images: &[CameraImage], bed: &scenes::Bed, index: usize, split: &str) -> SamplePlan {
    let mut plan = SamplePlan { jobs: Vec::new(), links: Vec::new(), files: Vec::new(), coco: SampleCoco::new() };
    let mut next_ann = (index as u64) * 100_000 + 1;
    for (ci, img) in images.iter().enumerate() {
        let stem = format!("{index:06}_{}", img.name);
        let rgb_rel = format!("coco/images/{stem}.png");
        let depth_rgb_rel = format!("depth/rgb/{stem}.png");
        if cfg.formats.coco || cfg.formats.depth {
            let first = if cfg.formats.coco { &rgb_rel } else { &depth_rgb_rel };
            plan.jobs.push((first.clone(), img.rgb.clone(), image::ExtendedColorType::Rgb8, img.width, img.height));
            plan.files.push(first.clone());
            if cfg.formats.coco && cfg.formats.depth {
                plan.links.push((rgb_rel.clone(), depth_rgb_rel.clone()));
                plan.files.push(depth_rgb_rel.clone());
            }
        }
        if cfg.formats.coco {
            if let Some(ids) = &img.id {
                let id_rel = format!("coco/ids/{stem}.png");
                plan.jobs.push((id_rel.clone(), id16_png(ids), image::ExtendedColorType::L16, img.width, img.height));
                plan.files.push(id_rel);
            }
            plan.coco.add_image(img, bed, index, ci, &stem, split, &mut next_ann);
        }
        if cfg.formats.depth
            && let Some(d) = &img.depth_m
        {
            let d_rel = format!("depth/depth/{stem}.png");
            plan.jobs.push((d_rel.clone(), depth_mm_png(d), image::ExtendedColorType::L16, img.width, img.height));
            plan.files.push(d_rel);
        }
    }
    plan
}

/// Writes `mcap/NNNNNN.mcap` (transforms, each camera's PNG as written, the spears);
/// returns its relative path.
fn write_mcap(
    out: &Path,
    index: usize,
    world_from_rig: &Affine3A,
    images: &[CameraImage],
    jobs: &[PngJob],
    bed: &scenes::Bed,
) -> Result<String> {
    let rel = format!("mcap/{index:06}.mcap");
    let path = out.join(&rel);
    let f = std::fs::File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut rec = Recorder::new(std::io::BufWriter::new(f))?;
    let t_ns = index as u64 * 1_000_000_000;
    rec.transforms(world_from_rig, &images.iter().map(|i| (i.name.clone(), i.world_from_camera)).collect::<Vec<_>>(), &[], t_ns)?;
    for (img, first) in images.iter().zip(jobs.iter().filter(|j| j.2 == image::ExtendedColorType::Rgb8)) {
        let png = std::fs::read(out.join(&first.0)).with_context(|| format!("cannot read {}", first.0))?;
        rec.camera(img, &png, t_ns)?;
    }
    rec.spears(&bed.spears, t_ns)?;
    rec.finish().with_context(|| format!("writing {}", path.display()))?;
    Ok(rel)
}

/// The same RGB image in both layouts: a hard link where the file system has them.
fn link_copies(out: &Path, links: &[(String, String)]) -> Result<()> {
    for (src, dst) in links {
        let (src, dst) = (out.join(src), out.join(dst));
        let _ = std::fs::remove_file(&dst);
        if std::fs::hard_link(&src, &dst).is_err() {
            std::fs::copy(&src, &dst).with_context(|| format!("cannot write {}", dst.display()))?;
        }
    }
    Ok(())
}
