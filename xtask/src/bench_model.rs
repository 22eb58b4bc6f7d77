//! `bench model`: the whole DCIRNet end to end (frame in, completed depth read back) for the
//! paper and tiny configurations, next to the PyTorch reference on the CPU with the same weights
//! in the same run, with GFLOP/s against the GEMM ceiling of the same run (and against 1024³
//! GEMM samples taken between the warm frames: the "paired" ratio), per-stage GPU times,
//! the number of pipelines, the static memory plan, and the cold start (at every size) of a new
//! process with an empty and a populated Mesa shader cache.

use crate::bench_gemm::CeilingProbe;
use dcirnet::graph::{timing, NodeReport, PreparedGraph};
use dcirnet::{CompleterOptions, DcirNet, DepthCompleter, GpuContext};
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const USAGE: &str = "bench model [--configs tiny,paper] [--sizes 224x224,240x320] [--runs N] \
[--tiny-weights W] [--paper-weights W] [--no-torch] [--no-cold-start] [--nodes N] [--passes P]";

/// The weights each configuration is benchmarked with: the committed tiny test model and the
/// paper-configuration weights that `cargo xtask parity` writes.
fn default_weights(config: &str) -> Result<PathBuf, String> {
    match config {
        "tiny" => Ok(PathBuf::from("tests/golden/tiny_weights.safetensors")),
        "paper" => Ok(PathBuf::from("target/parity/paper_weights.safetensors")),
        other => Err(format!("unknown configuration {other}; {USAGE}")),
    }
}

/// Random frame inputs: RGB bytes and depths in [0.3, 1.5] m with 30% holes.
pub(crate) fn frame(h: usize, w: usize, seed: u64) -> (Vec<u8>, Vec<f32>) {
    let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
    let rgb = (0..h * w * 3).map(|_| rng.random::<u8>()).collect();
    let depth = (0..h * w)
        .map(|_| {
            if rng.random::<f32>() < 0.3 {
                0.0
            } else {
                rng.random_range(0.3f32..1.5)
            }
        })
        .collect();
    (rgb, depth)
}

/// One engine measurement of a configuration at one size.
pub(crate) struct EngineRow {
    pub build_s: f64,
    pub first_s: f64,
    pub warm_median_s: f64,
    pub warm_min_s: f64,
    pub warm_max_s: f64,
    pub flops: u64,
    pub pipelines: usize,
    pub stages: Vec<(String, f64, u64)>,
    pub memory: dcirnet::graph::MemoryReport,
    /// The completed depth of the last run (the frame of [`frame`] with seed 7).
    pub depth: Vec<f32>,
    /// With a probe: the 1024³ GEMM rate sampled before the first and after every warm frame.
    pub ceiling: Option<timing::Spread>,
    /// With a probe: each warm frame's GFLOP/s over the mean of the GEMM samples either side of
    /// it, so that the machine's drift between frames cancels out of the ratio.
    pub paired_ratio: Option<timing::Spread>,
    /// With a probe: the [`node_classes`] table.
    pub classes: Vec<ClassRow>,
    /// With a probe: the same for every node alone, slowest first.
    pub nodes: Vec<ClassRow>,
}

/// Timed passes per class table unless `--passes` says: each takes about a frame and a GEMM
/// sample.
const CLASS_PASSES: usize = 3;

/// Which nodes a row of the class table sums: the kinds of work the whole-network rate is made
/// of, so that a ratio to the GEMM rate can be read per kind (#12 item 4 names the refinement
/// and the GEMM-shaped layers).
type ClassFilter = fn(&NodeReport) -> bool;

fn is_gemm_shaped(n: &NodeReport) -> bool {
    n.shaders.iter().any(|s| {
        matches!(
            *s,
            "gemm_cpu" | "gemm_gpu" | "gemm_split_k" | "conv_strip_cpu"
        )
    })
}

fn is_cspn(n: &NodeReport) -> bool {
    n.shaders
        .iter()
        .any(|s| matches!(*s, "affinity" | "propagate"))
}

fn is_attention(n: &NodeReport) -> bool {
    n.shaders.contains(&"window_attention")
}

const CLASSES: &[(&str, ClassFilter)] = &[
    ("GEMM-shaped (GEMMs, convs)", is_gemm_shaped),
    ("  in the refinement", |n| {
        is_gemm_shaped(n) && n.stage == "refine"
    }),
    ("  elsewhere", |n| is_gemm_shaped(n) && n.stage != "refine"),
    ("CSPN affinity, propagation", is_cspn),
    ("window attention", is_attention),
    ("everything else", |n| {
        !is_gemm_shaped(n) && !is_cspn(n) && !is_attention(n)
    }),
    ("the refinement (stage)", |n| n.stage == "refine"),
    ("all nodes", |_| true),
];

