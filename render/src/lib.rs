//! Off-screen wgpu renderer of the harvester's three cameras (docs/design.md §3).
//!
//! [`Renderer`] uploads a [`scenes::Bed`] once and renders every camera of the rig at
//! a rig pose: RGB8 (sRGB), metric depth along the optical axis (camera z, metres;
//! 0 where no surface was hit) and instance ids (u32; 0 = background, spears 1..,
//! clutter from [`scenes::WEED_ID_BASE`]), with the exact intrinsics and
//! `world_from_camera` used (OpenCV camera axes: x right, y down, z forward).
//!
//! It runs on lavapipe (Mesa's software Vulkan) by default; `WGPU_BACKEND=gl` selects
//! llvmpipe through EGL. Depth and ids are written to R32Uint colour targets rather
//! than read from the depth buffer, which the GL backend cannot copy.

mod camera;
mod error;
mod gpu;
mod lighting;
mod post;
mod renderer;

pub use camera::{CameraParams, Intrinsics, SENSOR_HEIGHT_PX, SENSOR_WIDTH_PX, distort, undistort};
pub use error::RenderError;
pub use gpu::Gpu;
pub use lighting::{LightingMode, LightingParams};
pub use renderer::{CameraImage, Outputs, RenderTiming, Renderer, SpearInstance, SpearShape};
