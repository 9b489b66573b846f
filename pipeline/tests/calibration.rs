//! Calibration file parsing and validation errors.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use pipeline::{CalibError, Calibration};

fn nominal_toml() -> String {
    Calibration::nominal(1024, 768).unwrap().to_toml_string()
}

#[test]
fn round_trip_and_extra_top_level_tables() {
    let text = format!("[rig]\nbar_height_m = 0.8\nbaseline_m = 0.45\n\n{}", nominal_toml());
    let c = Calibration::from_toml_str(&text).unwrap();
    assert_eq!(c, Calibration::nominal(1024, 768).unwrap());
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
