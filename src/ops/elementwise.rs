//! Elementwise ops over tensors of equal size.

use crate::error::{Error, Result};
use crate::graph::{grid, groups, Dispatch, Graph, TensorId};
use crate::shader::{Defines, KernelKey};

fn kernel(op: &str, n: usize) -> KernelKey {
    let mut d = Defines::new();
    d.flag(op).flag_if("VEC4", n.is_multiple_of(4));
    KernelKey::new("elementwise", d)
}

/// Every variant, for validation.
pub fn variants() -> Vec<KernelKey> {
    vec![kernel("ADD", 4), kernel("ADD", 3)]
}

/// `a + b`, for tensors of the same shape.
pub fn add(g: &mut Graph, a: TensorId, b: TensorId, label: &str) -> Result<TensorId> {
    let shape = g.shape(a).to_vec();
    if g.shape(b) != shape.as_slice() {
        return Err(Error::Shape(format!(
            "{label}: cannot add {:?} and {:?}",
            shape,
            g.shape(b)
        )));
    }
    let n: usize = shape.iter().product();
    let out = g.tensor(label, &shape, g.info(a).layout);
    let lanes = if n.is_multiple_of(4) { 4 } else { 1 };
    let d = Dispatch::new(kernel("ADD", n), grid(groups(n / lanes, 256)))
        .params_u32(&[n as u32])
        .read(1, a)
        .read(2, b)
        .write(5, out);
    g.push(label, vec![d], n as u64);
    Ok(out)
}
