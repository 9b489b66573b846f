//! The render's time split against the wall clock: the GPU time of each pass (timestamp
//! queries) lies within the frame's measured wall time, every camera has its pass, and a
//! frame with lens distortion reports the time the distortion took.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use glam::{Affine3A, Vec3};
use render::{CameraParams, LightingParams, Outputs, Renderer};
use scenes::BedParams;

#[test]
fn pass_times_lie_within_the_frame_and_name_every_camera() {
    let p = CameraParams { width: 320, height: 240, distortion: [-0.1, 0.02, 0.0, 0.0, 0.0], ..CameraParams::default() };
    let bed = scenes::generate(&BedParams { length_m: 2.0, ..BedParams::default() }, 3).unwrap();
    let mounts = &bed.enclosure.rig.cameras;
    let poses: Vec<Affine3A> = mounts.iter().map(scenes::CameraMount::rig_from_camera).collect();
    let names: Vec<String> = mounts.iter().map(|c| c.name.clone()).collect();
    let mut r = Renderer::new(&p, 3).unwrap();
    r.load_bed(&bed).unwrap();
    for (k, outputs) in [Outputs::RGB, Outputs::ALL, Outputs::RGB].into_iter().enumerate() {
        let t0 = std::time::Instant::now();
        let world_from_rig = Affine3A::from_translation(Vec3::new(0.8 + 0.1 * k as f32, 0.0, 0.0));
        r.render(world_from_rig, &poses, &names, &LightingParams::default(), outputs, k as u64).unwrap();
        let wall_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t = r.last_timing();
        let split = t.encode_ms + t.gpu_ms + t.readback_ms;
        assert!(split <= wall_ms + 1e-6, "split {split} ms > wall {wall_ms} ms: {t:?}");
        assert!(t.distortion_ms > 0.0 && t.distortion_ms <= t.readback_ms, "{t:?}");
        // lavapipe has timestamp queries; a device without them reports none at all.
        if r.adapter_name().contains("llvmpipe") && r.adapter_name().contains("Vulkan") {
            assert!(t.shadow_pass_ms.is_some(), "lavapipe without pass times: {t:?}");
        }
        match t.shadow_pass_ms {
            Some(shadow) => {
                assert_eq!(t.camera_pass_ms.len(), 3, "{t:?}");
                let passes: f64 = shadow + t.camera_pass_ms.iter().sum::<f64>();
                assert!(t.camera_pass_ms.iter().chain([&shadow]).all(|v| v.is_finite() && *v >= 0.0), "{t:?}");
                assert!(t.camera_pass_ms.iter().all(|v| *v > 0.0), "a camera pass took no time: {t:?}");
                assert!(passes <= wall_ms, "passes {passes} ms > wall {wall_ms} ms: {t:?}");
            }
            None => assert!(t.camera_pass_ms.is_empty(), "{t:?}"),
        }
    }
}