/// One row of the class table: median GPU seconds over the passes, FLOPs, and the pass's
/// GFLOP/s over the mean of the 1024³ GEMM samples either side of it.
pub(crate) struct ClassRow {
    pub name: String,
    pub seconds: f64,
    pub flops: u64,
    pub paired_ratio: timing::Spread,
}

/// Times every node `passes` times with a GEMM sample before the first and after every pass, and
/// sums the nodes per [`CLASSES`] row; returns those rows and one row per node, slowest first.
fn node_classes(
    ctx: &GpuContext,
    graph: &PreparedGraph,
    probe: &CeilingProbe,
    passes: usize,
) -> Result<(Vec<ClassRow>, Vec<ClassRow>), String> {
    let t = Instant::now();
    let mut times = vec![timing::time_nodes(ctx, graph).map_err(|e| e.to_string())?];
    // Each GEMM sample as long as a timed pass (the first pass only measures that).
    let window = t.elapsed();
    let mut gemm = vec![probe.sample(ctx, window)?];
    for _ in 0..passes {
        times.push(timing::time_nodes(ctx, graph).map_err(|e| e.to_string())?);
        gemm.push(probe.sample(ctx, window)?);
    }
    times.remove(0);
    let row = |name: String, nodes: &[usize]| {
        let flops: u64 = nodes.iter().map(|&i| graph.nodes()[i].flops).sum();
        let per_pass: Vec<f64> = times
            .iter()
            .map(|t| nodes.iter().map(|&i| t[i]).sum())
            .collect();
        let ratios: Vec<f64> = per_pass
            .iter()
            .zip(gemm.windows(2))
            .map(|(t, g)| flops as f64 / t / 1e9 / (0.5 * (g[0] + g[1])))
            .collect();
        ClassRow {
            name,
            seconds: timing::median(&per_pass),
            flops,
            paired_ratio: timing::Spread::of(&ratios),
        }
    };
    let classes = CLASSES
        .iter()
        .map(|&(name, keep)| {
            let nodes: Vec<usize> = (0..graph.nodes().len())
                .filter(|&i| keep(&graph.nodes()[i]))
                .collect();
            row(name.to_string(), &nodes)
        })
        .collect();
    let mut nodes: Vec<ClassRow> = graph
        .nodes()
        .iter()
        .enumerate()
        .map(|(i, n)| row(n.label.clone(), &[i]))
        .collect();
    nodes.sort_by(|a, b| b.seconds.total_cmp(&a.seconds));
    Ok((classes, nodes))
}

pub(crate) fn bench_engine(
    ctx: &GpuContext,
    net: &DcirNet,
    (h, w): (usize, usize),
    runs: usize,
    f16_storage: bool,
    probe: Option<&CeilingProbe>,
    passes: usize,
) -> Result<EngineRow, String> {
    let e = |e: dcirnet::Error| e.to_string();
    let t = Instant::now();
    let options = CompleterOptions {
        f16_storage,
        ..CompleterOptions::at_frame_size(h, w)
    };
    let completer = DepthCompleter::new(ctx, net, &options).map_err(e)?;
    let build_s = t.elapsed().as_secs_f64();
    let (rgb, depth) = frame(h, w, 7);
    let t = Instant::now();
    completer.complete(&rgb, &depth).map_err(e)?;
    let first_s = t.elapsed().as_secs_f64();
    let graph = completer.graph();
    let flops: u64 = graph.nodes().iter().map(|n| n.flops).sum();
    let mut warm = Vec::new();
    let mut out = Vec::new();
    // Each GEMM sample as long as the first warm frame.
    let window = Duration::from_secs_f64(first_s.min(10.0));
    let mut gemm = probe
        .map(|p| p.sample(ctx, window))
        .transpose()?
        .into_iter()
        .collect::<Vec<_>>();
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        out = completer.complete(&rgb, &depth).map_err(e)?.depth;
        warm.push(t.elapsed().as_secs_f64());
        if let Some(p) = probe {
            gemm.push(p.sample(ctx, window)?);
        }
    }
    let paired: Vec<f64> = warm
        .iter()
        .zip(gemm.windows(2))
        .map(|(t, g)| flops as f64 / t / 1e9 / (0.5 * (g[0] + g[1])))
        .collect();
    let (ceiling, paired_ratio) = match probe {
        Some(_) => (
            Some(timing::Spread::of(&gemm)),
            Some(timing::Spread::of(&paired)),
        ),
        None => (None, None),
    };
    let warm = timing::Spread::of(&warm);
    let times = timing::time_nodes(ctx, graph).map_err(e)?;
    let stages = crate::stage_totals(graph, &times);
    let (classes, nodes) = match probe {
        Some(p) => node_classes(ctx, graph, p, passes.max(1))?,
        None => (Vec::new(), Vec::new()),
    };
    Ok(EngineRow {
        build_s,
        first_s,
        warm_min_s: warm.min,
        warm_max_s: warm.max,
        warm_median_s: warm.median,
        flops,
        pipelines: graph.pipeline_count(),
        stages: stages.into_iter().map(|(k, (t, f))| (k, t, f)).collect(),
        memory: graph.memory(),
        depth: out,
        ceiling,
        paired_ratio,
        classes,
        nodes,
    })
}

