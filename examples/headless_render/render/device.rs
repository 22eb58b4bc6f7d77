//! The renderer's own device, created as a host creates one, and texture read-back.

use dcirnet::wgpu;
use dcirnet::{DepthCompleter, Error, Result};

/// A device and queue the host created, with the adapter's description.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: wgpu::AdapterInfo,
}

/// The adapter a headless renderer picks: high performance, no surface; `WGPU_BACKEND` narrows
/// the backends searched.
pub fn adapter() -> Result<wgpu::Adapter> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        ..Default::default()
    }))
    .map_err(|e| Error::NoAdapter(format!("no GPU adapter for the headless renderer: {e}")))
}

/// A device on `adapter` with `features` and `limits`.
pub fn request_device(
    adapter: &wgpu::Adapter,
    features: wgpu::Features,
    limits: wgpu::Limits,
) -> Result<Gpu> {
    let info = adapter.get_info();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("headless-renderer"),
        required_features: features,
        required_limits: limits,
        ..Default::default()
    }))
    .map_err(|e| Error::DeviceRequest {
        adapter: info.name.clone(),
        reason: e.to_string(),
    })?;
    Ok(Gpu {
        device,
        queue,
        adapter: info,
    })
}

/// The renderer's device, created as a host does: it asks dcirnet what it needs before
/// `request_device` and adds that to its own needs (none beyond WebGPU's here).
pub fn headless() -> Result<Gpu> {
    let adapter = adapter()?;
    let features = DepthCompleter::required_features();
    let limits = DepthCompleter::required_limits();
    request_device(&adapter, features, limits)
}

/// A texture copied into a mappable buffer, rows padded to wgpu's 256-byte alignment.
pub(super) struct Readback {
    buffer: wgpu::Buffer,
    row: usize,
    padded_row: usize,
    rows: usize,
}

impl Readback {
    /// Records the copy of `texture` (`texel_bytes` per texel) into a new buffer.
    pub(super) fn record(
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        texture: &wgpu::Texture,
        texel_bytes: u32,
    ) -> Self {
        let size = texture.size();
        let row = size.width * texel_bytes;
        let padded_row =
            row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("headless-renderer/readback"),
            size: padded_row as u64 * size.height as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded_row),
                    rows_per_image: None,
                },
            },
            size,
        );
        Readback {
            buffer,
            row: row as usize,
            padded_row: padded_row as usize,
            rows: size.height as usize,
        }
    }

    /// Waits for the copy (already submitted) and returns the rows without their padding.
    pub(super) fn bytes(&self, gpu: &Gpu) -> Result<Vec<u8>> {
        let slice = self.buffer.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        gpu.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Gpu {
                action: "waiting for the frame".into(),
                reason: e.to_string(),
            })?;
        let mapped = slice.get_mapped_range().map_err(|e| Error::Gpu {
            action: "mapping the read-back buffer".into(),
            reason: e.to_string(),
        })?;
        let mut out = Vec::with_capacity(self.row * self.rows);
        for r in mapped.chunks(self.padded_row).take(self.rows) {
            out.extend_from_slice(&r[..self.row]);
        }
        Ok(out)
    }
}
