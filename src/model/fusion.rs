//! The cross-modal fusion module `fusion_i` (CMFM, architecture §5): DEPA-style spatial gating
//! (eqs. 1-4) and CMX's ChannelEmbed (eq. 5), from the stage features of both branches.
//!
//! Graph: one 7×7 implicit-GEMM conv over cat[R, D] computes the six single-output CBS convs
//! (SiLU), the gate kernel computes the 5×5 mixes, the gates and X = cat[R·Ad, D·Ar] (or the
//! sum); then ChannelEmbed as GEMMs and a depthwise conv, with `channel_embed.4` and the outer
//! `norm` (both inference BatchNorms) folded into the last GEMM and the residual GEMM, so that
//! `P = norm(res + e)` is the epilogue's residual add.

use super::config::{DcirConfig, FusionGate, FusionMode};
use super::convs::{self, ConvLayer};
use super::WeightStore;
use crate::error::{Error, Result};
use crate::graph::{Graph, Layout, TensorId};
use crate::ops::conv::ConvParams;
use crate::ops::depthwise;
use crate::ops::fusion_gate::{self, Gate, Mode};
use crate::ops::gemm::{self, Epilogue};

fn gate_of(cfg: &DcirConfig) -> Gate {
    match cfg.fusion_gate {
        FusionGate::Sigmoid => Gate::Sigmoid,
        FusionGate::Softmax => Gate::Softmax,
    }
}

fn mode_of(cfg: &DcirConfig) -> Mode {
    match cfg.fusion_mode {
        FusionMode::Concat => Mode::Concat,
        FusionMode::Sum => Mode::Sum,
    }
}

