//! GEMM throughput of both kernel profiles against a CPU sgemm on the same machine.

use dcirnet::graph::{Graph, PreparedGraph};
use dcirnet::ops::gemm;
use dcirnet::{GpuContext, KernelProfile};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};

/// M×K×N: Swin-T shapes at 224×224 (qkv, fc1 and fc2 of stage 0, qkv of stage 1, fc1 of
/// stage 2) and the square reference.
pub const SHAPES: &[(usize, usize, usize)] = &[
    (3136, 96, 288),
    (3136, 96, 384),
    (3136, 384, 96),
    (784, 192, 576),
    (196, 384, 1536),
    (1024, 1024, 1024),
];

pub fn random(n: usize, rng: &mut SmallRng) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// A random `A[M,K] · W[K,N]` prepared on `ctx`, its input written.
fn prepared_gemm(ctx: &GpuContext, m: usize, k: usize, n: usize) -> Result<PreparedGraph, String> {
    let mut rng = SmallRng::seed_from_u64(1);
    let mut g = Graph::new(ctx.profile());
    let a = g.input("a", &[m, k]);
    let w = gemm::linear_weight(&mut g, "w", &random(n * k, &mut rng), n, k, None)
        .map_err(|e| e.to_string())?;
    let c =
        gemm::linear(&mut g, a, &w, gemm::Epilogue::default(), "c").map_err(|e| e.to_string())?;
    g.mark_output(c);
    let p = PreparedGraph::new(ctx, &g, "bench").map_err(|e| e.to_string())?;
    p.write_input(ctx.queue(), a, &random(m * k, &mut rng))
        .map_err(|e| e.to_string())?;
    Ok(p)
}

/// Seconds per GEMM on the GPU: the graph is encoded `reps` times into one submission.
fn time_gpu(ctx: &GpuContext, m: usize, k: usize, n: usize, min: Duration) -> Result<f64, String> {
    let p = prepared_gemm(ctx, m, k, n)?;
    let (jit, per) = time_prepared(ctx, &p, min)?;
    eprintln!("  {} {m}x{k}x{n}: first dispatch {jit:.2} s", ctx.profile());
    Ok(per)
}

/// The 1024³ GEMM prepared once and sampled between the frames of another benchmark, so that
/// each frame is compared with the GEMM rate of the same few seconds: on a shared CPU the rate
/// drifts by more than the differences being measured.
pub struct CeilingProbe {
    prepared: PreparedGraph,
}

impl CeilingProbe {
    pub const SIZE: usize = 1024;

    pub fn new(ctx: &GpuContext) -> Result<CeilingProbe, String> {
        let n = Self::SIZE;
        let prepared = prepared_gemm(ctx, n, n, n)?;
        time_prepared(ctx, &prepared, Duration::ZERO)?;
        Ok(CeilingProbe { prepared })
    }

    /// GFLOP/s of the GEMM run back to back for at least `min` now (each run about 0.2–0.5 s on
    /// lavapipe): a window as long as the thing compared with it, so that both see the same kind
    /// of interference from the rest of the machine.
    pub fn sample(&self, ctx: &GpuContext, min: Duration) -> Result<f64, String> {
        let n = Self::SIZE;
        let t = Instant::now();
        let mut runs = 0usize;
        while runs == 0 || t.elapsed() < min {
            let mut enc = ctx.device().create_command_encoder(&Default::default());
            self.prepared.encode(&mut enc);
            ctx.queue().submit([enc.finish()]);
            ctx.wait_idle().map_err(|e| e.to_string())?;
            runs += 1;
        }
        Ok(2.0 * (n * n * n) as f64 * runs as f64 / t.elapsed().as_secs_f64() / 1e9)
    }
}

