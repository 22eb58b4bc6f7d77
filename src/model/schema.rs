//! The state-dict names and shapes a configuration expects (docs/design.md#configurations):
//! used to check a weights file before loading it, and to make random weights for benchmarks
//! and tests.

use super::config::DcirConfig;
use std::collections::BTreeMap;

/// Name → shape of every tensor of one Swin branch under `prefix` (without the
/// `relative_position_index` and `num_batches_tracked` buffers, which the engine ignores).
pub fn swin_branch(cfg: &DcirConfig, prefix: &str) -> BTreeMap<String, Vec<usize>> {
    let mut m = BTreeMap::new();
    let mut put = |name: String, shape: &[usize]| {
        m.insert(format!("{prefix}.{name}"), shape.to_vec());
    };
    let (p, c0) = (cfg.patch_size, cfg.embed_dim);
    put("patch_embed.proj.weight".into(), &[c0, cfg.in_chans, p, p]);
    put("patch_embed.proj.bias".into(), &[c0]);
    put("patch_embed.norm.weight".into(), &[c0]);
    put("patch_embed.norm.bias".into(), &[c0]);
    for i in 0..cfg.num_stages() {
        let c = cfg.stage_channels(i);
        let heads = cfg.num_heads[i];
        let hidden = cfg.mlp_ratio * c;
        for j in 0..cfg.depths[i] {
            let b = format!("layers.{i}.blocks.{j}");
            for n in ["norm1", "norm2"] {
                put(format!("{b}.{n}.weight"), &[c]);
                put(format!("{b}.{n}.bias"), &[c]);
            }
            put(
                format!("{b}.attn.relative_position_bias_table"),
                &[169, heads],
            );
            put(format!("{b}.attn.qkv.weight"), &[3 * c, c]);
            put(format!("{b}.attn.qkv.bias"), &[3 * c]);
            put(format!("{b}.attn.proj.weight"), &[c, c]);
            put(format!("{b}.attn.proj.bias"), &[c]);
            put(format!("{b}.mlp.fc1.weight"), &[hidden, c]);
            put(format!("{b}.mlp.fc1.bias"), &[hidden]);
            put(format!("{b}.mlp.fc2.weight"), &[c, hidden]);
            put(format!("{b}.mlp.fc2.bias"), &[c]);
        }
        if i + 1 < cfg.num_stages() {
            put(format!("layers.{i}.downsample.norm.weight"), &[4 * c]);
            put(format!("layers.{i}.downsample.norm.bias"), &[4 * c]);
            put(
                format!("layers.{i}.downsample.reduction.weight"),
                &[2 * c, 4 * c],
            );
        }
        put(format!("norm{i}.weight"), &[c]);
        put(format!("norm{i}.bias"), &[c]);
    }
    m
}

/// Every tensor of the whole network (docs/design.md#configurations): both branches, the four
/// fusion modules, the decoder and the refinement.
pub fn model(cfg: &DcirConfig) -> BTreeMap<String, Vec<usize>> {
    let mut m = swin_branch(cfg, "backbone_rgb_branch");
    m.extend(swin_branch(cfg, "backbone_xyz_branch"));
    for i in 0..cfg.num_stages() {
        m.extend(fusion(cfg, i));
    }
    m.extend(decoder(cfg));
    m.extend(refinement(cfg));
    m
}

fn conv(
    m: &mut BTreeMap<String, Vec<usize>>,
    name: &str,
    cout: usize,
    cin: usize,
    k: usize,
    bias: bool,
) {
    m.insert(format!("{name}.weight"), vec![cout, cin, k, k]);
    if bias {
        m.insert(format!("{name}.bias"), vec![cout]);
    }
}

fn batch_norm(m: &mut BTreeMap<String, Vec<usize>>, name: &str, c: usize) {
    for t in ["weight", "bias", "running_mean", "running_var"] {
        m.insert(format!("{name}.{t}"), vec![c]);
    }
}

/// `name.conv` (no bias) followed by `name.bn`: ultralytics' CBS and mmseg's ConvModule.
fn conv_bn(m: &mut BTreeMap<String, Vec<usize>>, name: &str, cout: usize, cin: usize, k: usize) {
    conv(m, &format!("{name}.conv"), cout, cin, k, false);
    batch_norm(m, &format!("{name}.bn"), cout);
}