/// The reference's forward times: size → (first, median) seconds.
fn bench_torch(
    weights: &Path,
    sizes: &str,
    runs: usize,
) -> Result<BTreeMap<String, (f64, f64)>, String> {
    let py = crate::parity::python();
    let out = Command::new(&py)
        .args(["xtask/reference/bench_ref.py", "--weights"])
        .arg(weights)
        .args([
            "--sizes",
            sizes,
            "--runs",
            &runs.to_string(),
            "--threads",
            "2",
        ])
        .env("OMP_NUM_THREADS", "2")
        .env("OMP_WAIT_POLICY", "PASSIVE")
        .output()
        .map_err(|e| {
            format!(
                "could not run {} ({e}); see xtask/reference/setup-torch.sh",
                py.display()
            )
        })?;
    if !out.status.success() {
        return Err(format!(
            "bench_ref.py failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let mut rows = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let v: serde_json::Value = serde_json::from_str(line)
            .map_err(|e| format!("bench_ref.py printed {line:?}: {e}"))?;
        let num = |k: &str| {
            v[k].as_f64()
                .ok_or_else(|| format!("bench_ref.py: no {k} in {line}"))
        };
        let size = v["size"].as_str().unwrap_or_default().to_string();
        rows.insert(size, (num("first_s")?, num("median_s")?));
    }
    Ok(rows)
}

/// `bench cold-start --weights W --size HxW` (the child process of the cold-start measurement):
/// prints `open_s build_s compile_s first_s` of a fresh process that does what `dcirnet complete`
/// does before its first frame: the warm-up, which compiles every kernel (on two devices where
/// the driver compiles on its queue thread, `GpuContext::compile_helper`).
pub fn cold_start_child(args: &[String]) -> Result<(), String> {
    let e = |e: dcirnet::Error| e.to_string();
    let weights = crate::flag(args, "--weights").ok_or("--weights W")?;
    let (h, w) = crate::parse_size(crate::flag(args, "--size").unwrap_or("240x320"))?;
    let t = Instant::now();
    let ctx = GpuContext::new().map_err(e)?;
    let net = DcirNet::open(Path::new(weights)).map_err(e)?;
    let open_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let completer =
        DepthCompleter::new(&ctx, &net, &CompleterOptions::at_frame_size(h, w)).map_err(e)?;
    let build_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    completer.warm_up(|_| {}).map_err(e)?;
    let compile_s = t.elapsed().as_secs_f64();
    let (rgb, depth) = frame(h, w, 7);
    let t = Instant::now();
    completer.complete(&rgb, &depth).map_err(e)?;
    println!(
        "{open_s} {build_s} {compile_s} {}",
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// One cold start of a new process, in seconds.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ColdStart {
    /// The whole process.
    pub wall: f64,
    /// GPU context and weights.
    pub open: f64,
    /// Pipelines, bind groups and buffers.
    pub build: f64,
    /// The warm-up: every kernel's first dispatch (the driver's compile).
    pub compile: f64,
    /// The first frame.
    pub first: f64,
}

impl ColdStart {
    /// `process W s = context+weights … + pipelines/buffers … + kernel compile … + first frame …`.
    pub fn describe(&self) -> String {
        format!(
            "process {:.2} s = context+weights {:.2} s + pipelines/buffers {:.2} s + kernel compile (warm-up) {:.2} s + first frame {:.2} s",
            self.wall, self.open, self.build, self.compile, self.first
        )
    }
}

/// Runs the child in a new process with the given driver shader-cache directory (Mesa's and
/// NVIDIA's) and extra environment; returns (process wall seconds, open, build, first inference).
pub(crate) fn cold_start(
    weights: &Path,
    size: &str,
    cache: &Path,
    env: &[(&str, &str)],
) -> Result<ColdStart, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let t = Instant::now();
    let out = Command::new(exe)
        .args(["bench", "cold-start", "--size", size, "--weights"])
        .arg(weights)
        .env("MESA_SHADER_CACHE_DIR", cache)
        .env("__GL_SHADER_DISK_CACHE_PATH", cache)
        .envs(env.iter().copied())
        .output()
        .map_err(|e| e.to_string())?;
    let wall = t.elapsed().as_secs_f64();
    if !out.status.success() {
        return Err(format!(
            "cold-start child failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let v: Vec<f64> = text
        .split_whitespace()
        .filter_map(|s| s.parse().ok())
        .collect();
    match v.as_slice() {
        &[open, build, compile, first] => Ok(ColdStart {
            wall,
            open,
            build,
            compile,
            first,
        }),
        _ => Err(format!("cold-start child printed {text:?}")),
    }
}

pub fn run(args: &[String]) -> Result<(), String> {
    let e = |e: dcirnet::Error| e.to_string();
    let configs = crate::flag(args, "--configs").unwrap_or("tiny,paper");
    let sizes_arg = crate::flag(args, "--sizes").unwrap_or("224x224,240x320");
    let sizes: Vec<(usize, usize)> = sizes_arg
        .split(',')
        .map(crate::parse_size)
        .collect::<Result<_, _>>()?;
    let runs: usize = crate::flag(args, "--runs")
        .unwrap_or("3")
        .parse()
        .map_err(|_| format!("bad --runs; {USAGE}"))?;
    let torch = !args.iter().any(|a| a == "--no-torch");
    let cold = !args.iter().any(|a| a == "--no-cold-start");
    let top_nodes: usize = crate::flag(args, "--nodes")
        .unwrap_or("0")
        .parse()
        .map_err(|_| format!("bad --nodes; {USAGE}"))?;
    let passes: usize = match crate::flag(args, "--passes") {
        Some(p) => p.parse().map_err(|_| format!("bad --passes; {USAGE}"))?,
        None => CLASS_PASSES,
    };

    let ctx = GpuContext::new().map_err(e)?;
    println!(
        "adapter: {} / kernel profile {}",
        ctx.adapter_summary(),
        ctx.profile()
    );
    let ceiling_before = crate::bench_gemm::gemm_rate(&ctx, 1024, 1024, 1024)?;
    let probe = CeilingProbe::new(&ctx)?;
    println!("GEMM ceiling (1024^3) at the start: {ceiling_before:.2} GFLOP/s");
    let mut summary = Vec::new();
    for config in configs.split(',') {
        let weights = match crate::flag(args, &format!("--{config}-weights")) {
            Some(p) => PathBuf::from(p),
            None => default_weights(config)?,
        };
        if !weights.exists() {
            return Err(format!(
                "{}: missing (the paper weights come from `cargo xtask parity --sizes 224x224`)",
                weights.display()
            ));
        }
        let net = DcirNet::open(&weights).map_err(e)?;
        let reference = if torch {
            Some(bench_torch(&weights, sizes_arg, runs)?)
        } else {
            None
        };
        for &(h, w) in &sizes {
            let r = bench_engine(&ctx, &net, (h, w), runs, false, Some(&probe), passes)?;
            println!("\n{config} at {h}x{w}: build {:.2} s, first inference {:.2} s, warm median {:.3} s (min {:.3}) over {runs}; {} pipelines",
                r.build_s, r.first_s, r.warm_median_s, r.warm_min_s, r.pipelines);
            if let Some(c) = &r.ceiling {
                println!(
                    "  1024^3 GEMM between the frames: median {:.2} GFLOP/s ({:.2}-{:.2})",
                    c.median, c.min, c.max
                );
            }
            let m = &r.memory;
            println!(
                "  memory: intermediates {:.1} MB with reuse ({} slots) vs {:.1} MB one buffer each; textures {:.1} MB; io {:.1} MB; weights {:.1} MB; total {:.1} MB",
                m.intermediate_peak as f64 / 1e6,
                m.slots,
                m.intermediate_no_reuse as f64 / 1e6,
                m.textures as f64 / 1e6,
                m.io as f64 / 1e6,
                m.weights as f64 / 1e6,
                m.total() as f64 / 1e6
            );
            println!(
                "  {:>36} {:>10} {:>8} {:>9}",
                "stage (GPU timestamps)", "ms", "GFLOP", "GFLOP/s"
            );
            let mut total = 0.0;
            for (stage, t, f) in &r.stages {
                total += t;
                println!(
                    "  {:>36} {:>10.2} {:>8.3} {:>9.2}",
                    stage,
                    t * 1e3,
                    *f as f64 / 1e9,
                    *f as f64 / t.max(1e-12) / 1e9
                );
            }
            println!(
                "  {:>36} {:>10.2} {:>8.3} {:>9.2}",
                "sum of nodes",
                total * 1e3,
                r.flops as f64 / 1e9,
                r.flops as f64 / total / 1e9
            );
            if !r.classes.is_empty() {
                println!(
                    "  {:>36} {:>10} {:>8} {:>9} {:>17}",
                    "kind of node (median of passes)", "ms", "GFLOP", "GFLOP/s", "paired (min-max)"
                );
            }
            for (i, c) in r
                .classes
                .iter()
                .chain(r.nodes.iter().take(top_nodes))
                .enumerate()
            {
                if i == r.classes.len() {
                    println!("  the {top_nodes} slowest nodes:");
                }
                let p = &c.paired_ratio;
                println!(
                    "  {:>36} {:>10.2} {:>8.3} {:>9.2} {:>17}",
                    c.name,
                    c.seconds * 1e3,
                    c.flops as f64 / 1e9,
                    c.flops as f64 / c.seconds / 1e9,
                    format!(
                        "{:.0}% ({:.0}-{:.0})",
                        100.0 * p.median,
                        100.0 * p.min,
                        100.0 * p.max
                    )
                );
            }
            let t = reference
                .as_ref()
                .and_then(|m| m.get(&format!("{h}x{w}")).copied());
            let cold_s = if cold {
                let size = format!("{h}x{w}");
                let cache = std::env::temp_dir().join(format!(
                    "dcirnet-cold-{config}-{size}-{}",
                    std::process::id()
                ));
                let _ = std::fs::remove_dir_all(&cache);
                let empty = cold_start(&weights, &size, &cache, &[])?;
                let warm = cold_start(&weights, &size, &cache, &[])?;
                let _ = std::fs::remove_dir_all(&cache);
                for (what, v) in [("empty Mesa cache", empty), ("populated Mesa cache", warm)] {
                    println!("cold start {config} {size}, {what}: {}", v.describe());
                }
                Some(empty.wall)
            } else {
                None
            };
            summary.push((config.to_string(), (h, w), r, t, cold_s));
        }
    }
    let ceiling_after = crate::bench_gemm::gemm_rate(&ctx, 1024, 1024, 1024)?;
    let ceiling = 0.5 * (ceiling_before + ceiling_after);
    println!("\nGEMM ceiling (1024^3): {ceiling_before:.2} GFLOP/s at the start, {ceiling_after:.2} at the end; mean {ceiling:.2}");
    println!(
        "{:>6} {:>8} {:>11} {:>9} {:>8} {:>17} {:>12} {:>9} {:>10} {:>8}",
        "config",
        "size",
        "engine s",
        "GFLOP/s",
        "ceiling",
        "paired (min-max)",
        "PyTorch s",
        "torch/us",
        "pipelines",
        "cold s"
    );
    for (config, (h, w), r, t, cold_s) in &summary {
        let rate = r.flops as f64 / r.warm_median_s / 1e9;
        let (ts, ratio) = match t {
            Some((_, med)) => (format!("{med:.3}"), format!("{:.2}", med / r.warm_median_s)),
            None => ("-".into(), "-".into()),
        };
        let cold = cold_s.map_or("-".into(), |c| format!("{c:.1}"));
        let paired = r.paired_ratio.as_ref().map_or("-".into(), |p| {
            format!(
                "{:.0}% ({:.0}-{:.0})",
                100.0 * p.median,
                100.0 * p.min,
                100.0 * p.max
            )
        });
        println!(
            "{:>6} {:>8} {:>11.3} {:>9.2} {:>7.0}% {:>17} {:>12} {:>9} {:>10} {:>8}",
            config,
            format!("{h}x{w}"),
            r.warm_median_s,
            rate,
            100.0 * rate / ceiling,
            paired,
            ts,
            ratio,
            r.pipelines,
            cold
        );
    }
    Ok(())
}
