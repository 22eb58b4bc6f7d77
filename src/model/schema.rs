//! The state-dict names and shapes a configuration expects (architecture §9, §11): used to check a
//! weights file before loading it, and to make random weights for benchmarks and tests.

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

/// Buffers that may be present in a state dict and are not weights.
pub fn is_ignored_buffer(name: &str) -> bool {
    name.ends_with("num_batches_tracked") || name.ends_with("relative_position_index")
}

/// The number of parameters described by `tensors`.
pub fn parameter_count(tensors: &BTreeMap<String, Vec<usize>>) -> usize {
    tensors.values().map(|s| s.iter().product::<usize>()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn branch_parameter_counts_match_the_spec() {
        // §9.1: 27,520,698 per paper branch; §11: 2,282,926 per tiny branch.
        assert_eq!(
            parameter_count(&swin_branch(&DcirConfig::paper(), "b")),
            27_520_698
        );
        assert_eq!(
            parameter_count(&swin_branch(&DcirConfig::tiny(), "b")),
            2_282_926
        );
    }
}
