//! `bench gemm-lanes [--blocks 12x1,6x2,8x1] [--sizes 1024x1024x1024,...]`: an experiment for
//! CPU adapters (lavapipe), outside the kernel set: a GEMM whose eight invocations of a
//! workgroup (one 256-bit SIMD vector in lavapipe) share their rows and own adjacent columns,
//! so that A's loads are the same address in every lane (one scalar load and a broadcast when
//! the driver sees the address is uniform) and each lane keeps only TM x TN accumulators (12
//! fit AVX2's 16 registers, where the kernel set's 24 x 16 block spills). Prints the driver's
//! compile time (first dispatch), GFLOP/s and the error against a CPU sgemm, next to the
//! kernel set's `gemm_cpu` on the same shape in the same run. Other blocks: `sg1`/`sg2`
//! (subgroup broadcasts of A's rows), `texTM` (A and B read as textures) and `taTMxTNQ` (A read
//! as a texture, B from a buffer at addresses the workgroup shares, as `gemm_cpu` reads it).

use dcirnet::wgpu;
use dcirnet::GpuContext;
use rand::rngs::SmallRng;
use rand::SeedableRng;
use std::time::{Duration, Instant};
use wgpu::util::DeviceExt;

/// The bindings and entry point of the SSBO variants.
const SSBO_HEADER: &str = "struct Params { m: u32, n: u32, k: u32, pad: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> c: array<f32>;
@compute @workgroup_size(8, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
";

/// The SSBO variants' stores: accumulator (i, j) to row row0 + i, column col0 + 8j.
fn stores(tm: usize, tn: usize) -> String {
    let mut s = String::new();
    for i in 0..tm {
        for j in 0..tn {
            s += &format!(
                "    if (row0 + {i}u < p.m && col0 + {}u < p.n) {{ c[(row0 + {i}u) * p.n + col0 + {}u] = acc{i}_{j}; }}\n",
                8 * j,
                8 * j
            );
        }
    }
    s += "}\n";
    s
}

/// The WGSL of one block shape: TM rows x TN columns per invocation, the TN columns of a lane
/// 8 apart so that lane i of the workgroup reads column base + 8j + i.
fn source(tm: usize, tn: usize) -> String {
    let mut s = String::new();
    s += SSBO_HEADER;
    s += &format!("    let row0 = wid.y * {tm}u;\n");
    s += &format!("    let col0 = wid.x * {}u + lid.x;\n", 8 * tn);
    s += "    let kq = p.k / 4u;\n";
    for i in 0..tm {
        s += &format!("    let ra{i} = min(row0 + {i}u, p.m - 1u) * kq;\n");
    }
    for j in 0..tn {
        s += &format!("    let cc{j} = min(col0 + {}u, p.n - 1u);\n", 8 * j);
        for i in 0..tm {
            s += &format!("    var acc{i}_{j} = 0.0;\n");
        }
    }
    s += &k_loop(
        (tm, tn),
        |r, j| format!("b[(kk * 4u + {r}u) * p.n + cc{j}]"),
        |i| format!("a[ra{i} + kk]"),
    );
    s += &stores(tm, tn);
    s
}

/// The K loop over quads of k: per quad, B's value `b(r, j)` for k row r and column group j,
/// then each row's vec4 `a(i)` of A, accumulated into `acc{i}_{j}`.
fn k_loop(
    (tm, tn): (usize, usize),
    b: impl Fn(usize, usize) -> String,
    a: impl Fn(usize) -> String,
) -> String {
    let mut s = String::from("    for (var kk = 0u; kk < kq; kk++) {\n");
    for r in 0..4 {
        for j in 0..tn {
            s += &format!("        let b{r}_{j} = {};\n", b(r, j));
        }
    }
    for i in 0..tm {
        s += &format!("        let a{i} = {};\n", a(i));
        for j in 0..tn {
            s += &format!(
                "        acc{i}_{j} += a{i}.x * b0_{j} + a{i}.y * b1_{j} + a{i}.z * b2_{j} + a{i}.w * b3_{j};\n"
            );
        }
    }
    s += "    }\n";
    s
}

/// The subgroup variant (`--blocks sg1`, `sg2`): lane i of the 8-lane workgroup loads A's row
/// row0 + i (one gather gives eight rows) and hands each row to every lane with
/// `subgroupBroadcast`, so no lane gathers a row another lane also gathers; TN columns per lane.
fn source_subgroup(tn: usize) -> String {
    let mut s = String::new();
    s += SSBO_HEADER;
    s += "    let row0 = wid.y * 8u;\n";
    s += &format!("    let col0 = wid.x * {}u + lid.x;\n", 8 * tn);
    s += "    let kq = p.k / 4u;\n";
    s += "    let ra = min(row0 + lid.x, p.m - 1u) * kq;\n";
    for j in 0..tn {
        s += &format!("    let cc{j} = min(col0 + {}u, p.n - 1u);\n", 8 * j);
        for i in 0..8 {
            s += &format!("    var acc{i}_{j} = 0.0;\n");
        }
    }
    s += "    for (var kk = 0u; kk < kq; kk++) {\n";
    s += "        let k0 = kk * 4u;\n";
    s += "        let mine = a[ra + kk];\n";
    for r in 0..4 {
        let comp = ["x", "y", "z", "w"][r];
        for j in 0..tn {
            s += &format!("        let b{r}_{j} = b[(k0 + {r}u) * p.n + cc{j}];\n");
        }
        for i in 0..8 {
            s += &format!("        let a{i}_{r} = subgroupBroadcast(mine.{comp}, {i}u);\n");
            for j in 0..tn {
                s += &format!("        acc{i}_{j} = fma(a{i}_{r}, b{r}_{j}, acc{i}_{j});\n");
            }
        }
    }
    s += "    }\n";
    s += &stores(8, tn);
    s
}

/// The texture variant (`--blocks tex4`, `tex8`): A and B read with `textureLoad` from
/// rgba32float textures (A: K/4 x M texels, four k of a row each; B: N/4 x K texels, four
/// columns of a k each), which lavapipe fetches with one vector gather per channel instead of
/// a loop over the lanes; each invocation owns TM rows x 4 columns.
fn source_texture(tm: usize) -> String {
    let mut s = String::new();
    s += "struct Params { m: u32, n: u32, k: u32, pad: u32 }\n";
    s += "@group(0) @binding(0) var<uniform> p: Params;\n";
    s += "@group(0) @binding(1) var ta: texture_2d<f32>;\n";
    s += "@group(0) @binding(2) var tb: texture_2d<f32>;\n";
    s += "@group(0) @binding(3) var<storage, read_write> c: array<vec4<f32>>;\n";
    s += "@compute @workgroup_size(8, 1, 1)\n";
    s += "fn main(@builtin(global_invocation_id) gid: vec3<u32>) {\n";
    s += "    let cq = gid.x;\n";
    s += &format!("    let row0 = gid.y * {tm}u;\n");
    s += "    if (cq * 4u >= p.n || row0 >= p.m) { return; }\n";
    s += "    let kq = p.k / 4u;\n";
    for i in 0..tm {
        s += &format!("    let r{i} = i32(min(row0 + {i}u, p.m - 1u));\n");
        s += &format!("    var acc{i} = vec4<f32>(0.0);\n");
    }
    s += "    for (var kk = 0u; kk < kq; kk++) {\n";
    for r in 0..4 {
        s += &format!(
            "        let b{r} = textureLoad(tb, vec2<i32>(i32(cq), i32(kk * 4u + {r}u)), 0);\n"
        );
    }
    for i in 0..tm {
        s += &format!("        let a{i} = textureLoad(ta, vec2<i32>(i32(kk), r{i}), 0);\n");
        s += &format!("        acc{i} += a{i}.x * b0 + a{i}.y * b1 + a{i}.z * b2 + a{i}.w * b3;\n");
    }
    s += "    }\n";
    for i in 0..tm {
        s += &format!(
            "    if (row0 + {i}u < p.m) {{ c[((row0 + {i}u) * p.n) / 4u + cq] = acc{i}; }}\n"
        );
    }
    s += "}\n";
    s
}

/// The A-texture variant (`--blocks ta24x4`, TM x TNQ): A read with `textureLoad` (K/4 x M
/// texels) at rows that differ between the lanes, B read from a storage buffer at columns the
/// eight invocations of a workgroup share (one load and a broadcast), the split of `gemm_cpu`;
/// each invocation owns TM rows x 4·TNQ columns.
fn source_texture_a(tm: usize, tnq: usize, b_texture: bool) -> String {
    let mut s = String::new();
    s += "struct Params { m: u32, n: u32, k: u32, pad: u32 }\n";
    s += "@group(0) @binding(0) var<uniform> p: Params;\n";
    s += "@group(0) @binding(1) var ta: texture_2d<f32>;\n";
    if b_texture {
        s += "@group(0) @binding(2) var tb: texture_2d<f32>;\n";
    } else {
        s += "@group(0) @binding(2) var<storage, read> b: array<vec4<f32>>;\n";
    }
    s += "@group(0) @binding(3) var<storage, read_write> c: array<vec4<f32>>;\n";
    s += "@compute @workgroup_size(8, 1, 1)\n";
    s += "fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {\n";
    s += &format!("    let cb = wid.x * {tnq}u;\n");
    s += &format!("    let row0 = (wid.y * 8u + lid.x) * {tm}u;\n");
    s += "    let nq = p.n / 4u;\n";
    s += "    let kq = p.k / 4u;\n";
    for i in 0..tm {
        s += &format!("    let r{i} = i32(min(row0 + {i}u, p.m - 1u));\n");
        for j in 0..tnq {
            s += &format!("    var acc{i}_{j} = vec4<f32>(0.0);\n");
        }
    }
    s += &k_loop(
        (tm, tnq),
        |r, j| {
            if b_texture {
                format!("textureLoad(tb, vec2<i32>(i32(cb + {j}u), i32(kk * 4u + {r}u)), 0)")
            } else {
                format!("b[(kk * 4u + {r}u) * nq + cb + {j}u]")
            }
        },
        |i| format!("textureLoad(ta, vec2<i32>(i32(kk), r{i}), 0)"),
    );
    for i in 0..tm {
        for j in 0..tnq {
            s += &format!(
                "    if (row0 + {i}u < p.m && cb + {j}u < nq) {{ c[(row0 + {i}u) * nq + cb + {j}u] = acc{i}_{j}; }}\n"
            );
        }
    }
    s += "}\n";
    s
}

/// (first dispatch seconds, seconds per GEMM, max |gpu - cpu| / max |cpu|).
fn time_block(
    ctx: &GpuContext,
    (tm, tn, kind): (usize, usize, Kind),
    (m, k, n): (usize, usize, usize),
    min: Duration,
) -> Result<(f64, f64, f64), String> {
    let device = ctx.device();
    let mut rng = SmallRng::seed_from_u64(3);
    let a = crate::bench_gemm::random(m * k, &mut rng);
    let b = crate::bench_gemm::random(k * n, &mut rng);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("gemm-lanes"),
        source: wgpu::ShaderSource::Wgsl(
            match kind {
                Kind::Subgroup => source_subgroup(tn),
                Kind::Texture => source_texture(tm),
                Kind::TextureA => source_texture_a(tm, tn, false),
                Kind::TextureAB => source_texture_a(tm, tn, true),
                Kind::Lanes => source(tm, tn),
            }
            .into(),
        ),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("gemm-lanes"),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let params: [u32; 4] = [m as u32, n as u32, k as u32, 0];
    let init = |label: &str, data: &[u8], usage: wgpu::BufferUsages| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: data,
            usage,
        })
    };
    let pb = init(
        "p",
        bytemuck::cast_slice(&params),
        wgpu::BufferUsages::UNIFORM,
    );
    let ab = init("a", bytemuck::cast_slice(&a), wgpu::BufferUsages::STORAGE);
    let bb = init("b", bytemuck::cast_slice(&b), wgpu::BufferUsages::STORAGE);
    let poison = vec![f32::NAN; m * n];
    let cb = init(
        "c",
        bytemuck::cast_slice(&poison),
        wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
    );
    let texture = |label: &str, data: &[f32], width: usize, height: usize| {
        rgba32f_texture(ctx, label, data, [width, height, 1]).create_view(&Default::default())
    };
    let (ta, tb);
    let (ra, rb) = if kind == Kind::TextureA {
        ta = texture("a", &a, k / 4, m);
        (
            wgpu::BindingResource::TextureView(&ta),
            bb.as_entire_binding(),
        )
    } else if kind == Kind::Texture || kind == Kind::TextureAB {
        ta = texture("a", &a, k / 4, m);
        tb = texture("b", &b, n / 4, k);
        (
            wgpu::BindingResource::TextureView(&ta),
            wgpu::BindingResource::TextureView(&tb),
        )
    } else {
        (ab.as_entire_binding(), bb.as_entire_binding())
    };
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("gemm-lanes"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: pb.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: ra,
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: rb,
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: cb.as_entire_binding(),
            },
        ],
    });
    let groups = match kind {
        Kind::Texture => ((n / 4).div_ceil(8) as u32, m.div_ceil(tm) as u32),
        Kind::TextureA | Kind::TextureAB => {
            ((n / 4).div_ceil(tn) as u32, m.div_ceil(8 * tm) as u32)
        }
        _ => (n.div_ceil(8 * tn) as u32, m.div_ceil(tm) as u32),
    };
    let groups = [groups.0, groups.1, 1];
    let run = |reps| time_dispatches(ctx, &pipeline, &bind, groups, reps);
    let first = run(1)?;
    let once = run(1)?;
    let reps = ((min.as_secs_f64() / once.max(1e-6)) as usize).clamp(1, 200);
    let per = run(reps)? / reps as f64;
    // Check against a CPU sgemm.
    let got = read_floats(ctx, &cb, m * n)?;
    let mut want = vec![0.0f32; m * n];
    crate::bench_gemm::sgemm((m, k, n), &a, &b, &mut want);
    Ok((first, per, dcirnet::cpu::max_rel_error(&got, &want)))
}

