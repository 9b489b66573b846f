//! COCO instance segmentation with keypoints: per camera image the annotations of
//! every spear (keypoints base and tip, visible or occluded) and weed (uncompressed RLE
//! masks from the id image, bboxes, areas), each sample's images and annotations in
//! `coco/samples/NNNNNN.json`, and [`finalise`] joining them into
//! `coco/annotations.json` (with `depth/intrinsics.json` of the depth layout).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use render::CameraImage;
use serde::{Deserialize, Serialize};

use crate::dataset::config::DatasetConfig;
use crate::io::ground_truth::rows4;

#[derive(Debug, Clone, Serialize, Deserialize)]
struct CocoImage {
    id: u64,
    file_name: String,
    width: u32,
    height: u32,
    sample: usize,
    split: String,
    camera: CocoCamera,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct CocoCamera {
    name: String,
    #[serde(rename = "K")]
    k: [[f64; 3]; 3],
    distortion: [f64; 5],
    world_from_camera: [[f64; 4]; 4],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Rle {
    counts: Vec<u64>,
    size: [u32; 2],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct CocoAnnotation {
    id: u64,
    image_id: u64,
    category_id: u32,
    instance_id: u32,
    segmentation: Rle,
    area: u64,
    bbox: [f64; 4],
    iscrowd: u8,
    #[serde(skip_serializing_if = "Option::is_none")]
    keypoints: Option<[f64; 6]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    num_keypoints: Option<u32>,
}

/// One sample's COCO images and annotations (`coco/samples/NNNNNN.json`).
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct SampleCoco {
    images: Vec<CocoImage>,
    annotations: Vec<CocoAnnotation>,
}

impl SampleCoco {
    /// No images yet.
    pub(crate) fn new() -> Self {
        Self { images: Vec::new(), annotations: Vec::new() }
    }

    /// Adds camera `ci`'s image of sample `index` (file `images/{stem}.png`) and its
    /// annotations, numbered on from `next_ann`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn add_image(
        &mut self,
        img: &CameraImage,
        bed: &scenes::Bed,
        index: usize,
        ci: usize,
        stem: &str,
        split: &str,
        next_ann: &mut u64,
    ) {
        let image_id = (index as u64) * 10 + ci as u64 + 1;
        self.annotations.extend(annotate(img, bed, image_id, next_ann));
        self.images.push(CocoImage {
            id: image_id,
            file_name: format!("images/{stem}.png"),
            width: img.width,
            height: img.height,
            sample: index,
            split: split.to_owned(),
            camera: CocoCamera {
                name: img.name.clone(),
                k: img.intrinsics.matrix(),
                distortion: img.distortion,
                world_from_camera: rows4(&img.world_from_camera),
            },
        });
    }

    /// Writes `coco/samples/{index:06}.json` into `out`.
    ///
    /// # Errors
    /// The file cannot be written; the error names it.
    pub(crate) fn write(&self, out: &Path, index: usize) -> Result<()> {
        let p = out.join(format!("coco/samples/{index:06}.json"));
        crate::io::write_atomic(&p, &serde_json::to_vec(self)?)
    }
}

/// Per instance id: column-major (COCO) uncompressed run-length counts (starting with
/// a run of zeros), bbox corners and area, all in one pass over the id image: the mask
/// of an id toggles only where the id changes, so runs are differences of toggles.
fn instance_runs(ids: &[u32], w: usize, h: usize) -> std::collections::BTreeMap<u32, (Vec<u64>, [usize; 4], u64)> {
    use std::collections::BTreeMap;
    let mut toggles: BTreeMap<u32, Vec<u64>> = BTreeMap::new();
    let mut boxes: BTreeMap<u32, ([usize; 4], u64)> = BTreeMap::new();
    let mut prev = 0u32;
    let mut pos = 0u64;
    for x in 0..w {
        for y in 0..h {
            let id = ids[y * w + x];
            if id != prev {
                if prev != 0 {
                    toggles.entry(prev).or_default().push(pos);
                }
                if id != 0 {
                    toggles.entry(id).or_default().push(pos);
                }
                prev = id;
            }
            if id != 0 {
                let e = boxes.entry(id).or_insert(([usize::MAX, usize::MAX, 0, 0], 0));
                e.0 = [e.0[0].min(x), e.0[1].min(y), e.0[2].max(x), e.0[3].max(y)];
                e.1 += 1;
            }
            pos += 1;
        }
    }
    let total = pos;
    toggles
        .into_iter()
        .filter_map(|(id, t)| {
            let mut counts = Vec::with_capacity(t.len() + 2);
            let mut last = 0u64;
            for &p in &t {
                counts.push(p - last);
                last = p;
            }
            counts.push(total - last);
            boxes.get(&id).map(|&(bb, area)| (id, (counts, bb, area)))
        })
        .collect()
}

/// Instance annotations of one camera image from its id and depth images.
fn annotate(img: &CameraImage, bed: &scenes::Bed, image_id: u64, next_id: &mut u64) -> Vec<CocoAnnotation> {
    let (w, h) = (img.width as usize, img.height as usize);
    let (Some(ids), Some(depth)) = (&img.id, &img.depth_m) else { return Vec::new() };
    let runs = instance_runs(ids, w, h);
    let cfw = img.world_from_camera.inverse();
    let k = img.intrinsics;
    let mut out = Vec::new();
    for (inst, (counts, [x0, y0, x1, y1], area)) in runs {
        let spear = (inst < scenes::WEED_ID_BASE).then(|| bed.spear(inst)).flatten();
        let is_weed = inst >= scenes::WEED_ID_BASE && bed.weeds.iter().any(|wd| wd.id == inst);
        if spear.is_none() && !is_weed {
            continue; // fern stubs are clutter without a category
        }
        let keypoints = spear.map(|s| {
            let mut kp = [0.0; 6];
            for (j, p) in [s.base_m, s.tip_m].iter().enumerate() {
                let q = cfw.transform_point3(*p);
                let Some([u, v]) = k.project([f64::from(q.x), f64::from(q.y), f64::from(q.z)]) else { continue };
                let (u, v) = if img.distortion.iter().any(|d| *d != 0.0) {
                    let (xd, yd) = render::distort(&img.distortion, f64::from(q.x / q.z), f64::from(q.y / q.z));
                    (k.fx * xd + k.cx, k.fy * yd + k.cy)
                } else {
                    (u, v)
                };
                let (ui, vi) = (u.round(), v.round());
                if ui < 0.0 || vi < 0.0 || ui >= w as f64 || vi >= h as f64 {
                    continue; // outside the image: v = 0
                }
                let i = vi as usize * w + ui as usize;
                // Visible (2) when the depth there reaches the keypoint, else occluded (1).
                let visible = ids[i] == inst || depth[i] >= q.z - 0.5 * s.diameter_m - 0.004;
                kp[3 * j] = u;
                kp[3 * j + 1] = v;
                kp[3 * j + 2] = if visible { 2.0 } else { 1.0 };
            }
            kp
        });
        out.push(CocoAnnotation {
            id: *next_id,
            image_id,
            category_id: if spear.is_some() { 1 } else { 2 },
            instance_id: inst,
            segmentation: Rle { counts, size: [img.height, img.width] },
            area,
            bbox: [x0 as f64, y0 as f64, (x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64],
            iscrowd: 0,
            num_keypoints: keypoints.map(|kp| u32::from(kp[2] > 0.0) + u32::from(kp[5] > 0.0)),
            keypoints,
        });
        *next_id += 1;
    }
    out
}

/// Writes `coco/annotations.json` and `depth/intrinsics.json` from every finished
/// sample found in the output folder (all shards), in sample order. Called after each
/// run; `dataset-merge` is the same step for shards written on other machines.
///
/// # Errors
/// Unreadable per-sample files or a failed write.
pub fn finalise(cfg: &DatasetConfig, out: &Path) -> Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(out.join("coco/samples"))
        .with_context(|| format!("cannot list {}", out.join("coco/samples").display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    entries.sort();
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for p in &entries {
        let s: SampleCoco = serde_json::from_slice(&std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?)
            .with_context(|| format!("cannot parse {}", p.display()))?;
        images.extend(s.images);
        annotations.extend(s.annotations);
    }
    if cfg.formats.coco {
        let coco = serde_json::json!({
            "info": {"description": "harvest-twin synthetic asparagus dataset", "version": env!("CARGO_PKG_VERSION")},
            "licenses": [],
            "categories": [
                {"id": 1, "name": "asparagus_spear", "supercategory": "plant", "keypoints": ["base", "tip"], "skeleton": [[1, 2]]},
                {"id": 2, "name": "weed", "supercategory": "plant"}
            ],
            "images": images,
            "annotations": annotations,
        });
        let p = out.join("coco/annotations.json");
        crate::io::write_atomic(&p, &serde_json::to_vec(&coco)?)?;
    }
    if cfg.formats.depth {
        let k = cfg.scene.cameras.intrinsics();
        let intr = serde_json::json!({
            "width": cfg.scene.cameras.width,
            "height": cfg.scene.cameras.height,
            "K": k.matrix(),
            "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
            "distortion": cfg.scene.cameras.distortion,
            "depth_unit_m": 0.001,
            "depth_along": "optical axis (camera z); 0 = no surface",
        });
        let p = out.join("depth/intrinsics.json");
        crate::io::write_atomic(&p, &serde_json::to_vec_pretty(&intr)?)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::instance_runs;

    #[test]
    fn instance_runs_match_a_direct_column_major_encoding() {
        let (w, h) = (5, 4);
        let ids: Vec<u32> = vec![0, 1, 1, 0, 2, 0, 1, 0, 0, 2, 3, 3, 0, 0, 2, 0, 0, 0, 1, 2];
        let runs = instance_runs(&ids, w, h);
        for (&id, (counts, bbox, area)) in &runs {
            let mut direct = Vec::new();
            let (mut cur, mut run) = (false, 0u64);
            for x in 0..w {
                for y in 0..h {
                    let v = ids[y * w + x] == id;
                    if v != cur {
                        direct.push(run);
                        (cur, run) = (v, 0);
                    }
                    run += 1;
                }
            }
            direct.push(run);
            assert_eq!(counts, &direct, "id {id}");
            assert_eq!(*area, ids.iter().filter(|&&i| i == id).count() as u64);
            let xs: Vec<usize> = (0..w * h).filter(|&i| ids[i] == id).map(|i| i % w).collect();
            assert_eq!((bbox[0], bbox[2]), (*xs.iter().min().unwrap(), *xs.iter().max().unwrap()));
        }
        assert_eq!(runs.keys().copied().collect::<Vec<_>>(), vec![1, 2, 3]);
    }
}
