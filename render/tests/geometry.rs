//! The renderer's geometry against independent truth: ids where the scene's spears
//! project, depth equal to the analytic ray/heightfield distance, determinism, and
//! sensor noise that follows the frame seed with the camera's noise parameters.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use glam::{DVec3, Vec3};
use render::{CameraParams, Outputs};

fn params() -> CameraParams {
    CameraParams { width: 640, height: 480, shot_noise: 0.0, read_noise: 0.0, ..CameraParams::default() }
}

#[test]
fn spears_project_onto_their_ids() {
    let mut checked = 0;
    let mut hits = 0;
    let mut misses = Vec::new();
    for rig_x in [0.0f32, 1.5, 3.0] {
        let r = common::render_default(&params(), rig_x, Outputs::ALL, 3);
        for img in &r.images {
            let k = img.intrinsics;
            let camera_from_world = img.world_from_camera.inverse();
            let depth = img.depth_m.as_ref().unwrap();
            let ids = img.id.as_ref().unwrap();
            for s in &r.bed.spears {
                let p = camera_from_world.transform_point3(s.point_at(0.5));
                let Some([u, v]) = k.project([f64::from(p.x), f64::from(p.y), f64::from(p.z)]) else { continue };
                let (ui, vi) = (u.round(), v.round());
                if ui < 1.0 || vi < 1.0 || ui >= f64::from(img.width - 1) || vi >= f64::from(img.height - 1) {
                    continue;
                }
                let i = vi as usize * img.width as usize + ui as usize;
                // Not occluded: the first surface along the ray is this spear's front,
                // within a diameter (plus 5 mm) of the centreline point.
                if depth[i] < p.z - 1.5 * s.diameter_m - 0.005 {
                    continue;
                }
                checked += 1;
                if ids[i] == s.id {
                    hits += 1;
                } else {
                    misses.push((img.name.clone(), s.id, ids[i]));
                }
            }
        }
    }
    assert!(checked >= 40, "only {checked} unoccluded spear points in view");
    let rate = hits as f64 / checked as f64;
    assert!(rate >= 0.98, "{hits}/{checked} spears hold their id at the projected mid point; misses {misses:?}");
}

#[test]
fn ground_depth_equals_ray_heightfield_distance() {
    let r = common::render_default(&params(), 1.0, Outputs::ALL, 5);
    let e = &r.bed.enclosure;
    let rig_from_world = r.world_from_rig.inverse();
    let mut compared = 0;
    let mut worst: f64 = 0.0;
    for img in &r.images {
        let k = img.intrinsics;
        let depth = img.depth_m.as_ref().unwrap();
        let ids = img.id.as_ref().unwrap();
        let (w, h) = (img.width as usize, img.height as usize);
        let origin = img.world_from_camera.translation.into();
        for v in (2..h - 2).step_by(5) {
            for u in (2..w - 2).step_by(5) {
                // Only soil pixels well inside a soil region (no spear or leaf edge near).
                let near_object =
                    (-2i64..=2).any(|dv| (-2i64..=2).any(|du| ids[((v as i64 + dv) as usize) * w + (u as i64 + du) as usize] != 0));
                if near_object {
                    continue;
                }
                // The ray through the pixel centre, with unit camera z: t is the depth.
                let d_cam = Vec3::new(((u as f64 - k.cx) / k.fx) as f32, ((v as f64 - k.cy) / k.fy) as f32, 1.0);
                let d = img.world_from_camera.transform_vector3(d_cam);
                let Some(t) = r.bed.soil.raycast(origin, d, 5.0) else { continue };
                let hit = rig_from_world.transform_point3(origin + d * t);
                let inside = hit.x > e.x_range_m[0] + 0.03 && hit.x < e.x_range_m[1] - 0.03 && hit.y.abs() < e.half_width_m - 0.03;
                if !inside {
                    continue; // the wall is in front of that soil
                }
                let err = (f64::from(depth[v * w + u]) - f64::from(t)).abs();
                worst = worst.max(err);
                assert!(err < 0.002, "{} pixel ({u}, {v}): depth {} m vs ray {} m", img.name, depth[v * w + u], t);
                compared += 1;
            }
        }
    }
    assert!(compared > 5000, "only {compared} soil pixels compared");
    eprintln!("{compared} soil pixels, worst depth error {:.3} mm", worst * 1e3);
}

