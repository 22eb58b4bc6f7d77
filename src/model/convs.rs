//! Loading PyTorch conv layers (Conv2d with an optional BatchNorm to fold) from a
//! [`WeightStore`] into graph weights, by state-dict name. Packed weights are kept in the store,
//! so graphs built later for other input sizes share them.

use super::WeightStore;
use crate::error::Result;
use crate::graph::Graph;
use crate::ops::conv::{self, BatchNorm, ConvParams, ConvWeight, Segment};
use crate::ops::gemm::{self, LinearWeight};

/// `name.running_mean` etc. of a BatchNorm2d of `c` channels.
pub fn batch_norm(store: &WeightStore, name: &str, c: usize) -> Result<BatchNorm> {
    let get = |what: &str| store.get(&format!("{name}.{what}"), &[c]);
    Ok(BatchNorm::new(
        get("weight")?,
        get("bias")?,
        get("running_mean")?,
        get("running_var")?,
    ))
}

/// How a conv layer is stored: `conv` (its Conv2d's name), whether it has a bias, and the name of
/// the BatchNorm that follows it, if any.
#[derive(Clone, Debug)]
pub struct ConvLayer<'a> {
    /// The Conv2d, e.g. `decode_head_depth_restoration.fpn_convs.0.conv`.
    pub conv: &'a str,
    /// `[cout, cin, k, k]`.
    pub shape: [usize; 4],
    /// The Conv2d has a bias.
    pub bias: bool,
    /// The BatchNorm2d after it, e.g. `decode_head_depth_restoration.fpn_convs.0.bn`.
    pub bn: Option<&'a str>,
}

/// The layer's parameters with its BatchNorm folded.
pub fn params(store: &WeightStore, l: &ConvLayer) -> Result<ConvParams> {
    let w = store.get(&format!("{}.weight", l.conv), &l.shape)?;
    let b = if l.bias {
        Some(store.get(&format!("{}.bias", l.conv), &[l.shape[0]])?)
    } else {
        None
    };
    let mut p = ConvParams::new(l.conv, &l.shape, w, b)?;
    if let Some(bn) = l.bn {
        p = p.fold_bn(l.conv, &batch_norm(store, bn, l.shape[0])?)?;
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
        l.conv,
        l.shape,
        l.bias || l.bn.is_some(),
        &seg,
        out_align,
        || params(store, l),
    )
}

/// A 1×1 conv layer (BatchNorm folded) as a Linear layer: `[cout, cin, 1, 1]` is `[N, K]`.
pub fn linear_1x1(g: &mut Graph, store: &WeightStore, l: &ConvLayer) -> Result<LinearWeight> {
    let [n, k, _, _] = l.shape;
    linear_from(g, store, l.conv, n, k, l.bias || l.bn.is_some(), || {
        params(store, l)
    })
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
