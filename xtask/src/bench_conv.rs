//! Convolution throughput (implicit GEMM) against the plain GEMM ceiling, in one run.
//!
//! Cases: the UPerNet 3×3 convs of the paper configuration at 224×224 (fpn_convs 512→512 and
//! fpn_bottleneck 2048→512 at 56×56, the latter both as a conv over a materialised concatenation
//! and with the four levels read and resized inside the A-read), the same for the tiny
//! configuration, the full-resolution refinement convs (the narrow ones run as strip convs in
//! the CPU profile), the fusion gates' 7×7 single convs, and plain GEMMs of the same M×K×N.
//! `--only A,B` keeps the cases whose name contains one of the strings; `--repeat N` runs the kept
//! cases N times in turn, so that twins (a conv read from a buffer and from a texture) alternate.

use dcirnet::graph::{Graph, PreparedGraph, TensorId};
use dcirnet::model::decoder::CatMode;
use dcirnet::ops::conv::{self, ConvParams, ConvSpec, Segment};
use dcirnet::ops::gemm::{self, Act};
use dcirnet::ops::resize;
use dcirnet::{GpuContext, KernelProfile};
use rand::rngs::SmallRng;
use rand::SeedableRng;
use std::time::Duration;

use crate::bench_gemm::random;

/// What one case builds.
enum Case {
    /// A k×k conv, stride 1, same padding, ReLU, on an `h × w × cin` map (outputs padded to a
    /// multiple of 4); with `texels`, the map moved into a texture first (`ops::texels`, its
    /// time included) and read from there, as the refinement's CPU-profile convs read theirs.
    Conv {
        h: usize,
        w: usize,
        cin: usize,
        cout: usize,
        k: usize,
        texels: bool,
    },
    /// A 3×3 conv over `levels` maps of `c` channels, level i at `(h >> i) × (w >> i)`, resized
    /// to `h × w`: materialised (concat, then one conv), per level (each level resized to a
    /// tensor of its own, one conv reading all) or fused (read through the resampling A-read).
    Cat {
        h: usize,
        w: usize,
        c: usize,
        levels: usize,
        cout: usize,
        mode: CatMode,
    },
    /// A plain GEMM.
    /// A Linear layer with activation `act` (GELU: an MLP's fc1).
    Gemm {
        m: usize,
        k: usize,
        n: usize,
        act: Act,
    },
}

impl Case {
    /// A conv read from a buffer.
    fn conv(h: usize, w: usize, cin: usize, cout: usize, k: usize) -> Case {
        Case::Conv {
            h,
            w,
            cin,
            cout,
            k,
            texels: false,
        }
    }

    fn cat(h: usize, w: usize, c: usize, levels: usize, cout: usize, mode: CatMode) -> Case {
        Case::Cat {
            h,
            w,
            c,
            levels,
            cout,
            mode,
        }
    }

    fn name(&self) -> String {
        match *self {
            Case::Conv {
                h,
                w,
                cin,
                cout,
                k,
                texels,
            } => format!(
                "conv {k}x{k} {cin}->{cout} @{h}x{w}{}",
                if texels { " texels" } else { "" }
            ),
            Case::Cat {
                h,
                w,
                c,
                levels,
                cout,
                mode,
            } => format!("cat{levels}x{c}->{cout} @{h}x{w} {mode:?}"),
            Case::Gemm { m, k, n, act } => match act {
                Act::None => format!("gemm {m}x{k}x{n}"),
                act => format!("gemm {m}x{k}x{n} {act:?}"),
            },
        }
    }

