//! Per-stage time and GFLOP/s of one Swin branch, against the GEMM ceiling of the same run.

use crate::random_weights;
use dcirnet::graph::{timing, Graph, PreparedGraph};
use dcirnet::model::{backbone, schema, DcirConfig};
use dcirnet::GpuContext;
use std::collections::BTreeMap;
use std::time::Instant;

/// `bench backbone [--config paper|tiny] [--size HxW] [--top N]` (`--top`: the N slowest nodes)
pub fn run(args: &[String]) -> Result<(), String> {
    let cfg = DcirConfig::preset(crate::flag(args, "--config").unwrap_or("paper"))
        .map_err(|e| e.to_string())?;
    let (h, w) = crate::parse_size(crate::flag(args, "--size").unwrap_or("224x224"))?;
    let top: usize = crate::flag(args, "--top")
        .unwrap_or("0")
        .parse()
        .map_err(|_| "bad --top")?;
    let ctx = GpuContext::new().map_err(|e| e.to_string())?;
    println!(
        "adapter: {} / kernel profile {}",
        ctx.adapter_summary(),
        ctx.profile()
    );
    let store = random_weights(&schema::swin_branch(&cfg, "b"), 1)?;
    let mut g = Graph::new(ctx.profile());
    let image = g.input("rgb", &[h * w, 3]);
    let outs = backbone::swin_branch(&mut g, &store, &cfg, "b", image, (h, w))
        .map_err(|e| e.to_string())?;
    outs.iter().for_each(|o| g.mark_output(o.tensor));
    let p = PreparedGraph::new(&ctx, &g, "backbone").map_err(|e| e.to_string())?;
    let t = Instant::now();
    let _ = timing::time_nodes(&ctx, &p).map_err(|e| e.to_string())?;
    println!(
        "first run (shader JIT included): {:.2} s, {} pipelines",
        t.elapsed().as_secs_f64(),
        p.pipeline_count()
    );
    let mut best: Option<Vec<f64>> = None;
    for _ in 0..3 {
        let times = timing::time_nodes(&ctx, &p).map_err(|e| e.to_string())?;
        best = Some(match best {
            None => times,
            Some(b) => b.iter().zip(&times).map(|(a, b)| a.min(*b)).collect(),
        });
    }
    let times = best.unwrap();
    let mut stages: BTreeMap<String, (f64, u64)> = BTreeMap::new();
    let mut attention = BTreeMap::new();
    for (node, &t) in p.nodes().iter().zip(&times) {
        let e = stages.entry(node.stage.clone()).or_default();
        e.0 += t;
        e.1 += node.flops;
        if node.label.ends_with(".attn") {
            attention
                .entry(node.stage.clone())
                .or_insert_with(Vec::new)
                .push(t);
        }
    }
    let ceiling = crate::bench_gemm::gemm_rate(&ctx, 1024, 1024, 1024)?;
    println!(
        "config {} at {h}x{w}, one branch; GEMM ceiling (1024^3, same run): {ceiling:.2} GFLOP/s",
        if cfg.embed_dim == 96 {
            "paper"
        } else {
            "custom"
        }
    );
    println!(
        "{:>24} {:>10} {:>8} {:>10} {:>9}",
        "stage", "ms", "GFLOP", "GFLOP/s", "% ceiling"
    );
    let (mut total_t, mut total_f) = (0.0, 0u64);
    for (stage, (t, f)) in &stages {
        total_t += t;
        total_f += f;
        let rate = *f as f64 / t / 1e9;
        println!(
            "{:>24} {:>10.2} {:>8.3} {:>10.2} {:>8.0}%",
            stage,
            t * 1e3,
            *f as f64 / 1e9,
            rate,
            100.0 * rate / ceiling
        );
    }
    let rate = total_f as f64 / total_t / 1e9;
    println!(
        "{:>24} {:>10.2} {:>8.3} {:>10.2} {:>8.0}%",
        "branch",
        total_t * 1e3,
        total_f as f64 / 1e9,
        rate,
        100.0 * rate / ceiling
    );
    for (stage, ts) in attention {
        let ms: Vec<String> = ts.iter().map(|t| format!("{:.2}", t * 1e3)).collect();
        println!(
            "window attention in {stage}: {} ms per block",
            ms.join(", ")
        );
    }
    crate::bench_heads::print_top_nodes(&p, &times, top);
    Ok(())
}
