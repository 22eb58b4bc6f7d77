//! `jit KEY...`: the driver's compile time of single kernel variants, e.g.
//! `MESA_SHADER_CACHE_DISABLE=true cargo xtask jit 'gemm_cpu[AVEC4,BIAS,CVEC4,TM=24]'`.
//! Each variant is built with the bindings naga finds in it (`KernelKey::reflect`), bound to
//! small zeroed buffers and textures with zero parameters, and dispatched on one workgroup; the wall time of that first dispatch is the
//! compile time on drivers that compile at first dispatch (lavapipe).

use dcirnet::shader::{Defines, KernelKey};
use dcirnet::GpuContext;
use std::time::Instant;

/// Parses `shader[FLAG,NAME=VALUE,...]`.
fn parse_key(s: &str) -> Result<KernelKey, String> {
    let (name, rest) = s.split_once('[').unwrap_or((s, "]"));
    let inner = rest
        .strip_suffix(']')
        .ok_or_else(|| format!("'{s}': missing ']'"))?;
    let mut d = Defines::new();
    for part in inner.split(',').filter(|p| !p.is_empty()) {
        match part.split_once('=') {
            Some((k, v)) => {
                d.set(
                    k,
                    v.parse()
                        .map_err(|_| format!("'{s}': bad value in {part}"))?,
                );
            }
            None => {
                d.flag(part);
            }
        }
    }
    let shader = dcirnet::shader::shader_names()
        .into_iter()
        .find(|n| *n == name)
        .ok_or_else(|| format!("no shader named '{name}'"))?;
    Ok(KernelKey::new(shader, d))
}

pub fn run(args: &[String]) -> Result<(), String> {
    let ctx = GpuContext::new().map_err(|e| e.to_string())?;
    let device = ctx.device();
    println!("adapter: {}", ctx.adapter_summary());
    for arg in args {
        let key = parse_key(arg)?;
        let sig = key.reflect()?.bindings;
        let t = Instant::now();
        let pipeline = ctx
            .pipelines()
            .get(device, &key, &sig)
            .map_err(|e| e.to_string())?;
        let create = t.elapsed().as_secs_f64();
        let t = Instant::now();
        dcirnet::context::dispatch_once(device, ctx.queue(), &pipeline, &sig, &[])?;
        println!(
            "{key}: create {create:.2} s, first dispatch {:.2} s, WGSL {} lines",
            t.elapsed().as_secs_f64(),
            key.wgsl()?.lines().count()
        );
    }
    Ok(())
}