    /// Builds the graph; returns it with its inputs.
    fn build(
        &self,
        profile: KernelProfile,
        rng: &mut SmallRng,
    ) -> Result<(Graph, Vec<TensorId>), String> {
        let e = |e: dcirnet::Error| e.to_string();
        let mut g = Graph::new(profile);
        let out;
        let mut inputs = Vec::new();
        match *self {
            Case::Conv {
                h,
                w,
                cin,
                cout,
                k,
                texels,
            } => {
                let x = g.input("x", &[h, w, cin]);
                let a = if texels {
                    dcirnet::ops::texels::to_texels(&mut g, x, (0, cin), "x.texels").map_err(e)?
                } else {
                    x
                };
                // Narrow outputs padded to 4 channels, as the model packs them.
                let p = ConvParams::new(
                    "w",
                    &[cout, cin, k, k],
                    random(cout * cin * k * k, rng),
                    Some(random(cout, rng)),
                )
                .map_err(e)?;
                let seg = [Segment { cin, padded: cin }];
                let cw = conv::conv_weight_from(&mut g, "w", &p, &seg, 4).map_err(e)?;
                out = conv::conv2d(&mut g, a, &cw, ConvSpec::same(k, Act::Relu), "conv")
                    .map_err(e)?;
                inputs.push(x);
            }
            Case::Cat {
                h,
                w,
                c,
                levels,
                cout,
                mode,
            } => {
                for l in 0..levels {
                    inputs.push(g.input(&format!("x{l}"), &[(h >> l).max(1), (w >> l).max(1), c]));
                }
                let cin = c * levels;
                let p = ConvParams::new(
                    "w",
                    &[cout, cin, 3, 3],
                    random(cout * cin * 9, rng),
                    Some(random(cout, rng)),
                )
                .map_err(e)?;
                let spec = ConvSpec::same(3, Act::Relu);
                if mode != CatMode::Materialise {
                    let segs = vec![Segment { cin: c, padded: c }; levels];
                    let cw = conv::conv_weight_from(&mut g, "w", &p, &segs, 1).map_err(e)?;
                    let mut ins: Vec<conv::ConvInput> = Vec::new();
                    for (l, &t) in inputs.iter().enumerate() {
                        ins.push(if mode == CatMode::PerLevel && l > 0 {
                            resize::resize(&mut g, t, (h, w), None, &format!("up{l}"))
                                .map_err(e)?
                                .into()
                        } else {
                            t.into()
                        });
                    }
                    out = conv::conv2d_cat(&mut g, &ins, Some((h, w)), &cw, spec, "conv")
                        .map_err(e)?;
                } else {
                    let seg = [Segment { cin, padded: cin }];
                    let cw = conv::conv_weight_from(&mut g, "w", &p, &seg, 1).map_err(e)?;
                    let cat = resize::concat(&mut g, &inputs, (h, w), 4, "cat").map_err(e)?;
                    out = conv::conv2d(&mut g, cat, &cw, spec, "conv").map_err(e)?;
                }
            }
            Case::Gemm { m, k, n, act } => {
                let a = g.input("a", &[m, k]);
                let lw =
                    gemm::linear_weight(&mut g, "w", &random(n * k, rng), n, k, None).map_err(e)?;
                out = gemm::linear(&mut g, a, &lw, gemm::Epilogue::act(act), "gemm").map_err(e)?;
                inputs.push(a);
            }
        }
        g.mark_output(out);
        Ok((g, inputs))
    }
}

/// (seconds per run, seconds of the first run: shader JIT included, FLOP).
fn time_case(ctx: &GpuContext, case: &Case, min: Duration) -> Result<(f64, f64, f64), String> {
    let mut rng = SmallRng::seed_from_u64(1);
    let (g, inputs) = case.build(ctx.profile(), &mut rng)?;
    let flop = g.flops() as f64;
    let p = PreparedGraph::new(ctx, &g, "bench").map_err(|e| e.to_string())?;
    for t in inputs {
        let n = p.info(t).len();
        p.write_input(ctx.queue(), t, &random(n, &mut rng))
            .map_err(|e| e.to_string())?;
    }
    let (first, per) = crate::bench_gemm::time_prepared(ctx, &p, min)?;
    Ok((per, first, flop))
}

