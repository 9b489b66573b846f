//! `harvest-twin render`'s files read back against independent truth: the id PNGs
//! hold each spear's id where ground_truth.json's spear projects with the file's own
//! K and world_from_camera, the depth PNGs hold that point's depth in millimetres, and
//! calibration.toml agrees with ground_truth.json.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::PathBuf;

use scenarios::render_pass::{RenderPass, run};

fn mat4(v: &serde_json::Value) -> [[f64; 4]; 4] {
    let mut m = [[0.0; 4]; 4];
    for (i, row) in v.as_array().unwrap().iter().enumerate() {
        for (j, x) in row.as_array().unwrap().iter().enumerate() {
            m[i][j] = x.as_f64().unwrap();
        }
    }
    m
}

fn apply_inverse_rigid(m: &[[f64; 4]; 4], p: [f64; 3]) -> [f64; 3] {
    // camera_from_world = inverse(world_from_camera) for a rigid transform: R^T (p - t).
    let d = [p[0] - m[0][3], p[1] - m[1][3], p[2] - m[2][3]];
    [0, 1, 2].map(|j| m[0][j] * d[0] + m[1][j] * d[1] + m[2][j] * d[2])
}

#[test]
fn rendered_files_agree_with_ground_truth() {
    let mut sc = scenarios::Scenario::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/default.toml")).unwrap();
    sc.cameras.width = 512;
    sc.cameras.height = 384;
    sc.tractor.start_x_m = 0.5;
    let out = std::env::temp_dir().join(format!("harvest-twin-render-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let summary = run(&RenderPass { scenario: &sc, out: &out, frames: Some(3), progress: false }).unwrap();
    assert_eq!(summary.frames, 3);
    let gt: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("ground_truth.json")).unwrap()).unwrap();
    let calib: toml::Table = toml::from_str(&std::fs::read_to_string(out.join("calibration.toml")).unwrap()).unwrap();
    let cams = gt["cameras"].as_array().unwrap();
    let ccams = calib["camera"].as_array().unwrap();
    assert_eq!(cams.len(), 3);
    for (c, cc) in cams.iter().zip(ccams) {
        assert_eq!(c["name"].as_str(), cc["name"].as_str());
        assert_eq!(c["width"].as_i64(), cc["width"].as_integer());
        let k_gt = c["K"][0][0].as_f64().unwrap();
        let k_cal = cc["k"].as_array().unwrap()[0].as_array().unwrap()[0].as_float().unwrap();
        assert!((k_gt - k_cal).abs() < 1e-9);
        assert!((k_gt - 1014.4927 * 512.0 / 2048.0).abs() < 1e-3, "fx {k_gt}");
    }
    let (mut checked, mut hits) = (0, 0);
    // Spear mid points skipped: behind the camera, outside the image, hidden.
    let (mut spear_behind, mut spear_outside, mut spear_hidden) = (0, 0, 0);
    // Soil samples: compared, or skipped on an object, without a soil hit, behind a wall.
    let (mut soil_samples, mut soil_compared, mut soil_on_object, mut soil_no_hit, mut soil_walled) = (0, 0, 0, 0, 0);
    for f in gt["frames"].as_array().unwrap() {
        let index = f["index"].as_u64().unwrap();
        for (ci, c) in cams.iter().enumerate() {
            let name = c["name"].as_str().unwrap();
            let dir = out.join(format!("frames/{index:06}"));
            let ids = image::open(dir.join(format!("{name}_id.png"))).unwrap().into_luma16();
            let depth = image::open(dir.join(format!("{name}_depth.png"))).unwrap().into_luma16();
            assert!(image::open(dir.join(format!("{name}.png"))).unwrap().color() == image::ColorType::Rgb8);
            let wfc = mat4(&f["world_from_camera"][ci]);
            let (fx, fy, cx, cy) = (
                c["K"][0][0].as_f64().unwrap(),
                c["K"][1][1].as_f64().unwrap(),
                c["K"][0][2].as_f64().unwrap(),
                c["K"][1][2].as_f64().unwrap(),
            );
            for s in gt["spears"].as_array().unwrap() {
                let vec3 = |k: &str| -> Vec<f64> { s[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect() };
                let (b, a, c) = (vec3("base_m"), vec3("axis"), vec3("bend_per_m"));
                // The centreline at half length, from the file's own description of it.
                let d = 0.5 * s["length_m"].as_f64().unwrap();
                let mid = [0, 1, 2].map(|i| b[i] + a[i] * d + c[i] * 0.5 * d * d);
                let p = apply_inverse_rigid(&wfc, mid);
                if p[2] < 0.1 {
                    spear_behind += 1;
                    continue;
                }
                let (u, v) = ((fx * p[0] / p[2] + cx).round(), (fy * p[1] / p[2] + cy).round());
                if u < 0.0 || v < 0.0 || u >= 512.0 || v >= 384.0 {
                    spear_outside += 1;
                    continue;
                }
                let d_mm = f64::from(depth.get_pixel(u as u32, v as u32)[0]);
                let radius_mm = 500.0 * s["diameter_m"].as_f64().unwrap();
                if d_mm < 1000.0 * p[2] - 3.0 * radius_mm - 6.0 {
                    spear_hidden += 1;
                    continue; // something in front of it
                }
                checked += 1;
                if u64::from(ids.get_pixel(u as u32, v as u32)[0]) == s["id"].as_u64().unwrap() {
                    hits += 1;
                }
            }
            // Soil pixels: the depth PNG holds the ray/heightfield distance in mm.
            let bed = scenes::generate(&sc.bed, sc.run.seed).unwrap();
            let o = glam::Vec3::new(wfc[0][3] as f32, wfc[1][3] as f32, wfc[2][3] as f32);
            let rig_x = f["world_from_rig"][0][3].as_f64().unwrap() as f32;
            for (pu, pv) in (0..40).map(|i| (20 + (i * 97) % 470, 200 + (i * 37) % 180)) {
                soil_samples += 1;
                if ids.get_pixel(pu, pv)[0] != 0 {
                    soil_on_object += 1;
                    continue;
                }
                let dc = [(f64::from(pu) - cx) / fx, (f64::from(pv) - cy) / fy, 1.0];
                let dw = [0, 1, 2].map(|r| (wfc[r][0] * dc[0] + wfc[r][1] * dc[1] + wfc[r][2] * dc[2]) as f32);
                let dir = glam::Vec3::from_array(dw);
                let Some(t) = bed.soil.raycast(o, dir, 5.0) else {
                    soil_no_hit += 1;
                    continue;
                };
                let hit = o + dir * t;
                if (hit.x - rig_x).abs() > 1.15 || hit.y.abs() > 0.65 {
                    soil_walled += 1;
                    continue; // the enclosure wall is in front
                }
                let d_mm = f64::from(depth.get_pixel(pu, pv)[0]);
                assert!((d_mm - 1000.0 * f64::from(t)).abs() <= 2.5, "{name} ({pu}, {pv}): depth PNG {d_mm} mm vs ray {} mm", 1000.0 * t);
                soil_compared += 1;
            }
        }
    }
    let spear_counts =
        format!("{checked} checked; skipped {spear_behind} behind the camera, {spear_outside} outside the image, {spear_hidden} hidden");
    assert!(checked >= 20, "only {checked} spear points in view ({spear_counts})");
    assert!(hits as f64 >= 0.95 * checked as f64, "{hits}/{checked} ids at projected spear mid points ({spear_counts})");
    // The samples lie in the lower half of each image, which sees mostly soil between
    // the walls: at least half of them must reach the depth comparison.
    let soil_counts = format!(
        "{soil_compared} of {soil_samples} soil samples compared; skipped {soil_on_object} on an object, {soil_no_hit} without a soil hit, {soil_walled} behind a wall"
    );
    assert!(2 * soil_compared >= soil_samples, "too few soil depths compared: {soil_counts}");
    eprintln!("spear points: {spear_counts}\nsoil: {soil_counts}");
    let _ = std::fs::remove_dir_all(&out);
}
