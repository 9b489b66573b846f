//! Without a usable adapter the renderer fails with one clear error naming the
//! package that provides a software driver, and does not panic.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::process::Command;

/// Set in the child process that runs the check with `WGPU_BACKEND=metal`.
const CHILD: &str = "HARVEST_TWIN_NO_ADAPTER_CHILD";
/// Printed by the child once the check has passed.
const PASSED: &str = "no-adapter check passed";

#[test]
fn missing_adapter_names_the_driver_package() {
    if std::env::var_os(CHILD).is_some() {
        // Metal does not exist on Linux: no adapter can be found for it.
        assert_eq!(std::env::var("WGPU_BACKEND").as_deref(), Ok("metal"));
        let err = render::Renderer::new(&render::CameraParams::default(), 3).err().unwrap();
        let msg = err.to_string();
        assert!(msg.contains("mesa-vulkan-drivers"), "{msg}");
        assert!(matches!(err, render::RenderError::NoAdapter { .. }));
        println!("{PASSED}");
        return;
    }
    // The backend is chosen through the environment: run this test again in a child
    // process started with it, so no thread of this process sees the environment change.
    let out = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "missing_adapter_names_the_driver_package", "--nocapture", "--test-threads=1"])
        .env(CHILD, "1")
        .env("WGPU_BACKEND", "metal")
        .output()
        .expect("re-running the test binary");
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success() && stdout.contains(PASSED), "the check failed in the child process ({}):\n{stdout}\n{stderr}", out.status);
}

#[test]
fn zero_resolution_is_rejected_with_its_key() {
    let p = render::CameraParams { width: 0, ..Default::default() };
    let msg = p.validate().unwrap_err().to_string();
    assert!(msg.contains("cameras.width"), "{msg}");
}
