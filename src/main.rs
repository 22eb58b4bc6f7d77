//! The `dcirnet` command line.

use clap::{Parser, Subcommand};
use dcirnet::io::compare::{compare_files, write_heatmap};
use dcirnet::io::DepthReadOptions;
use dcirnet::{context, GpuContext};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod cli;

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
    /// Completes one RGB-D frame: writes the completed depth as EXR (one float32 channel `Z`,
    /// metres), optionally a preview PNG and a PLY point cloud.
    #[command(after_help = EXIT_CODES)]
    Complete {
        /// RGB image (PNG or JPEG, 8-bit).
        #[arg(long, value_name = "RGB")]
        rgb: PathBuf,
        /// Raw depth: 16-bit PNG (see --depth-scale), EXR (float metres) or .npy.
        #[arg(long, value_name = "DEPTH")]
        depth: PathBuf,
        /// Output EXR.
        #[arg(short = 'o', long = "output", value_name = "OUT.exr")]
        output: PathBuf,
        /// Model weights (dcirnet safetensors); default: $DCIRNET_WEIGHTS or the bundled model.
        #[arg(long, value_name = "W")]
        weights: Option<PathBuf>,
        /// Run the network at H W (the result is resized back to the input's size).
        #[arg(long, num_args = 2, value_names = ["H", "W"])]
        size: Option<Vec<usize>>,
        /// Units per metre of 16-bit PNG depth: 1000 (RealSense D4xx, TransCG), 4000 (L515).
        #[arg(long, default_value_t = 1000.0, value_name = "UNITS")]
        depth_scale: f32,
        /// Raw depths outside [MIN, MAX] metres count as missing (TransCG: 0.3 1.5).
        #[arg(long, num_args = 2, value_names = ["MIN", "MAX"])]
        depth_range: Option<Vec<f32>>,
        /// Colour-mapped raw and completed depth side by side.
        #[arg(long, value_name = "PNG")]
        preview: Option<PathBuf>,
        /// Point cloud of the completed depth (needs intrinsics).
        #[arg(long, value_name = "PLY")]
        ply: Option<PathBuf>,
        /// Intrinsics as `fx fy cx cy` in pixels of the input image.
        #[arg(long, num_args = 4, value_names = ["FX", "FY", "CX", "CY"])]
        camera: Option<Vec<f64>>,
        /// Intrinsics from a TransCG camIntrinsics .npy (1280x720) or a JSON file.
        #[arg(long, value_name = "FILE")]
        intrinsics: Option<PathBuf>,
        /// Replace existing outputs.
        #[arg(long)]
        overwrite: bool,
    },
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

#[allow(clippy::too_many_arguments)]
fn run_complete(
    rgb: &Path,
    depth: &Path,
    output: &Path,
    weights: Option<&Path>,
    size: Option<&[usize]>,
    depth_scale: f32,
    depth_range: Option<&[f32]>,
    preview: Option<&Path>,
    ply: Option<&Path>,
    camera: Option<&[f64]>,
    intrinsics: Option<&Path>,
    overwrite: bool,
) -> dcirnet::Result<String> {
    let range = match depth_range {
        Some(&[min, max]) => dcirnet::model::input::DepthRange { min, max },
        _ => dcirnet::model::input::DepthRange::ANY,
    };
    let image = dcirnet::io::image::read_rgb(rgb)?;
    let k = match (camera, intrinsics) {
        (Some(&[fx, fy, cx, cy]), _) => Some(dcirnet::io::intrinsics::Intrinsics {
            fx,
            fy,
            cx,
            cy,
            width: image.width,
            height: image.height,
        }),
        (_, Some(p)) if p.extension().is_some_and(|e| e == "npy") => {
            let (w, h) = dcirnet::io::intrinsics::TRANSCG_RESOLUTION;
            Some(
                dcirnet::io::intrinsics::Intrinsics::read_npy(p, w, h)?
                    .scaled_to(image.width, image.height),
            )
        }
        (_, Some(p)) => Some(
            dcirnet::io::intrinsics::Intrinsics::read_json(p)?.scaled_to(image.width, image.height),
        ),
        _ => None,
    };
    cli::complete::complete(&cli::complete::CompleteArgs {
        rgb,
        depth,
        output,
        weights,
        size: size.map(|s| (s[0], s[1])),
        depth_scale,
        depth_range: range,
        preview,
        ply,
        intrinsics: k,
        overwrite,
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Info => info().map(|()| ExitCode::SUCCESS),
        Command::Complete {
            rgb,
            depth,
            output,
            weights,
            size,
            depth_scale,
            depth_range,
            preview,
            ply,
            camera,
            intrinsics,
            overwrite,
        } => run_complete(
            rgb,
            depth,
            output,
            weights.as_deref(),
            size.as_deref(),
            *depth_scale,
            depth_range.as_deref(),
            preview.as_deref(),
            ply.as_deref(),
            camera.as_deref(),
            intrinsics.as_deref(),
            *overwrite,
        )
        .map(|line| {
            println!("{line}");
            ExitCode::SUCCESS
        }),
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
