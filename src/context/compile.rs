//! Compiling kernels before their first real dispatch, on several cores.
//!
//! Mesa's lavapipe runs LLVM on a pipeline at its first dispatch, on the queue thread of the
//! device it was dispatched on, and keeps the machine code in its on-disk shader cache, keyed by
//! the shader. So each extra device of the same adapter compiles on another core, and every later
//! device (of this process or another) loads the result from the cache.
//! [`GpuContext::precompile`] spreads a list of kernels over such devices, costliest first; the
//! graph's warm-up ([`PreparedGraph::warm_up`](crate::graph::PreparedGraph::warm_up)) uses the
//! same one-workgroup dispatch ([`compile_once`]) and cost estimate ([`compile_cost`]).

use super::{build_pipeline, tensor_texture, BindingKind, BindingSignature, GpuContext, Pipeline};
use crate::error::{Error, Result};
use crate::shader::KernelKey;
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

/// An estimate of how long a driver that compiles at first dispatch takes over `wgsl`, in no
/// particular unit: the WGSL length, scaled up by the accumulators (`var acc…`) its unrolled body
/// keeps live, since LLVM's register allocation is what grows with them. On lavapipe, compile
/// seconds per WGSL kilobyte measured 1.4 for `gemm_cpu` (96 accumulators), 0.66 for the
/// propagation step (4) and 0.32–0.37 for the strip convs (16) (notes/thin-layers.md); the
/// window attention's CPU body keeps 56 (its seven queries' outputs, named so for this count).
pub fn compile_cost(wgsl: &str) -> usize {
    let accumulators = wgsl.matches("var acc").count();
    wgsl.len() * (32 + accumulators) / 32
}

/// Builds `key`'s pipeline with `signature` on `device` and dispatches it once on one workgroup
/// ([`dispatch_once`]): on a driver that compiles at first dispatch, this is the compile. Only
/// for kernels that bind tensors ([`compiles_once`]).
pub fn compile_once(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    key: &KernelKey,
    signature: &[(u32, BindingKind)],
    params: &[u32],
) -> Result<()> {
    let pipeline = build_pipeline(device, key, signature)?;
    dispatch_once(device, queue, &pipeline, signature, params).map_err(|reason| Error::Gpu {
        action: format!("compiling kernel {key}"),
        reason,
    })
}

/// Dispatches `pipeline` (bound as `signature`, tensors only: [`compiles_once`]) once on one
/// workgroup with `params` in its uniform block (zero-padded), small zeroed buffers for its
/// buffer tensors and one-texel textures for its texture-held ones (accesses past them are
/// clamped by wgpu's bounds checks), then waits.
pub fn dispatch_once(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    pipeline: &Pipeline,
    signature: &[(u32, BindingKind)],
    params: &[u32],
) -> std::result::Result<(), String> {
    let mut uniform = vec![0u32; 64];
    let n = params.len().min(uniform.len());
    uniform[..n].copy_from_slice(&params[..n]);
    if !compiles_once(signature) {
        return Err(format!(
            "{signature:?} binds a texture that is not a tensor's"
        ));
    }
    enum Resource {
        Buffer(wgpu::Buffer),
        Texels(wgpu::TextureView),
    }
    let resources: Vec<Resource> = signature
        .iter()
        .map(|&(_, kind)| {
            if kind.is_tensor_texture() {
                return Resource::Texels(tensor_texture(device, "dcirnet/compile", [1, 1, 1]).1);
            }
            let (usage, bytes) = match kind {
                BindingKind::Uniform => (wgpu::BufferUsages::UNIFORM, 256),
                _ => (wgpu::BufferUsages::STORAGE, 64 << 10),
            };
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("dcirnet/compile"),
                size: bytes,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            if kind == BindingKind::Uniform {
                queue.write_buffer(&buffer, 0, bytemuck::cast_slice(&uniform));
            }
            Resource::Buffer(buffer)
        })
        .collect();
    let entries: Vec<wgpu::BindGroupEntry> = signature
        .iter()
        .zip(&resources)
        .map(|(&(binding, _), r)| wgpu::BindGroupEntry {
            binding,
            resource: match r {
                Resource::Buffer(b) => b.as_entire_binding(),
                Resource::Texels(v) => wgpu::BindingResource::TextureView(v),
            },
        })
        .collect();
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("dcirnet/compile"),
        layout: &pipeline.layout,
        entries: &entries,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline.pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(1, 1, 1);
    }
    queue.submit([encoder.finish()]);
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// Whether `signature` binds only tensors, in buffers or textures (what [`compile_once`] can
/// dispatch without the host's textures that `completer::texture_io` binds).
pub fn compiles_once(signature: &[(u32, BindingKind)]) -> bool {
    signature
        .iter()
        .all(|&(_, k)| !matches!(k, BindingKind::Texture | BindingKind::StorageTextureR32))
}

