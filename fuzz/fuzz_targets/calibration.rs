//! `Calibration::from_toml_str` on arbitrary text: returns, errors say something, an
//! accepted calibration has finite values that `Camera::new` accepts again, and it reads
//! back equal from what the writer makes of it (the format promises every finite value
//! reads back).
#![no_main]

use libfuzzer_sys::fuzz_target;
use pipeline::calib::{Calibration, Camera, FloatStyle};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let calib = match Calibration::from_toml_str(&text) {
        Ok(c) => c,
        Err(e) => {
            assert!(!e.to_string().is_empty(), "empty error message");
            return;
        }
    };
    for c in &calib.cameras {
        let d = c.distortion;
        assert!(c.k.iter().chain(c.rig_from_camera.iter()).chain([d.k1, d.k2, d.p1, d.p2, d.k3].iter()).all(|v| v.is_finite()));
        assert!(Camera::new(c.name.clone(), c.width, c.height, c.k, c.distortion, c.rig_from_camera).is_ok());
    }
    assert!([calib.rig.bar_height_m, calib.rig.baseline_m].iter().flatten().all(|v| v.is_finite()), "{:?}", calib.rig);
    for style in [FloatStyle::Plain, FloatStyle::Debug] {
        let written = calib.to_toml_with(&["fuzz"], style);
        match Calibration::from_toml_str(&written) {
            Ok(back) => assert_eq!(back, calib, "{style:?} round trip differs:\n{written}"),
            Err(e) => panic!("{style:?}: the written calibration does not read back: {e}\n{written}"),
        }
    }
});
