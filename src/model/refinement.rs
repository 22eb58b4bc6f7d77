//! The depth refinement `refine` (architecture §7): the full-resolution neck (D13) and CSPN++ in
//! BP-Net's form (eqs. 6-8).
//!
//! Graph: `neck_reduce` (1×1) at 1/4 resolution; `neck_fuse` over the materialised
//! `cat[up(r), rgb, D0, raw]` (channels padded to a multiple of 4); the five heads'
//! first 3×3 layers (affinity k = 3, 5, 7, convmask, convck all read G) are one conv with 5·Cr
//! outputs, and each second layer reads its slice of it; then the affinity normalisation, φ, β,
//! the propagation (one node, ping-pong states), convct over `[G, D0, M, L]` and the α blend.

use super::config::DcirConfig;
use super::convs::{self, ConvLayer};
use super::WeightStore;
use crate::error::{Error, Result};
use crate::graph::{Graph, TensorId};
use crate::ops::conv::{self, ConvInput, ConvParams, ConvSpec, Segment};
use crate::ops::cspn::{self, Head, PropagationInputs};
use crate::ops::gemm::{self, Act, Epilogue};
use crate::ops::{pixel, resize};

const PREFIX: &str = "refine";

/// The refinement's outputs (all `[H, W, ·]`).
#[derive(Clone, Copy, Debug)]
pub struct Refined {
    /// Guidance features G `[H, W, Cr]`.
    pub g: TensorId,
    /// Confidence φ `[H, W, 3]`.
    pub phi: TensorId,
    /// Kernel weights β `[H, W, 3]`.
    pub beta: TensorId,
    /// Σβ·D after T/2 steps `[H, W, 1]`.
    pub m: TensorId,
    /// Σβ·D after T steps `[H, W, 1]`.
    pub l: TensorId,
    /// Step weights α `[H, W, 3]`.
    pub alpha: TensorId,
    /// The refined depth `[H, W, 1]`: the network's output.
    pub d_ref: TensorId,
}

