//! Stage 2: the homography maps ground points where the camera projects them, and the
//! precomputed warp map agrees with imageproc's homography warp.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use image::{GrayImage, Luma};
use nalgebra::Vector3;
use pipeline::Calibration;
use pipeline::config::GroundConfig;
use pipeline::ground::{GroundGrid, GroundWarpMap, project_to_ground};

#[test]
fn homography_is_the_projection_of_ground_points() {
    let calib = Calibration::nominal(2048, 1536).unwrap();
    for cam in &calib.cameras {
        let h = cam.ground_homography();
        // p3 ~ vanishing point of z; H = [p1 p2 p4] must agree with the full projection.
        for &(x, y) in &[(0.3, 0.0), (0.55, 0.2), (0.8, -0.4)] {
            let q = h * Vector3::new(x, y, 1.0);
            let p = cam.project_ground(x, y).unwrap();
            assert!((q.x / q.z - p.x).abs() < 1e-9 && (q.y / q.z - p.y).abs() < 1e-9);
        }
    }
    // All three optical axes hit the ground near (0.55, 0).
    for cam in &calib.cameras {
        let p = cam.project_ground(0.55, 0.0).unwrap();
        assert!((p.x - 1024.0).abs() < 1e-6 && (p.y - 768.0).abs() < 1e-6, "{p:?}");
    }
}

#[test]
fn warp_map_agrees_with_imageproc_warp() {
    let calib = Calibration::nominal(1024, 768).unwrap();
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    // A smooth test pattern (bilinear interpolation of both must agree closely).
    let map = GrayImage::from_fn(1024, 768, |x, y| {
        let v = 127.5 + 100.0 * ((f64::from(x) / 23.0).sin() * (f64::from(y) / 17.0).cos());
        Luma([v.round() as u8])
    });
    for cam in &calib.cameras {
        let reference = project_to_ground(&map, cam, &grid).unwrap();
        let wm = GroundWarpMap::new(cam, &grid).unwrap();
        let (x0, y0, w, h) = wm.crop;
        let crop: Vec<u8> = (y0..y0 + h).flat_map(|y| (x0..x0 + w).map(move |x| (x, y))).map(|(x, y)| map.get_pixel(x, y).0[0]).collect();
        let mut ours = vec![0u8; (grid.width_px * grid.height_px) as usize];
        wm.warp_into(&crop, &mut ours).unwrap();
        let mut worst = 0i32;
        let mut compared = 0;
        for (i, (a, b)) in ours.iter().zip(reference.as_raw()).enumerate() {
            let (col, row) = (i as u32 % grid.width_px, i as u32 / grid.width_px);
            if !wm.sees(col, row) || *b == 0 {
                continue;
            }
            compared += 1;
            worst = worst.max((i32::from(*a) - i32::from(*b)).abs());
        }
        assert!(compared > 500_000, "{compared}");
        assert!(worst <= 3, "camera {}: largest difference {worst}", cam.name);
    }
}

#[test]
fn wrong_image_size_and_bad_region_are_errors() {
    let calib = Calibration::nominal(1024, 768).unwrap();
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    assert!(project_to_ground(&GrayImage::new(640, 480), &calib.cameras[0], &grid).is_err());
    let bad = GroundConfig { x_min_m: 0.9, ..GroundConfig::default() };
    assert!(GroundGrid::new(&bad).is_err());
    // A region far beside the bed is not in the cameras' view.
    let far = GroundGrid::from_bounds(0.25, 0.85, 5.0, 6.0, 0.001).unwrap();
    assert!(GroundWarpMap::new(&calib.cameras[1], &far).is_err());
}

