//! One Swin branch of the backbone (`backbone_rgb_branch` or `backbone_xyz_branch`), in the
//! segmentation form of SwinDRNet (docs/design.md#swin-backbone): zero padding instead of window
//! clipping, odd blocks always shifted, padded tokens attended with k = b_k and v = b_v, patch
//! merging that pads odd grids, and an output LayerNorm per stage.

use super::config::DcirConfig;
use super::layers;
use super::weight_path::{ConvLayer, LayerNormSpec, LinearSpec, TensorSpec, WeightPath};
use super::WeightStore;
use crate::error::{Error, Result};
use crate::graph::{Graph, TensorId};
use crate::ops::attention::{window_attention, WindowGrid, RELATIVE_POSITIONS};
use crate::ops::gemm::{linear, linear_as, Act, Epilogue};
use crate::ops::layernorm::{layer_norm, normalize_as, EPS};
use crate::ops::space_to_depth::space_to_depth;

/// The RGB branch's path in the state dict.
pub const RGB_BRANCH: &str = "backbone_rgb_branch";
/// The depth branch's path (its input is the depth map; the name is SwinDRNet's).
pub const XYZ_BRANCH: &str = "backbone_xyz_branch";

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

/// The tensors of one Swin branch, as its state dict names them.
#[derive(Clone, Debug)]
pub struct SwinBranchWeights {
    /// The branch's path, e.g. `backbone_rgb_branch`.
    pub name: String,
    /// `patch_embed.proj` (Conv2d patch×patch, stride patch) and `patch_embed.norm`.
    pub patch_embed: PatchEmbedWeights,
    /// `layers.i` with the output norm `norm{i}`, per stage.
    pub stages: Vec<StageWeights>,
}

/// `patch_embed`.
#[derive(Clone, Debug)]
pub struct PatchEmbedWeights {
    /// The module's path.
    pub name: String,
    /// `proj`.
    pub proj: ConvLayer,
    /// `norm`.
    pub norm: LayerNormSpec,
}

/// One stage: `layers.i.blocks.*`, the patch merging `layers.i.downsample` (all stages but the
/// last) and the output norm `norm{i}`.
#[derive(Clone, Debug)]
pub struct StageWeights {
    /// The blocks, even ones unshifted, odd ones shifted.
    pub blocks: Vec<SwinBlockWeights>,
    /// The patch merging after the stage.
    pub downsample: Option<PatchMergingWeights>,
    /// `norm{i}`.
    pub norm: LayerNormSpec,
}

/// `layers.i.blocks.j`.
#[derive(Clone, Debug)]
pub struct SwinBlockWeights {
    /// The block's path.
    pub name: String,
    /// `norm1`.
    pub norm1: LayerNormSpec,
    /// `attn.qkv`.
    pub qkv: LinearSpec,
    /// `attn.qkv.bias` (also the k and v of padded tokens).
    pub qkv_bias: TensorSpec,
    /// `attn.relative_position_bias_table` `[RELATIVE_POSITIONS, heads]`.
    pub relative_position_bias_table: TensorSpec,
    /// `attn.proj`.
    pub proj: LinearSpec,
    /// `norm2`.
    pub norm2: LayerNormSpec,
    /// `mlp.fc1`.
    pub fc1: LinearSpec,
    /// `mlp.fc2`.
    pub fc2: LinearSpec,
}

/// `layers.i.downsample`: LayerNorm(4C) and a bias-free Linear(4C, 2C).
#[derive(Clone, Debug)]
pub struct PatchMergingWeights {
    /// The module's path.
    pub name: String,
    /// `norm`.
    pub norm: LayerNormSpec,
    /// `reduction`.
    pub reduction: LinearSpec,
}

