//! The UPerNet decoder `decode_head_depth_restoration` (SwinDRNet `UPerHead`):
//! PPM on P3, lateral 1×1 convs, the top-down path, the FPN 3×3 convs and `fpn_bottleneck`, then
//! `conv_seg` and the bilinear resize to the input size (docs/design.md#upernet-decoder).
//!
//! The PPM's `cat` + `resize` is read by the bottleneck conv itself (in the GPU profile its
//! A-read resamples the pooled maps; the CPU profile resizes each first, see
//! [`gemm::fuses_resample`]); `fpn_bottleneck`'s has the choices of [`CatMode`].

use super::config::DcirConfig;
use super::convs;
use super::weight_path::{ConvLayer, WeightPath};
use super::WeightStore;
use crate::error::{Error, Result};
use crate::graph::{Graph, TensorId};
use crate::ops::conv::{self, ConvInput, ConvSpec, Segment};
use crate::ops::gemm::{self, Act, Epilogue};
use crate::ops::resize;

/// The decoder's path in the state dict.
pub const PREFIX: &str = "decode_head_depth_restoration";

/// How `fpn_bottleneck` reads `cat[O0, up(O1), up(O2), up(O3)]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CatMode {
    /// [`CatMode::Materialise`] when the concatenation fits the graph's binding limit
    /// ([`Graph::binding_limit`], the device's), else
    /// [`CatMode::PerLevel`] (both measured faster on lavapipe than [`CatMode::Fused`]).
    #[default]
    Auto,
    /// Materialise the concatenation, then one conv.
    Materialise,
    /// Upsample each level to its own tensor (each a quarter of the concatenation), then one
    /// conv reading the four (one accumulating dispatch per level).
    PerLevel,
    /// Read the four levels through the resampling A-read: no upsampled copy at all (the least
    /// memory), one accumulating dispatch per level. Where the profile's GEMM has no such A-read
    /// ([`gemm::fuses_resample`]: the CPU profile) each level is resized into its own tensor
    /// first, as with [`CatMode::PerLevel`].
    Fused,
}

/// The decoder's outputs.
#[derive(Clone, Copy, Debug)]
pub struct Decoded {
    /// F_dec `[h0, w0, channels]`, handed to the refinement.
    pub f_dec: TensorId,
    /// The coarse depth D0 `[H, W, 1]`.
    pub d0: TensorId,
}

/// The tensors of the decoder, as its state dict names them (every layer a ConvModule but
/// `conv_seg`).
#[derive(Clone, Debug)]
pub struct DecoderWeights {
    /// `psp_modules.k.1`, the 1×1 after each pooling.
    pub psp_modules: Vec<ConvLayer>,
    /// `bottleneck` (3×3 over P3 and the upsampled pooled maps).
    pub bottleneck: ConvLayer,
    /// `lateral_convs.i` (1×1), every stage but the last.
    pub lateral_convs: Vec<ConvLayer>,
    /// `fpn_convs.i` (3×3), every stage but the last.
    pub fpn_convs: Vec<ConvLayer>,
    /// `fpn_bottleneck` (3×3 over the concatenated levels).
    pub fpn_bottleneck: ConvLayer,
    /// `conv_seg` (1×1 to one channel, with a bias).
    pub conv_seg: ConvLayer,
}

/// The tensors of the decoder at `wp` ([`PREFIX`]).
pub fn weights(wp: &WeightPath, cfg: &DcirConfig) -> DecoderWeights {
    let ch = cfg.decoder_channels;
    let last = cfg.num_stages() - 1;
    let c3 = cfg.stage_channels(last);
    DecoderWeights {
        psp_modules: (0..cfg.pool_scales.len())
            .map(|k| wp.pp("psp_modules").pp(k).pp(1).conv_bn(ch, c3, 1))
            .collect(),
        bottleneck: wp
            .pp("bottleneck")
            .conv_bn(ch, c3 + cfg.pool_scales.len() * ch, 3),
        lateral_convs: (0..last)
            .map(|i| {
                wp.pp("lateral_convs")
                    .pp(i)
                    .conv_bn(ch, cfg.stage_channels(i), 1)
            })
            .collect(),
        fpn_convs: (0..last)
            .map(|i| wp.pp("fpn_convs").pp(i).conv_bn(ch, ch, 3))
            .collect(),
        fpn_bottleneck: wp
            .pp("fpn_bottleneck")
            .conv_bn(ch, cfg.num_stages() * ch, 3),
        conv_seg: wp.pp("conv_seg").conv(1, ch, 1, true),
    }
}

