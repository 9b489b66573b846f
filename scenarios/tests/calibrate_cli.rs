//! The `harvest-twin calibrate` command line: from a rendered frame and a perturbed prior
//! it writes a calibration the pipeline reads, closer to the renderer's truth than the
//! prior, and report.json with the table 4.4 keys; bad input exits 1 with an error naming
//! the file, the key or the cause, never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use pipeline::calib::Calibration;
use pipeline::online_calib;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("calibrate_cli_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn harvest_twin(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_harvest-twin"))
        .current_dir(repo())
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .args(args)
        .output()
        .unwrap()
}

fn os(s: &str) -> &std::ffi::OsStr {
    s.as_ref()
}

/// Renders frames 0..=1 of the default scenario into `dir`.
fn render(dir: &Path) {
    let o =
        harvest_twin(&[os("render"), os("scenarios/default.toml"), os("--frames"), os("2"), os("--quiet"), os("--out"), dir.as_os_str()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The calibration's errors against the truth are well below the prior's. The bars come
/// from the pooled check `cargo test -p e2e-tests --test online_calibration --
/// --ignored --nocapture` (two-timestep calibrations of 40 windows of the default
/// scenario's rough beds, the kind of frames this test calibrates): the relative
/// rotation and translation end at most 0.12x the prior's; the ground normal at up to
/// 0.50x (mean 0.17 deg from priors of 0.78-1.0 deg), since on a rough bed the best plane
/// through the soil in view is not the bed's z = 0. One window is a single draw from
/// that spread, so the normal's bar is 0.75x.
fn closer_than_the_prior(before: &online_calib::PoseErrors, after: &online_calib::PoseErrors) {
    assert!(after.relative_rotation_deg < 0.5 * before.relative_rotation_deg, "{before:?} -> {after:?}");
    assert!(after.relative_translation_m < 0.5 * before.relative_translation_m, "{before:?} -> {after:?}");
    assert!(after.normal_deg < 0.75 * before.normal_deg, "{before:?} -> {after:?}");
}

#[test]
fn calibrate_writes_a_calibration_closer_to_the_truth_and_the_report() {
    let dir = scratch("ok");
    let render_out = dir.join("render");
    render(&render_out);
    let truth = Calibration::from_file(&render_out.join("calibration.toml")).unwrap();
    // Prior: each camera rotated by 1 deg and shifted by 10 mm; the file keeps [rig] baseline_m.
    let prior = online_calib::perturb(&truth, 1f64.to_radians(), 0.01, 3).unwrap();
    let prior_path = dir.join("prior.toml");
    let baseline_m = (truth.cameras[2].centre_m() - truth.cameras[0].centre_m()).norm();
    let rig = pipeline::calib::Rig { bar_height_m: None, baseline_m: Some(baseline_m) };
    let text = Calibration::new(prior.cameras.clone(), rig).to_toml_with(&[], pipeline::calib::FloatStyle::Debug);
    std::fs::write(&prior_path, text).unwrap();
    let out = dir.join("out");
    let o = harvest_twin(&[
        os("calibrate"),
        os("--images"),
        render_out.join("frames").as_os_str(),
        os("--prior"),
        prior_path.as_os_str(),
        os("--frame"),
        os("1"),
        os("--out"),
        out.as_os_str(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("calibrated frame 000001"), "{stdout}");

    let est = Calibration::from_file(&out.join("calibration.toml")).unwrap();
    let (before, after) = (online_calib::pose_errors(&prior, &truth), online_calib::pose_errors(&est, &truth));
    closer_than_the_prior(&before, &after);

    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    for key in ["views", "tracks", "residuals", "rmse_initial_px", "rmse_final_px", "time_s", "features_per_image", "matches_per_pair"] {
        assert!(report.get(key).is_some(), "report.json lacks {key}: {report}");
    }
    assert_eq!(report["views"], 3);
    assert_eq!(report["features_per_image"].as_array().unwrap().len(), 3);
    assert_eq!(report["matches_per_pair"].as_array().unwrap().len(), 3);
    let (tracks, residuals) = (report["tracks"].as_u64().unwrap(), report["residuals"].as_u64().unwrap());
    assert!(tracks >= 20 && residuals >= 2 * tracks && residuals <= 3 * tracks, "{report}");
    let (r0, r1) = (report["rmse_initial_px"].as_f64().unwrap(), report["rmse_final_px"].as_f64().unwrap());
    assert!(r1 <= r0 && r1 < 1.0, "{report}");

    // Frames 0 and 1 adjusted together: six views, the calibration of frame 1.
    let out2 = dir.join("out2");
    let frames_dir = render_out.join("frames");
    let two = |timesteps: &str, out: &Path| {
        harvest_twin(&[
            os("calibrate"),
            os("--images"),
            frames_dir.as_os_str(),
            os("--prior"),
            prior_path.as_os_str(),
            os("--frame"),
            os("0"),
            os("--timesteps"),
            os(timesteps),
            os("--out"),
            out.as_os_str(),
        ])
    };
    let o = two("2", &out2);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("calibrated frame 000001 (2 timesteps)"), "{stdout}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out2.join("report.json")).unwrap()).unwrap();
    assert_eq!((report["views"].as_u64(), report["timesteps"].as_u64()), (Some(6), Some(2)), "{report}");
    assert_eq!(report["frames"], serde_json::json!([0, 1]));
    assert_eq!(report["features_per_image"].as_array().unwrap().len(), 6);
    let est = Calibration::from_file(&out2.join("calibration.toml")).unwrap();
    closer_than_the_prior(&before, &online_calib::pose_errors(&est, &truth));
    // More timesteps than consecutive frames: an error naming the flag, nothing written.
    let out3 = dir.join("out3");
    let o = two("3", &out3);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("--timesteps 3") && stderr.contains("2 consecutive frame folder(s)"), "{stderr}");
    assert!(!out3.join("calibration.toml").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

fn fails_with(args: &[&std::ffi::OsStr], needles: &[&str]) {
    let o = harvest_twin(args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "`{n}` not in: {stderr}");
    }
}

#[test]
fn bad_input_names_the_file_or_key_and_exits_1() {
    let dir = scratch("bad");
    let truth = Calibration::nominal(256, 192).unwrap();
    let prior_path = dir.join("prior.toml");
    std::fs::write(&prior_path, truth.to_toml_string()).unwrap();
    let frames = dir.join("frames");
    std::fs::create_dir_all(frames.join("000000")).unwrap();
    let out = dir.join("out");
    let calibrate = |prior: &Path, images: &Path| -> Vec<std::ffi::OsString> {
        ["calibrate", "--images"]
            .iter()
            .map(Into::into)
            .chain([
                images.as_os_str().to_owned(),
                "--prior".into(),
                prior.as_os_str().to_owned(),
                "--out".into(),
                out.as_os_str().to_owned(),
            ])
            .collect()
    };
    let run = |args: Vec<std::ffi::OsString>, needles: &[&str]| {
        let refs: Vec<&std::ffi::OsStr> = args.iter().map(std::ffi::OsString::as_os_str).collect();
        fails_with(&refs, needles);
    };
    // A missing prior file.
    run(calibrate(&dir.join("missing.toml"), &frames), &["missing.toml"]);
    // An unknown key in a camera table.
    let bad = dir.join("bad_key.toml");
    std::fs::write(&bad, truth.to_toml_string().replacen("width =", "widht =", 1)).unwrap();
    run(calibrate(&bad, &frames), &["bad_key.toml", "widht"]);
    // A non-positive baseline.
    let bad = dir.join("bad_baseline.toml");
    std::fs::write(&bad, format!("[rig]\nbaseline_m = -1.0\n\n{}", truth.to_toml_string())).unwrap();
    run(calibrate(&bad, &frames), &["bad_baseline.toml", "rig.baseline_m"]);
    // A frame folder without images.
    run(calibrate(&prior_path, &frames), &["cam0.png"]);
    // No frame folders at all.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    run(calibrate(&prior_path, &empty), &["no frame folders"]);
    // Blank images: a typed calibration error, the prior stays.
    for c in 0..3 {
        image::GrayImage::from_pixel(256, 192, image::Luma([80])).save(frames.join("000000").join(format!("cam{c}.png"))).unwrap();
    }
    run(calibrate(&prior_path, &frames), &["blank", "the prior stays the calibration"]);
    assert!(!out.join("calibration.toml").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