/// The refinement from F_dec (`[h0, w0, C]`), the RGB image and raw depth (`[H, W, 3]`,
/// `[H, W, 1]`) and D0 (`[H, W, 1]`).
pub fn refinement(
    g: &mut Graph,
    store: &WeightStore,
    cfg: &DcirConfig,
    f_dec: TensorId,
    rgb: TensorId,
    raw: TensorId,
    d0: TensorId,
) -> Result<Refined> {
    let cr = cfg.refine_channels;
    let cd = cfg.decoder_channels;
    let &[h, w, _] = g.shape(d0) else {
        return Err(Error::Shape(format!("{PREFIX}: D0 is not a map")));
    };
    if g.shape(rgb) != [h, w, 3] || g.shape(raw) != [h, w, 1] || g.shape(f_dec).len() != 3 {
        return Err(Error::Shape(format!(
            "{PREFIX}: rgb {:?}, raw {:?}, D0 {:?}, F_dec {:?}",
            g.shape(rgb),
            g.shape(raw),
            g.shape(d0),
            g.shape(f_dec)
        )));
    }
    if cfg.cspn_kernels.len() != 3 {
        return Err(Error::Shape(format!(
            "{PREFIX}: the engine propagates exactly three kernel sizes, not {:?}",
            cfg.cspn_kernels
        )));
    }
    g.set_stage(PREFIX);
    let relu3 = ConvSpec::same(3, Act::Relu);
    let lin3 = ConvSpec::same(3, Act::None);

    // Neck (D13).
    let name = format!("{PREFIX}.neck_reduce");
    let (conv, bn) = (format!("{name}.conv"), format!("{name}.bn"));
    let reduce = convs::linear_1x1(
        g,
        store,
        &ConvLayer {
            conv: &conv,
            shape: [cr, cd, 1, 1],
            bias: false,
            bn: Some(&bn),
        },
    )?;
    let r = gemm::linear(g, f_dec, &reduce, Epilogue::act(Act::Relu), &name)?;
    // cat[up(r), rgb, D0, raw] materialised (channels padded to a multiple of 4): measured
    // faster here than reading up(r) through the resampling A-read next to a packed
    // [rgb, D0, raw] map (notes/kernels-heads.md).
    let cat = resize::concat(
        g,
        &[r, rgb, d0, raw],
        (h, w),
        4,
        &format!("{PREFIX}.neck_cat"),
    )?;
    let name = format!("{PREFIX}.neck_fuse");
    let (conv, bn) = (format!("{name}.conv"), format!("{name}.bn"));
    let layer = ConvLayer {
        conv: &conv,
        shape: [cr, cr + 5, 3, 3],
        bias: false,
        bn: Some(&bn),
    };
    let segs = [Segment {
        cin: cr + 5,
        padded: g.shape(cat)[2],
    }];
    let wf = convs::packed_conv(g, store, &conv, layer.shape, true, &segs, 1, || {
        convs::params(store, &layer)
    })?;
    let gmap = conv::conv2d(g, cat, &wf, relu3, &name)?;

    // The heads' first layers, stacked: weight3x3, weight5x5, weight7x7, convmask, convck.
    let cspn = format!("{PREFIX}.cspn");
    let firsts: Vec<String> = cfg
        .cspn_kernels
        .iter()
        .map(|k| format!("{cspn}.weight{k}x{k}.conv.0.conv"))
        .chain(
            ["convmask", "convck"]
                .iter()
                .map(|h| format!("{cspn}.{h}.0.conv")),
        )
        .collect();
    let first_layer = |base: &str| -> Result<ConvParams> {
        let conv = format!("{base}.conv");
        let bn = format!("{base}.bn");
        convs::params(
            store,
            &ConvLayer {
                conv: &conv,
                shape: [cr, cr, 3, 3],
                bias: false,
                bn: Some(&bn),
            },
        )
    };
    let stack_key = format!("{cspn}.first_layers");
    let seg = [Segment {
        cin: cr,
        padded: cr,
    }];
    let nh = firsts.len();
    let wh = convs::packed_conv(
        g,
        store,
        &stack_key,
        [nh * cr, cr, 3, 3],
        true,
        &seg,
        1,
        || {
            let ps: Vec<ConvParams> = firsts
                .iter()
                .map(|b| first_layer(b))
                .collect::<Result<_>>()?;
            convs::stack(&stack_key, &ps)
        },
    )?;
    let hidden = conv::conv2d(g, gmap, &wh, relu3, &stack_key)?;
    let slice = |j: usize| ConvInput {
        tensor: hidden,
        channels: Some((j * cr, cr)),
    };

    // Affinity heads' second layers (BN, no activation), normalised into local kernels.
    let mut heads = Vec::with_capacity(3);
    for (j, &k) in cfg.cspn_kernels.iter().enumerate() {
        let base = format!("{cspn}.weight{k}x{k}.conv.1.conv");
        let (conv, bn) = (format!("{base}.conv"), format!("{base}.bn"));
        let layer = ConvLayer {
            conv: &conv,
            shape: [k * k - 1, cr, 3, 3],
            bias: false,
            bn: Some(&bn),
        };
        let wk = convs::packed_conv(g, store, &conv, layer.shape, true, &seg, 4, || {
            convs::params(store, &layer)
        })?;
        let a = conv::conv2d_cat(g, &[slice(j)], None, &wk, lin3, &base)?;
        heads.push(Head {
            tensor: a,
            offset: 0,
            count: k * k - 1,
        });
    }
    let kernels = cspn::affinity(
        g,
        [heads[0], heads[1], heads[2]],
        &format!("{cspn}.kernels"),
    )?;

    // φ = sigmoid(convmask) · valid, β = softmax(convck): second layers with bias, no BN.
    let mut logits = Vec::with_capacity(2);
    for (j, head) in ["convmask", "convck"].iter().enumerate() {
        let conv = format!("{cspn}.{head}.1.conv.conv");
        let layer = ConvLayer {
            conv: &conv,
            shape: [3, cr, 3, 3],
            bias: true,
            bn: None,
        };
        let wk = convs::packed_conv(g, store, &conv, layer.shape, true, &seg, 4, || {
            convs::params(store, &layer)
        })?;
        logits.push(conv::conv2d_cat(
            g,
            &[slice(3 + j)],
            None,
            &wk,
            lin3,
            &conv,
        )?);
    }
    let phi = pixel::sigmoid_mask(
        g,
        logits[0],
        3,
        raw,
        pixel::VALID_THRESHOLD,
        &format!("{cspn}.phi"),
    )?;
    let beta = pixel::softmax_channels(g, logits[1], 3, &format!("{cspn}.beta"))?;

    // Propagation.
    let (m, l) = cspn::propagate(
        g,
        &PropagationInputs {
            kernels,
            phi,
            beta,
            d0,
            raw,
        },
        cfg.cspn_steps,
        &format!("{cspn}.propagate"),
    )?;

    // α = softmax(convct(cat[G, D0, M, L])), D_ref = Σ α·[D0, M, L].
    let hs = resize::concat(g, &[d0, m, l], (h, w), 4, &format!("{cspn}.hs"))?;
    let base = format!("{cspn}.convct.0.conv");
    let (conv, bn) = (format!("{base}.conv"), format!("{base}.bn"));
    let layer = ConvLayer {
        conv: &conv,
        shape: [cr, cr + 3, 3, 3],
        bias: false,
        bn: Some(&bn),
    };
    let segs = [
        Segment {
            cin: cr,
            padded: cr,
        },
        Segment {
            cin: 3,
            padded: g.shape(hs)[2],
        },
    ];
    let wc = convs::packed_conv(g, store, &conv, layer.shape, true, &segs, 1, || {
        convs::params(store, &layer)
    })?;
    let t = conv::conv2d_cat(g, &[gmap.into(), hs.into()], None, &wc, relu3, &base)?;
    let conv = format!("{cspn}.convct.1.conv.conv");
    let layer = ConvLayer {
        conv: &conv,
        shape: [3, cr, 3, 3],
        bias: true,
        bn: None,
    };
    let wk = convs::conv(g, store, &layer, 4)?;
    let a_logits = conv::conv2d(g, t, &wk, lin3, &conv)?;
    let (alpha, d_ref) = pixel::blend(g, a_logits, [d0, m, l], &format!("{PREFIX}.d_ref"))?;
    Ok(Refined {
        g: gmap,
        phi,
        beta,
        m,
        l,
        alpha,
        d_ref,
    })
}