/// The tensors of the Swin branch at `wp` (without the `relative_position_index` buffers, which
/// the engine computes).
pub fn weights(wp: &WeightPath, cfg: &DcirConfig) -> SwinBranchWeights {
    let (p, c0) = (cfg.patch_size, cfg.embed_dim);
    let pe = wp.pp("patch_embed");
    let patch_embed = PatchEmbedWeights {
        name: pe.path().to_string(),
        proj: pe.pp("proj").conv(c0, cfg.in_chans, p, true),
        norm: pe.pp("norm").layer_norm(c0),
    };
    let stages = (0..cfg.num_stages())
        .map(|i| {
            let c = cfg.stage_channels(i);
            let layer = wp.pp("layers").pp(i);
            let blocks = (0..cfg.depths[i])
                .map(|j| block_weights(&layer.pp("blocks").pp(j), cfg, c, cfg.num_heads[i]))
                .collect();
            let downsample = (i + 1 < cfg.num_stages()).then(|| {
                let ds = layer.pp("downsample");
                PatchMergingWeights {
                    name: ds.path().to_string(),
                    norm: ds.pp("norm").layer_norm(4 * c),
                    reduction: ds.pp("reduction").linear(2 * c, 4 * c, false),
                }
            });
            StageWeights {
                blocks,
                downsample,
                norm: wp.pp(format!("norm{i}")).layer_norm(c),
            }
        })
        .collect();
    SwinBranchWeights {
        name: wp.path().to_string(),
        patch_embed,
        stages,
    }
}

fn block_weights(wp: &WeightPath, cfg: &DcirConfig, c: usize, heads: usize) -> SwinBlockWeights {
    let hidden = cfg.mlp_ratio * c;
    let attn = wp.pp("attn");
    let qkv = attn.pp("qkv").linear(3 * c, c, true);
    SwinBlockWeights {
        name: wp.path().to_string(),
        norm1: wp.pp("norm1").layer_norm(c),
        qkv_bias: qkv.bias.clone().expect("qkv is declared with a bias"),
        qkv,
        relative_position_bias_table: attn
            .tensor("relative_position_bias_table", &[RELATIVE_POSITIONS, heads]),
        proj: attn.pp("proj").linear(c, c, true),
        norm2: wp.pp("norm2").layer_norm(c),
        fc1: wp.pp("mlp").pp("fc1").linear(hidden, c, true),
        fc2: wp.pp("mlp").pp("fc2").linear(c, hidden, true),
    }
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
    let branch = weights(&WeightPath::new(prefix), cfg);
    let stage = |g: &mut Graph, s: &str| g.set_stage(&format!("{prefix}.{s}"));

    // Patch embedding: the image padded to a multiple of the patch, laid out per patch, a GEMM.
    stage(g, "patch_embed");
    let p = cfg.patch_size;
    let pe = &branch.patch_embed;
    let x = patch_embed(g, store, pe, image, (height, width), cin)?;
    let (mut h, mut w) = (height.div_ceil(p), width.div_ceil(p));
    let norm = layers::layer_norm(g, store, &pe.norm)?;
    let mut x = layer_norm(g, x, &norm, EPS, &pe.norm.name)?;

    let mut outputs = Vec::new();
    for (i, sw) in branch.stages.iter().enumerate() {
        stage(g, &format!("stage{i}"));
        let c = cfg.stage_channels(i);
        let heads = cfg.num_heads[i];
        for (j, block) in sw.blocks.iter().enumerate() {
            let shift = if j % 2 == 1 { cfg.shift_size } else { 0 };
            x = swin_block(g, store, block, x, WindowGrid { h, w, shift }, heads)?;
        }
        let norm = layers::layer_norm(g, store, &sw.norm)?;
        let out = layer_norm(g, x, &norm, EPS, &sw.norm.name)?;
        outputs.push(StageFeatures {
            tensor: out,
            h,
            w,
            c,
        });
        if let Some(ds) = &sw.downsample {
            x = patch_merging(g, store, ds, x, (h, w), c)?;
            h = h.div_ceil(2);
            w = w.div_ceil(2);
        }
    }
    Ok(outputs)
}

/// Patch merging: 2×2 neighbours gathered into `[⌈h/2⌉·⌈w/2⌉, 4C]` (odd grids padded), then
/// LayerNorm and the reduction to 2C. The LayerNorm's affine is folded into the reduction
/// (which gains a bias).
fn patch_merging(
    g: &mut Graph,
    store: &WeightStore,
    ds: &PatchMergingWeights,
    x: TensorId,
    hw: (usize, usize),
    c: usize,
) -> Result<TensorId> {
    let name = &ds.name;
    let merged = space_to_depth(g, x, hw, 2, &format!("{name}.gather"))?;
    // Read by the reduction alone: f16 where the graph stores it so.
    let hidden = g.hidden_dtype();
    let merged = normalize_as(g, merged, 4 * c, EPS, hidden, &ds.norm.name)?;
    let reduction = layers::norm_linear(g, store, &ds.norm, &ds.reduction, None)?;
    linear(
        g,
        merged,
        &reduction,
        Epilogue::default(),
        &ds.reduction.name,
    )
}