/// An rgba32float 2-D array texture of `width × height × layers` texels filled with `data`
/// (layer-major, rows in order), made as the graph makes a texture-held tensor's.
pub(crate) fn rgba32f_texture(
    ctx: &GpuContext,
    label: &str,
    data: &[f32],
    extent: [usize; 3],
) -> wgpu::Texture {
    ctx.device().create_texture_with_data(
        ctx.queue(),
        &dcirnet::context::tensor_texture_descriptor(label, extent),
        wgpu::util::TextureDataOrder::LayerMajor,
        bytemuck::cast_slice(data),
    )
}

/// Seconds to run `reps` dispatches of `pipeline` with `bind` on `groups` workgroups in one
/// pass, from submit to idle.
pub(crate) fn time_dispatches(
    ctx: &GpuContext,
    pipeline: &wgpu::ComputePipeline,
    bind: &wgpu::BindGroup,
    groups: [u32; 3],
    reps: usize,
) -> Result<f64, String> {
    let mut enc = ctx.device().create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, bind, &[]);
        for _ in 0..reps {
            pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
        }
    }
    let t = Instant::now();
    ctx.queue().submit([enc.finish()]);
    ctx.wait_idle().map_err(|e| e.to_string())?;
    Ok(t.elapsed().as_secs_f64())
}