/// The cases; `--quick` keeps the small ones.
fn cases(quick: bool) -> Vec<Case> {
    let mut v = vec![
        // Tiny configuration (decoder 64 channels, Cr 16) at 224x224.
        Case::conv(56, 56, 64, 64, 3),
        Case::conv(56, 56, 256, 64, 3),
        Case::cat(56, 56, 64, 4, 64, CatMode::Materialise),
        Case::cat(56, 56, 64, 4, 64, CatMode::PerLevel),
        Case::cat(56, 56, 64, 4, 64, CatMode::Fused),
        Case::conv(224, 224, 16, 16, 3),
        // neck_fuse at 240x320: cat[up(r), rgb, D0, raw] (21 channels padded to 24) -> 16.
        Case::conv(240, 320, 24, 16, 3),
        Case::conv(224, 224, 16, 80, 3),
        Case::conv(224, 224, 16, 48, 3),
        Case::conv(224, 224, 16, 3, 3),
        Case::conv(224, 224, 16, 8, 3),
        Case::conv(56, 56, 32, 3, 7),
        Case::conv(224, 224, 16, 24, 3),
        Case::conv(224, 224, 64, 3, 3),
        Case::conv(224, 224, 64, 24, 3),
        // The fusion gates' single convs (tiny, stages 0 to 3 at 240x320).
        Case::conv(60, 80, 64, 6, 7),
        Case::conv(30, 40, 128, 6, 7),
        Case::conv(15, 20, 256, 6, 7),
        Case::conv(8, 10, 512, 6, 7),
        // A tiny Swin stage 0 MLP at 240x320 (4800 tokens, C 32): fc1 with its GELU, with a
        // ReLU and with no epilogue (what the epilogue costs), fc2.
        Case::Gemm {
            m: 4800,
            k: 32,
            n: 128,
            act: Act::Gelu,
        },
        Case::Gemm {
            m: 4800,
            k: 32,
            n: 128,
            act: Act::Relu,
        },
        Case::Gemm {
            m: 4800,
            k: 32,
            n: 128,
            act: Act::None,
        },
        Case::Gemm {
            m: 4800,
            k: 128,
            n: 32,
            act: Act::None,
        },
        Case::Gemm {
            m: 3136,
            k: 576,
            n: 64,
            act: Act::None,
        },
        Case::Gemm {
            m: 3136,
            k: 2304,
            n: 64,
            act: Act::None,
        },
    ];
    if !quick {
        v.extend(big_cases());
    }
    // Each GEMM-run conv also read from a texture, right after its buffer-read twin.
    let mut out = Vec::with_capacity(2 * v.len());
    for case in v {
        let twin = match case {
            Case::Conv {
                h,
                w,
                cin,
                cout,
                k,
                texels: false,
            } if cin % 4 == 0
                && !gemm::StripConv::takes(KernelProfile::Cpu, k, 1, cout.next_multiple_of(4)) =>
            {
                Some(Case::Conv {
                    h,
                    w,
                    cin,
                    cout,
                    k,
                    texels: true,
                })
            }
            _ => None,
        };
        out.push(case);
        out.extend(twin);
    }
    out
}

/// The paper configuration's cases (left out by `--quick`).
fn big_cases() -> Vec<Case> {
    vec![
        // Paper configuration at 224x224.
        Case::conv(56, 56, 512, 512, 3),
        Case::Gemm {
            m: 3136,
            k: 4608,
            n: 512,
            act: Act::None,
        },
        Case::conv(56, 56, 2048, 512, 3),
        Case::cat(56, 56, 512, 4, 512, CatMode::Materialise),
        Case::cat(56, 56, 512, 4, 512, CatMode::PerLevel),
        Case::cat(56, 56, 512, 4, 512, CatMode::Fused),
        Case::conv(224, 224, 32, 32, 3),
        Case::Gemm {
            m: 1024,
            k: 1024,
            n: 1024,
            act: Act::None,
        },
    ]
}

/// Runs the benchmark and prints the table.
pub fn run(args: &[String]) -> Result<(), String> {
    let profiles: Vec<KernelProfile> = match crate::flag(args, "--profile").unwrap_or("cpu") {
        "both" => KernelProfile::ALL.to_vec(),
        p => vec![p.parse()?],
    };
    let min = Duration::from_secs_f64(
        crate::flag(args, "--min-seconds")
            .unwrap_or("1")
            .parse()
            .map_err(|_| "bad --min-seconds")?,
    );
    let quick = args.iter().any(|a| a == "--quick");
    let only = crate::flag(args, "--only").unwrap_or("");
    let base = GpuContext::new().map_err(|e| e.to_string())?;
    println!("adapter: {}", base.adapter_summary());
    println!(
        "{:>8} {:>40} {:>9} {:>10} {:>10} {:>12}",
        "profile", "case", "GFLOP", "ms", "GFLOP/s", "first run s"
    );
    let repeat: usize = crate::flag(args, "--repeat")
        .unwrap_or("1")
        .parse()
        .map_err(|_| "bad --repeat")?;
    for &profile in &profiles {
        let ctx = base.with_profile(profile);
        let kept: Vec<Case> = cases(quick)
            .into_iter()
            .filter(|c| only.split(',').any(|o| c.name().contains(o)))
            .collect();
        for case in (0..repeat).flat_map(|_| &kept) {
            let (per, first, flop) = time_case(&ctx, case, min)?;
            println!(
                "{:>8} {:>40} {:>9.3} {:>10.2} {:>10.2} {:>12.2}",
                profile.name(),
                case.name(),
                flop / 1e9,
                per * 1e3,
                flop / per / 1e9,
                first
            );
        }
    }
    Ok(())
}
