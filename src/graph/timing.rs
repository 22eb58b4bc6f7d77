//! Per-node GPU timing with timestamp queries, and the statistics of repeated runs, for the
//! benchmarks (`cargo xtask bench`) and `dcirnet bench`.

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

/// The median of `times`: the middle value, or the mean of the two middle values for an even
/// count; NaN for no times.
pub fn median(times: &[f64]) -> f64 {
    let mut sorted = times.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => sorted[n / 2],
        _ => 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]),
    }
}

/// The median, smallest and largest of a benchmark's repeated runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    /// See [`median`].
    pub median: f64,
    /// The fastest run.
    pub min: f64,
    /// The slowest run.
    pub max: f64,
}

impl Spread {
    /// The spread of `times`; every field NaN for no times.
    pub fn of(times: &[f64]) -> Spread {
        if times.is_empty() {
            return Spread {
                median: f64::NAN,
                min: f64::NAN,
                max: f64::NAN,
            };
        }
        Spread {
            median: median(times),
            min: times.iter().copied().fold(f64::INFINITY, f64::min),
            max: times.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_no_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&[7.0]), 7.0);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn spread_of_runs() {
        let s = Spread::of(&[0.4, 0.1, 0.3, 0.2]);
        assert_eq!((s.median, s.min, s.max), (0.25, 0.1, 0.4));
        let none = Spread::of(&[]);
        assert!(none.median.is_nan() && none.min.is_nan() && none.max.is_nan());
    }
}