/// sRGB8 level to linear intensity (IEC 61966-2-1).
fn linear_from_srgb(level: f64) -> f64 {
    let s = level / 255.0;
    if s <= 0.04045 { s / 12.92 } else { ((s + 0.055) / 1.055).powf(2.4) }
}

/// Slope of the sRGB encoding at linear intensity `c`, levels per unit of intensity.
fn srgb_levels_per_linear(c: f64) -> f64 {
    255.0 * if c <= 0.003_130_8 { 12.92 } else { 1.055 / 2.4 * c.powf(1.0 / 2.4 - 1.0) }
}

#[test]
fn rendering_is_deterministic() {
    let p = CameraParams { width: 320, height: 240, ..CameraParams::default() };
    let a = common::render_default_frame(&p, 2.0, Outputs::ALL, 9, 7);
    let b = common::render_default_frame(&p, 2.0, Outputs::ALL, 9, 7);
    for (x, y) in a.images.iter().zip(&b.images) {
        assert!(x.rgb == y.rgb, "{}: colour differs", x.name);
        assert!(x.depth_m == y.depth_m && x.id == y.id, "{}: depth or ids differ", x.name);
    }
    // Another frame seed draws other sensor noise: the geometry stays, the colour of
    // nearly every pixel moves, by as much as the shot and read noise predict.
    let c = common::render_default_frame(&p, 2.0, Outputs::ALL, 9, 8);
    for (x, y) in a.images.iter().zip(&c.images) {
        assert!(x.depth_m == y.depth_m && x.id == y.id, "{}: depth or ids depend on the frame seed", x.name);
        let pixels = x.rgb.len() / 3;
        let differing = x.rgb.chunks(3).zip(y.rgb.chunks(3)).filter(|(s, t)| s != t).count();
        let fraction = differing as f64 / pixels as f64;
        // Noise added in linear light with variance shot·c + read², then sRGB-encoded:
        // the difference of two independent draws has twice that variance (in levels,
        // through the encoding's slope) plus twice the rounding variance 1/12. Channels
        // near 0 or 255 are left out: clamping there shrinks the noise.
        let (mut observed, mut predicted, mut channels) = (0.0, 0.0, 0usize);
        for (&s, &t) in x.rgb.iter().zip(&y.rgb) {
            if !(24..=231).contains(&s) || !(24..=231).contains(&t) {
                continue;
            }
            let lin = linear_from_srgb(0.5 * (f64::from(s) + f64::from(t)));
            let sigma_lin = (lin * f64::from(p.shot_noise) + f64::from(p.read_noise).powi(2)).sqrt();
            let sigma = sigma_lin * srgb_levels_per_linear(lin);
            predicted += 2.0 * sigma * sigma + 2.0 / 12.0;
            observed += (f64::from(s) - f64::from(t)).powi(2);
            channels += 1;
        }
        let ratio = observed / predicted;
        eprintln!(
            "{}: {:.1} % of pixels differ; rms difference {:.2} levels, predicted {:.2} over {channels} channels",
            x.name,
            100.0 * fraction,
            (observed / channels as f64).sqrt(),
            (predicted / channels as f64).sqrt()
        );
        assert!(fraction > 0.95, "{}: only {:.1} % of pixels change with the frame seed", x.name, 100.0 * fraction);
        assert!(channels > pixels, "{}: only {channels} channels away from 0 and 255", x.name);
        assert!(
            (0.8..1.25).contains(&ratio),
            "{}: squared colour difference between frame seeds is {ratio:.2} times what shot noise {} and read noise {} predict",
            x.name,
            p.shot_noise,
            p.read_noise
        );
    }
}

#[test]
fn camera_poses_follow_the_rig_and_intrinsics_scale() {
    let p = params();
    let r = common::render_default(&p, 0.5, Outputs::RGB, 1);
    let k = p.intrinsics();
    assert!((k.fx - 1014.49 * 640.0 / 2048.0).abs() < 0.01);
    for (img, m) in r.images.iter().zip(&r.bed.enclosure.rig.cameras) {
        let expected: DVec3 = (m.position_m + Vec3::new(0.5, 0.0, 0.0)).as_dvec3();
        assert!((img.world_from_camera.translation.as_dvec3() - expected).length() < 1e-6);
        // The optical axis (camera +z) points at the mount's look-at point.
        let axis = img.world_from_camera.transform_vector3(Vec3::Z);
        let to_target = (m.look_at_m - m.position_m).normalize();
        assert!(axis.dot(to_target) > 0.99999);
    }
}
