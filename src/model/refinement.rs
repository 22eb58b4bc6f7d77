//! The depth refinement `refine`: the full-resolution neck and CSPN++ in
//! BP-Net's form (eqs. 6-8; docs/design.md#cspn-refinement).
//!
//! Graph: `neck_reduce` (1×1) at 1/4 resolution; `neck_fuse` over the materialised
//! `cat[up(r), rgb, D0, raw]` (channels padded to a multiple of 4); the five heads'
//! first 3×3 layers (affinity k = 3, 5, 7, convmask, convck all read G) are one conv with 5·Cr
//! outputs, and each second layer reads its slice of it; then the affinity normalisation, φ, β,
//! the propagation (one node, ping-pong states), convct over `[G, D0, M, L]` and the α blend.

use super::config::DcirConfig;
use super::convs;
use super::weight_path::{ConvLayer, WeightPath};
use super::WeightStore;
use crate::context::KernelProfile;
use crate::error::{Error, Result};
use crate::graph::{Graph, TensorId};
use crate::ops::conv::{self, ConvInput, ConvParams, ConvSpec, Segment};
use crate::ops::cspn::{self, Head, Kernels, PropagationInputs};
use crate::ops::gemm::{self, Act, Epilogue, StripConv};
use crate::ops::{pixel, resize, texels};

/// The refinement's path in the state dict.
pub const PREFIX: &str = "refine";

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

/// The tensors of the refinement, as its state dict names them.
#[derive(Clone, Debug)]
pub struct RefinementWeights {
    /// `neck_reduce` (1×1 ConvModule on F_dec).
    pub neck_reduce: ConvLayer,
    /// `neck_fuse` (3×3 ConvModule over `cat[up(r), rgb, D0, raw]`).
    pub neck_fuse: ConvLayer,
    /// `cspn.weight{k}x{k}`, per kernel size k: the affinity heads.
    pub affinity: Vec<CspnHead>,
    /// `cspn.convmask`: the confidence φ.
    pub convmask: CspnHead,
    /// `cspn.convck`: the kernel weights β.
    pub convck: CspnHead,
    /// `cspn.convct`: the step weights α, over `[G, D0, M, L]`.
    pub convct: CspnHead,
}

/// A CSPN head: a 3×3 ConvModule with ReLU, then a 3×3 conv to its outputs (a ConvModule
/// without activation for the affinity heads, a conv with a bias for the others).
#[derive(Clone, Debug)]
pub struct CspnHead {
    /// The first layer (`….0.conv`).
    pub first: ConvLayer,
    /// The second layer (`….1.conv`).
    pub second: ConvLayer,
}

/// The tensors of the refinement at `wp` ([`PREFIX`]).
pub fn weights(wp: &WeightPath, cfg: &DcirConfig) -> RefinementWeights {
    let cr = cfg.refine_channels;
    let nk = cfg.cspn_kernels.len();
    let cspn = wp.pp("cspn");
    let head = |name: &str, cin: usize| CspnHead {
        first: cspn.pp(name).pp(0).pp("conv").conv_bn(cr, cin, 3),
        second: cspn
            .pp(name)
            .pp(1)
            .pp("conv")
            .pp("conv")
            .conv(nk, cr, 3, true),
    };
    RefinementWeights {
        neck_reduce: wp.pp("neck_reduce").conv_bn(cr, cfg.decoder_channels, 1),
        neck_fuse: wp.pp("neck_fuse").conv_bn(cr, cr + NECK_GUIDES, 3),
        affinity: cfg
            .cspn_kernels
            .iter()
            .map(|&k| {
                let conv = cspn.pp(format!("weight{k}x{k}")).pp("conv");
                CspnHead {
                    first: conv.pp(0).pp("conv").conv_bn(cr, cr, 3),
                    second: conv.pp(1).pp("conv").conv_bn(k * k - 1, cr, 3),
                }
            })
            .collect(),
        convmask: head("convmask", cr),
        convck: head("convck", cr),
        convct: head("convct", cr + 3),
    }
}