/// One kernel compiled by [`GpuContext::precompile`].
#[derive(Clone, Debug)]
pub struct Compiled {
    /// The kernel variant.
    pub kernel: String,
    /// Wall time of its first dispatch: the compile, on a cold driver cache.
    pub elapsed: Duration,
}

impl GpuContext {
    /// Compiles each of `kernels` (variant and binding signature; buffers only) by one
    /// dispatch of one workgroup with a zeroed uniform block, on one extra device per core
    /// where the adapter compiles at first dispatch and shares a disk cache (lavapipe:
    /// [`GpuContext::compile_helper`]), else on this context's device. The costliest kernels
    /// ([`compile_cost`]) go first, each to the next free device. Calls `progress` as each
    /// one is done and returns them all. Graphs built afterwards on any device of the adapter
    /// find their pipelines compiled.
    pub fn precompile(
        &self,
        kernels: &[(KernelKey, BindingSignature)],
        mut progress: impl FnMut(&Compiled),
    ) -> Result<Vec<Compiled>> {
        if let Some(k) = kernels.iter().find(|(_, s)| !compiles_once(s)) {
            return Err(Error::Gpu {
                action: format!("compiling kernel {} ahead of time", k.0),
                reason: "it binds a host's texture".into(),
            });
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let mut devices: Vec<_> = (0..cores).map_while(|_| self.compile_helper()).collect();
        if devices.is_empty() {
            devices.push((self.device().clone(), self.queue().clone()));
        }
        let mut order: Vec<usize> = (0..kernels.len()).collect();
        order.sort_by_cached_key(|&i| kernels[i].0.wgsl().map_or(0, |w| compile_cost(&w)));
        let compile = |device: &wgpu::Device, queue: &wgpu::Queue, i: usize| {
            let (key, signature) = &kernels[i];
            let start = Instant::now();
            compile_once(device, queue, key, signature, &[]).map(|()| Compiled {
                kernel: key.to_string(),
                elapsed: start.elapsed(),
            })
        };
        let mut done = Vec::with_capacity(kernels.len());
        // A queue of what is left, costliest last: each device takes the next one when free.
        let left = Mutex::new(order);
        std::thread::scope(|scope| {
            let (tx, rx) = mpsc::channel();
            // Each thread owns its device: dropping it at the end lets Mesa finish writing its
            // cache entries.
            for (device, queue) in devices {
                let (tx, left, compile) = (tx.clone(), &left, &compile);
                scope.spawn(move || loop {
                    let next = left.lock().unwrap_or_else(|e| e.into_inner()).pop();
                    let Some(i) = next else { break };
                    let result = compile(&device, &queue, i);
                    let failed = result.is_err();
                    if tx.send(result).is_err() || failed {
                        break;
                    }
                });
            }
            drop(tx);
            for result in rx {
                match result {
                    Ok(c) => {
                        progress(&c);
                        done.push(c);
                    }
                    Err(e) => {
                        // The other devices stop after their current kernel.
                        left.lock().unwrap_or_else(|e| e.into_inner()).clear();
                        return Err(e);
                    }
                }
            }
            Ok(done)
        })
    }
}
