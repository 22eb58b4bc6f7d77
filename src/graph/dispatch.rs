//! The recording layer: what a kernel asks the GPU to do, independent of wgpu objects. Ops emit
//! [`Dispatch`]es that name tensors; a [`PreparedGraph`](super::PreparedGraph) resolves them
//! into pipelines, bind groups and compute-pass commands.

use super::TensorId;
use crate::context::BindingKind;
use crate::shader::{KernelKey, Slot};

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
    /// Binds `tensor` at `slot` (one of the kernel's named slots).
    pub fn bind(mut self, slot: Slot, tensor: TensorId) -> Self {
        self.bindings.push(Binding {
            slot: slot.binding,
            tensor,
            kind: slot.kind,
        });
        self
    }
    /// Sets the parameter block: the kernel's uniform struct, as 32-bit words.
    pub fn params<P: bytemuck::Pod>(mut self, params: &P) -> Self {
        self.params = bytemuck::pod_collect_to_vec(bytemuck::bytes_of(params));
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
