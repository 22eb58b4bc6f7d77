//! The recording layer: what a kernel asks the GPU to do, independent of wgpu objects. Ops emit
//! [`Dispatch`]es that name tensors; a [`PreparedGraph`](super::PreparedGraph) resolves them
//! into pipelines, bind groups and compute-pass commands.

use super::TensorId;
use crate::context::BindingKind;
use crate::shader::KernelKey;

/// One tensor bound to a kernel.
#[derive(Clone, Debug)]
pub struct Binding {
    /// `@binding` number in group 0.
    pub slot: u32,
    /// The tensor.
    pub tensor: TensorId,
    /// Read or write.
    pub kind: BindingKind,
}

/// One compute dispatch. Binding 0 is always the parameter block, built from `params`.
#[derive(Clone, Debug)]
pub struct Dispatch {
    /// The kernel variant.
    pub kernel: KernelKey,
    /// Tensors bound at binding 1 and up.
    pub bindings: Vec<Binding>,
    /// The parameter block as 32-bit words (shapes, strides, scalars).
    pub params: Vec<u32>,
    /// Workgroup counts.
    pub workgroups: [u32; 3],
}

impl Dispatch {
    /// A dispatch of `kernel` with no bindings yet.
    pub fn new(kernel: KernelKey, workgroups: [u32; 3]) -> Self {
        Dispatch {
            kernel,
            bindings: Vec::new(),
            params: Vec::new(),
            workgroups,
        }
    }
    /// Binds `tensor` for reading at `slot`.
    pub fn read(mut self, slot: u32, tensor: TensorId) -> Self {
        self.bindings.push(Binding {
            slot,
            tensor,
            kind: BindingKind::Read,
        });
        self
    }
    /// Binds `tensor` for writing at `slot`.
    pub fn write(mut self, slot: u32, tensor: TensorId) -> Self {
        self.bindings.push(Binding {
            slot,
            tensor,
            kind: BindingKind::Write,
        });
        self
    }
    /// Appends 32-bit unsigned parameters.
    pub fn params_u32(mut self, values: &[u32]) -> Self {
        self.params.extend_from_slice(values);
        self
    }
    /// Appends 32-bit float parameters.
    pub fn params_f32(mut self, values: &[f32]) -> Self {
        self.params.extend(values.iter().map(|v| v.to_bits()));
        self
    }
    /// The binding signature: uniform block first, then the bindings by slot.
    pub fn signature(&self) -> Vec<(u32, BindingKind)> {
        let mut sig = vec![(0, BindingKind::Uniform)];
        let mut b: Vec<(u32, BindingKind)> =
            self.bindings.iter().map(|b| (b.slot, b.kind)).collect();
        b.sort();
        sig.extend(b);
        sig
    }
}

/// Workgroup counts for `groups` workgroups, folded into two dimensions when one would pass
/// the 65535 limit. Kernels recover the linear index with `linear_group` (snippet `grid`).
pub fn grid(groups: u32) -> [u32; 3] {
    const MAX: u32 = 65535;
    if groups <= MAX {
        [groups.max(1), 1, 1]
    } else {
        let y = groups.div_ceil(MAX);
        [groups.div_ceil(y), y, 1]
    }
}

/// Ceiling division for workgroup counts.
pub fn groups(n: usize, per_group: usize) -> u32 {
    n.div_ceil(per_group).max(1) as u32
}
