//! One Swin branch of the backbone (`backbone_rgb_branch` or `backbone_xyz_branch`), in the
//! segmentation-style form of SwinDRNet (architecture §4): zero padding instead of window
//! clipping, odd blocks always shifted, padded tokens attended with k = b_k and v = b_v, patch
//! merging that pads odd grids, and an output LayerNorm per stage.

use super::config::DcirConfig;
use super::layers;
use super::WeightStore;
use crate::error::{Error, Result};
use crate::graph::{Graph, TensorId};
use crate::ops::attention::{window_attention, WindowGrid};
use crate::ops::gemm::{linear, Act, Epilogue};
use crate::ops::layernorm::{layer_norm, normalize, EPS};
use crate::ops::space_to_depth::space_to_depth;

/// A stage output F^i: tokens `[h·w, C]` in row-major grid order (channels last).
#[derive(Clone, Copy, Debug)]
pub struct StageFeatures {
    /// The tensor.
    pub tensor: TensorId,
    /// Grid rows.
    pub h: usize,
    /// Grid columns.
    pub w: usize,
    /// Channels.
    pub c: usize,
}

/// Builds a branch reading `image` (`[H·W, Cin]`, Cin = 3 for RGB or 1 for the depth branch,
/// whose patch embedding folds its three identical input channels into one) and returns
/// F^0..F^3. `prefix` is the state-dict prefix, e.g. `backbone_rgb_branch`.
pub fn swin_branch(
    g: &mut Graph,
    store: &WeightStore,
    cfg: &DcirConfig,
    prefix: &str,
    image: TensorId,
    (height, width): (usize, usize),
) -> Result<Vec<StageFeatures>> {
    let cin = *g.shape(image).last().unwrap_or(&0);
    if g.shape(image).iter().product::<usize>() != height * width * cin || height == 0 || width == 0
    {
        return Err(Error::Shape(format!(
            "{prefix}: input {:?} is not a {height}x{width} image",
            g.shape(image)
        )));
    }
    let stage = |g: &mut Graph, s: &str| g.set_stage(&format!("{prefix}.{s}"));

    // Patch embedding: the image padded to a multiple of the patch, laid out per patch, a GEMM.
    stage(g, "patch_embed");
    let p = cfg.patch_size;
    let c0 = cfg.embed_dim;
    let x = patch_embed(
        g,
        store,
        cfg,
        &format!("{prefix}.patch_embed"),
        image,
        (height, width),
        cin,
    )?;
    let (mut h, mut w) = (height.div_ceil(p), width.div_ceil(p));
    let norm = layers::layer_norm(g, store, &format!("{prefix}.patch_embed.norm"), c0)?;
    let mut x = layer_norm(g, x, &norm, EPS, &format!("{prefix}.patch_embed.norm"))?;

    let mut outputs = Vec::new();
    for i in 0..cfg.num_stages() {
        stage(g, &format!("stage{i}"));
        let c = cfg.stage_channels(i);
        let heads = cfg.num_heads[i];
        for j in 0..cfg.depths[i] {
            let shift = if j % 2 == 1 { cfg.shift_size } else { 0 };
            let name = format!("{prefix}.layers.{i}.blocks.{j}");
            x = swin_block(
                g,
                store,
                cfg,
                &name,
                x,
                WindowGrid { h, w, shift },
                c,
                heads,
            )?;
        }
        let norm = layers::layer_norm(g, store, &format!("{prefix}.norm{i}"), c)?;
        let out = layer_norm(g, x, &norm, EPS, &format!("{prefix}.norm{i}"))?;
        outputs.push(StageFeatures {
            tensor: out,
            h,
            w,
            c,
        });
        if i + 1 < cfg.num_stages() {
            let name = format!("{prefix}.layers.{i}.downsample");
            let merged = space_to_depth(g, x, (h, w), 2, &format!("{name}.gather"))?;
            // The merge LayerNorm's affine is folded into the reduction (which gains a bias).
            let merged = normalize(g, merged, 4 * c, EPS, &format!("{name}.norm"))?;
            let reduction = layers::norm_linear(
                g,
                store,
                &format!("{name}.norm"),
                &format!("{name}.reduction"),
                2 * c,
                4 * c,
                false,
                None,
            )?;
            x = linear(
                g,
                merged,
                &reduction,
                Epilogue::default(),
                &format!("{name}.reduction"),
            )?;
            h = h.div_ceil(2);
            w = w.div_ceil(2);
        }
    }
    Ok(outputs)
}

