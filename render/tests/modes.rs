//! Lighting modes and lens distortion against independent expectations: a failed LED
//! or a dim enclosure removes light; cover-off daylight brightens the bed; with
//! Brown-Conrady distortion, spear ids sit where the distortion model (applied to the
//! pinhole projection) puts them.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use glam::{Affine3A, Vec3};
use render::{CameraParams, LightingMode, LightingParams, Outputs, Renderer, distort};
use scenes::BedParams;

fn mean_brightness(lighting: &LightingParams) -> f64 {
    let p = CameraParams { width: 256, height: 192, shot_noise: 0.0, read_noise: 0.0, ..CameraParams::default() };
    let bed = scenes::generate(&BedParams::default(), 4).unwrap();
    let mounts = &bed.enclosure.rig.cameras;
    let poses: Vec<Affine3A> = mounts.iter().map(scenes::CameraMount::rig_from_camera).collect();
    let names: Vec<String> = mounts.iter().map(|c| c.name.clone()).collect();
    let mut r = Renderer::new(&p, 3).unwrap();
    r.load_bed(&bed).unwrap();
    let imgs = r.render(Affine3A::from_translation(Vec3::new(1.0, 0.0, 0.0)), &poses, &names, lighting, Outputs::RGB, 1).unwrap();
    let sum: u64 = imgs.iter().flat_map(|i| i.rgb.iter()).map(|&c| u64::from(c)).sum();
    sum as f64 / imgs.iter().map(|i| i.rgb.len()).sum::<usize>() as f64
}

#[test]
fn light_failures_and_dimming_remove_light_and_daylight_adds_it() {
    let nominal = mean_brightness(&LightingParams::default());
    let one_failed = mean_brightness(&LightingParams { failed_lights: vec![0], ..Default::default() });
    let dim = mean_brightness(&LightingParams { led_intensity: 0.4, ..Default::default() });
    let cover_off = mean_brightness(&LightingParams { mode: LightingMode::CoverOff, ..Default::default() });
    assert!(one_failed < nominal - 1.0, "one failed {one_failed} vs nominal {nominal}");
    assert!(dim < one_failed, "dim {dim} vs one failed {one_failed}");
    assert!(cover_off > nominal, "cover off {cover_off} vs nominal {nominal}");
    assert!(nominal > 20.0 && nominal < 200.0, "nominal mean level {nominal}");
}

#[test]
fn distorted_images_put_ids_where_the_model_projects() {
    let d = [-0.12, 0.03, 0.0005, -0.0003, 0.0];
    let p = CameraParams { width: 640, height: 480, distortion: d, shot_noise: 0.0, read_noise: 0.0, ..CameraParams::default() };
    let bed = scenes::generate(&BedParams::default(), 8).unwrap();
    let mounts = &bed.enclosure.rig.cameras;
    let poses: Vec<Affine3A> = mounts.iter().map(scenes::CameraMount::rig_from_camera).collect();
    let names: Vec<String> = mounts.iter().map(|c| c.name.clone()).collect();
    let mut r = Renderer::new(&p, 3).unwrap();
    r.load_bed(&bed).unwrap();
    let (mut checked, mut hits) = (0, 0);
    for rig_x in [0.5f32, 2.0, 3.5] {
        let imgs = r
            .render(Affine3A::from_translation(Vec3::new(rig_x, 0.0, 0.0)), &poses, &names, &LightingParams::default(), Outputs::ALL, 1)
            .unwrap();
        for img in &imgs {
            let k = img.intrinsics;
            let cfw = img.world_from_camera.inverse();
            let (depth, ids) = (img.depth_m.as_ref().unwrap(), img.id.as_ref().unwrap());
            for s in &bed.spears {
                let q = cfw.transform_point3(s.point_at(0.5));
                if q.z <= 0.05 {
                    continue;
                }
                let (xd, yd) = distort(&d, f64::from(q.x / q.z), f64::from(q.y / q.z));
                let (u, v) = ((k.fx * xd + k.cx).round(), (k.fy * yd + k.cy).round());
                if u < 1.0 || v < 1.0 || u >= f64::from(img.width - 1) || v >= f64::from(img.height - 1) {
                    continue;
                }
                let i = v as usize * img.width as usize + u as usize;
                if depth[i] < q.z - 1.5 * s.diameter_m - 0.005 {
                    continue; // occluded
                }
                checked += 1;
                hits += usize::from(ids[i] == s.id);
            }
        }
    }
    assert!(checked >= 30, "only {checked} spear points checked");
    assert!(hits as f64 >= 0.95 * checked as f64, "{hits}/{checked} ids at distorted projections");
}
