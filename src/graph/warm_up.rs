//! Compiling a graph's kernels ahead of its first run, with progress.
//!
//! Some drivers compile a pipeline's machine code only when it is first dispatched: Mesa's
//! lavapipe runs LLVM on its queue thread then, seconds per large kernel, and keeps the result in
//! its on-disk shader cache. A first frame on a machine with an empty cache therefore stalls with
//! no sign of life. [`PreparedGraph::warm_up`] dispatches each distinct pipeline once, on a single
//! workgroup with the node's real bindings and parameters (so every access stays in bounds), and
//! reports each one as it finishes. The dispatches only write intermediate and output tensors,
//! which every real run rewrites, so results do not depend on whether a host warmed up.

use super::PreparedGraph;
use crate::context::GpuContext;
use crate::error::Result;
use std::time::{Duration, Instant};

/// One kernel compiled (or found in the driver's cache) during [`PreparedGraph::warm_up`].
#[derive(Clone, Debug)]
pub struct WarmUpStep {
    /// Kernels done so far, this one included.
    pub done: usize,
    /// Distinct kernels of the graph.
    pub total: usize,
    /// The kernel variant, e.g. `gemm_cpu[AVEC4,BIAS,CVEC4,IM2COL,TM=24]`.
    pub kernel: String,
    /// Wall time of its one-workgroup dispatch: the driver's compile time when it compiles at
    /// first dispatch and its cache is cold, about a millisecond otherwise.
    pub elapsed: Duration,
}

/// What [`PreparedGraph::warm_up`] reports: each kernel as it starts and as it is done.
#[derive(Clone, Copy, Debug)]
pub enum WarmUpEvent<'a> {
    /// Kernel `index` (from 0) of `total` is being dispatched (and, on a cold driver cache,
    /// compiled: this may take a while).
    Starting {
        /// Its position, from 0.
        index: usize,
        /// Distinct kernels of the graph.
        total: usize,
        /// The kernel variant.
        kernel: &'a str,
    },
    /// A kernel is done.
    Done(&'a WarmUpStep),
}

impl PreparedGraph {
    /// Dispatches every distinct pipeline of the graph once (one workgroup) and waits for each,
    /// calling `progress` before and after each. On drivers that compile at first dispatch this
    /// moves the whole compile here; elsewhere it costs a few milliseconds. Returns the steps.
    pub fn warm_up(
        &self,
        ctx: &GpuContext,
        mut progress: impl FnMut(WarmUpEvent<'_>),
    ) -> Result<Vec<WarmUpStep>> {
        let firsts = self.first_dispatch_of_each_pipeline();
        let total = firsts.len();
        let mut steps = Vec::with_capacity(total);
        for (n, &i) in firsts.iter().enumerate() {
            let kernel = self.dispatch_kernel(i).to_string();
            progress(WarmUpEvent::Starting {
                index: n,
                total,
                kernel: &kernel,
            });
            let start = Instant::now();
            let mut encoder =
                ctx.device()
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("dcirnet/warm-up"),
                    });
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("dcirnet/warm-up"),
                    timestamp_writes: None,
                });
                self.record_one_workgroup(&mut pass, i);
            }
            ctx.queue().submit([encoder.finish()]);
            ctx.wait_idle()?;
            let step = WarmUpStep {
                done: n + 1,
                total,
                kernel,
                elapsed: start.elapsed(),
            };
            progress(WarmUpEvent::Done(&step));
            steps.push(step);
        }
        Ok(steps)
    }
}
