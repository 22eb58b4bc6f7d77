//! `cargo xtask parity`: the whole engine (every stage output, fused features, F_dec, D0, φ, β, α,
//! D_ref) against the PyTorch reference in the same run, for any
//! configuration (the paper's by default) at the protocol sizes. Needs the torch environment
//! (`bash xtask/reference/setup-torch.sh`, or `DCIRNET_PYTHON` naming a Python with torch).

use dcirnet::graph::{Graph, PreparedGraph, TensorId};
use dcirnet::io::layout::chw_to_hwc;
use dcirnet::model::{DcirNet, WeightStore};
use dcirnet::GpuContext;
use std::path::{Path, PathBuf};
use std::process::Command;

pub fn python() -> PathBuf {
    std::env::var_os("DCIRNET_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(".venv-ref/bin/python"))
}

/// `parity [--config paper] [--sizes 224x224,240x320,126x224] [--out target/parity] [--reuse]`
/// (`--reuse`: compare against reference outputs already written there)
pub fn run(args: &[String]) -> Result<(), String> {
    let config = crate::flag(args, "--config").unwrap_or("paper");
    let sizes = crate::flag(args, "--sizes").unwrap_or("224x224,240x320,126x224");
    let out = PathBuf::from(crate::flag(args, "--out").unwrap_or("target/parity"));
    let have_all = sizes
        .split(',')
        .all(|s| out.join(format!("{config}_{s}.safetensors")).exists());
    if args.iter().any(|a| a == "--reuse") && have_all {
        println!("reusing the reference outputs in {}", out.display());
        return compare_all(config, sizes, &out);
    }
    let py = python();
    let status = Command::new(&py)
        .args([
            "xtask/reference/parity.py",
            "--config",
            config,
            "--sizes",
            sizes,
            "--out",
        ])
        .arg(&out)
        .env("PYTHONUNBUFFERED", "1")
        .status()
        .map_err(|e| {
            format!(
                "could not run {} ({e}); install the reference with `bash xtask/reference/setup-torch.sh`",
                py.display()
            )
        })?;
    if !status.success() {
        return Err(format!("the reference script failed ({status})"));
    }
    compare_all(config, sizes, &out)
}

fn compare_all(config: &str, sizes: &str, out: &Path) -> Result<(), String> {
    let net = DcirNet::open(&out.join(format!("{config}_weights.safetensors")))
        .map_err(|e| e.to_string())?;
    let ctx = GpuContext::new().map_err(|e| e.to_string())?;
    println!(
        "engine: {} / kernel profile {}",
        ctx.adapter_summary(),
        ctx.profile()
    );
    println!(
        "{:>9} {:>10} {:>16} {:>16}",
        "size", "tensor", "engine rel err", "torch f32 err"
    );
    for size in sizes.split(',') {
        let (h, w) = crate::parse_size(size)?;
        compare_model(
            &ctx,
            &net,
            &out.join(format!("{config}_{h}x{w}.safetensors")),
            (h, w),
        )?;
    }
    Ok(())
}

/// Runs the whole network and prints max |engine − ref| / max |ref| per named tensor.
fn compare_model(
    ctx: &GpuContext,
    net: &DcirNet,
    golden: &Path,
    (h, w): (usize, usize),
) -> Result<(), String> {
    let gold = WeightStore::open(golden).map_err(|e| e.to_string())?;
    let get = |name: &str| -> Result<Vec<f32>, String> {
        let (shape, data) = gold.get_any(name).map_err(|e| e.to_string())?;
        Ok(chw_to_hwc(&data, shape[1]))
    };
    let mut g = Graph::new(ctx.profile());
    let rgb = g.input("rgb", &[h, w, 3]);
    let dep = g.input("depth_raw", &[h, w, 1]);
    let t = net
        .build(&mut g, rgb, dep, (h, w))
        .map_err(|e| e.to_string())?;
    let mut named: Vec<(String, TensorId)> = Vec::new();
    for (i, (r, d)) in t.features.iter().enumerate() {
        named.push((format!("F_rgb_{i}"), *r));
        named.push((format!("F_dep_{i}"), *d));
    }
    for (i, p) in t.fused.iter().enumerate() {
        named.push((format!("P_{i}"), *p));
    }
    for (n, x) in [
        ("F_dec", t.f_dec),
        ("D0", t.d0),
        ("phi", t.phi),
        ("beta", t.beta),
        ("alpha", t.alpha),
        ("D_ref", t.d_ref),
    ] {
        named.push((n.to_string(), x));
    }
    let outs: Vec<TensorId> = named.iter().map(|(_, t)| *t).collect();
    outs.iter().for_each(|&x| g.mark_output(x));
    let p = PreparedGraph::new(ctx, &g, "parity").map_err(|e| e.to_string())?;
    let got = p
        .run(
            ctx,
            &[(rgb, &get("rgb")?), (dep, &get("depth_raw")?)],
            &outs,
        )
        .map_err(|e| e.to_string())?;
    for ((name, _), data) in named.iter().zip(&got) {
        let err = dcirnet::cpu::max_rel_error(data, &get(name)?);
        println!(
            "{:>9} {:>10} {:>16.2e} {:>16}",
            format!("{h}x{w}"),
            name,
            err,
            gold.metadata(&format!("f32_rel_err.{name}")).unwrap_or("-")
        );
    }
    Ok(())
}
