//! Texture ends of the embedding API (`shaders/texture_io.wgsl`): a host's RGB and raw-depth
//! textures into the buffers of the input stage, and the completed depth into an R32Float
//! storage texture. These run outside the graph (textures are per frame), in the same encoder.

use crate::context::{BindingKind, GpuContext, Pipeline};
use crate::error::{Error, Result};
use crate::shader::{Defines, KernelKey};
use std::sync::Arc;

fn kernel(to_texture: bool, srgb: bool) -> KernelKey {
    let mut d = Defines::new();
    d.flag_if("TO_TEXTURE", to_texture)
        .flag_if("FROM_TEXTURE", !to_texture)
        .flag_if("SRGB", srgb);
    KernelKey::new("texture_io", d)
}

/// Every variant, for validation.
pub fn variants() -> Vec<KernelKey> {
    vec![
        kernel(false, false),
        kernel(false, true),
        kernel(true, false),
    ]
}

/// The RGB texture formats the embedding API reads.
pub fn rgb_format_supported(format: wgpu::TextureFormat) -> bool {
    matches!(
        format,
        wgpu::TextureFormat::Rgba8Unorm | wgpu::TextureFormat::Rgba8UnormSrgb
    )
}

/// Pipelines and the parameter block for one frame size.
pub struct TextureIo {
    from_unorm: Arc<Pipeline>,
    from_srgb: Arc<Pipeline>,
    to_texture: Arc<Pipeline>,
    params: wgpu::Buffer,
    size: (u32, u32),
}

fn buffer(buffer: &wgpu::Buffer, offset: u64, size: u64) -> wgpu::BindingResource<'_> {
    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
        buffer,
        offset,
        size: std::num::NonZeroU64::new(size.div_ceil(16) * 16),
    })
}

impl TextureIo {
    /// Builds the pipelines for frames of `width × height`.
    pub fn new(ctx: &GpuContext, (width, height): (u32, u32)) -> Result<Self> {
        let from_sig = [
            (0, BindingKind::Uniform),
            (1, BindingKind::Texture),
            (2, BindingKind::Texture),
            (5, BindingKind::Write),
            (6, BindingKind::Write),
        ];
        let to_sig = [
            (0, BindingKind::Uniform),
            (1, BindingKind::Read),
            (5, BindingKind::StorageTextureR32),
        ];
        let device = ctx.device();
        let params = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("dcirnet/texture-io-params"),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: true,
        });
        params
            .slice(..)
            .get_mapped_range_mut()
            .map_err(|e| Error::Gpu {
                action: "mapping texture parameters".into(),
                reason: e.to_string(),
            })?
            .copy_from_slice(bytemuck::cast_slice(&[width, height, 0, 0]));
        params.unmap();
        Ok(TextureIo {
            from_unorm: ctx
                .pipelines()
                .get(device, &kernel(false, false), &from_sig)?,
            from_srgb: ctx
                .pipelines()
                .get(device, &kernel(false, true), &from_sig)?,
            to_texture: ctx.pipelines().get(device, &kernel(true, false), &to_sig)?,
            params,
            size: (width, height),
        })
    }

    fn groups(&self) -> (u32, u32) {
        (self.size.0.div_ceil(8), self.size.1.div_ceil(8))
    }

    /// One dispatch over the frame: bind group 0 = the parameter block and `entries`. The bind
    /// group is made per call because the host's texture views may change every frame.
    fn dispatch<const N: usize>(
        &self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        label: &str,
        pipeline: &Pipeline,
        entries: [(u32, wgpu::BindingResource<'_>); N],
    ) {
        let mut all = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: self.params.as_entire_binding(),
        }];
        all.extend(
            entries
                .into_iter()
                .map(|(binding, resource)| wgpu::BindGroupEntry { binding, resource }),
        );
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(label),
            layout: &pipeline.layout,
            entries: &all,
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(label),
            timestamp_writes: None,
        });
        pass.set_pipeline(&pipeline.pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        let (x, y) = self.groups();
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Records the copy of the frame's textures into `rgb255` and `depth` (buffer, offset, bytes).
    pub fn encode_inputs(
        &self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        (rgb, srgb): (&wgpu::TextureView, bool),
        depth: &wgpu::TextureView,
        rgb255: (&wgpu::Buffer, u64, u64),
        depth_out: (&wgpu::Buffer, u64, u64),
    ) {
        let pipeline = if srgb {
            &self.from_srgb
        } else {
            &self.from_unorm
        };
        let entries = [
            (1, wgpu::BindingResource::TextureView(rgb)),
            (2, wgpu::BindingResource::TextureView(depth)),
            (5, buffer(rgb255.0, rgb255.1, rgb255.2)),
            (6, buffer(depth_out.0, depth_out.1, depth_out.2)),
        ];
        self.dispatch(device, encoder, "dcirnet/textures-in", pipeline, entries);
    }

    /// Records the copy of `depth` (buffer, offset, bytes) into the R32Float `output` view.
    pub fn encode_output(
        &self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        depth: (&wgpu::Buffer, u64, u64),
        output: &wgpu::TextureView,
    ) {
        let entries = [
            (1, buffer(depth.0, depth.1, depth.2)),
            (5, wgpu::BindingResource::TextureView(output)),
        ];
        self.dispatch(
            device,
            encoder,
            "dcirnet/texture-out",
            &self.to_texture,
            entries,
        );
    }
}