/// The channels `neck_fuse` reads besides the reduced features: RGB (3), D0 and the raw depth.
const NECK_GUIDES: usize = 5;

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
    let rw = weights(&WeightPath::new(PREFIX), cfg);
    g.set_stage(PREFIX);
    let gmap = neck(g, store, &rw, f_dec, [rgb, d0, raw], (h, w))?;
    // G as the first layers and convct read it (one texture-held copy for both).
    let g_read = read_by_texels(g, gmap.into(), &format!("{PREFIX}.g.texels"))?;
    let hidden = first_layers(g, store, &rw, g_read)?;
    let (phi, beta) = confidence_and_kernel_weights(g, store, &rw, &hidden, raw)?;
    let kernels = affinity_kernels(g, store, &rw, &hidden, [phi, raw])?;
    let (m, l) = cspn::propagate(
        g,
        &PropagationInputs { kernels, beta, d0 },
        cfg.cspn_steps,
        &format!("{PREFIX}.cspn.propagate"),
    )?;
    let (alpha, d_ref) = step_blend(g, store, &rw.convct, g_read, [d0, m, l], (h, w))?;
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

/// The neck (docs/design.md#neck): `neck_reduce` at 1/4 resolution, then `neck_fuse` over
/// `cat[up(r), rgb, D0, raw]`; returns the guidance features G `[H, W, Cr]`.
fn neck(
    g: &mut Graph,
    store: &WeightStore,
    rw: &RefinementWeights,
    f_dec: TensorId,
    [rgb, d0, raw]: [TensorId; 3],
    (h, w): (usize, usize),
) -> Result<TensorId> {
    let reduce = &rw.neck_reduce;
    let reduce_w = convs::linear_1x1(g, store, reduce)?;
    let r = gemm::linear(
        g,
        f_dec,
        &reduce_w,
        Epilogue::act(Act::Relu),
        &reduce.module,
    )?;
    // cat[up(r), rgb, D0, raw] materialised (channels padded to a multiple of 4): measured
    // faster here than reading up(r) through the resampling A-read next to a packed
    // [rgb, D0, raw] map (notes/kernels-heads.md).
    let cat = concat_for_conv(g, &[r, rgb, d0, raw], (h, w), &format!("{PREFIX}.neck_cat"))?;
    let fuse = &rw.neck_fuse;
    let segs = [Segment {
        cin: fuse.shape[1],
        padded: g.shape(cat)[2],
    }];
    let wf = convs::packed_conv(g, store, &fuse.name, fuse.shape, true, &segs, 1, || {
        convs::params(store, fuse)
    })?;
    let relu3 = ConvSpec::same(3, Act::Relu);
    conv::conv2d_cat(g, &[cat.into()], None, &wf, relu3, &fuse.module)
}

/// The channel concatenation of `maps` resized to `size`, zero-padded to channel quads, for a
/// conv to read: in the CPU profile written straight into a texture-held tensor (as
/// [`read_by_texels`] would move it, without the buffer in between), elsewhere in a buffer.
fn concat_for_conv(
    g: &mut Graph,
    maps: &[TensorId],
    size: (usize, usize),
    label: &str,
) -> Result<TensorId> {
    if g.profile() == KernelProfile::Cpu {
        texels::concat(g, maps, size, label)
    } else {
        resize::concat(g, maps, size, 4, label)
    }
}

/// The five heads' first layers reading G (weight3x3, weight5x5, weight7x7, convmask, convck),
/// stacked into one conv of 5·Cr outputs; returns their slices.
fn first_layers(
    g: &mut Graph,
    store: &WeightStore,
    rw: &RefinementWeights,
    gmap: ConvInput,
) -> Result<Vec<ConvInput>> {
    let firsts: Vec<&ConvLayer> = rw
        .affinity
        .iter()
        .chain([&rw.convmask, &rw.convck])
        .map(|head| &head.first)
        .collect();
    let [_, cr, kh, kw] = firsts[0].shape;
    let stack_key = format!("{PREFIX}.cspn.first_layers");
    let seg = [Segment {
        cin: cr,
        padded: cr,
    }];
    let wh = convs::packed_conv(
        g,
        store,
        &stack_key,
        [firsts.len() * cr, cr, kh, kw],
        true,
        &seg,
        1,
        || {
            let ps: Vec<ConvParams> = firsts
                .iter()
                .map(|l| convs::params(store, l))
                .collect::<Result<_>>()?;
            convs::stack(&stack_key, &ps)
        },
    )?;
    let hidden = conv::conv2d_cat(
        g,
        &[gmap],
        None,
        &wh,
        ConvSpec::same(3, Act::Relu),
        &stack_key,
    )?;
    Ok((0..firsts.len())
        .map(|j| ConvInput {
            tensor: hidden,
            channels: Some((j * cr, cr)),
        })
        .collect())
}

