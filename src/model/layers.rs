//! Loading PyTorch layers from a [`WeightStore`] into graph weights, by state-dict name.

use super::WeightStore;
use crate::error::Result;
use crate::graph::{Graph, Layout};
use crate::ops::gemm::{self, LinearWeight};
use crate::ops::layernorm::NormWeight;

/// `nn.Linear(k, n)` at `name` (`name.weight` `[n, k]`, `name.bias` `[n]` when `bias`).
/// `scale` multiplies the first `rows` outputs (weights and bias) — Swin's q scaling.
pub fn linear(
    g: &mut Graph,
    store: &WeightStore,
    name: &str,
    n: usize,
    k: usize,
    bias: bool,
    scale: Option<(usize, f32)>,
) -> Result<LinearWeight> {
    let mut w = store.get(&format!("{name}.weight"), &[n, k])?;
    let mut b = if bias {
        Some(store.get(&format!("{name}.bias"), &[n])?)
    } else {
        None
    };
    if let Some((rows, s)) = scale {
        w[..rows * k].iter_mut().for_each(|v| *v *= s);
        if let Some(b) = b.as_mut() {
            b[..rows].iter_mut().for_each(|v| *v *= s);
        }
    }
    gemm::linear_weight(g, name, &w, n, k, b.as_deref())
}

/// `nn.LayerNorm(c)` at `name`.
pub fn layer_norm(g: &mut Graph, store: &WeightStore, name: &str, c: usize) -> Result<NormWeight> {
    let gamma = store.packed(&format!("{name}.weight"), || {
        store.get(&format!("{name}.weight"), &[c])
    })?;
    let beta = store.packed(&format!("{name}.bias"), || {
        store.get(&format!("{name}.bias"), &[c])
    })?;
    let gamma = g.weight_shared(&format!("{name}.weight"), &[c], Layout::RowMajor, gamma)?;
    let beta = g.weight_shared(&format!("{name}.bias"), &[c], Layout::RowMajor, beta)?;
    Ok(NormWeight { gamma, beta, c })
}
