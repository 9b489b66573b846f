//! Calibration file parsing and validation errors.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use pipeline::calib::{FloatStyle, Rig};
use pipeline::{CalibError, Calibration};

fn nominal_toml() -> String {
    Calibration::nominal(1024, 768).unwrap().to_toml_string()
}

#[test]
fn round_trip_and_extra_top_level_tables() {
    let text = format!("[rig]\nbar_height_m = 0.8\nbaseline_m = 0.45\n\n{}", nominal_toml());
    let c = Calibration::from_toml_str(&text).unwrap();
    assert_eq!(c.cameras, Calibration::nominal(1024, 768).unwrap().cameras);
    assert_eq!(c.rig, Rig { bar_height_m: Some(0.8), baseline_m: Some(0.45) });
    assert_eq!(c.cameras.len(), 3);
    assert!((c.cameras[0].centre_m().y + 0.45).abs() < 1e-12);
}

#[test]
fn unknown_camera_key_is_an_error_naming_it() {
    let text = nominal_toml().replacen("width = 1024", "width = 1024\nfocal_mm = 3.5", 1);
    let e = Calibration::from_toml_str(&text).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("focal_mm") && msg.contains("camera[0]"), "{msg}");
}

#[test]
fn missing_key_and_garbage_are_errors() {
    let text = nominal_toml().replacen("height = 768\n", "", 1);
    assert!(matches!(Calibration::from_toml_str(&text), Err(CalibError::Parse { .. })));
    assert!(matches!(Calibration::from_toml_str("not toml ["), Err(CalibError::Parse { .. })));
    assert!(matches!(Calibration::from_toml_str("[rig]\nx = 1\n"), Err(CalibError::CameraCount { .. })));
    assert!(matches!(Calibration::from_file(std::path::Path::new("/nonexistent/calib.toml")), Err(CalibError::Io { .. })));
}

#[test]
fn singular_k_is_bad_intrinsics() {
    let mut c = Calibration::nominal(1024, 768).unwrap();
    c.cameras[1].k[(1, 1)] = 0.0;
    let e = Calibration::from_toml_str(&c.to_toml_string()).unwrap_err();
    assert!(matches!(e, CalibError::BadIntrinsics { ref camera } if camera == "cam1"), "{e}");
}

#[test]
fn camera_below_ground_is_rejected() {
    let mut c = Calibration::nominal(1024, 768).unwrap();
    c.cameras[2].rig_from_camera[(2, 3)] = -0.05;
    let e = Calibration::from_toml_str(&c.to_toml_string()).unwrap_err();
    assert!(matches!(e, CalibError::BelowGround { .. }), "{e}");
}

#[test]
fn camera_looking_at_the_sky_does_not_see_the_ground() {
    let c = Calibration::nominal(1024, 768).unwrap();
    let mut cam = c.cameras[0].clone();
    // Flip the optical axis upwards: rotate 180 degrees about the camera's x axis.
    let flip = nalgebra::Matrix4::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    cam.rig_from_camera *= flip;
    let e = pipeline::Camera::new(cam.name, cam.width, cam.height, cam.k, cam.distortion, cam.rig_from_camera).unwrap_err();
    assert!(matches!(e, CalibError::GroundNotInView { .. }), "{e}");
}

#[test]
fn non_rigid_pose_is_rejected() {
    let mut c = Calibration::nominal(1024, 768).unwrap();
    c.cameras[0].rig_from_camera[(0, 0)] *= 1.1;
    let e = Calibration::from_toml_str(&c.to_toml_string()).unwrap_err();
    assert!(matches!(e, CalibError::NotRigid { .. }), "{e}");
}

/// A calibration like the renderer's: a distorting lens, poses that went through `f32`
/// (the scene's precision), the rig table from `f32` values.
fn rendered_like() -> Calibration {
    let mut c = Calibration::nominal(1024, 768).unwrap();
    for cam in &mut c.cameras {
        cam.distortion = pipeline::calib::Distortion { k1: -0.08, k2: 0.02, p1: 0.0005, p2: -0.0003, k3: 0.0 };
        cam.rig_from_camera.iter_mut().for_each(|v| *v = f64::from(*v as f32));
    }
    let ys = [-0.45f32, 0.0, 0.45];
    c.rig = Rig::from_f32(0.8, ys[2] - ys[0]);
    c
}