/// `input` the way the CPU profile's GEMM reads a conv input fastest: as a texture-held copy
/// (texel fetches cost less than half a buffer read there, notes/thin-layers.md). The copy costs
/// a read and a write of the map, worth it for the refinement's full-resolution convs. Other
/// profiles, and channels that are not quads, keep the buffer.
fn read_by_texels(g: &mut Graph, input: ConvInput, label: &str) -> Result<ConvInput> {
    let (_, _, c) = g.hwc(input.tensor, label)?;
    let (off, count) = input.channels.unwrap_or((0, c));
    if g.profile() != KernelProfile::Cpu || c % 4 != 0 || off % 4 != 0 || count % 4 != 0 {
        return Ok(input);
    }
    Ok(texels::to_texels(g, input.tensor, (off, count), label)?.into())
}

/// A head's second layer on its slice of the stacked first layers, outputs padded to 4; read
/// from a texture where the GEMM (not a strip conv) runs it.
fn second_layer(
    g: &mut Graph,
    store: &WeightStore,
    layer: &ConvLayer,
    input: ConvInput,
    label: &str,
) -> Result<TensorId> {
    let seg = [Segment {
        cin: layer.shape[1],
        padded: layer.shape[1],
    }];
    let wk = convs::packed_conv(g, store, &layer.name, layer.shape, true, &seg, 4, || {
        convs::params(store, layer)
    })?;
    let lin3 = ConvSpec::same(3, Act::None);
    let input = if StripConv::takes(g.profile(), layer.shape[3], 1, wk.n) {
        input
    } else {
        read_by_texels(g, input, &format!("{label}.texels"))?
    };
    conv::conv2d_cat(g, &[input], None, &wk, lin3, label)
}

/// The affinity heads' second layers (BN, no activation), normalised into local kernels and
/// packed with φ and the raw depth.
fn affinity_kernels(
    g: &mut Graph,
    store: &WeightStore,
    rw: &RefinementWeights,
    hidden: &[ConvInput],
    [phi, raw]: [TensorId; 2],
) -> Result<Kernels> {
    let mut heads = Vec::with_capacity(3);
    for (head, &input) in rw.affinity.iter().zip(hidden) {
        let a = second_layer(g, store, &head.second, input, &head.second.module)?;
        heads.push(Head {
            tensor: a,
            offset: 0,
            count: head.second.shape[0],
        });
    }
    cspn::affinity(
        g,
        [heads[0], heads[1], heads[2]],
        phi,
        raw,
        &format!("{PREFIX}.cspn.kernels"),
    )
}

/// φ = sigmoid(convmask) · valid and β = softmax(convck): second layers with bias, no BN.
fn confidence_and_kernel_weights(
    g: &mut Graph,
    store: &WeightStore,
    rw: &RefinementWeights,
    hidden: &[ConvInput],
    raw: TensorId,
) -> Result<(TensorId, TensorId)> {
    let n = rw.affinity.len();
    let [mask, ck] = [(&rw.convmask, hidden[n]), (&rw.convck, hidden[n + 1])]
        .map(|(head, input)| second_layer(g, store, &head.second, input, &head.second.name));
    let phi = pixel::sigmoid_mask(
        g,
        mask?,
        3,
        raw,
        pixel::VALID_THRESHOLD,
        &format!("{PREFIX}.cspn.phi"),
    )?;
    let beta = pixel::softmax_channels(g, ck?, 3, &format!("{PREFIX}.cspn.beta"))?;
    Ok((phi, beta))
}

/// α = softmax(convct(cat[G, D0, M, L])) and D_ref = Σ α·[D0, M, L].
fn step_blend(
    g: &mut Graph,
    store: &WeightStore,
    convct: &CspnHead,
    gmap: ConvInput,
    [d0, m, l]: [TensorId; 3],
    (h, w): (usize, usize),
) -> Result<(TensorId, TensorId)> {
    let hs = concat_for_conv(g, &[d0, m, l], (h, w), &format!("{PREFIX}.cspn.hs"))?;
    let first = &convct.first;
    let cr = match gmap.channels {
        Some((_, count)) => count,
        None => g.shape(gmap.tensor)[2],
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
    let wc = convs::packed_conv(g, store, &first.name, first.shape, true, &segs, 1, || {
        convs::params(store, first)
    })?;
    let relu3 = ConvSpec::same(3, Act::Relu);
    let t = conv::conv2d_cat(g, &[gmap, hs.into()], None, &wc, relu3, &first.module)?;
    let second = &convct.second;
    let wk = convs::conv(g, store, second, 4)?;
    let a_logits = conv::conv2d(g, t, &wk, ConvSpec::same(3, Act::None), &second.name)?;
    pixel::blend(g, a_logits, [d0, m, l], &format!("{PREFIX}.d_ref"))
}
