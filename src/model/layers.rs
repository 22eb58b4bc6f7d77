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

/// `nn.LayerNorm(k)` at `norm` feeding `nn.Linear(k, n)` at `name`, with the norm's γ and β folded
/// into the Linear: `W' = W·diag(γ)`, `b' = b + W·β` (exact in real arithmetic). The graph then
/// runs [`crate::ops::layernorm::normalize`] before the GEMM. `scale` as in [`linear`], applied
/// after folding.
#[allow(clippy::too_many_arguments)]
pub fn norm_linear(
    g: &mut Graph,
    store: &WeightStore,
    norm: &str,
    name: &str,
    n: usize,
    k: usize,
    bias: bool,
    scale: Option<(usize, f32)>,
) -> Result<LinearWeight> {
    let (rows, s) = scale.unwrap_or((0, 1.0));
    let fold = || -> Result<(Vec<f32>, Vec<f32>)> {
        let gamma = store.get(&format!("{norm}.weight"), &[k])?;
        let beta = store.get(&format!("{norm}.bias"), &[k])?;
        let mut w = store.get(&format!("{name}.weight"), &[n, k])?;
        let mut b = if bias {
            store.get(&format!("{name}.bias"), &[n])?
        } else {
            vec![0.0; n]
        };
        for o in 0..n {
            let row = &mut w[o * k..(o + 1) * k];
            let shift: f64 = row
                .iter()
                .zip(&beta)
                .map(|(&wv, &bv)| wv as f64 * bv as f64)
                .sum();
            b[o] = (b[o] as f64 + shift) as f32;
            row.iter_mut().zip(&gamma).for_each(|(wv, &gv)| *wv *= gv);
            if o < rows {
                row.iter_mut().for_each(|wv| *wv *= s);
                b[o] *= s;
            }
        }
        Ok((gemm::pack_linear(&w, n, k), b))
    };
    let w = store.packed(&format!("{name}.weight/after-{norm}"), || Ok(fold()?.0))?;
    let b = store.packed(&format!("{name}.bias/after-{norm}"), || Ok(fold()?.1))?;
    gemm::linear_weight_packed(g, name, w, n, k, Some(b))
}
