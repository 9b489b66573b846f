//! Criterion benchmark of the ground flow (stage 4a) on bench_stages' flow inputs, for
//! the comparison with OpenCV's `calcOpticalFlowPyrLK` (pipeline/benches/opencv_compare.py).
//!
//! `CARGO_TARGET_DIR=/work/target-lk cargo bench -p pipeline --bench bench_flow`
//! reads `$PIPELINE_BENCH_DIR/1024x768/flow_{prev,next}.png` (default /tmp/pipeline-bench;
//! run `cargo bench -p pipeline --bench bench_stages -- flow_lk` once to write them).
//! Functions: `ground_motion` (stateless, as bench_stages' `flow_lk`), `flow_state`
//! (the pipeline's case: each call's prev is the previous call's next), `pyramids` and
//! `track` (its two halves), and `kornia_lk` (kornia's `calc_optical_flow_pyr_lk` on the
//! same points and parameters: the implementation this one replaced).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use kornia_image::{Image, ImageSize};
use kornia_imgproc::optical_flow_pyr_lk::{BorderMode, PyrLKParams, calc_optical_flow_pyr_lk};
use pipeline::config::PipelineConfig;
use pipeline::flow::lk::{LkParams, Pyramid, track};
use pipeline::flow::{FlowState, ground_motion};
use pipeline::ground::GroundGrid;
use std::hint::black_box;

fn load(dir: &std::path::Path, name: &str) -> (u32, u32, Vec<u8>) {
    let p = dir.join(name);
    let img = image::open(&p).unwrap_or_else(|e| panic!("{}: {e} (run bench_stages -- flow_lk first)", p.display())).to_luma8();
    (img.width(), img.height(), img.into_raw())
}

fn bench(c: &mut Criterion) {
    let dir =
        std::path::PathBuf::from(std::env::var("PIPELINE_BENCH_DIR").unwrap_or_else(|_| "/tmp/pipeline-bench".into())).join("1024x768");
    let cfg = PipelineConfig::default();
    let g = &cfg.ground;
    let grid = GroundGrid::from_bounds(g.x_min_m, g.x_max_m, g.y_min_m, g.y_max_m, cfg.flow.m_per_px).unwrap();
    let (w, h, fa) = load(&dir, "flow_prev.png");
    let (_, _, fb) = load(&dir, "flow_next.png");
    assert_eq!((w, h), (grid.width_px, grid.height_px), "flow inputs do not match the default flow grid");
    let (w, h) = (w as usize, h as usize);
    let levels = cfg.flow.pyramid_levels;
    // The points ground_motion seeds (8 x 5 cell centres inside a 12 px margin).
    let m = 12.0f32;
    let (cols, rows) = (cfg.flow.grid_cols, cfg.flow.grid_rows);
    let pts: Vec<[f32; 2]> = (0..rows)
        .flat_map(|r| {
            (0..cols).map(move |c| {
                [m + (w as f32 - 2.0 * m) * (c as f32 + 0.5) / cols as f32, m + (h as f32 - 2.0 * m) * (r as f32 + 0.5) / rows as f32]
            })
        })
        .collect();

    let mut group = c.benchmark_group("flow_1024x768");
    group.sample_size(50);
    group.bench_function("ground_motion", |b| {
        b.iter(|| black_box(ground_motion(black_box(&fa), black_box(&fb), &grid, [0.0, 0.0], &cfg.flow).unwrap()));
    });
    group.bench_function("flow_state", |b| {
        let mut st = FlowState::new();
        let mut flip = false;
        b.iter(|| {
            flip = !flip;
            let (p, n) = if flip { (&fa, &fb) } else { (&fb, &fa) };
            black_box(st.ground_motion(p, n, &grid, [0.0, 0.0], &cfg.flow).unwrap())
        });
    });
    let (mut pa, mut pb) = (Pyramid::new(), Pyramid::new());
    // Built here too so that `track` runs when filtered alone.
    pa.build(&fa, w, h, levels).unwrap();
    pb.build(&fb, w, h, levels).unwrap();
    group.bench_function("pyramids", |b| {
        b.iter(|| {
            pa.build(black_box(&fa), w, h, levels).unwrap();
            pb.build(black_box(&fb), w, h, levels).unwrap();
        });
    });
    let params = LkParams { min_eigen_threshold: cfg.flow.min_eigen_threshold, ..LkParams::default() };
    group.bench_function("track", |b| b.iter(|| black_box(track(&pa, &pb, &pts, &pts, &params).unwrap())));
    group.bench_function("kornia_lk", |b| {
        let size = ImageSize { width: w, height: h };
        let kp = PyrLKParams {
            max_level: levels,
            use_initial_flow: true,
            border_mode: BorderMode::Reject,
            min_eigen_threshold: cfg.flow.min_eigen_threshold as f32,
            ..PyrLKParams::default()
        };
        b.iter(|| {
            let to_f32 = |v: &[u8]| v.iter().map(|&p| f32::from(p) / 255.0).collect::<Vec<f32>>();
            let ka = Image::<f32, 1>::new(size, to_f32(&fa)).unwrap();
            let kb = Image::<f32, 1>::new(size, to_f32(&fb)).unwrap();
            black_box(calc_optical_flow_pyr_lk(&ka, &kb, &pts, Some(&pts), &kp).unwrap())
        });
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
