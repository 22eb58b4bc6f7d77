//! Per-node GPU timing with timestamp queries, for benchmarks and `dcirnet bench`.

use super::PreparedGraph;
use crate::context::GpuContext;
use crate::error::{Error, Result};

/// Runs `graph` once with a timestamp around every node and returns each node's GPU time in
/// seconds (in [`PreparedGraph::nodes`] order). Needs `TIMESTAMP_QUERY_INSIDE_ENCODERS`.
/// Each node runs in a compute pass of its own here, so the total is a little above
/// [`PreparedGraph::encode`]'s single-pass run.
pub fn time_nodes(ctx: &GpuContext, graph: &PreparedGraph) -> Result<Vec<f64>> {
    let device = ctx.device();
    let needed = wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS;
    if !device.features().contains(needed) {
        return Err(Error::MissingCapability(
            "timestamp queries inside encoders (per-node timing)".into(),
        ));
    }
    let n = graph.nodes().len() as u32 + 1;
    let queries = device.create_query_set(&wgpu::QuerySetDescriptor {
        label: Some("dcirnet/timing"),
        ty: wgpu::QueryType::Timestamp,
        count: n,
    });
    let resolve = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("dcirnet/timing-resolve"),
        size: n as u64 * 8,
        usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let read = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("dcirnet/timing-read"),
        size: n as u64 * 8,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    graph.encode_timed(&mut encoder, &queries);
    encoder.resolve_query_set(&queries, 0..n, &resolve, 0);
    encoder.copy_buffer_to_buffer(&resolve, 0, &read, 0, n as u64 * 8);
    ctx.queue().submit([encoder.finish()]);
    read.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    ctx.wait_idle()?;
    let view = read.slice(..).get_mapped_range().map_err(|e| Error::Gpu {
        action: "reading timestamps".into(),
        reason: e.to_string(),
    })?;
    let ticks: &[u64] = bytemuck::cast_slice(&view);
    let period = ctx.queue().get_timestamp_period() as f64 * 1e-9;
    Ok(ticks
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]) as f64 * period)
        .collect())
}
