//! The state-dict names and shapes a configuration expects (docs/design.md#configurations): used to check a
//! weights file before loading it, and to make random weights for benchmarks and tests. Each
//! module's own weight declaration (the one its builder reads through) is recorded here, so the
//! list cannot drift from what the builders read.

use super::backbone;
use super::config::DcirConfig;
use super::weight_path::WeightPath;
use std::cell::RefCell;
use std::collections::BTreeMap;

/// Tensor name → shape.
pub type Schema = BTreeMap<String, Vec<usize>>;

/// The tensors `declare` declares under the path `root`.
fn record(root: &str, declare: impl FnOnce(&WeightPath)) -> Schema {
    let schema = RefCell::new(Schema::new());
    declare(&WeightPath::recording(root, &schema));
    schema.into_inner()
}

/// Name → shape of every tensor of one Swin branch under `prefix` (without the
/// `relative_position_index` and `num_batches_tracked` buffers, which the engine ignores).
pub fn swin_branch(cfg: &DcirConfig, prefix: &str) -> Schema {
    record(prefix, |wp| {
        backbone::weights(wp, cfg);
    })
}

/// Every tensor of the whole network (docs/design.md#configurations): both branches, the four fusion modules, the decoder and
/// the refinement.
pub fn model(cfg: &DcirConfig) -> Schema {
    let mut m = swin_branch(cfg, backbone::RGB_BRANCH);
    m.extend(swin_branch(cfg, backbone::XYZ_BRANCH));
    for i in 0..cfg.num_stages() {
        m.extend(fusion(cfg, i));
    }
    m.extend(decoder(cfg));
    m.extend(refinement(cfg));
    m
}

/// The fusion module of stage `i` (docs/design.md#cross-modal-fusion).
pub fn fusion(cfg: &DcirConfig, i: usize) -> Schema {
    record(&super::fusion::path(i), |wp| {
        super::fusion::weights(wp, cfg, i);
    })
}

/// The UPerNet head `decode_head_depth_restoration` (docs/design.md#upernet-decoder).
pub fn decoder(cfg: &DcirConfig) -> Schema {
    record(super::decoder::PREFIX, |wp| {
        super::decoder::weights(wp, cfg);
    })
}

/// The refinement: neck and CSPN heads (docs/design.md#cspn-refinement).
pub fn refinement(cfg: &DcirConfig) -> Schema {
    record(super::refinement::PREFIX, |wp| {
        super::refinement::weights(wp, cfg);
    })
}

/// Buffers that may be present in a state dict and are not weights.
pub fn is_ignored_buffer(name: &str) -> bool {
    name.ends_with("num_batches_tracked") || name.ends_with("relative_position_index")
}

/// The number of parameters described by `tensors` (BatchNorm running statistics are buffers, not
/// parameters, as PyTorch counts them).
pub fn parameter_count(tensors: &Schema) -> usize {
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
