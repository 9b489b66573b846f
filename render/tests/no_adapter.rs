//! Without a usable adapter the renderer fails with one clear error naming the
//! package that provides a software driver, and does not panic.
#![allow(clippy::unwrap_used, missing_docs)]

#[test]
fn missing_adapter_names_the_driver_package() {
    // Metal does not exist on Linux: no adapter can be found for it. This test binary
    // holds only this test, so changing the environment affects nothing else.
    #[allow(unsafe_code)]
    // SAFETY: single-threaded test binary; no other thread reads the environment.
    unsafe {
        std::env::set_var("WGPU_BACKEND", "metal");
    }
    let err = render::Renderer::new(&render::CameraParams::default(), 3).err().unwrap();
    let msg = err.to_string();
    assert!(msg.contains("mesa-vulkan-drivers"), "{msg}");
    assert!(matches!(err, render::RenderError::NoAdapter { .. }));
}

#[test]
fn zero_resolution_is_rejected_with_its_key() {
    let p = render::CameraParams { width: 0, ..Default::default() };
    let msg = p.validate().unwrap_err().to_string();
    assert!(msg.contains("cameras.width"), "{msg}");
}
