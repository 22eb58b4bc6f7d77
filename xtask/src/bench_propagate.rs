//! The CSPN++ propagation alone (affinity normalisation, then T steps of the three kernel
//! sizes) on random maps, timed by GPU timestamps, with the 1024³ GEMM rate of the same run.

use dcirnet::graph::{timing, Graph, PreparedGraph};
use dcirnet::ops::cspn::{self, Head, PropagationInputs};
use dcirnet::GpuContext;
use rand::{Rng, SeedableRng};

/// `bench propagate [--size HxW] [--steps T] [--runs N]`
pub fn run(args: &[String]) -> Result<(), String> {
    let e = |e: dcirnet::Error| e.to_string();
    let (h, w) = crate::parse_size(crate::flag(args, "--size").unwrap_or("240x320"))?;
    let number = |name: &str, default: &str| -> Result<usize, String> {
        crate::flag(args, name)
            .unwrap_or(default)
            .parse()
            .map_err(|_| format!("bad {name}"))
    };
    let steps = number("--steps", "12")?;
    let runs = number("--runs", "5")?.max(1);
    let ctx = GpuContext::new().map_err(e)?;
    println!(
        "adapter: {} / kernel profile {}",
        ctx.adapter_summary(),
        ctx.profile()
    );
    let mut g = Graph::new(ctx.profile());
    let heads = [(8, "a3"), (24, "a5"), (48, "a7")].map(|(count, name)| Head {
        tensor: g.input(name, &[h, w, count]),
        offset: 0,
        count,
    });
    let maps = [
        g.input("phi", &[h, w, 3]),
        g.input("beta", &[h, w, 3]),
        g.input("d0", &[h, w, 1]),
        g.input("raw", &[h, w, 1]),
    ];
    let [phi, beta, d0, raw] = maps;
    let kernels = cspn::affinity(&mut g, heads, phi, raw, "kernels").map_err(e)?;
    let inputs = PropagationInputs { kernels, beta, d0 };
    let (_, last) = cspn::propagate(&mut g, &inputs, steps, "propagate").map_err(e)?;
    g.mark_output(last);
    let p = PreparedGraph::new(&ctx, &g, "propagate").map_err(e)?;
    let mut rng = rand::rngs::SmallRng::seed_from_u64(3);
    for t in heads.iter().map(|h| h.tensor).chain(maps) {
        let v: Vec<f32> = (0..p.info(t).len())
            .map(|_| rng.random_range(0.0f32..1.0))
            .collect();
        p.write_input(ctx.queue(), t, &v).map_err(e)?;
    }
    timing::time_nodes(&ctx, &p).map_err(e)?;
    let mut best = vec![f64::INFINITY; p.nodes().len()];
    for _ in 0..runs {
        let times = timing::time_nodes(&ctx, &p).map_err(e)?;
        best.iter_mut().zip(times).for_each(|(b, t)| *b = b.min(t));
    }
    let ceiling = crate::bench_gemm::gemm_rate(&ctx, 1024, 1024, 1024)?;
    println!(
        "{h}x{w}, {steps} steps, best of {runs}; GEMM ceiling (1024^3, same run): {ceiling:.2} GFLOP/s"
    );
    crate::bench_heads::print_top_nodes(&p, &best, best.len());
    Ok(())
}
