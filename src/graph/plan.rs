//! The static memory plan: intermediate tensors share buffers when their lifetimes do not overlap.

use super::{Graph, TensorKind};

/// Where each planned tensor lives: `slot_of[t]` is the shared buffer of intermediate tensor `t`.
#[derive(Clone, Debug)]
pub struct MemoryPlan {
    /// Per tensor, the index of its shared slot (intermediates that are not outputs only).
    pub slot_of: Vec<Option<usize>>,
    /// Size in bytes of each slot.
    pub slot_bytes: Vec<u64>,
    /// Bytes of every kind of memory, for reports.
    pub report: MemoryReport,
}

/// Memory use of a prepared graph.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryReport {
    /// Shared intermediate slots after reuse.
    pub intermediate_peak: u64,
    /// What the intermediates would take with one buffer each.
    pub intermediate_no_reuse: u64,
    /// Inputs and outputs (dedicated buffers).
    pub io: u64,
    /// Weights (buffers, and the whole textures of texture-held ones).
    pub weights: u64,
    /// Texture-held intermediates ([`Layout::Texture`](super::Layout::Texture)), one texture each.
    pub textures: u64,
    /// Number of shared slots.
    pub slots: usize,
}

impl MemoryReport {
    /// Total device memory of the graph's tensors.
    pub fn total(&self) -> u64 {
        self.intermediate_peak + self.io + self.weights + self.textures
    }
}

/// Rounds a binding size up so vec4 views of it stay whole.
pub(crate) fn padded(bytes: u64) -> u64 {
    bytes.div_ceil(16) * 16
}

/// Device bytes of a weight: its buffer, or its whole texture (a texture-held weight's last
/// layer is allocated in full, [`TensorInfo::texels`](super::TensorInfo::texels)).
fn weight_bytes(info: &super::TensorInfo) -> u64 {
    match info.texels() {
        Some([w, h, layers]) => (w * h * layers * 16) as u64,
        None => padded(info.bytes()),
    }
}

impl MemoryPlan {
    /// Plans `graph` executed in `order` (a topological order of its nodes).
    ///
    /// Greedy by first use: when a node runs, tensors whose last reader ran before it are freed;
    /// each tensor it writes takes the smallest free slot that fits, else grows the largest free
    /// slot, else opens a new one. A node's outputs never share a slot with its inputs.
    pub fn new(graph: &Graph, order: &[usize]) -> Self {
        let tensors = graph.tensors();
        let planned = |t: usize| {
            matches!(tensors[t].kind, TensorKind::Intermediate)
                && !tensors[t].is_output
                && !tensors[t].in_texture()
        };
        let mut first = vec![usize::MAX; tensors.len()];
        let mut last = vec![0usize; tensors.len()];
        for (pos, &ni) in order.iter().enumerate() {
            for b in graph.nodes()[ni]
                .dispatches
                .iter()
                .flat_map(|d| &d.bindings)
            {
                let t = b.tensor.0;
                if b.kind.writes() && first[t] == usize::MAX {
                    first[t] = pos;
                }
                last[t] = last[t].max(pos);
            }
        }
        let mut slot_of = vec![None; tensors.len()];
        let mut slot_bytes: Vec<u64> = Vec::new();
        let mut free: Vec<usize> = Vec::new();
        let mut live: Vec<usize> = Vec::new();
        let mut report = MemoryReport::default();
        for (t, info) in tensors.iter().enumerate() {
            match info.kind {
                TensorKind::Weight(_) => report.weights += weight_bytes(info),
                _ if info.in_texture() => report.textures += info.bytes(),
                TensorKind::Input => report.io += padded(info.bytes()),
                TensorKind::Intermediate if info.is_output => report.io += padded(info.bytes()),
                TensorKind::Intermediate => report.intermediate_no_reuse += padded(info.bytes()),
            }
            let _ = t;
        }
        for (pos, &ni) in order.iter().enumerate() {
            // Free what died before this node.
            live.retain(|&t| {
                if last[t] < pos {
                    free.push(slot_of[t].expect("live tensors have slots"));
                    false
                } else {
                    true
                }
            });
            let mut written: Vec<usize> = graph.nodes()[ni]
                .dispatches
                .iter()
                .flat_map(|d| &d.bindings)
                .filter(|b| b.kind.writes() && planned(b.tensor.0) && first[b.tensor.0] == pos)
                .map(|b| b.tensor.0)
                .collect();
            written.dedup();
            for t in written {
                if slot_of[t].is_some() {
                    continue;
                }
                let need = padded(tensors[t].bytes());
                let fit = free
                    .iter()
                    .enumerate()
                    .filter(|(_, &s)| slot_bytes[s] >= need)
                    .min_by_key(|(_, &s)| slot_bytes[s])
                    .map(|(i, _)| i);
                let slot =
                    match fit.or_else(|| (0..free.len()).max_by_key(|&i| slot_bytes[free[i]])) {
                        Some(i) => {
                            let s = free.swap_remove(i);
                            slot_bytes[s] = slot_bytes[s].max(need);
                            s
                        }
                        None => {
                            slot_bytes.push(need);
                            slot_bytes.len() - 1
                        }
                    };
                slot_of[t] = Some(slot);
                live.push(t);
            }
        }
        report.intermediate_peak = slot_bytes.iter().sum();
        report.slots = slot_bytes.len();
        MemoryPlan {
            slot_of,
            slot_bytes,
            report,
        }
    }
}
