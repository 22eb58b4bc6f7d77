//! LayerNorm over the last axis (two-pass, fixed reduction order: deterministic).

use crate::context::KernelProfile;
use crate::error::{Error, Result};
use crate::graph::{grid, groups, Dispatch, Graph, Layout, TensorId};
use crate::shader::{Defines, KernelKey};

/// PyTorch's default epsilon, used by Swin and SwinDRNet.
pub const EPS: f32 = 1e-5;

/// LayerNorm parameters in the graph.
#[derive(Clone, Copy, Debug)]
pub struct NormWeight {
    /// `[C]`
    pub gamma: TensorId,
    /// `[C]`
    pub beta: TensorId,
    /// Channels.
    pub c: usize,
}

/// Adds LayerNorm weights to the graph.
pub fn norm_weight(g: &mut Graph, name: &str, gamma: &[f32], beta: &[f32]) -> Result<NormWeight> {
    let c = gamma.len();
    if beta.len() != c {
        return Err(Error::Tensor {
            name: format!("{name}.bias"),
            reason: format!("has {} values, weight has {c}", beta.len()),
        });
    }
    let gamma = g.weight(
        &format!("{name}.weight"),
        &[c],
        Layout::RowMajor,
        gamma.to_vec(),
    )?;
    let beta = g.weight(
        &format!("{name}.bias"),
        &[c],
        Layout::RowMajor,
        beta.to_vec(),
    )?;
    Ok(NormWeight { gamma, beta, c })
}

/// The kernel variant for rows of `c` channels; `affine` applies γ and β.
pub fn kernel(profile: KernelProfile, c: usize, affine: bool) -> KernelKey {
    let mut d = Defines::new();
    d.flag_if("VEC4", c.is_multiple_of(4))
        .flag_if("COOPERATIVE", profile == KernelProfile::Gpu)
        .flag_if("NOAFFINE", !affine);
    KernelKey::new("layernorm", d)
}

/// Every variant, for validation.
pub fn variants(profile: KernelProfile) -> Vec<KernelKey> {
    let mut v = Vec::new();
    for affine in [true, false] {
        v.push(kernel(profile, 4, affine));
        v.push(kernel(profile, 3, affine));
    }
    v
}

/// LayerNorm of `x` (`[.., C]`) over its last axis.
pub fn layer_norm(
    g: &mut Graph,
    x: TensorId,
    w: &NormWeight,
    eps: f32,
    label: &str,
) -> Result<TensorId> {
    norm(g, x, w.c, Some(w), eps, label)
}

/// LayerNorm without its affine part, `(x − mean) / sqrt(var + eps)`: for a LayerNorm whose γ and
/// β are folded into the Linear that follows it (exact: `W·(γ⊙x̂ + β) + b = (W·diag γ)·x̂ + (W·β + b)`).
pub fn normalize(g: &mut Graph, x: TensorId, c: usize, eps: f32, label: &str) -> Result<TensorId> {
    norm(g, x, c, None, eps, label)
}

fn norm(
    g: &mut Graph,
    x: TensorId,
    c_expected: usize,
    w: Option<&NormWeight>,
    eps: f32,
    label: &str,
) -> Result<TensorId> {
    let shape = g.shape(x).to_vec();
    let c = *shape.last().unwrap_or(&0);
    if c != c_expected {
        return Err(Error::Shape(format!(
            "{label}: input has {c} channels, the norm expects {c_expected}"
        )));
    }
    let rows = shape.iter().rev().skip(1).product::<usize>();
    let out = g.tensor(label, &shape, g.info(x).layout);
    let profile = g.profile();
    let wg = match profile {
        KernelProfile::Cpu => grid(groups(rows, 64)),
        KernelProfile::Gpu => grid(rows as u32),
    };
    let mut d = Dispatch::new(kernel(profile, c, w.is_some()), wg)
        .params_u32(&[rows as u32, c as u32])
        .params_f32(&[eps])
        .params_u32(&[0])
        .read(1, x);
    if let Some(w) = w {
        d = d.read(2, w.gamma).read(3, w.beta);
    }
    g.push(label, vec![d.write(5, out)], 8 * (rows * c) as u64);
    Ok(out)
}
