//! Overlays like thesis figure 4.12: the summed ground image with each camera's blobs
//! (tinted red / green / blue for cam0 / cam1 / cam2), their fitted lines, hypotheses
//! (triangles and means; accepted in white, rejected in grey), track covariance ellipses
//! (3 sigma, magnified), tracks (yellow: valid, orange: tentative) and harvest marks
//! (magenta discs); below it each camera's image with the projected targets.

use crate::calib::Camera;
use crate::decision::HarvestTarget;
use crate::ground::GroundGrid;
use crate::pipeline::StepOutput;
use image::{Rgb, RgbImage, imageops};
use imageproc::drawing::{draw_cross_mut, draw_filled_circle_mut, draw_hollow_circle_mut, draw_line_segment_mut};
use nalgebra::{Matrix2, Vector2, Vector3};

const CAMERA_TINT: [[u8; 3]; 3] = [[255, 60, 60], [60, 255, 60], [80, 120, 255]];
/// Ellipses are drawn at 3 sigma and magnified so that 1 mm covariances are visible.
const ELLIPSE_SIGMAS: f64 = 3.0;
const ELLIPSE_MAGNIFY: f64 = 5.0;

fn px(grid: &GroundGrid, p: &Vector2<f64>) -> (f32, f32) {
    let (c, r) = grid.pixel_from_ground(p);
    (c as f32, r as f32)
}

fn ellipse(img: &mut RgbImage, grid: &GroundGrid, centre: &Vector2<f64>, cov: &Matrix2<f64>, colour: Rgb<u8>) {
    let eig = cov.symmetric_eigen();
    let scale = ELLIPSE_SIGMAS * ELLIPSE_MAGNIFY;
    let pts: Vec<(f32, f32)> = (0..=48)
        .map(|k| {
            let a = f64::from(k) / 48.0 * std::f64::consts::TAU;
            let mut off = Vector2::zeros();
            for j in 0..2 {
                off += eig.eigenvectors.column(j) * (eig.eigenvalues[j].max(0.0).sqrt() * scale * if j == 0 { a.cos() } else { a.sin() });
            }
            px(grid, &(centre + off))
        })
        .collect();
    for w in pts.windows(2) {
        draw_line_segment_mut(img, w[0], w[1], colour);
    }
}

/// Draws the ground overlay of one step.
#[must_use]
pub fn ground_overlay(step: &StepOutput, grid: &GroundGrid, targets: &[HarvestTarget]) -> RgbImage {
    let (w, h) = (grid.width_px, grid.height_px);
    let mut img = RgbImage::new(w, h);
    // Summed probability as grey, blobs tinted per camera.
    for (i, p) in img.pixels_mut().enumerate() {
        let sum: u32 = step.ground.iter().map(|g| u32::from(g.as_raw().get(i).copied().unwrap_or(0))).sum();
        let grey = (sum / 3).min(255) as u8 / 2;
        let mut c = [grey; 3];
        for (cam, m) in step.hypotheses.masks.iter().enumerate() {
            if m.as_raw().get(i).copied().unwrap_or(0) > 0 {
                for k in 0..3 {
                    c[k] = c[k].saturating_add(CAMERA_TINT[cam][k] / 2);
                }
            }
        }
        *p = Rgb(c);
    }
    for b in &step.hypotheses.blobs {
        let a = b.centroid_m - b.direction * b.extent_m.0;
        let e = b.centroid_m + b.direction * b.extent_m.1;
        draw_line_segment_mut(&mut img, px(grid, &a), px(grid, &e), Rgb(CAMERA_TINT[b.camera]));
    }
    for hyp in &step.hypotheses.hypotheses {
        let colour = if hyp.accepted() { Rgb([255, 255, 255]) } else { Rgb([120, 120, 120]) };
        for k in 0..3 {
            draw_line_segment_mut(&mut img, px(grid, &hyp.vertices_m[k]), px(grid, &hyp.vertices_m[(k + 1) % 3]), colour);
        }
        if hyp.accepted() {
            let (c, r) = px(grid, &hyp.mean_m);
            draw_cross_mut(&mut img, colour, c as i32, r as i32);
            ellipse(&mut img, grid, &hyp.mean_m, &hyp.covariance_m2, Rgb([200, 200, 255]));
        }
    }
    for t in &step.tracks {
        let p = Vector2::new(t.state[0], t.state[1]);
        let cov = Matrix2::new(t.covariance[0][0], t.covariance[0][1], t.covariance[1][0], t.covariance[1][1]);
        let colour = if t.valid { Rgb([255, 230, 0]) } else { Rgb([255, 140, 0]) };
        ellipse(&mut img, grid, &p, &cov, colour);
    }
    for tg in targets {
        let (c, r) = px(grid, &Vector2::new(tg.x_m, tg.y_m));
        draw_filled_circle_mut(&mut img, (c as i32, r as i32), 6, Rgb([255, 0, 255]));
    }
    img
}

/// Draws targets into a camera image (full resolution): the cut point and the base.
pub fn draw_targets_on_camera(img: &mut RgbImage, camera: &Camera, targets: &[HarvestTarget], scale: f64) {
    for tg in targets {
        let top = Vector3::new(tg.x_m, tg.y_m, tg.height_m);
        let base = Vector3::new(tg.x_m, tg.y_m, 0.0);
        let cut = Vector3::from(tg.cut_point_m);
        let (Some(b), Some(t), Some(c)) = (camera.project(&base), camera.project(&top), camera.project(&cut)) else { continue };
        let s = |p: nalgebra::Point2<f64>| ((p.x * scale) as f32, (p.y * scale) as f32);
        draw_line_segment_mut(img, s(b), s(t), Rgb([255, 0, 255]));
        let (cx, cy) = s(c);
        draw_hollow_circle_mut(img, (cx as i32, cy as i32), 8, Rgb([255, 0, 255]));
    }
}

/// The full overlay: ground overlay on top, the three camera images (scaled to a third
/// of the ground overlay's width each, at least 320 px) below, with projected targets.
#[must_use]
pub fn compose_overlay(
    step: &StepOutput,
    grid: &GroundGrid,
    cameras: &[Camera],
    images: &[&RgbImage],
    targets: &[HarvestTarget],
) -> RgbImage {
    let top = ground_overlay(step, grid, targets);
    let cell_w = (top.width() / 3).max(320);
    let mut thumbs = Vec::new();
    for (cam, img) in cameras.iter().zip(images) {
        let scale = f64::from(cell_w) / f64::from(img.width().max(1));
        let cell_h = (f64::from(img.height()) * scale).round().max(1.0) as u32;
        let mut t = imageops::resize(*img, cell_w, cell_h, imageops::FilterType::Triangle);
        draw_targets_on_camera(&mut t, cam, targets, scale);
        thumbs.push(t);
    }
    let thumbs_h = thumbs.iter().map(RgbImage::height).max().unwrap_or(0);
    let width = top.width().max(cell_w * 3);
    let mut out = RgbImage::new(width, top.height() + thumbs_h);
    imageops::replace(&mut out, &top, 0, 0);
    for (i, t) in thumbs.iter().enumerate() {
        let x = i64::from(cell_w) * i64::try_from(i).unwrap_or(0);
        imageops::replace(&mut out, t, x, i64::from(top.height()));
    }
    out
}
