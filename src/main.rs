//! The `dcirnet` command line.

use clap::{Parser, Subcommand};
use dcirnet::io::compare::{compare_files, write_heatmap};
use dcirnet::io::DepthReadOptions;
use dcirnet::{context, GpuContext};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

const EXIT_CODES: &str = "Exit codes:
  0  success (compare: every pixel within the tolerance)
  1  compare: some pixel over the tolerance
  2  error: unreadable or invalid input, mismatched sizes, bad arguments, or a failed write
     (one line on stderr naming the file; no partial output is left)";

#[derive(Parser)]
#[command(
    name = "dcirnet",
    version,
    about = "DCIRNet depth completion on any GPU (wgpu)",
    after_help = EXIT_CODES
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Lists the adapters, the chosen one, its kernel profile, features and limits.
    Info,
    /// Compares two depth maps (EXR, 16-bit PNG or .npy): max and mean absolute error, pixels
    /// over the tolerance, PSNR.
    #[command(after_help = EXIT_CODES)]
    Compare {
        /// The reference depth map.
        a: PathBuf,
        /// The depth map compared against it (same size).
        b: PathBuf,
        /// Tolerance on the absolute error, metres.
        #[arg(long, default_value_t = 1e-3, value_name = "METRES")]
        tol: f64,
        /// Write a colour-mapped |A − B| heatmap PNG here (mismatched validity in white).
        #[arg(long, value_name = "PNG")]
        heatmap: Option<PathBuf>,
        /// Units per metre of integer depth (16-bit PNG, uint16 .npy): 1000 for RealSense
        /// D4xx/TransCG D435, 4000 for an L515.
        #[arg(long, default_value_t = 1000.0, value_name = "UNITS")]
        depth_scale: f32,
    },
}

fn info() -> dcirnet::Result<()> {
    let opts = dcirnet::ContextOptions::from_env()?;
    println!("adapters:");
    for a in context::enumerate_adapters(opts.backends) {
        println!(
            "  {} ({:?}, {:?}, driver {} {})",
            a.name, a.backend, a.device_type, a.driver, a.driver_info
        );
    }
    let ctx = GpuContext::with_options(&opts)?;
    println!("chosen: {}", ctx.adapter_summary());
    println!("kernel profile: {}", ctx.profile());
    println!("features: {:?}", ctx.device().features());
    let l = ctx.device().limits();
    println!("limits:");
    println!(
        "  max_storage_buffer_binding_size: {}",
        l.max_storage_buffer_binding_size
    );
    println!("  max_buffer_size: {}", l.max_buffer_size);
    println!(
        "  max_compute_workgroup_storage_size: {}",
        l.max_compute_workgroup_storage_size
    );
    println!(
        "  max_compute_invocations_per_workgroup: {}",
        l.max_compute_invocations_per_workgroup
    );
    println!(
        "  max_compute_workgroups_per_dimension: {}",
        l.max_compute_workgroups_per_dimension
    );
    println!(
        "  max_storage_buffers_per_shader_stage: {}",
        l.max_storage_buffers_per_shader_stage
    );
    println!(
        "  min_storage_buffer_offset_alignment: {}",
        l.min_storage_buffer_offset_alignment
    );
    Ok(())
}

/// `dcirnet compare`: prints the figures; `Ok(true)` when within the tolerance.
fn compare(
    a: &Path,
    b: &Path,
    tol: f64,
    heatmap: Option<&Path>,
    depth_scale: f32,
) -> dcirnet::Result<bool> {
    if !(tol.is_finite() && tol >= 0.0) {
        return Err(dcirnet::Error::Shape(format!(
            "--tol must be a finite number of metres ≥ 0, got {tol}"
        )));
    }
    let opts = DepthReadOptions {
        units_per_metre: depth_scale,
        ..Default::default()
    };
    let c = compare_files(a, b, &opts, tol)?;
    if let Some(h) = heatmap {
        write_heatmap(h, &c, &[a, b])?;
    }
    println!("{} vs {}", a.display(), b.display());
    println!("{c}");
    if let Some(h) = heatmap {
        println!("heatmap: {}", h.display());
    }
    Ok(c.within_tolerance())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Info => info().map(|()| ExitCode::SUCCESS),
        Command::Compare {
            a,
            b,
            tol,
            heatmap,
            depth_scale,
        } => compare(a, b, *tol, heatmap.as_deref(), *depth_scale)
            .map(|ok| ExitCode::from(if ok { 0 } else { 1 })),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            // One line, whatever the underlying library's message looks like.
            let msg = e.to_string().replace(['\n', '\r'], " ");
            eprintln!("dcirnet: {msg}");
            ExitCode::from(2)
        }
    }
}
