//! GEMM / Linear with fused epilogues: `C = act(A·B + bias) + residual`.
//!
//! `A` is `[M, K]` (tokens × channels); `B` is a weight re-laid out once at load to `[K, ldb]`
//! with `ldb = N` rounded up to 16 (PyTorch stores Linear weights `[N, K]`). Two designs:
//! - [`KernelProfile::Cpu`]: each invocation keeps a `TM × 16` block of C in registers and reads
//!   A and B directly as vec4 (`shaders/gemm_cpu.wgsl`);
//! - [`KernelProfile::Gpu`]: 64×64 workgroup tiles staged in workgroup memory (`shaders/gemm_gpu.wgsl`).

use crate::context::KernelProfile;
use crate::error::{Error, Result};
use crate::graph::{groups, Dispatch, Graph, Layout, TensorId};
use crate::shader::{Defines, KernelKey};

/// Rows of C per invocation of the CPU kernel (24 × 16 outputs: the block that measured best).
pub const CPU_TM: usize = 24;
/// Padding of B's row stride, so the CPU kernel's 16-wide column blocks stay in a row.
pub const B_ALIGN: usize = 16;

/// A Linear layer's weights, re-laid out for the GEMM kernels.
#[derive(Clone, Copy, Debug)]
pub struct LinearWeight {
    /// `[K, ldb]`, row-major, zero-padded columns.
    pub w: TensorId,
    /// `[N]`, if the layer has a bias.
    pub bias: Option<TensorId>,
    /// Input features.
    pub k: usize,
    /// Output features.
    pub n: usize,
}

/// Re-lays out a PyTorch Linear weight `[N, K]` (and bias `[N]`) into graph weights.
pub fn linear_weight(
    g: &mut Graph,
    name: &str,
    weight: &[f32],
    n: usize,
    k: usize,
    bias: Option<&[f32]>,
) -> Result<LinearWeight> {
    if weight.len() != n * k {
        return Err(Error::Tensor {
            name: format!("{name}.weight"),
            reason: format!("has {} values, expected {n}x{k}", weight.len()),
        });
    }
    let packed = std::sync::Arc::new(pack_linear(weight, n, k));
    linear_weight_packed(
        g,
        name,
        packed,
        n,
        k,
        bias.map(|b| std::sync::Arc::new(b.to_vec())),
    )
}

/// PyTorch's `[N, K]` Linear weight as the GEMM kernels read it: `[K, ldb]`, zero-padded columns.
pub fn pack_linear(weight: &[f32], n: usize, k: usize) -> Vec<f32> {
    let ldb = n.div_ceil(B_ALIGN) * B_ALIGN;
    let mut packed = vec![0.0f32; k * ldb];
    for o in 0..n {
        for i in 0..k {
            packed[i * ldb + o] = weight[o * k + i];
        }
    }
    packed
}

/// A Linear layer from weights already packed by [`pack_linear`] (shared, not copied).
pub fn linear_weight_packed(
    g: &mut Graph,
    name: &str,
    packed: std::sync::Arc<Vec<f32>>,
    n: usize,
    k: usize,
    bias: Option<std::sync::Arc<Vec<f32>>>,
) -> Result<LinearWeight> {
    let ldb = n.div_ceil(B_ALIGN) * B_ALIGN;
    let w = g.weight_shared(&format!("{name}.weight"), &[k, ldb], Layout::Packed, packed)?;
    let bias = match bias {
        Some(b) => Some(g.weight_shared(&format!("{name}.bias"), &[n], Layout::RowMajor, b)?),
        None => None,
    };
    Ok(LinearWeight { w, bias, k, n })
}

/// What happens to each output of a GEMM before it is stored.
#[derive(Clone, Copy, Debug, Default)]
pub struct Epilogue {
    /// Exact-erf GELU after the bias.
    pub gelu: bool,
    /// `[M, N]` tensor added last.
    pub residual: Option<TensorId>,
}

/// The kernel variant for a GEMM of this shape and epilogue.
pub fn kernel(
    profile: KernelProfile,
    k: usize,
    n: usize,
    bias: bool,
    epilogue: &Epilogue,
) -> KernelKey {
    let mut d = Defines::new();
    d.flag_if("BIAS", bias)
        .flag_if("GELU", epilogue.gelu)
        .flag_if("RESIDUAL", epilogue.residual.is_some());
    match profile {
        KernelProfile::Cpu => {
            d.set("TM", CPU_TM as u32)
                .flag_if("AVEC4", k.is_multiple_of(4))
                .flag_if("CVEC4", n.is_multiple_of(4));
            KernelKey::new("gemm_cpu", d)
        }
        KernelProfile::Gpu => KernelKey::new("gemm_gpu", d),
    }
}

/// Every variant, for validation.
pub fn variants(profile: KernelProfile) -> Vec<KernelKey> {
    let mut v = Vec::new();
    for bits in 0..32u32 {
        let (bias, gelu, res, kvec, nvec) = (
            bits & 1 != 0,
            bits & 2 != 0,
            bits & 4 != 0,
            bits & 8 != 0,
            bits & 16 != 0,
        );
        if profile == KernelProfile::Gpu && (kvec || nvec) {
            continue;
        }
        let epi = Epilogue {
            gelu,
            residual: res.then_some(TensorId(0)),
        };
        v.push(kernel(
            profile,
            if kvec { 4 } else { 3 },
            if nvec { 4 } else { 3 },
            bias,
            &epi,
        ));
    }
    v
}

/// `act(a · w + bias) + residual` for `a` of shape `[.., K]`; returns `[.., N]`.
pub fn linear(
    g: &mut Graph,
    a: TensorId,
    w: &LinearWeight,
    epilogue: Epilogue,
    label: &str,
) -> Result<TensorId> {
    let shape = g.shape(a).to_vec();
    let k = *shape.last().unwrap_or(&0);
    if k != w.k {
        return Err(Error::Shape(format!(
            "{label}: input has {k} features, the layer expects {}",
            w.k
        )));
    }
    let m = shape.iter().rev().skip(1).product::<usize>();
    let mut out_shape = shape.clone();
    *out_shape.last_mut().unwrap() = w.n;
    if let Some(r) = epilogue.residual {
        if g.shape(r).iter().product::<usize>() != m * w.n {
            return Err(Error::Shape(format!(
                "{label}: residual {:?} does not match output {out_shape:?}",
                g.shape(r)
            )));
        }
    }
    let layout = g.info(a).layout;
    let out = g.tensor(label, &out_shape, layout);
    let ldb = g.shape(w.w)[1];
    let profile = g.profile();
    let key = kernel(profile, k, w.n, w.bias.is_some(), &epilogue);
    let workgroups = match profile {
        KernelProfile::Cpu => [groups(w.n, 64), groups(m, 4 * CPU_TM), 1],
        KernelProfile::Gpu => [groups(w.n, 64), groups(m, 64), 1],
    };
    let mut d = Dispatch::new(key, workgroups)
        .params_u32(&[m as u32, w.n as u32, k as u32, ldb as u32])
        .read(1, a)
        .read(2, w.w);
    if let Some(b) = w.bias {
        d = d.read(3, b);
    }
    if let Some(r) = epilogue.residual {
        d = d.read(4, r);
    }
    d = d.write(5, out);
    g.push(label, vec![d], 2 * (m * k * w.n) as u64);
    Ok(out)
}
