//! What a kernel variant asks of a device beyond its tensors: storage buffers and textures per
//! shader stage, invocations per workgroup, workgroup memory. A browser's device has WebGPU's
//! defaults unless its page asks for more (8 storage buffers, 256 invocations, 16 KiB), so
//! the graph checks each kernel's needs against the device it is prepared on
//! ([`crate::graph::check_limits`]) and a plain test holds every variant to those defaults.

use super::KernelKey;

/// A kernel variant's needs, read from its WGSL by naga.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KernelResources {
    /// `var<storage>` buffers.
    pub storage_buffers: u32,
    /// `var<uniform>` buffers.
    pub uniform_buffers: u32,
    /// Sampled textures.
    pub sampled_textures: u32,
    /// Storage textures.
    pub storage_textures: u32,
    /// `@workgroup_size` of the entry point.
    pub workgroup_size: [u32; 3],
    /// Bytes of `var<workgroup>` memory.
    pub workgroup_bytes: u32,
}

impl KernelResources {
    /// The needs of `module`'s bindings and its (one) compute entry point.
    pub fn of(module: &naga::Module) -> Result<Self, String> {
        let mut layouter = naga::proc::Layouter::default();
        layouter
            .update(module.to_ctx())
            .map_err(|e| format!("laying out types: {e}"))?;
        let mut r = KernelResources {
            storage_buffers: 0,
            uniform_buffers: 0,
            sampled_textures: 0,
            storage_textures: 0,
            workgroup_size: [1, 1, 1],
            workgroup_bytes: 0,
        };
        for (_, g) in module.global_variables.iter() {
            match g.space {
                naga::AddressSpace::Storage { .. } => r.storage_buffers += 1,
                naga::AddressSpace::Uniform => r.uniform_buffers += 1,
                naga::AddressSpace::WorkGroup => r.workgroup_bytes += layouter[g.ty].size,
                naga::AddressSpace::Handle => match module.types[g.ty].inner {
                    naga::TypeInner::Image {
                        class: naga::ImageClass::Storage { .. },
                        ..
                    } => r.storage_textures += 1,
                    naga::TypeInner::Image { .. } => r.sampled_textures += 1,
                    _ => {}
                },
                _ => {}
            }
        }
        if let Some(ep) = module.entry_points.first() {
            r.workgroup_size = ep.workgroup_size;
        }
        Ok(r)
    }

    /// Invocations per workgroup.
    pub fn invocations(&self) -> u32 {
        self.workgroup_size.iter().product()
    }

    /// The first of `limits` this kernel passes, as (limit's name, the limit, what it needs).
    pub fn first_limit_passed(&self, limits: &wgpu::Limits) -> Option<(&'static str, u32, u32)> {
        per_kernel_limits(limits)
            .into_iter()
            .zip(self.needs())
            .find(|&((_, limit), need)| need > limit)
            .map(|((name, limit), need)| (name, limit, need))
    }

    /// What this kernel needs of each of [`per_kernel_limits`], in its order.
    fn needs(&self) -> [u32; 9] {
        let [x, y, z] = self.workgroup_size;
        [
            self.storage_buffers,
            self.uniform_buffers,
            self.sampled_textures,
            self.storage_textures,
            self.invocations(),
            x,
            y,
            z,
            self.workgroup_bytes,
        ]
    }
}

/// Whether `limits` grant at least WebGPU's defaults on every per-kernel limit. Every variant
/// fits those (`tests/shaders.rs::every_variant_fits_webgpus_default_limits`), so only a device
/// that grants less has its kernels read ([`crate::graph::check_limits`]): reading the unrolled
/// CPU-profile kernels takes about 0.4 s.
pub fn grants_webgpu_defaults(limits: &wgpu::Limits) -> bool {
    let defaults = per_kernel_limits(&wgpu::Limits::default());
    per_kernel_limits(limits)
        .iter()
        .zip(defaults)
        .all(|(&(_, have), (_, default))| have >= default)
}

/// The limits that bound one kernel, named as `wgpu::Limits` names them.
fn per_kernel_limits(limits: &wgpu::Limits) -> [(&'static str, u32); 9] {
    [
        (
            "max_storage_buffers_per_shader_stage",
            limits.max_storage_buffers_per_shader_stage,
        ),
        (
            "max_uniform_buffers_per_shader_stage",
            limits.max_uniform_buffers_per_shader_stage,
        ),
        (
            "max_sampled_textures_per_shader_stage",
            limits.max_sampled_textures_per_shader_stage,
        ),
        (
            "max_storage_textures_per_shader_stage",
            limits.max_storage_textures_per_shader_stage,
        ),
        (
            "max_compute_invocations_per_workgroup",
            limits.max_compute_invocations_per_workgroup,
        ),
        (
            "max_compute_workgroup_size_x",
            limits.max_compute_workgroup_size_x,
        ),
        (
            "max_compute_workgroup_size_y",
            limits.max_compute_workgroup_size_y,
        ),
        (
            "max_compute_workgroup_size_z",
            limits.max_compute_workgroup_size_z,
        ),
        (
            "max_compute_workgroup_storage_size",
            limits.max_compute_workgroup_storage_size,
        ),
    ]
}

impl KernelKey {
    /// What this variant asks of a device ([`KernelResources`]), from its WGSL parsed by naga
    /// (without validation, which the tests and the driver do).
    pub fn resources(&self) -> Result<KernelResources, String> {
        let text = self.wgsl()?;
        let module = naga::front::wgsl::parse_str(&text).map_err(|e| e.emit_to_string(&text))?;
        KernelResources::of(&module)
    }
}
