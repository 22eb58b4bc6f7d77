//! Per-node time of the heads (four fusion modules, the UPerNet decoder, the refinement) on
//! random weights and random stage features, against the GEMM ceiling of the same run.

use crate::random_weights;
use dcirnet::graph::{timing, Graph, Layout, PreparedGraph};
use dcirnet::model::decoder::{self, CatMode};
use dcirnet::model::{fusion, refinement, schema, DcirConfig};
use dcirnet::GpuContext;
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::time::Instant;

/// `bench heads [--config paper|tiny] [--size HxW] [--cat auto|fused|materialise] [--top N]`
pub fn run(args: &[String]) -> Result<(), String> {
    let e = |e: dcirnet::Error| e.to_string();
    let cfg_name = crate::flag(args, "--config").unwrap_or("tiny");
    let cfg = DcirConfig::preset(cfg_name).map_err(e)?;
    let (h, w) = crate::parse_size(crate::flag(args, "--size").unwrap_or("224x224"))?;
    let cat = match crate::flag(args, "--cat").unwrap_or("auto") {
        "auto" => CatMode::Auto,
        "fused" => CatMode::Fused,
        "materialise" => CatMode::Materialise,
        other => return Err(format!("--cat {other}: auto, fused or materialise")),
    };
    let top: usize = crate::flag(args, "--top")
        .unwrap_or("12")
        .parse()
        .map_err(|_| "bad --top")?;
    let ctx = GpuContext::new().map_err(e)?;
    println!(
        "adapter: {} / kernel profile {}",
        ctx.adapter_summary(),
        ctx.profile()
    );
    let mut shapes = BTreeMap::new();
    for i in 0..cfg.num_stages() {
        shapes.extend(schema::fusion(&cfg, i));
    }
    shapes.extend(schema::decoder(&cfg));
    shapes.extend(schema::refinement(&cfg));
    // BatchNorm variances must be positive.
    let store = random_weights(&shapes, 1)?;
    let mut tensors = BTreeMap::new();
    for (name, shape) in &shapes {
        let (_, mut v) = store.get_any(name).map_err(e)?;
        if name.ends_with("running_var") {
            v.iter_mut().for_each(|x| *x = 0.5 + x.abs());
        }
        tensors.insert(name.clone(), (shape.clone(), v));
    }
    let store = dcirnet::model::WeightStore::from_tensors(
        &tensors,
        BTreeMap::new(),
        std::path::Path::new("random-weights"),
    )
    .map_err(e)?;

    let mut g = Graph::new(ctx.profile());
    let mut inputs = Vec::new();
    let mut ps = Vec::new();
    let (mut sh, mut sw) = (h.div_ceil(4), w.div_ceil(4));
    for i in 0..cfg.num_stages() {
        let c = cfg.stage_channels(i);
        let r = g.input(&format!("F_rgb_{i}"), &[sh, sw, c]);
        let d = g.input(&format!("F_dep_{i}"), &[sh, sw, c]);
        inputs.extend([r, d]);
        ps.push(fusion::fusion(&mut g, &store, &cfg, i, r, d).map_err(e)?);
        sh = sh.div_ceil(2);
        sw = sw.div_ceil(2);
    }
    let rgb = g.input("rgb", &[h * w, 3]);
    let raw = g.input("depth_raw", &[h * w, 1]);
    g.reshape(rgb, &[h, w, 3], Layout::Hwc).map_err(e)?;
    g.reshape(raw, &[h, w, 1], Layout::Hwc).map_err(e)?;
    inputs.extend([rgb, raw]);
    let dec = decoder::decoder(&mut g, &store, &cfg, &ps, (h, w), cat).map_err(e)?;
    let r = refinement::refinement(&mut g, &store, &cfg, dec.f_dec, rgb, raw, dec.d0).map_err(e)?;
    g.mark_output(r.d_ref);
    let p = PreparedGraph::new(&ctx, &g, "heads").map_err(e)?;
    let mut rng = rand::rngs::SmallRng::seed_from_u64(2);
    for t in inputs {
        let n = p.info(t).len();
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(0.0f32..1.0)).collect();
        p.write_input(ctx.queue(), t, &v).map_err(e)?;
    }
    let t = Instant::now();
    let _ = timing::time_nodes(&ctx, &p).map_err(e)?;
    println!(
        "first run (shader JIT included): {:.2} s; {} pipelines, {} dispatches, memory {:.1} MB",
        t.elapsed().as_secs_f64(),
        p.pipeline_count(),
        p.dispatch_count(),
        p.memory().total() as f64 / 1e6
    );
    let mut best: Option<Vec<f64>> = None;
    for _ in 0..3 {
        let times = timing::time_nodes(&ctx, &p).map_err(e)?;
        best = Some(match best {
            None => times,
            Some(b) => b.iter().zip(&times).map(|(a, b)| a.min(*b)).collect(),
        });
    }
    let times = best.expect("three runs");
    let ceiling = crate::bench_gemm::gemm_rate(&ctx, 1024, 1024, 1024)?;
    println!(
        "config {cfg_name} at {h}x{w}, fpn concat {cat:?}; GEMM ceiling (1024^3, same run): {ceiling:.2} GFLOP/s"
    );
    let stages = crate::stage_totals(&p, &times);
    println!(
        "{:>44} {:>10} {:>8} {:>10}",
        "stage / node", "ms", "GFLOP", "GFLOP/s"
    );
    let (mut tt, mut tf) = (0.0, 0u64);
    for (stage, (t, f)) in &stages {
        tt += t;
        tf += f;
        println!(
            "{:>44} {:>10.2} {:>8.3} {:>10.2}",
            stage,
            t * 1e3,
            *f as f64 / 1e9,
            *f as f64 / t / 1e9
        );
    }
    println!(
        "{:>44} {:>10.2} {:>8.3} {:>10.2}",
        "heads",
        tt * 1e3,
        tf as f64 / 1e9,
        tf as f64 / tt / 1e9
    );
    print_top_nodes(&p, &times, top);
    Ok(())
}

/// The `top` slowest nodes of `p` (per-node `times` in seconds): label, ms, GFLOP, GFLOP/s.
pub(crate) fn print_top_nodes(p: &PreparedGraph, times: &[f64], top: usize) {
    let mut nodes: Vec<(f64, &str, u64)> = p
        .nodes()
        .iter()
        .zip(times)
        .map(|(n, &t)| (t, n.label.as_str(), n.flops))
        .collect();
    nodes.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (t, label, f) in nodes.iter().take(top) {
        println!(
            "{:>44} {:>10.2} {:>8.3} {:>10.2}",
            label,
            t * 1e3,
            *f as f64 / 1e9,
            *f as f64 / t / 1e9
        );
    }
}
