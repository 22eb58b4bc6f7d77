//! Compute pipelines, created once per (kernel variant, binding signature) and shared by every
//! graph on a context. Shapes never enter the key: they travel in each dispatch's uniforms.

use crate::error::{Error, Result};
use crate::shader::KernelKey;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// How one binding of a kernel is used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BindingKind {
    /// The dispatch's parameter block (`var<uniform>`).
    Uniform,
    /// A tensor the kernel reads (`var<storage, read>`).
    Read,
    /// A tensor the kernel writes (`var<storage, read_write>`).
    Write,
    /// A 2-D float texture the kernel loads from (`texture_2d<f32>`, not filtered).
    Texture,
    /// An R32Float storage texture the kernel writes (`texture_storage_2d<r32float, write>`).
    StorageTextureR32,
    /// A tensor held in a texture ([`Layout::Texture`](crate::graph::Layout::Texture)) that the
    /// kernel loads from (`texture_2d_array<f32>`, not filtered).
    TextureArray,
    /// A tensor held in a texture that the kernel writes
    /// (`texture_storage_2d_array<rgba32float, write>`).
    StorageTextureArray,
}

impl BindingKind {
    /// Whether a kernel writes what it binds this way.
    pub fn writes(self) -> bool {
        matches!(self, BindingKind::Write | BindingKind::StorageTextureArray)
    }

    /// Whether a kernel reads a tensor it binds this way.
    pub fn reads(self) -> bool {
        matches!(self, BindingKind::Read | BindingKind::TextureArray)
    }

    /// Whether this binds a tensor's texture rather than its buffer.
    pub fn is_tensor_texture(self) -> bool {
        matches!(
            self,
            BindingKind::TextureArray | BindingKind::StorageTextureArray
        )
    }
}

/// The texture of a texture-held tensor (what [`BindingKind::TextureArray`] and
/// [`BindingKind::StorageTextureArray`] bind): `[width, height, layers]` rgba32float texels,
/// readable and writable by kernels and copyable both ways, and its 2-D array view.
pub fn tensor_texture(
    device: &wgpu::Device,
    label: &str,
    extent: [usize; 3],
) -> (wgpu::Texture, wgpu::TextureView) {
    let texture = device.create_texture(&tensor_texture_descriptor(label, extent));
    let view = texture.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    });
    (texture, view)
}

/// The descriptor of a [`tensor_texture`], for a caller that creates it with its data.
pub fn tensor_texture_descriptor(
    label: &str,
    [width, height, layers]: [usize; 3],
) -> wgpu::TextureDescriptor<'_> {
    wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: width as u32,
            height: height as u32,
            depth_or_array_layers: layers as u32,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba32Float,
        usage: wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::STORAGE_BINDING
            | wgpu::TextureUsages::COPY_SRC
            | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    }
}

/// The bindings of a kernel: `(@binding number in group 0, use)`, in binding order. Numbers may
/// leave gaps, so that optional bindings keep fixed numbers in the shader.
pub type BindingSignature = Vec<(u32, BindingKind)>;

/// A compute pipeline and the layout of its one bind group.
#[derive(Debug)]
pub struct Pipeline {
    /// The pipeline.
    pub pipeline: wgpu::ComputePipeline,
    /// Layout of bind group 0.
    pub layout: wgpu::BindGroupLayout,
}

/// The cache of pipelines of a context.
#[derive(Default)]
pub struct PipelineCache {
    pipelines: Mutex<HashMap<(KernelKey, BindingSignature), Arc<Pipeline>>>,
}

impl PipelineCache {
    /// The pipeline for `key` with `signature`, built on first use.
    pub fn get(
        &self,
        device: &wgpu::Device,
        key: &KernelKey,
        signature: &[(u32, BindingKind)],
    ) -> Result<Arc<Pipeline>> {
        let map_key = (key.clone(), signature.to_vec());
        if let Some(p) = self.lock().get(&map_key) {
            return Ok(p.clone());
        }
        let pipeline = Arc::new(build(device, key, signature)?);
        #[cfg(all(feature = "testing", not(target_arch = "wasm32")))]
        log_built(key, signature);
        self.lock().insert(map_key, pipeline.clone());
        Ok(pipeline)
    }

    /// How many pipelines were built.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    /// Whether none was built yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn lock(
        &self,
    ) -> std::sync::MutexGuard<'_, HashMap<(KernelKey, BindingSignature), Arc<Pipeline>>> {
        // A panic while holding the lock cannot leave the map inconsistent: take it anyway.
        self.pipelines.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The line of a pipeline in `tests/golden/test-kernels.txt`: its variant and its signature.
pub fn pipeline_line(key: &KernelKey, signature: &[(u32, BindingKind)]) -> String {
    format!("{key}\t{signature:?}")
}

/// With `DCIRNET_PIPELINE_LOG` set (test builds only), appends each pipeline a cache builds to
/// that file: how `bash xtask/test-kernels.sh` finds the kernels the test suite uses.
#[cfg(all(feature = "testing", not(target_arch = "wasm32")))]
fn log_built(key: &KernelKey, signature: &[(u32, BindingKind)]) {
    use std::io::Write;
    let Some(path) = std::env::var_os("DCIRNET_PIPELINE_LOG") else {
        return;
    };
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path);
    if let Ok(mut f) = file {
        // One write per line: appends from concurrent test processes do not interleave.
        let _ = f.write_all(format!("{}\n", pipeline_line(key, signature)).as_bytes());
    }
}

/// Builds the pipeline of `key` with `signature` on `device` (uncached).
pub fn build(
    device: &wgpu::Device,
    key: &KernelKey,
    signature: &[(u32, BindingKind)],
) -> Result<Pipeline> {
    let label = key.to_string();
    let wgsl = key.wgsl().map_err(|reason| Error::Shader {
        shader: label.clone(),
        reason,
    })?;
    // Natively a shader's errors are caught here, with its name. On the web an error scope
    // resolves only through the browser's event loop: there the graph's own scope
    // (`PreparedGraph::new_async`) reports them, with wgpu's message naming the label.
    #[cfg(not(target_arch = "wasm32"))]
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(&label),
        source: wgpu::ShaderSource::Wgsl(wgsl.into()),
    });
    let entries: Vec<wgpu::BindGroupLayoutEntry> = signature
        .iter()
        .map(|&(binding, kind)| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: match kind {
                BindingKind::Uniform => wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                BindingKind::Read | BindingKind::Write => wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage {
                        read_only: kind == BindingKind::Read,
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                BindingKind::Texture => wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                BindingKind::StorageTextureR32 => wgpu::BindingType::StorageTexture {
                    access: wgpu::StorageTextureAccess::WriteOnly,
                    format: wgpu::TextureFormat::R32Float,
                    view_dimension: wgpu::TextureViewDimension::D2,
                },
                BindingKind::TextureArray => wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2Array,
                    multisampled: false,
                },
                BindingKind::StorageTextureArray => wgpu::BindingType::StorageTexture {
                    access: wgpu::StorageTextureAccess::WriteOnly,
                    format: wgpu::TextureFormat::Rgba32Float,
                    view_dimension: wgpu::TextureViewDimension::D2Array,
                },
            },
            count: None,
        })
        .collect();
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(&label),
        entries: &entries,
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(&label),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(&label),
        layout: Some(&pipeline_layout),
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    #[cfg(not(target_arch = "wasm32"))]
    if let Some(err) = pollster::block_on(scope.pop()) {
        return Err(Error::Shader {
            shader: label,
            reason: err.to_string(),
        });
    }
    Ok(Pipeline { pipeline, layout })
}