/// `fusion_{stage}` on R = F_rgb^i and D = F_dep^i, both `[h, w, C]` (views of the backbone's
/// `[h·w, C]` tokens are fine: see [`Graph::reshape`]). Returns P_i `[h, w, C]`.
pub fn fusion(
    g: &mut Graph,
    store: &WeightStore,
    cfg: &DcirConfig,
    stage: usize,
    r: TensorId,
    d: TensorId,
) -> Result<TensorId> {
    let c = cfg.stage_channels(stage);
    let pre = format!("fusion_{stage}");
    if g.shape(r).len() != 3 || g.shape(r)[2] != c || g.shape(d) != g.shape(r) {
        return Err(Error::Shape(format!(
            "{pre}: R {:?} and D {:?} must be feature maps [h, w, {c}]",
            g.shape(r),
            g.shape(d)
        )));
    }
    g.set_stage(&pre);
    let cbs = |name: &str, cin: usize, k: usize| -> Result<ConvParams> {
        let conv = format!("{pre}.{name}.conv");
        let bn = format!("{pre}.{name}.bn");
        convs::params(
            store,
            &ConvLayer {
                conv: &conv,
                shape: [1, cin, k, k],
                bias: false,
                bn: Some(&bn),
            },
        )
    };

    // Eqs. 1-2: the six C→1 CBS convs as one conv, then the gate kernel.
    let single_key = format!("{pre}.single_convs");
    let seg = crate::ops::conv::Segment { cin: c, padded: c };
    let single = convs::packed_conv(
        g,
        store,
        &single_key,
        [6, 2 * c, 7, 7],
        true,
        &[seg, seg],
        4,
        || {
            let [a, b, e, f, h, i] = [
                cbs("proj_rgb", c, 3)?,
                cbs("ms_rgb_3", c, 3)?,
                cbs("ms_rgb_7", c, 7)?,
                cbs("proj_depth", c, 3)?,
                cbs("ms_depth_3", c, 3)?,
                cbs("ms_depth_7", c, 7)?,
            ];
            fusion_gate::single_conv_params(&single_key, c, [&a, &b, &e], [&f, &h, &i])
        },
    )?;
    let mix = store.packed(&format!("{pre}.mix"), || {
        fusion_gate::mix_values(&pre, &cbs("mix_rgb", 2, 5)?, &cbs("mix_depth", 2, 5)?)
    })?;
    let mix = g.weight_shared(&format!("{pre}.mix"), &[102], Layout::Packed, mix)?;
    let s = fusion_gate::single_conv_outputs(g, r, d, &single, &format!("{pre}.single_convs"))?;
    let mode = mode_of(cfg);
    let x = fusion_gate::fusion_gate(g, s, mix, r, d, gate_of(cfg), mode, &format!("{pre}.gate"))?;

    // Eq. 5: ChannelEmbed, with channel_embed.4 and norm folded.
    let ce = format!("{pre}.channel_emb");
    let xc = if mode == Mode::Concat { 2 * c } else { c };
    let bn4 = || convs::batch_norm(store, &format!("{ce}.channel_embed.4"), c);
    let norm = || convs::batch_norm(store, &format!("{ce}.norm"), c);
    let plain = |name: String, cin: usize, bias: bool| {
        move || {
            let w = store.get(&format!("{name}.weight"), &[c, cin, 1, 1])?;
            let b = if bias {
                Some(store.get(&format!("{name}.bias"), &[c])?)
            } else {
                None
            };
            ConvParams::new(&name, &[c, cin, 1, 1], w, b)
        }
    };
    // The skip, scaled by the outer norm: norm(s) = a·s + b, its shift goes with the embed branch.
    let skip_key = format!("{ce}.residual");
    let skip = match mode {
        Mode::Concat => {
            let make = plain(skip_key.clone(), xc, false);
            convs::linear_from(g, store, &skip_key, c, xc, false, || {
                let (a, _) = norm()?.scale_shift();
                Ok(make()?.affine(&a, &vec![0.0; c]))
            })?
        }
        Mode::Sum => {
            // The identity skip becomes diag(a).
            convs::linear_from(
                g,
                store,
                &format!("{skip_key}.identity"),
                c,
                c,
                false,
                || {
                    let (a, _) = norm()?.scale_shift();
                    let mut w = vec![0.0f32; c * c];
                    for (o, &ao) in a.iter().enumerate() {
                        w[o * c + o] = ao as f32;
                    }
                    ConvParams::new(&skip_key, &[c, c, 1, 1], w, None)
                },
            )?
        }
    };
    let skip = gemm::linear(g, x, &skip, Epilogue::default(), &format!("{ce}.residual"))?;
    let e0_key = format!("{ce}.channel_embed.0");
    let e0 = convs::linear_from(
        g,
        store,
        &e0_key,
        c,
        xc,
        true,
        plain(e0_key.clone(), xc, true),
    )?;
    let e = gemm::linear(g, x, &e0, Epilogue::default(), &e0_key)?;
    let dw_name = format!("{ce}.channel_embed.1");
    let dw = depthwise::depthwise_weight(
        g,
        &dw_name,
        &store.get(&format!("{dw_name}.weight"), &[c, 1, 3, 3])?,
        Some(&store.get(&format!("{dw_name}.bias"), &[c])?),
    )?;
    let e = depthwise::depthwise3x3(g, e, &dw, true, &dw_name)?;
    let e3_key = format!("{ce}.channel_embed.3");
    let make3 = plain(e3_key.clone(), c, true);
    let e3 = convs::linear_from(g, store, &e3_key, c, c, true, || {
        let (a4, b4) = bn4()?.scale_shift();
        let (an, bn) = norm()?.scale_shift();
        let scale: Vec<f64> = a4.iter().zip(&an).map(|(x, y)| x * y).collect();
        let shift: Vec<f64> = (0..c).map(|o| b4[o] * an[o] + bn[o]).collect();
        Ok(make3()?.affine(&scale, &shift))
    })?;
    let p = gemm::linear(g, e, &e3, Epilogue::residual(skip), &format!("{pre}.out"))?;
    Ok(p)
}
