//! The true calibration of the rendered cameras: as values for the closed loop and the
//! tests ([`true_calibration`]) and as the perception crate's calibration file
//! (`calibration.toml` of a render pass, [`calibration_toml`]), both through
//! [`pipeline::calib`], which owns the file format.

use anyhow::{Context, Result};
use nalgebra::{Matrix3, Matrix4};
use pipeline::calib::{Calibration, Camera, Distortion, Rig};
use scenes::Bed;

use crate::io::ground_truth::rows4;
use crate::scenario::Scenario;

/// The comment lines at the top of a render pass's `calibration.toml`.
pub const HEADER: [&str; 2] = [
    "True calibration of the rendered cameras (harvest-twin render).",
    "Rig frame = ground frame: z = 0 on the nominal ground, x along travel, y across (left +).",
];

/// The cameras exactly as the renderer draws them and the rig's `[rig]` table (bar
/// height; baseline = spread of the cameras' y, metres).
fn exact(scenario: &Scenario, bed: &Bed) -> Result<Calibration> {
    let k = scenario.cameras.intrinsics().matrix();
    let k = Matrix3::from_fn(|r, c| k[r][c]);
    let d = scenario.cameras.distortion;
    let distortion = Distortion { k1: d[0], k2: d[1], p1: d[2], p2: d[3], k3: d[4] };
    let rig = &bed.enclosure.rig;
    let cameras = rig
        .cameras
        .iter()
        .map(|c| {
            let m = rows4(&c.rig_from_camera());
            Camera::new(
                c.name.clone(),
                scenario.cameras.width,
                scenario.cameras.height,
                k,
                distortion,
                Matrix4::from_fn(|r, col| m[r][col]),
            )
            .with_context(|| format!("camera {} of the scenario's rig", c.name))
        })
        .collect::<Result<Vec<_>>>()?;
    let ys = rig.cameras.iter().map(|c| c.position_m.y);
    let baseline_m = ys.clone().fold(f32::MIN, f32::max) - ys.fold(f32::MAX, f32::min);
    Ok(Calibration::new(cameras, Rig::from_f32(rig.bar_height_m, baseline_m)))
}

/// The true calibration of the rendered cameras, with the values that reading the render
/// pass's `calibration.toml` gives: the file spells −0.0 as `-0`, which reads back as
/// +0.0, so signed zeros are folded to +0.0 here. The closed loop and a perception run on
/// a render's folder therefore start from bit-identical calibrations.
///
/// # Errors
/// A camera of the scenario's rig that [`Camera::new`] rejects (names the camera).
pub fn true_calibration(scenario: &Scenario, bed: &Bed) -> Result<Calibration> {
    let mut calib = exact(scenario, bed)?;
    for c in &mut calib.cameras {
        // x + 0.0 is x for every value but −0.0, which it makes +0.0.
        c.k.iter_mut().chain(c.rig_from_camera.iter_mut()).for_each(|v| *v += 0.0);
        let d = &mut c.distortion;
        for v in [&mut d.k1, &mut d.k2, &mut d.p1, &mut d.p2, &mut d.k3] {
            *v += 0.0;
        }
    }
    Ok(calib)
}

/// The render pass's `calibration.toml`: [`HEADER`], `[rig]` and the cameras as the
/// renderer draws them.
///
/// # Errors
/// As [`true_calibration`].
pub fn calibration_toml(scenario: &Scenario, bed: &Bed) -> Result<String> {
    Ok(exact(scenario, bed)?.to_toml(&HEADER))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// The file a render pass writes reads back, through the perception crate's reader, as
    /// exactly the values the closed loop uses (every bit, signed zeros included), and
    /// holds the rig as the scene has it.
    #[test]
    fn the_render_file_reads_back_as_the_closed_loop_values() {
        for path in ["../scenarios/default.toml", "../scenarios/bumpy.toml"] {
            let sc = Scenario::load(std::path::Path::new(path)).unwrap();
            let bed = scenes::generate(&sc.bed, sc.run.seed).unwrap();
            let text = calibration_toml(&sc, &bed).unwrap();
            assert!(text.starts_with(&format!("# {}\n# {}\n\n[rig]\n", HEADER[0], HEADER[1])), "{path}: {text}");
            let read = Calibration::from_toml_str(&text).unwrap();
            let values = true_calibration(&sc, &bed).unwrap();
            assert_eq!(read.rig, values.rig, "{path}");
            assert_eq!(read.cameras.len(), bed.enclosure.rig.cameras.len(), "{path}");
            for (r, v) in read.cameras.iter().zip(&values.cameras) {
                let bits = |c: &Camera| -> Vec<u64> {
                    let d = c.distortion;
                    c.k.iter().chain(c.rig_from_camera.iter()).chain([d.k1, d.k2, d.p1, d.p2, d.k3].iter()).map(|v| v.to_bits()).collect()
                };
                assert_eq!(bits(r), bits(v), "{path}: camera {}", r.name);
                assert_eq!((&r.name, r.width, r.height), (&v.name, v.width, v.height));
            }
            // The rig table is the scene's: bar height and the outer cameras' spread (m).
            let rig = &bed.enclosure.rig;
            let bar = read.rig.bar_height_m.unwrap();
            assert!((bar - f64::from(rig.bar_height_m)).abs() < 1e-6, "{path}: bar {bar}");
            let spread = (values.cameras[2].centre_m() - values.cameras[0].centre_m()).norm();
            assert!((read.rig.baseline_m.unwrap() - spread).abs() < 1e-6, "{path}: baseline");
        }
    }
}