/// The decoder on P_0..P_3 (`[h_i, w_i, C_i]`), for an input image of `out_size`.
pub fn decoder(
    g: &mut Graph,
    store: &WeightStore,
    cfg: &DcirConfig,
    p: &[TensorId],
    out_size: (usize, usize),
    cat_mode: CatMode,
) -> Result<Decoded> {
    let n = cfg.num_stages();
    let ch = cfg.decoder_channels;
    if p.len() != n || n < 2 {
        return Err(Error::Shape(format!(
            "{PREFIX}: {} stage maps for {n} stages",
            p.len()
        )));
    }
    let mut sizes = Vec::with_capacity(n);
    for (i, &t) in p.iter().enumerate() {
        match *g.shape(t) {
            [h, w, c] if c == cfg.stage_channels(i) => sizes.push((h, w)),
            ref s => {
                return Err(Error::Shape(format!(
                    "{PREFIX}: P_{i} is {s:?}, expected [h, w, {}]",
                    cfg.stage_channels(i)
                )))
            }
        }
    }
    let dw = weights(&WeightPath::new(PREFIX), cfg);
    g.set_stage(PREFIX);
    let relu3 = ConvSpec::same(3, Act::Relu);

    // Lateral 1x1 ConvModules.
    let mut lat = Vec::with_capacity(n);
    for (&t, l) in p.iter().zip(&dw.lateral_convs) {
        let w = convs::linear_1x1(g, store, l)?;
        lat.push(gemm::linear(g, t, &w, Epilogue::act(Act::Relu), &l.name)?);
    }

    // PSP on P3: pooled maps through 1x1 ConvModules, then the 3x3 bottleneck over
    // cat[P3, up(pooled)...], the pooled maps resized in the A-read.
    let p3 = p[n - 1];
    let c3 = cfg.stage_channels(n - 1);
    let mut inputs: Vec<ConvInput> = vec![p3.into()];
    for (k, (&s, l)) in cfg.pool_scales.iter().zip(&dw.psp_modules).enumerate() {
        let name = format!("{PREFIX}.psp_modules.{k}");
        let pooled = resize::adaptive_avg_pool(g, p3, (s, s), &format!("{name}.0"))?;
        let w = convs::linear_1x1(g, store, l)?;
        inputs.push(gemm::linear(g, pooled, &w, Epilogue::act(Act::Relu), &l.name)?.into());
    }
    let l = &dw.bottleneck;
    let mut segs = vec![Segment {
        cin: c3,
        padded: c3,
    }];
    segs.extend(vec![
        Segment {
            cin: ch,
            padded: ch
        };
        cfg.pool_scales.len()
    ]);
    let w = convs::packed_conv(g, store, &l.name, l.shape, true, &segs, 1, || {
        convs::params(store, l)
    })?;
    let l3 = conv::conv2d_cat(g, &inputs, Some(sizes[n - 1]), &w, relu3, &l.name)?;
    lat.push(l3);

    // Top-down: L_{i-1} += resize(L_i), in place in PyTorch, a resize with an add here.
    for i in (1..n).rev() {
        let name = format!("{PREFIX}.top_down.{i}");
        lat[i - 1] = resize::resize(g, lat[i], sizes[i - 1], Some(lat[i - 1]), &name)?;
    }

    // FPN 3x3 ConvModules; O3 = L3.
    let mut outs = Vec::with_capacity(n);
    for (&l, layer) in lat.iter().zip(&dw.fpn_convs) {
        let w = convs::conv(g, store, layer, 1)?;
        outs.push(conv::conv2d(g, l, &w, relu3, &layer.name)?);
    }
    outs.push(lat[n - 1]);

    // fpn_bottleneck over cat[O0, up(O1), ...] at level-0 size.
    let layer = &dw.fpn_bottleneck;
    let conv = &layer.name;
    let cat_bytes = (sizes[0].0 * sizes[0].1 * n * ch * 4) as u64;
    let mode = match cat_mode {
        CatMode::Auto if cat_bytes > g.binding_limit() => CatMode::PerLevel,
        CatMode::Auto => CatMode::Materialise,
        m => m,
    };
    let f_dec = if mode != CatMode::Materialise {
        let segs = vec![
            Segment {
                cin: ch,
                padded: ch
            };
            n
        ];
        let w = convs::packed_conv(g, store, conv, layer.shape, true, &segs, 1, || {
            convs::params(store, layer)
        })?;
        let mut ins: Vec<ConvInput> = Vec::with_capacity(n);
        for (i, &o) in outs.iter().enumerate() {
            ins.push(if mode == CatMode::PerLevel && i > 0 {
                let name = format!("{PREFIX}.fpn_up.{i}");
                resize::resize(g, o, sizes[0], None, &name)?.into()
            } else {
                o.into()
            });
        }
        conv::conv2d_cat(g, &ins, Some(sizes[0]), &w, relu3, conv)?
    } else {
        let cat = resize::concat(g, &outs, sizes[0], 1, &format!("{PREFIX}.fpn_cat"))?;
        let w = convs::conv(g, store, layer, 1)?;
        conv::conv2d(g, cat, &w, relu3, conv)?
    };

    // conv_seg (512 -> 1, bias; outputs padded to 4 so it stays on the vec4 store path), then
    // channel 0 resized to the input size.
    let seg_layer = &dw.conv_seg;
    let w = convs::conv(g, store, seg_layer, 4)?;
    let seg = conv::conv2d(g, f_dec, &w, ConvSpec::same(1, Act::None), &seg_layer.name)?;
    let d0 = resize::resize_channels(g, seg, (0, 1), out_size, None, &format!("{PREFIX}.d0"))?;
    Ok(Decoded { f_dec, d0 })
}