/// The first `floats` f32s of `buffer` (a `COPY_SRC` buffer), copied back to the host.
pub(crate) fn read_floats(
    ctx: &GpuContext,
    buffer: &wgpu::Buffer,
    floats: usize,
) -> Result<Vec<f32>, String> {
    let read = ctx.device().create_buffer(&wgpu::BufferDescriptor {
        label: Some("xtask/read"),
        size: (floats * 4) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = ctx.device().create_command_encoder(&Default::default());
    enc.copy_buffer_to_buffer(buffer, 0, &read, 0, (floats * 4) as u64);
    ctx.queue().submit([enc.finish()]);
    read.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    ctx.wait_idle().map_err(|e| e.to_string())?;
    let view = read
        .slice(..)
        .get_mapped_range()
        .map_err(|e| e.to_string())?;
    Ok(bytemuck::cast_slice(&view).to_vec())
}

pub fn run(args: &[String]) -> Result<(), String> {
    let pairs = |s: &str, sep: char| -> Result<Vec<Vec<usize>>, String> {
        s.split(',')
            .map(|b| {
                b.split(sep)
                    .map(|v| v.parse().map_err(|_| format!("bad number in {b}")))
                    .collect()
            })
            .collect()
    };
    let blocks: Vec<String> = crate::flag(args, "--blocks")
        .unwrap_or("12x1,sg1,sg2")
        .split(',')
        .map(str::to_string)
        .collect();
    let sizes = pairs(
        crate::flag(args, "--sizes").unwrap_or("1024x1024x1024,3136x96x384,3136x384x96"),
        'x',
    )?;
    let ctx = with_subgroups()?;
    println!(
        "adapter: {} (subgroups: {})",
        ctx.adapter_summary(),
        ctx.device().features().contains(wgpu::Features::SUBGROUP)
    );
    println!(
        "{:>8} {:>16} {:>10} {:>9} {:>9}",
        "block", "M x K x N", "compile s", "GFLOP/s", "rel err"
    );
    for s in &sizes {
        let &[m, k, n] = s.as_slice() else {
            return Err("sizes are MxKxN".into());
        };
        if k % 4 != 0 {
            return Err(format!("K = {k} must be a multiple of 4"));
        }
        for b in &blocks {
            let (tm, tn, sg) = match b.as_str() {
                "sg1" => (8, 1, Kind::Subgroup),
                "sg2" => (8, 2, Kind::Subgroup),
                t if (t.starts_with("ta") || t.starts_with("tb"))
                    && t[2..].split('x').all(|v| v.parse::<usize>().is_ok()) =>
                {
                    let v: Vec<usize> = t[2..].split('x').map(|x| x.parse().unwrap()).collect();
                    let &[tm, tnq] = v.as_slice() else {
                        return Err("texture blocks are taTMxTNQ or tbTMxTNQ".into());
                    };
                    let kind = if t.starts_with("ta") {
                        Kind::TextureA
                    } else {
                        Kind::TextureAB
                    };
                    (tm, tnq, kind)
                }
                t if t.starts_with("tex") && t[3..].parse::<usize>().is_ok() => {
                    (t[3..].parse().unwrap(), 4, Kind::Texture)
                }
                other => {
                    let v: Vec<usize> = other.split('x').filter_map(|x| x.parse().ok()).collect();
                    let &[tm, tn] = v.as_slice() else {
                        return Err("blocks are TMxTN, sg1, sg2 or texTM".into());
                    };
                    (tm, tn, Kind::Lanes)
                }
            };
            let (first, per, err) =
                time_block(&ctx, (tm, tn, sg), (m, k, n), Duration::from_millis(500))?;
            println!(
                "{:>8} {:>16} {:>10.2} {:>9.2} {:>9.1e}",
                b,
                format!("{m}x{k}x{n}"),
                first,
                2.0 * (m * k * n) as f64 / per / 1e9,
                err
            );
        }
        let set = crate::bench_gemm::gemm_rate(&ctx, m, k, n)?;
        println!(
            "{:>8} {:>16} {:>10} {:>9.2}",
            "gemm_cpu",
            format!("{m}x{k}x{n}"),
            "-",
            set
        );
    }
    Ok(())
}

/// Which experiment a block runs.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Kind {
    Lanes,
    Subgroup,
    Texture,
    TextureA,
    TextureAB,
}

/// The default context's adapter with `SUBGROUP` added where it has it.
fn with_subgroups() -> Result<GpuContext, String> {
    let base = GpuContext::new().map_err(|e| e.to_string())?;
    let info = base.adapter_info().cloned();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::VULKAN;
    let instance = wgpu::Instance::new(desc);
    let adapter = pollster::block_on(instance.request_adapter(&Default::default()))
        .map_err(|e| e.to_string())?;
    let features =
        adapter.features() & (wgpu::Features::SUBGROUP | GpuContext::optional_features());
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("gemm-lanes"),
        required_features: features,
        required_limits: adapter.limits(),
        ..Default::default()
    }))
    .map_err(|e| e.to_string())?;
    Ok(GpuContext::from_device(device, queue, info, None))
}
