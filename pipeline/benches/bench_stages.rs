//! Criterion benchmarks of each stage and of a whole three-camera timestep at 2048x1536
//! and 1024x768, on ray-cast synthetic frames (pipeline::synthetic).
//!
//! `CARGO_TARGET_DIR=/work/target-pipeline cargo bench -p pipeline --bench bench_stages`
//! The inputs are also written to `$PIPELINE_BENCH_DIR` (default /tmp/pipeline-bench)
//! for `benches/opencv_compare.py`, which times OpenCV on the same images.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use image::{GrayImage, RgbImage};
use pipeline::config::PipelineConfig;
use pipeline::flow::ground_motion;
use pipeline::ground::{GroundGrid, GroundWarpMap, project_to_ground};
use pipeline::hypotheses::{CameraGeometry, extract_blobs, find_hypotheses, line_mask, threshold_and_close, toe_angle_px};
use pipeline::probability::{ColourModel, ycbcr_image};
use pipeline::synthetic::{SyntheticSpear, render};
use pipeline::{Calibration, Pipeline};
use std::hint::black_box;
use std::io::Write;

fn spears() -> Vec<SyntheticSpear> {
    let mut v = Vec::new();
    // A dense bed: 12 spears over the first metre.
    for i in 0..12u32 {
        let f = f64::from(i);
        v.push(SyntheticSpear {
            base_m: [0.3 + 0.07 * f, -0.35 + ((f * 0.37) % 0.7)],
            height_m: 0.08 + (f * 0.023) % 0.25,
            diameter_m: 0.008 + (f * 0.0013) % 0.01,
            taper: 0.75,
        });
    }
    v
}

