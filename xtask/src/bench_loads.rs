//! `bench loads [--size HxW] [--vec4s Q]`: an experiment for CPU adapters (lavapipe), outside
//! the kernel set. Each invocation (one pixel) reads Q vec4s of its own, at addresses that differ
//! between invocations, and writes their weighted sum: once from a storage buffer (the path
//! every kernel of the set reads per-pixel data through) and once with `textureLoad` from an
//! rgba32float 2-D array texture of Q layers (the sampler's texel fetch). Prints the time per
//! dispatch of each and checks that both wrote the same sums.

use dcirnet::wgpu;
use dcirnet::GpuContext;
use wgpu::util::DeviceExt;

fn source(texture: bool, q: usize) -> String {
    let (binding, read) = if texture {
        (
            "@group(0) @binding(1) var src: texture_2d_array<f32>;",
            "textureLoad(src, vec2<u32>(i % p.w, i / p.w), {Q}u, 0)",
        )
    } else {
        (
            "@group(0) @binding(1) var<storage, read> src: array<vec4<f32>>;",
            "src[i * {QN}u + {Q}u]",
        )
    };
    let mut s = format!(
        "struct Params {{ w: u32, n: u32, pad0: u32, pad1: u32 }}
@group(0) @binding(0) var<uniform> p: Params;
{binding}
@group(0) @binding(2) var<storage, read_write> dst: array<vec4<f32>>;
@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {{
    let i = wid.x * 256u + lid.x;
    if (i >= p.n) {{ return; }}
    var acc = vec4<f32>(0.0);
"
    );
    for j in 0..q {
        let r = read
            .replace("{QN}", &q.to_string())
            .replace("{Q}", &j.to_string());
        s += &format!("    acc += {r} * {}.0;\n", j + 1);
    }
    s += "    dst[i] = acc;\n}\n";
    s
}

pub fn run(args: &[String]) -> Result<(), String> {
    let e = |e: dcirnet::Error| e.to_string();
    let (h, w) = crate::parse_size(crate::flag(args, "--size").unwrap_or("240x320"))?;
    let q: usize = crate::flag(args, "--vec4s")
        .unwrap_or("21")
        .parse()
        .map_err(|_| "bad --vec4s")?;
    let ctx = GpuContext::new().map_err(e)?;
    let device = ctx.device();
    println!("adapter: {}", ctx.adapter_summary());
    let n = h * w;
    // Layer-major for the texture, pixel-major for the buffer: the same values.
    let value = |px: usize, layer: usize, c: usize| ((px * 7 + layer * 13 + c) % 97) as f32 / 97.0;
    let mut pixel_major = Vec::with_capacity(n * q * 4);
    for px in 0..n {
        for layer in 0..q {
            (0..4).for_each(|c| pixel_major.push(value(px, layer, c)));
        }
    }
    let mut layer_major = Vec::with_capacity(n * q * 4);
    for layer in 0..q {
        for px in 0..n {
            (0..4).for_each(|c| layer_major.push(value(px, layer, c)));
        }
    }
    let init = |data: &[u8], usage| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("bench-loads"),
            contents: data,
            usage,
        })
    };
    let params = init(
        bytemuck::cast_slice(&[w as u32, n as u32, 0, 0]),
        wgpu::BufferUsages::UNIFORM,
    );
    let buffer = init(
        bytemuck::cast_slice(&pixel_major),
        wgpu::BufferUsages::STORAGE,
    );
    let texture = crate::bench_lanes::rgba32f_texture(&ctx, "bench-loads", &layer_major, [w, h, q])
        .create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
    let mut sums = Vec::new();
    println!("{n} pixels, {q} vec4s each");
    for texture_read in [false, true] {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("bench-loads"),
            source: wgpu::ShaderSource::Wgsl(source(texture_read, q).into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("bench-loads"),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let dst = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("bench-loads"),
            size: (n * 16) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let src = if texture_read {
            wgpu::BindingResource::TextureView(&texture)
        } else {
            buffer.as_entire_binding()
        };
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("bench-loads"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: params.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: src,
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: dst.as_entire_binding(),
                },
            ],
        });
        let groups = [n.div_ceil(256) as u32, 1, 1];
        let run = |reps| {
            crate::bench_lanes::time_dispatches(&ctx, &pipeline, &bind, groups, reps)
                .map(|s| s / reps as f64)
        };
        let first = run(1)?;
        let best = (0..5).map(|_| run(10)).collect::<Result<Vec<_>, _>>()?;
        let best = best.into_iter().fold(f64::INFINITY, f64::min);
        println!(
            "{:>8}: first dispatch {:.2} s, {:.2} ms a dispatch, {:.1} ns a vec4 load",
            if texture_read { "texture" } else { "buffer" },
            first,
            best * 1e3,
            best * 1e9 / (n * q) as f64
        );
        sums.push(crate::bench_lanes::read_floats(&ctx, &dst, n * 4)?);
    }
    let diff = sums[0]
        .iter()
        .zip(&sums[1])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    println!("largest difference between the two: {diff:e}");
    Ok(())
}