/// `patch_embed.proj` (Conv2d patch×patch, stride patch) as space-to-depth and a GEMM. The
/// weight `[C0, 3, p, p]` is re-laid out to the space-to-depth order `(kx·p + ky)·Cin + ci`;
/// with `cin == 1` the three input channels are summed (exact for a 3× repeated input).
fn patch_embed(
    g: &mut Graph,
    store: &WeightStore,
    pe: &PatchEmbedWeights,
    image: TensorId,
    hw: (usize, usize),
    cin: usize,
) -> Result<TensorId> {
    let [c0, stored_in, p, _] = pe.proj.shape;
    let name = &pe.name;
    if cin != stored_in && cin != 1 {
        return Err(Error::Shape(format!(
            "{name}: input has {cin} channels; the weights take {stored_in} (or 1, folded)"
        )));
    }
    let k = p * p * cin;
    let proj = &pe.proj;
    let packed = store.packed(&format!("{}.weight/cin{cin}", proj.name), || {
        let w = proj.weight.read(store)?;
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
    let bias = match &proj.bias {
        Some(b) => Some(store.packed(&b.name, || b.read(store))?),
        None => None,
    };
    let weight = crate::ops::gemm::linear_weight_packed(g, &proj.name, packed, c0, k, bias)?;
    let patches = space_to_depth(g, image, hw, p, &format!("{name}.patches"))?;
    linear(g, patches, &weight, Epilogue::default(), &proj.name)
}

/// One Swin block: x + proj(W-MSA(LN1(x))), then x + fc2(GELU(fc1(LN2(x))))
/// (docs/design.md#stages-and-blocks).
fn swin_block(
    g: &mut Graph,
    store: &WeightStore,
    b: &SwinBlockWeights,
    x: TensorId,
    grid: WindowGrid,
    heads: usize,
) -> Result<TensorId> {
    let c = b.qkv.k;
    let head_dim = c / heads;
    // norm1's affine is folded into qkv, norm2's into fc1; q is scaled by head_dim^-0.5 inside
    // the qkv weights (the first C outputs). What only GEMMs and the attention read (the norms'
    // results, qkv, the attention's output and the MLP's hidden layer) is f16 where the graph
    // stores it so; the residual stream x stays f32.
    let hidden = g.hidden_dtype();
    let y = normalize_as(g, x, c, EPS, hidden, &b.norm1.name)?;
    let scale = (head_dim as f32).powf(-0.5);
    let qkv_w = layers::norm_linear(g, store, &b.norm1, &b.qkv, Some((c, scale)))?;
    let qkv = linear_as(g, y, &qkv_w, Epilogue::default(), hidden, &b.qkv.name)?;
    let table = layers::shared(g, store, &b.relative_position_bias_table)?;
    // Padded tokens are zero *after* norm1, so their k and v are qkv's own bias (not the folded one).
    let bias = layers::shared(g, store, &b.qkv_bias)?;
    let attn = window_attention(
        g,
        qkv,
        bias,
        table,
        heads,
        grid,
        &format!("{}.attn", b.name),
    )?;
    let proj = layers::linear(g, store, &b.proj, None)?;
    let x = linear(g, attn, &proj, Epilogue::residual(x), &b.proj.name)?;
    let y = normalize_as(g, x, c, EPS, hidden, &b.norm2.name)?;
    let fc1 = layers::norm_linear(g, store, &b.norm2, &b.fc1, None)?;
    let y = linear_as(g, y, &fc1, Epilogue::act(Act::Gelu), hidden, &b.fc1.name)?;
    let fc2 = layers::linear(g, store, &b.fc2, None)?;
    linear(g, y, &fc2, Epilogue::residual(x), &b.fc2.name)
}
