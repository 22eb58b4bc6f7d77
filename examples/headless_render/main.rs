//! A headless wgpu renderer that embeds dcirnet: it owns its device (created with dcirnet's
//! required features and limits), uploads an RGB-D frame as textures, records the depth
//! completion and then its own render pass into one command encoder, and writes the frame to PNG:
//! the completed depth as a colour map (left) and as a point cloud coloured by the RGB image,
//! seen from 30° to the side (right).
//!
//! ```sh
//! cargo run --release --example headless_render -- \
//!     --rgb rgb.png --depth depth.png --weights model.safetensors \
//!     [--intrinsics FILE | --camera FX FY CX CY] [--size W H] -o frame.png
//! ```
//!
//! Without intrinsics it uses DREDS' simulated camera at the frame's size.

// `tests/example_render.rs` uses what `main` leaves unused.
#[allow(dead_code, unused_imports)]
mod render;

use clap::Parser;
use render::{Args, Camera};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(about = "Completes an RGB-D frame inside a headless wgpu renderer and renders it to PNG")]
struct Cli {
    /// RGB image (PNG or JPEG, 8-bit).
    #[arg(long, value_name = "RGB")]
    rgb: PathBuf,
    /// Raw depth: 16-bit PNG (1000 units per metre), EXR (float metres) or .npy.
    #[arg(long, value_name = "DEPTH")]
    depth: PathBuf,
    /// Model weights (dcirnet safetensors): a renderer ships its own model.
    #[arg(long, value_name = "W")]
    weights: PathBuf,
    /// Intrinsics from a TransCG camIntrinsics .npy (1280x720) or a JSON file.
    #[arg(long, value_name = "FILE", conflicts_with = "camera")]
    intrinsics: Option<PathBuf>,
    /// Intrinsics as `fx fy cx cy` in pixels of the input image.
    #[arg(long, num_args = 4, value_names = ["FX", "FY", "CX", "CY"], allow_negative_numbers = true)]
    camera: Option<Vec<f64>>,
    /// Size of the rendered image (default: twice the frame's width, the frame's height).
    #[arg(long, num_args = 2, value_names = ["W", "H"])]
    size: Option<Vec<u32>>,
    /// The PNG to write.
    #[arg(short = 'o', long = "output", value_name = "PNG")]
    output: PathBuf,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let camera = match (cli.camera.as_deref(), cli.intrinsics) {
        (Some(&[fx, fy, cx, cy]), _) => Camera::Pixels([fx, fy, cx, cy]),
        (_, Some(p)) => Camera::File(p),
        _ => Camera::DredsSim,
    };
    let args = Args {
        rgb: cli.rgb,
        depth: cli.depth,
        weights: cli.weights,
        camera,
        output: cli.output,
        size: cli.size.map(|s| (s[0], s[1])),
    };
    match render::run(&args) {
        Ok(run) => {
            let (w, h) = run.rendered.image.size();
            println!(
                "{}: {w}x{h}, depth completed on {}",
                args.output.display(),
                run.gpu.adapter.name
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
