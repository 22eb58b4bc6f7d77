//! Loading PyTorch conv layers (Conv2d with an optional BatchNorm to fold) from a
//! [`WeightStore`] into graph weights, as their [`super::weight_path`] declarations name them.
//! Packed weights are kept in the store, so graphs built later for other input sizes share them.

use super::weight_path::{BatchNormSpec, ConvLayer};
use super::WeightStore;
use crate::error::Result;
use crate::graph::Graph;
use crate::ops::conv::{self, BatchNorm, ConvParams, ConvWeight, Segment};
use crate::ops::gemm::{self, LinearWeight};

/// The BatchNorm2d `bn`.
pub fn batch_norm(store: &WeightStore, bn: &BatchNormSpec) -> Result<BatchNorm> {
    Ok(BatchNorm::new(
        bn.weight.read(store)?,
        bn.bias.read(store)?,
        bn.running_mean.read(store)?,
        bn.running_var.read(store)?,
    ))
}

/// The layer's parameters with its BatchNorm folded.
pub fn params(store: &WeightStore, l: &ConvLayer) -> Result<ConvParams> {
    let w = l.weight.read(store)?;
    let b = l.bias.as_ref().map(|b| b.read(store)).transpose()?;
    let mut p = ConvParams::new(&l.name, &l.shape, w, b)?;
    if let Some(bn) = &l.bn {
        p = p.fold_bn(&l.name, &batch_norm(store, bn)?)?;
    }
    Ok(p)
}

/// Several layers stacked along their outputs (they read the same input): one conv with the
/// outputs of each in turn.
pub fn stack(name: &str, layers: &[ConvParams]) -> Result<ConvParams> {
    let first = &layers[0];
    let mut weight = Vec::new();
    let mut bias = Vec::new();
    for p in layers {
        if (p.cin, p.kh, p.kw) != (first.cin, first.kh, first.kw) {
            return Err(crate::Error::Shape(format!(
                "{name}: cannot stack a {}x{}x{} conv on a {}x{}x{} one",
                p.cin, p.kh, p.kw, first.cin, first.kh, first.kw
            )));
        }
        weight.extend_from_slice(&p.weight);
        bias.extend(match &p.bias {
            Some(b) => b.clone(),
            None => vec![0.0; p.cout],
        });
    }
    let cout = layers.iter().map(|p| p.cout).sum();
    ConvParams::new(
        name,
        &[cout, first.cin, first.kh, first.kw],
        weight,
        Some(bias),
    )
}

/// Packs the conv `make()` returns (PyTorch `shape`, with a bias when `bias`) for the given
/// segments and output alignment, once per store under `key`.
#[allow(clippy::too_many_arguments)]
pub fn packed_conv(
    g: &mut Graph,
    store: &WeightStore,
    key: &str,
    shape: [usize; 4],
    bias: bool,
    segments: &[Segment],
    out_align: usize,
    make: impl Fn() -> Result<ConvParams>,
) -> Result<ConvWeight> {
    let tag = format!("{key}/conv{segments:?}/{out_align}");
    let w = store.packed(&tag, || conv::pack_conv(key, &make()?, segments, out_align))?;
    let b = if bias {
        Some(store.packed(&format!("{tag}/bias"), || {
            Ok(conv::pack_bias(&make()?, out_align).unwrap_or_default())
        })?)
    } else {
        None
    };
    conv::conv_weight_packed(g, key, shape, segments, out_align, w, b)
}

/// A conv layer loaded, folded and packed for one input of all its channels.
pub fn conv(
    g: &mut Graph,
    store: &WeightStore,
    l: &ConvLayer,
    out_align: usize,
) -> Result<ConvWeight> {
    let seg = [Segment {
        cin: l.shape[1],
        padded: l.shape[1],
    }];
    packed_conv(
        g,
        store,
        &l.name,
        l.shape,
        l.has_bias(),
        &seg,
        out_align,
        || params(store, l),
    )
}

/// A 1×1 conv layer (BatchNorm folded) as a Linear layer: `[cout, cin, 1, 1]` is `[N, K]`.
pub fn linear_1x1(g: &mut Graph, store: &WeightStore, l: &ConvLayer) -> Result<LinearWeight> {
    let [n, k, _, _] = l.shape;
    linear_from(g, store, &l.name, n, k, l.has_bias(), || params(store, l))
}

/// A Linear layer from the conv parameters `make()` returns, packed once per store under `key`.
pub fn linear_from(
    g: &mut Graph,
    store: &WeightStore,
    key: &str,
    n: usize,
    k: usize,
    bias: bool,
    make: impl Fn() -> Result<ConvParams>,
) -> Result<LinearWeight> {
    let w = store.packed(&format!("{key}/linear"), || {
        Ok(gemm::pack_linear(&make()?.weight, n, k))
    })?;
    let b = if bias {
        Some(store.packed(&format!("{key}/linear/bias"), || {
            Ok(make()?.bias.unwrap_or_else(|| vec![0.0; n]))
        })?)
    } else {
        None
    };
    gemm::linear_weight_packed(g, key, w, n, k, b)
}