/// `patch_embed.proj` (Conv2d patch×patch, stride patch) as space-to-depth and a GEMM. The
/// weight `[C0, 3, p, p]` is re-laid out to the space-to-depth order `(kx·p + ky)·Cin + ci`;
/// with `cin == 1` the three input channels are summed (exact for a 3× repeated input).
fn patch_embed(
    g: &mut Graph,
    store: &WeightStore,
    cfg: &DcirConfig,
    name: &str,
    image: TensorId,
    hw: (usize, usize),
    cin: usize,
) -> Result<TensorId> {
    let (p, c0, stored_in) = (cfg.patch_size, cfg.embed_dim, cfg.in_chans);
    if cin != stored_in && cin != 1 {
        return Err(Error::Shape(format!(
            "{name}: input has {cin} channels; the weights take {stored_in} (or 1, folded)"
        )));
    }
    let k = p * p * cin;
    let packed = store.packed(&format!("{name}.proj.weight/cin{cin}"), || {
        let w = store.get(&format!("{name}.proj.weight"), &[c0, stored_in, p, p])?;
        let mut lin = vec![0.0f32; c0 * k];
        for o in 0..c0 {
            for ci in 0..stored_in {
                for ky in 0..p {
                    for kx in 0..p {
                        let dst = o * k + (kx * p + ky) * cin + if cin == 1 { 0 } else { ci };
                        lin[dst] += w[((o * stored_in + ci) * p + ky) * p + kx];
                    }
                }
            }
        }
        Ok(crate::ops::gemm::pack_linear(&lin, c0, k))
    })?;
    let bias = store.packed(&format!("{name}.proj.bias"), || {
        store.get(&format!("{name}.proj.bias"), &[c0])
    })?;
    let weight = crate::ops::gemm::linear_weight_packed(
        g,
        &format!("{name}.proj"),
        packed,
        c0,
        k,
        Some(bias),
    )?;
    let patches = space_to_depth(g, image, hw, p, &format!("{name}.patches"))?;
    linear(
        g,
        patches,
        &weight,
        Epilogue::default(),
        &format!("{name}.proj"),
    )
}

/// One Swin block (§4.3): x + proj(W-MSA(LN1(x))), then x + fc2(GELU(fc1(LN2(x)))).
#[allow(clippy::too_many_arguments)]
fn swin_block(
    g: &mut Graph,
    store: &WeightStore,
    cfg: &DcirConfig,
    name: &str,
    x: TensorId,
    grid: WindowGrid,
    c: usize,
    heads: usize,
) -> Result<TensorId> {
    let head_dim = c / heads;
    // norm1's affine is folded into qkv, norm2's into fc1; q is scaled by head_dim^-0.5 inside
    // the qkv weights (the first C outputs).
    let y = normalize(g, x, c, EPS, &format!("{name}.norm1"))?;
    let scale = (head_dim as f32).powf(-0.5);
    let qkv_w = layers::norm_linear(
        g,
        store,
        &format!("{name}.norm1"),
        &format!("{name}.attn.qkv"),
        3 * c,
        c,
        true,
        Some((c, scale)),
    )?;
    let qkv = linear(
        g,
        y,
        &qkv_w,
        Epilogue::default(),
        &format!("{name}.attn.qkv"),
    )?;
    let table_name = format!("{name}.attn.relative_position_bias_table");
    let table = store.packed(&table_name, || store.get(&table_name, &[169, heads]))?;
    let table = g.weight_shared(
        &table_name,
        &[169, heads],
        crate::graph::Layout::RowMajor,
        table,
    )?;
    // Padded tokens are zero *after* norm1, so their k and v are qkv's own bias (not the folded one).
    let bias_name = format!("{name}.attn.qkv.bias");
    let bias = store.packed(&bias_name, || store.get(&bias_name, &[3 * c]))?;
    let bias = g.weight_shared(&bias_name, &[3 * c], crate::graph::Layout::RowMajor, bias)?;
    let attn = window_attention(g, qkv, bias, table, heads, grid, &format!("{name}.attn"))?;
    let proj = layers::linear(g, store, &format!("{name}.attn.proj"), c, c, true, None)?;
    let x = linear(
        g,
        attn,
        &proj,
        Epilogue::residual(x),
        &format!("{name}.attn.proj"),
    )?;
    let y = normalize(g, x, c, EPS, &format!("{name}.norm2"))?;
    let hidden = cfg.mlp_ratio * c;
    let fc1 = layers::norm_linear(
        g,
        store,
        &format!("{name}.norm2"),
        &format!("{name}.mlp.fc1"),
        hidden,
        c,
        true,
        None,
    )?;
    let y = linear(
        g,
        y,
        &fc1,
        Epilogue::act(Act::Gelu),
        &format!("{name}.mlp.fc1"),
    )?;
    let fc2 = layers::linear(g, store, &format!("{name}.mlp.fc2"), c, hidden, true, None)?;
    linear(
        g,
        y,
        &fc2,
        Epilogue::residual(x),
        &format!("{name}.mlp.fc2"),
    )
}
