//! GPU time of each render pass of a frame (the ground shadows, then each camera's
//! scene pass) from timestamp queries written at the start and end of every pass, when
//! the device has them ([`crate::gpu::Gpu::timestamps`]). On lavapipe the timestamps
//! are taken as the rasteriser executes the pass, so they split the frame's
//! rasterising time between its passes.

use crate::error::RenderError;

/// The query set and the buffers its values are resolved into and read from.
pub(super) struct PassTimer {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    passes: u32,
    period_ns: f64,
}

impl PassTimer {
    /// A timer for up to `passes` passes a frame, or `None` without timestamp support.
    pub(super) fn new(gpu: &crate::gpu::Gpu, passes: u32) -> Option<Self> {
        if !gpu.timestamps || passes == 0 {
            return None;
        }
        let device = &gpu.device;
        let count = 2 * passes;
        let bytes = u64::from(count) * 8;
        let queries =
            device.create_query_set(&wgpu::QuerySetDescriptor { label: Some("pass times"), ty: wgpu::QueryType::Timestamp, count });
        let resolve = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pass times resolve"),
            size: bytes,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pass times readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Some(Self { queries, resolve, readback, passes, period_ns: f64::from(gpu.queue.get_timestamp_period()) })
    }

    /// The timestamp writes of pass `index` (0 = shadows, 1 + i = camera i), if it has a slot.
    pub(super) fn writes(&self, index: u32) -> Option<wgpu::RenderPassTimestampWrites<'_>> {
        (index < self.passes).then(|| wgpu::RenderPassTimestampWrites {
            query_set: &self.queries,
            beginning_of_pass_write_index: Some(2 * index),
            end_of_pass_write_index: Some(2 * index + 1),
        })
    }

    /// Records the resolve of the first `used` passes' timestamps and their copy into
    /// the readback buffer (at the end of the frame's encoder).
    pub(super) fn resolve(&self, encoder: &mut wgpu::CommandEncoder, used: u32) {
        let n = 2 * used.min(self.passes);
        if n == 0 {
            return;
        }
        encoder.resolve_query_set(&self.queries, 0..n, &self.resolve, 0);
        encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, u64::from(n) * 8);
    }

    /// The duration of each of the first `used` passes, ms, after the frame's work is
    /// done (maps, reads and unmaps the readback buffer).
    pub(super) fn read(&self, device: &wgpu::Device, used: u32) -> Result<Vec<f64>, RenderError> {
        let n = used.min(self.passes) as usize;
        if n == 0 {
            return Ok(Vec::new());
        }
        let slice = self.readback.slice(..(n as u64) * 16);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(format!("pass times: {e}")))?
            .map_err(|e| RenderError::Readback(format!("pass times: {e}")))?;
        let ms = {
            let view = slice.get_mapped_range().map_err(|e| RenderError::Readback(e.to_string()))?;
            let ticks: Vec<u64> =
                view.chunks_exact(8).map(|b| u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])).collect();
            ticks.chunks_exact(2).map(|p| p[1].saturating_sub(p[0]) as f64 * self.period_ns * 1e-6).collect()
        };
        self.readback.unmap();
        Ok(ms)
    }
}