fn bench_resolution(c: &mut Criterion, width: u32, height: u32) {
    let calib = Calibration::nominal(width, height).unwrap();
    let cfg = PipelineConfig::default();
    let sp = spears();
    let frame_a: Vec<RgbImage> = calib.cameras.iter().map(|cam| render(cam, 0.0, &sp)).collect();
    let frame_b: Vec<RgbImage> = calib.cameras.iter().map(|cam| render(cam, 1.0 / 30.0, &sp)).collect();
    let grid = GroundGrid::new(&cfg.ground).unwrap();
    let g = &cfg.ground;
    let flow_grid = GroundGrid::from_bounds(g.x_min_m, g.x_max_m, g.y_min_m, g.y_max_m, cfg.flow.m_per_px).unwrap();
    let cam = &calib.cameras[1];
    let img = &frame_a[1];
    let wm = GroundWarpMap::new(cam, &grid).unwrap();
    let crop = wm.crop;
    let model = ColourModel::fit(img, crop, &cfg.probability).unwrap();
    let mut prob = vec![0u8; crop.2 as usize * crop.3 as usize];
    model.map_crop(img, crop, &mut prob).unwrap();
    let mut ground = GrayImage::new(grid.width_px, grid.height_px);
    wm.warp_into(&prob, &mut ground).unwrap();
    let full_prob = {
        let mut m = GrayImage::new(width, height);
        model.map_crop(img, (0, 0, width, height), &mut m).unwrap();
        m
    };
    let geo: Vec<CameraGeometry> = calib.cameras.iter().map(|c| CameraGeometry { foot_m: c.foot_m(), height_m: c.centre_m().z }).collect();
    let grounds: Vec<GrayImage> = calib
        .cameras
        .iter()
        .zip(&frame_a)
        .map(|(c, im)| {
            let w = GroundWarpMap::new(c, &grid).unwrap();
            let m = ColourModel::fit(im, w.crop, &cfg.probability).unwrap();
            let mut p = vec![0u8; w.crop.2 as usize * w.crop.3 as usize];
            m.map_crop(im, w.crop, &mut p).unwrap();
            let mut gi = GrayImage::new(grid.width_px, grid.height_px);
            w.warp_into(&p, &mut gi).unwrap();
            gi
        })
        .collect();
    let mask = line_mask(cfg.hypotheses.closing_length_px, toe_angle_px(&geo[1], &grid));
    let closed = threshold_and_close(&ground, cfg.hypotheses.probability_threshold, &mask);
    let fwm = GroundWarpMap::new_full_image(cam, &flow_grid).unwrap();
    let luma_of = |im: &RgbImage| {
        let raw = im.as_raw();
        let mut f = vec![0u8; (flow_grid.width_px * flow_grid.height_px) as usize];
        fwm.warp_with(
            |j| (77 * u32::from(raw[3 * j]) + 150 * u32::from(raw[3 * j + 1]) + 29 * u32::from(raw[3 * j + 2]) + 128) >> 8,
            &mut f,
        );
        f
    };
    let (fa, fb) = (luma_of(&frame_a[1]), luma_of(&frame_b[1]));

    // Inputs for the OpenCV comparison.
    let dir = std::path::PathBuf::from(std::env::var("PIPELINE_BENCH_DIR").unwrap_or_else(|_| "/tmp/pipeline-bench".into()))
        .join(format!("{width}x{height}"));
    std::fs::create_dir_all(&dir).unwrap();
    img.save(dir.join("cam1.png")).unwrap();
    full_prob.save(dir.join("prob_cam1.png")).unwrap();
    closed.save(dir.join("closed_cam1.png")).unwrap();
    let mut bin = ground.clone();
    for p in bin.iter_mut() {
        *p = if f64::from(*p) >= cfg.hypotheses.probability_threshold * 255.0 { 255 } else { 0 };
    }
    bin.save(dir.join("binary_cam1.png")).unwrap();
    GrayImage::from_raw(flow_grid.width_px, flow_grid.height_px, fa.clone()).unwrap().save(dir.join("flow_prev.png")).unwrap();
    GrayImage::from_raw(flow_grid.width_px, flow_grid.height_px, fb.clone()).unwrap().save(dir.join("flow_next.png")).unwrap();
    let h = cam.ground_homography() * grid.ground_from_pixel_matrix();
    let mut f = std::fs::File::create(dir.join("meta.json")).unwrap();
    let hm: Vec<Vec<f64>> = (0..3).map(|r| (0..3).map(|k| h[(r, k)]).collect()).collect();
    writeln!(
        f,
        "{}",
        serde_json::json!({
            "image_from_cell": hm, "grid": [grid.width_px, grid.height_px],
            "closing_length_px": cfg.hypotheses.closing_length_px, "toe_angle_rad": toe_angle_px(&geo[1], &grid),
            "flow_grid": [flow_grid.width_px, flow_grid.height_px], "flow_points": [cfg.flow.grid_cols, cfg.flow.grid_rows],
            "pyramid_levels": cfg.flow.pyramid_levels,
        })
    )
    .unwrap();

    let mut group = c.benchmark_group(format!("{width}x{height}"));
    group.sample_size(20);
    group.bench_function("ycbcr_full_image", |b| {
        let mut out = Vec::new();
        b.iter(|| {
            ycbcr_image(img, &mut out);
            black_box(&out);
        });
    });
    group.bench_function("probability_fit", |b| b.iter(|| black_box(ColourModel::fit(img, crop, &cfg.probability).unwrap())));
    group.bench_function("probability_map_crop", |b| {
        let mut buf = vec![0u8; prob.len()];
        b.iter(|| model.map_crop_spans(img, crop, &wm.row_spans, black_box(&mut buf)).unwrap());
    });
    group.bench_function("warp_map_roi", |b| {
        let mut out = vec![0u8; (grid.width_px * grid.height_px) as usize];
        b.iter(|| wm.warp_into(&prob, black_box(&mut out)).unwrap());
    });
    group.bench_function("warp_imageproc_roi", |b| b.iter(|| black_box(project_to_ground(&full_prob, cam, &grid).unwrap())));
    group.bench_function("threshold_close", |b| {
        b.iter(|| black_box(threshold_and_close(&ground, cfg.hypotheses.probability_threshold, &mask)));
    });
    group.bench_function("blobs", |b| b.iter(|| black_box(extract_blobs(&closed, 1, &geo[1], &grid, &cfg.hypotheses).unwrap())));
    group.bench_function("hypotheses_3cam", |b| b.iter(|| black_box(find_hypotheses(&grounds, &geo, &grid, &cfg.hypotheses).unwrap())));
    group.bench_function("flow_lk", |b| b.iter(|| black_box(ground_motion(&fa, &fb, &flow_grid, [0.0, 0.0], &cfg.flow).unwrap())));
    // The timestep as configured by default, and without the toe-end walk's head cue
    // (with it, stage 1 fits a head model per camera and stage 3 reads it at the cells
    // the walk visits).
    let mut no_head = cfg.clone();
    no_head.hypotheses.toe_end_head_threshold = 1.0;
    for (name, config) in [("timestep_3cam", &cfg), ("timestep_3cam_no_head_cue", &no_head)] {
        group.bench_function(name, |b| {
            let mut p = Pipeline::new(&calib, config.clone()).unwrap();
            let (ra, rb): (Vec<&RgbImage>, Vec<&RgbImage>) = (frame_a.iter().collect(), frame_b.iter().collect());
            let mut k = 0u32;
            b.iter(|| {
                k += 1;
                let imgs = if k.is_multiple_of(2) { &ra } else { &rb };
                black_box(p.step(imgs, f64::from(k) / 30.0).unwrap());
            });
        });
    }
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_resolution(c, 2048, 1536);
    bench_resolution(c, 1024, 768);
}

criterion_group!(stages, benches);
criterion_main!(stages);