/// Times a prepared graph: `(seconds of the first run, shader JIT included; seconds per run)`,
/// the graph encoded as many times as fill `min` into one submission.
pub fn time_prepared(
    ctx: &GpuContext,
    p: &PreparedGraph,
    min: Duration,
) -> Result<(f64, f64), String> {
    let run = |reps: usize| -> Result<f64, String> {
        let mut enc = ctx.device().create_command_encoder(&Default::default());
        for _ in 0..reps {
            p.encode(&mut enc);
        }
        let t = Instant::now();
        ctx.queue().submit([enc.finish()]);
        ctx.wait_idle().map_err(|e| e.to_string())?;
        Ok(t.elapsed().as_secs_f64())
    };
    let first = run(1)?;
    let once = run(1)?;
    let reps = ((min.as_secs_f64() / once.max(1e-6)) as usize).clamp(1, 1000);
    let per = if reps == 1 {
        once
    } else {
        run(reps)? / reps as f64
    };
    Ok((first, per))
}

/// `C[M,N] = A[M,K] · B[K,N]` on the CPU (row-major, contiguous).
pub fn sgemm((m, k, n): (usize, usize, usize), a: &[f32], b: &[f32], c: &mut [f32]) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    // SAFETY: the asserts above: the slices hold m*k, k*n and m*n elements with these strides.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            k as isize,
            1,
            b.as_ptr(),
            n as isize,
            1,
            0.0,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

fn time_sgemm(m: usize, k: usize, n: usize, min: Duration) -> f64 {
    let mut rng = SmallRng::seed_from_u64(2);
    let a = random(m * k, &mut rng);
    let b = random(k * n, &mut rng);
    let mut c = vec![0.0f32; m * n];
    let mut once = || {
        let t = Instant::now();
        sgemm((m, k, n), &a, &b, &mut c);
        t.elapsed().as_secs_f64()
    };
    once();
    let first = once();
    let reps = ((min.as_secs_f64() / first.max(1e-6)) as usize).clamp(1, 1000);
    (0..reps).map(|_| once()).sum::<f64>() / reps as f64
}

/// GFLOP/s of one GEMM shape on `ctx` (the ceiling other benchmarks compare against).
pub fn gemm_rate(ctx: &GpuContext, m: usize, k: usize, n: usize) -> Result<f64, String> {
    Ok(2.0 * (m * k * n) as f64 / time_gpu(ctx, m, k, n, Duration::from_millis(500))? / 1e9)
}

/// Runs the benchmark and prints the table.
pub fn run(args: &[String]) -> Result<(), String> {
    let profiles: Vec<KernelProfile> = match crate::flag(args, "--profile").unwrap_or("both") {
        "both" => KernelProfile::ALL.to_vec(),
        p => vec![p.parse()?],
    };
    let min = Duration::from_secs_f64(
        crate::flag(args, "--min-seconds")
            .unwrap_or("1")
            .parse()
            .map_err(|_| "bad --min-seconds")?,
    );
    let base = GpuContext::new().map_err(|e| e.to_string())?;
    println!("adapter: {}", base.adapter_summary());
    println!(
        "sgemm: matrixmultiply 0.3 (threading), {} threads",
        std::env::var("MATMUL_NUM_THREADS").unwrap_or_else(|_| "default".into())
    );
    let mut header = format!("{:>18} {:>8}", "M x K x N", "GFLOP");
    for p in &profiles {
        header += &format!(" {:>12}", format!("{p} GFLOP/s"));
    }
    header += &format!(" {:>14} {:>12}", "sgemm GFLOP/s", "cpu/sgemm");
    println!("{header}");
    let ctxs: Vec<GpuContext> = profiles.iter().map(|&p| base.with_profile(p)).collect();
    for &(m, k, n) in SHAPES {
        let flop = 2.0 * (m * k * n) as f64;
        let mut line = format!("{:>18} {:>8.3}", format!("{m}x{k}x{n}"), flop / 1e9);
        let mut cpu_rate = None;
        for (p, ctx) in profiles.iter().zip(&ctxs) {
            let rate = flop / time_gpu(ctx, m, k, n, min)? / 1e9;
            if *p == KernelProfile::Cpu {
                cpu_rate = Some(rate);
            }
            line += &format!(" {rate:>12.2}");
        }
        let s = flop / time_sgemm(m, k, n, min) / 1e9;
        line += &format!(" {s:>14.2}");
        line += &match cpu_rate {
            Some(r) => format!(" {:>12.3}", r / s),
            None => format!(" {:>12}", "-"),
        };
        println!("{line}");
    }
    Ok(())
}