#[test]
fn gathered_warps_equal_the_per_cell_blend() {
    use pipeline::ground::luma_u8;
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let cfg = GroundConfig::default();
    let grid = GroundGrid::new(&cfg).unwrap();
    // The flow's coarser grid, as the pipeline builds it.
    let flow_grid = GroundGrid::from_bounds(cfg.x_min_m, cfg.x_max_m, cfg.y_min_m, cfg.y_max_m, 0.002).unwrap();
    for (w, h) in [(1024, 768), (2048, 1536)] {
        let calib = Calibration::nominal(w, h).unwrap();
        for cam in &calib.cameras {
            // The probability map's crop: its last cells sample the crop's last pixels.
            let wm = GroundWarpMap::new(cam, &grid).unwrap();
            let crop: Vec<u8> = (0..wm.crop.2 * wm.crop.3).map(|_| rng.random()).collect();
            let mut ours = vec![0u8; (grid.width_px * grid.height_px) as usize];
            wm.warp_into(&crop, &mut ours).unwrap();
            let mut per_cell = vec![0u8; ours.len()];
            wm.warp_with(|j| u32::from(crop[j]), &mut per_cell);
            assert_eq!(ours, per_cell, "{w}x{h} camera {}: warp_into", cam.name);
            // The luminance of the whole RGB image on the flow grid.
            let fwm = GroundWarpMap::new_full_image(cam, &flow_grid).unwrap();
            let rgb: Vec<u8> = (0..3 * w * h).map(|_| rng.random()).collect();
            let mut luma = vec![0u8; (flow_grid.width_px * flow_grid.height_px) as usize];
            fwm.warp_luma(&rgb, &mut luma).unwrap();
            let mut reference = vec![0u8; luma.len()];
            fwm.warp_rgb_with(&rgb, luma_u8, &mut reference).unwrap();
            assert_eq!(luma, reference, "{w}x{h} camera {}: warp_luma", cam.name);
            assert!(luma.iter().filter(|&&v| v != 0).count() > luma.len() / 2);
        }
    }
}

/// `rgb_at_cell` (the head cue's cell-by-cell colour) of a cropped map equals, channel by
/// channel, `warp_rgb_with` of the whole-image map on every cell, and is `None` exactly
/// where that map sees nothing.
#[test]
fn the_colour_at_a_cell_of_a_cropped_map_is_the_whole_image_warps() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let grid = GroundGrid::new(&GroundConfig::default()).unwrap();
    let (w, h) = (640u32, 480u32);
    let calib = Calibration::nominal(w, h).unwrap();
    for cam in &calib.cameras {
        let cropped = GroundWarpMap::new(cam, &grid).unwrap();
        assert!(cropped.crop.0 > 0 || cropped.crop.1 > 0 || cropped.crop.2 < w || cropped.crop.3 < h, "a real crop");
        let full = GroundWarpMap::new_full_image(cam, &grid).unwrap();
        let rgb: Vec<u8> = (0..3 * w * h).map(|_| rng.random()).collect();
        let channels: Vec<Vec<u8>> = (0..3)
            .map(|c| {
                let mut out = vec![0u8; (grid.width_px * grid.height_px) as usize];
                full.warp_rgb_with(&rgb, |p| p[c], &mut out).unwrap();
                out
            })
            .collect();
        let mut seen = 0usize;
        for row in 0..grid.height_px {
            for col in 0..grid.width_px {
                let i = (row * grid.width_px + col) as usize;
                let want = [channels[0][i], channels[1][i], channels[2][i]];
                match cropped.rgb_at_cell(&rgb, w, col, row) {
                    Some(got) => {
                        assert_eq!(got, want, "{} cell ({col}, {row})", cam.name);
                        seen += 1;
                    }
                    None => assert!(!full.sees(col, row), "{} cell ({col}, {row}) seen but not sampled", cam.name),
                }
            }
        }
        assert!(seen > (grid.width_px * grid.height_px) as usize / 2, "{}: {seen} cells", cam.name);
        assert_eq!(cropped.rgb_at_cell(&rgb, w, grid.width_px, 0), None, "outside the grid");
    }
}
