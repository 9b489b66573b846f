//! The wgpu device: adapter selection (lavapipe through Vulkan by default,
//! `WGPU_BACKEND=gl` for llvmpipe through EGL) with a clear error when none exists.
//!
//! Renderers share one process-wide device ([`Gpu::shared`]): wgpu's device and queue
//! are thread-safe, while separate Vulkan instances created and destroyed on parallel
//! threads (a sweep's runs) corrupted lavapipe's heap.

use std::sync::{Arc, Mutex};

use crate::error::RenderError;

/// A wgpu device and queue for off-screen rendering.
pub struct Gpu {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Name and backend of the adapter, for reports.
    pub adapter_name: String,
    /// The adapter's texture size limit, texels.
    pub max_texture_dimension: u32,
    /// The device writes GPU timestamps (per-pass times in [`crate::RenderTiming`]).
    pub timestamps: bool,
}

/// The process-wide device, opened on first use.
static SHARED: Mutex<Option<Arc<Gpu>>> = Mutex::new(None);

impl Gpu {
    /// The process-wide device, opened on the first call (an error is not cached:
    /// a later call tries again).
    ///
    /// # Errors
    /// As [`Gpu::new`].
    pub fn shared() -> Result<Arc<Self>, RenderError> {
        let mut slot = SHARED.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(g) = slot.as_ref() {
            return Ok(Arc::clone(g));
        }
        let g = Arc::new(Self::new()?);
        *slot = Some(Arc::clone(&g));
        Ok(g)
    }

    /// Opens the default adapter (no window, no surface). `WGPU_BACKEND` picks the
    /// backend (vulkan, gl); `WGPU_ADAPTER_NAME` a specific adapter.
    ///
    /// # Errors
    /// [`RenderError::NoAdapter`] naming the package that provides a software driver,
    /// [`RenderError::Device`] if the adapter cannot create a device.
    pub fn new() -> Result<Self, RenderError> {
        if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
            // lavapipe prints harmless warnings without it; a temp dir silences them.
            #[allow(unsafe_code)]
            // SAFETY: set once before the driver loads; no thread of ours reads it concurrently.
            unsafe {
                std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
            }
        }
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        if std::env::var_os("WGPU_BACKEND").is_none() {
            desc.backends = wgpu::Backends::VULKAN | wgpu::Backends::GL;
        }
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::default(),
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter { detail: e.to_string() })?;
        let info = adapter.get_info();
        let adapter_name = format!("{} ({:?})", info.name, info.backend);
        let limits = adapter.limits();
        let required_limits = wgpu::Limits {
            max_texture_dimension_2d: limits.max_texture_dimension_2d,
            max_texture_array_layers: limits.max_texture_array_layers,
            ..wgpu::Limits::downlevel_defaults()
        };
        // Timestamp queries time each render pass; lavapipe has them, others may not.
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let required_features = if timestamps { wgpu::Features::TIMESTAMP_QUERY } else { wgpu::Features::empty() };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("harvest-twin"),
            required_features,
            required_limits,
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device { adapter: adapter_name.clone(), detail: e.to_string() })?;
        Ok(Self { device, queue, adapter_name, max_texture_dimension: limits.max_texture_dimension_2d, timestamps })
    }
}
