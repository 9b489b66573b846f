//! Render errors.

/// Everything that can go wrong when rendering.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No GPU adapter (for lavapipe: no Vulkan driver installed).
    #[error(
        "no graphics adapter found ({detail}); install Mesa's software Vulkan driver with `apt-get install mesa-vulkan-drivers` (or set WGPU_BACKEND=gl to use llvmpipe through EGL)"
    )]
    NoAdapter {
        /// What wgpu said.
        detail: String,
    },
    /// The adapter refused to create a device.
    #[error("the graphics adapter `{adapter}` could not create a device: {detail}")]
    Device {
        /// Adapter name.
        adapter: String,
        /// What wgpu said.
        detail: String,
    },
    /// A parameter is out of range.
    #[error("invalid value for `{key}`: {value} ({reason})")]
    InvalidParameter {
        /// Dotted key in the scenario file.
        key: String,
        /// The value given.
        value: String,
        /// The valid range.
        reason: String,
    },
    /// Reading back the rendered images failed.
    #[error("reading back the rendered image failed: {0}")]
    Readback(String),
    /// The GPU reported an error (validation or out of memory).
    #[error("the GPU reported an error: {0}")]
    Gpu(String),
}
