//! `Pipeline::set_calibration` (the online calibration's update): a valid calibration
//! replaces the cameras and the ground homographies; an invalid one is an error and
//! leaves the pipeline as it was.
#![allow(clippy::unwrap_used, missing_docs)]

use pipeline::calib::Calibration;
use pipeline::online_calib::perturb;
use pipeline::{Pipeline, PipelineConfig, PipelineError};

#[test]
fn a_new_calibration_replaces_the_cameras_and_homographies() {
    let nominal = Calibration::nominal(1024, 768).unwrap();
    let mut p = Pipeline::new(&nominal, PipelineConfig::default()).unwrap();
    let moved = perturb(&nominal, 0.01, 0.005, 9).unwrap();
    p.set_calibration(&moved).unwrap();
    assert_eq!(p.cameras(), moved.cameras.as_slice());
    // The homographies are those of a pipeline built from the new calibration.
    let fresh = Pipeline::new(&moved, PipelineConfig::default()).unwrap();
    assert_eq!(p.homographies(), fresh.homographies());
    let reference = Pipeline::new(&nominal, PipelineConfig::default()).unwrap();
    assert_ne!(p.homographies(), reference.homographies());
}

#[test]
fn an_invalid_calibration_is_an_error_and_changes_nothing() {
    let nominal = Calibration::nominal(1024, 768).unwrap();
    let mut p = Pipeline::new(&nominal, PipelineConfig::default()).unwrap();
    let two = Calibration::new(nominal.cameras[..2].to_vec(), nominal.rig);
    assert!(matches!(p.set_calibration(&two), Err(PipelineError::CameraCount(2))));
    assert_eq!(p.cameras(), nominal.cameras.as_slice());
}