/// The fusion module of stage `i`.
pub fn fusion(cfg: &DcirConfig, i: usize) -> BTreeMap<String, Vec<usize>> {
    let mut m = BTreeMap::new();
    let c = cfg.stage_channels(i);
    let p = format!("fusion_{i}");
    for side in ["rgb", "depth"] {
        conv_bn(&mut m, &format!("{p}.proj_{side}"), 1, c, 3);
        conv_bn(&mut m, &format!("{p}.ms_{side}_3"), 1, c, 3);
        conv_bn(&mut m, &format!("{p}.ms_{side}_7"), 1, c, 7);
        conv_bn(&mut m, &format!("{p}.mix_{side}"), 1, 2, 5);
    }
    let x = match cfg.fusion_mode {
        super::FusionMode::Concat => {
            conv(
                &mut m,
                &format!("{p}.channel_emb.residual"),
                c,
                2 * c,
                1,
                false,
            );
            2 * c
        }
        super::FusionMode::Sum => c,
    };
    conv(
        &mut m,
        &format!("{p}.channel_emb.channel_embed.0"),
        c,
        x,
        1,
        true,
    );
    m.insert(
        format!("{p}.channel_emb.channel_embed.1.weight"),
        vec![c, 1, 3, 3],
    );
    m.insert(format!("{p}.channel_emb.channel_embed.1.bias"), vec![c]);
    conv(
        &mut m,
        &format!("{p}.channel_emb.channel_embed.3"),
        c,
        c,
        1,
        true,
    );
    batch_norm(&mut m, &format!("{p}.channel_emb.channel_embed.4"), c);
    batch_norm(&mut m, &format!("{p}.channel_emb.norm"), c);
    m
}

/// The UPerNet head `decode_head_depth_restoration`.
pub fn decoder(cfg: &DcirConfig) -> BTreeMap<String, Vec<usize>> {
    let mut m = BTreeMap::new();
    let p = "decode_head_depth_restoration";
    let ch = cfg.decoder_channels;
    let last = cfg.num_stages() - 1;
    let c3 = cfg.stage_channels(last);
    for (k, _) in cfg.pool_scales.iter().enumerate() {
        conv_bn(&mut m, &format!("{p}.psp_modules.{k}.1"), ch, c3, 1);
    }
    conv_bn(
        &mut m,
        &format!("{p}.bottleneck"),
        ch,
        c3 + cfg.pool_scales.len() * ch,
        3,
    );
    for i in 0..last {
        conv_bn(
            &mut m,
            &format!("{p}.lateral_convs.{i}"),
            ch,
            cfg.stage_channels(i),
            1,
        );
        conv_bn(&mut m, &format!("{p}.fpn_convs.{i}"), ch, ch, 3);
    }
    conv_bn(
        &mut m,
        &format!("{p}.fpn_bottleneck"),
        ch,
        cfg.num_stages() * ch,
        3,
    );
    conv(&mut m, &format!("{p}.conv_seg"), 1, ch, 1, true);
    m
}

/// The refinement: neck and CSPN heads.
pub fn refinement(cfg: &DcirConfig) -> BTreeMap<String, Vec<usize>> {
    let mut m = BTreeMap::new();
    let cr = cfg.refine_channels;
    let nk = cfg.cspn_kernels.len();
    conv_bn(&mut m, "refine.neck_reduce", cr, cfg.decoder_channels, 1);
    conv_bn(&mut m, "refine.neck_fuse", cr, cr + 5, 3);
    for &k in &cfg.cspn_kernels {
        let p = format!("refine.cspn.weight{k}x{k}.conv");
        conv_bn(&mut m, &format!("{p}.0.conv"), cr, cr, 3);
        conv_bn(&mut m, &format!("{p}.1.conv"), k * k - 1, cr, 3);
    }
    for (head, cin) in [("convmask", cr), ("convck", cr), ("convct", cr + 3)] {
        conv_bn(&mut m, &format!("refine.cspn.{head}.0.conv"), cr, cin, 3);
        conv(
            &mut m,
            &format!("refine.cspn.{head}.1.conv.conv"),
            nk,
            cr,
            3,
            true,
        );
    }
    m
}

/// Buffers that may be present in a state dict and are not weights.
pub fn is_ignored_buffer(name: &str) -> bool {
    name.ends_with("num_batches_tracked") || name.ends_with("relative_position_index")
}

/// The number of parameters described by `tensors` (BatchNorm running statistics are buffers, not
/// parameters, as PyTorch counts them).
pub fn parameter_count(tensors: &BTreeMap<String, Vec<usize>>) -> usize {
    tensors
        .iter()
        .filter(|(n, _)| !n.ends_with("running_mean") && !n.ends_with("running_var"))
        .map(|(_, s)| s.iter().product::<usize>())
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn branch_parameter_counts_match_the_spec() {
        // 27,520,698 per paper branch, 2,282,926 per tiny one (docs/design.md#compute).
        assert_eq!(
            parameter_count(&swin_branch(&DcirConfig::paper(), "b")),
            27_520_698
        );
        assert_eq!(
            parameter_count(&swin_branch(&DcirConfig::tiny(), "b")),
            2_282_926
        );
    }

    #[test]
    fn model_parameter_counts_match_the_spec() {
        let paper = DcirConfig::paper();
        let fusion: usize = (0..4).map(|i| parameter_count(&fusion(&paper, i))).sum();
        assert_eq!(fusion, 4_133_264);
        assert_eq!(parameter_count(&decoder(&paper)), 31_420_929);
        assert_eq!(parameter_count(&refinement(&paper)), 109_513);
        assert_eq!(parameter_count(&model(&paper)), 90_705_102);
        assert_eq!(parameter_count(&model(&DcirConfig::tiny())), 5_739_494);
    }
}