/// The text `harvest-twin render` wrote before the writer moved here (the format code of
/// its `calibration_toml`, applied to the same values).
fn renderer_text(c: &Calibration, bar_height_m: f32, baseline_m: f32) -> String {
    let mut s = String::from(
        "# True calibration of the rendered cameras (harvest-twin render).\n# Rig frame = ground frame: z = 0 on the nominal ground, x along travel, y across (left +).\n\n",
    );
    s.push_str(&format!("[rig]\nbar_height_m = {}\nbaseline_m = {}\n\n", bar_height_m, baseline_m));
    for cam in &c.cameras {
        let k: Vec<[f64; 3]> = (0..3).map(|r| [cam.k[(r, 0)], cam.k[(r, 1)], cam.k[(r, 2)]]).collect();
        let m: Vec<[f64; 4]> = (0..4).map(|r| std::array::from_fn(|j| cam.rig_from_camera[(r, j)])).collect();
        s.push_str("[[camera]]\n");
        s.push_str(&format!("name = \"{}\"\nwidth = {}\nheight = {}\n", cam.name, cam.width, cam.height));
        s.push_str(&format!("k = [{}]\n", k.iter().map(|r| format!("[{}, {}, {}]", r[0], r[1], r[2])).collect::<Vec<_>>().join(", ")));
        let d = cam.distortion;
        s.push_str(&format!("distortion = [{}, {}, {}, {}, {}]\n", d.k1, d.k2, d.p1, d.p2, d.k3));
        s.push_str(&format!(
            "rig_from_camera = [{}]\n\n",
            m.iter().map(|r| format!("[{}, {}, {}, {}]", r[0], r[1], r[2], r[3])).collect::<Vec<_>>().join(", ")
        ));
    }
    s
}

const RENDER_HEADER: [&str; 2] = [
    "True calibration of the rendered cameras (harvest-twin render).",
    "Rig frame = ground frame: z = 0 on the nominal ground, x along travel, y across (left +).",
];

#[test]
fn the_writer_spells_the_file_as_the_renderer_did() {
    let c = rendered_like();
    let text = c.to_toml(&RENDER_HEADER);
    assert_eq!(text, renderer_text(&c, 0.8, 0.45f32 - -0.45f32));
    assert!(text.contains("bar_height_m = 0.8\nbaseline_m = 0.9\n"), "{text}");
    assert!(text.contains("k = [[507, 0, 512], [0, 507, 384], [0, 0, 1]]"), "{text}");
}

/// Every value of a file read back is the value written, bit for bit; the one exception
/// is −0.0, which the plain spelling writes as `-0` and TOML reads as the integer 0.
fn assert_same_values(read: &Calibration, written: &Calibration, plain: bool) {
    let canon = |v: f64| if plain { v + 0.0 } else { v };
    let bits = |c: &Calibration| -> Vec<u64> {
        let mut v: Vec<u64> = Vec::new();
        for cam in &c.cameras {
            let d = cam.distortion;
            let values = cam.k.iter().chain(cam.rig_from_camera.iter()).copied().chain([d.k1, d.k2, d.p1, d.p2, d.k3]);
            v.extend(values.map(|x| canon(x).to_bits()));
        }
        v.extend([c.rig.bar_height_m, c.rig.baseline_m].iter().flatten().map(|x| x.to_bits()));
        v
    };
    assert_eq!(bits(read), bits(written));
    let names = |c: &Calibration| c.cameras.iter().map(|k| (k.name.clone(), k.width, k.height)).collect::<Vec<_>>();
    assert_eq!(names(read), names(written));
    assert_eq!(read.rig, written.rig);
}

#[test]
fn write_then_read_gives_the_same_values() {
    let mut c = rendered_like();
    // A negative zero and a value Debug spells with an exponent.
    c.cameras[1].rig_from_camera[(1, 3)] = -0.0;
    c.cameras[2].distortion.k3 = 1e-7;
    for style in [FloatStyle::Plain, FloatStyle::Debug] {
        let read = Calibration::from_toml_str(&c.to_toml_with(&RENDER_HEADER, style)).unwrap();
        assert_same_values(&read, &c, style == FloatStyle::Plain);
    }
    let plain = Calibration::from_toml_str(&c.to_toml(&[])).unwrap();
    assert_eq!(plain.cameras[1].rig_from_camera[(1, 3)].to_bits(), 0.0f64.to_bits(), "-0 reads as +0");
    let debug = Calibration::from_toml_str(&c.to_toml_with(&[], FloatStyle::Debug)).unwrap();
    assert_eq!(debug.cameras[1].rig_from_camera[(1, 3)].to_bits(), (-0.0f64).to_bits());
    // The cameras-only writer leaves the rig out; a value built in code reads back too.
    let cams = Calibration::from_toml_str(&c.to_toml_string()).unwrap();
    assert_eq!(cams, Calibration::new(c.cameras.clone(), Rig::default()));
    let dir = std::env::temp_dir().join(format!("pipeline-calib-write-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("calibration.toml");
    c.write(&path, &RENDER_HEADER).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), c.to_toml(&RENDER_HEADER));
    assert_same_values(&Calibration::load(&path).unwrap(), &c, true);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn load_errors_name_the_file_and_the_key() {
    let dir = std::env::temp_dir().join(format!("pipeline-calib-load-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(&path, format!("[rig]\nbaseline_m = \"wide\"\n\n{}", nominal_toml())).unwrap();
    let msg = Calibration::load(&path).unwrap_err().to_string();
    assert!(msg.contains("bad.toml") && msg.contains("rig") && msg.contains("baseline_m"), "{msg}");
    std::fs::write(&path, nominal_toml().replacen("width = 1024", "width = 1024\nfocal_mm = 3.5", 1)).unwrap();
    let msg = Calibration::load(&path).unwrap_err().to_string();
    assert!(msg.contains("bad.toml") && msg.contains("camera[0]") && msg.contains("focal_mm"), "{msg}");
    std::fs::remove_dir_all(&dir).unwrap();
}
