//! The headless renderer of the `headless_render` example, everything but argument parsing: a
//! host that owns its wgpu device, uploads an RGB-D frame as textures, records dcirnet and then
//! its own render pass into one command encoder, submits once and writes the frame to PNG.
//!
//! The image has two halves: on the left the completed depth through Turbo (the colours of
//! `dcirnet::io::preview`, over the raw depth's range, holes black); on the right the completed
//! depth as a point cloud coloured by the RGB frame, seen from the camera swung
//! [`RenderOptions::orbit_degrees`] around the cloud's centre.
//!
//! `tests/example_render.rs` includes this module, so the test runs the example's own path.

mod camera;
mod device;
mod renderer;

pub use device::{adapter, headless, request_device, Gpu};
pub use renderer::{RenderOptions, Rendered, Renderer, Scene, BACKGROUND};

use dcirnet::io::depth::DepthReadOptions;
use dcirnet::io::frame::read_rgbd;
use dcirnet::io::image::write_rgb_png;
use dcirnet::io::intrinsics::{Intrinsics, TRANSCG_RESOLUTION};
use dcirnet::{CompleterOptions, DcirNet, DepthCompleter, Error, Result};
use std::path::{Path, PathBuf};

/// What the example was asked to do.
pub struct Args {
    pub rgb: PathBuf,
    pub depth: PathBuf,
    pub weights: PathBuf,
    /// Where the intrinsics come from.
    pub camera: Camera,
    pub output: PathBuf,
    /// The image size (width, height); `None`: two frame-sized halves.
    pub size: Option<(u32, u32)>,
}

/// The intrinsics of the frame.
pub enum Camera {
    /// `fx fy cx cy` in pixels of the input frame.
    Pixels([f64; 4]),
    /// A TransCG `camIntrinsics` `.npy` (at 1280x720) or a JSON file (see `dcirnet::io::intrinsics`).
    File(PathBuf),
    /// DREDS' simulated camera at the frame's size.
    DredsSim,
}

impl Camera {
    fn at(&self, width: u32, height: u32) -> Result<Intrinsics> {
        let k = match self {
            Camera::Pixels(k) => Intrinsics::from_pixels(*k, width, height),
            Camera::File(p) => Intrinsics::read(p, TRANSCG_RESOLUTION)?.scaled_to(width, height),
            Camera::DredsSim => Intrinsics::dreds_sim(width, height),
        };
        k.validate()
            .map_err(|e| Error::Shape(format!("intrinsics: {e}")))?;
        Ok(k)
    }
}

/// A finished run: the device, the completer and the frame it rendered, and the result.
pub struct Run {
    pub gpu: Gpu,
    pub completer: DepthCompleter,
    pub scene: Scene,
    pub rendered: Rendered,
}

/// Reads the frame, creates the headless device and the completer on it, renders and writes
/// the PNG atomically (never over an input).
pub fn run(args: &Args) -> Result<Run> {
    let (rgb, raw) = read_rgbd(&args.rgb, &args.depth, &DepthReadOptions::default())?;
    let intrinsics = args.camera.at(raw.width, raw.height)?;
    let net = DcirNet::open(&args.weights)?;
    let gpu = headless()?;
    let options = CompleterOptions::new(raw.height as usize, raw.width as usize);
    let completer = DepthCompleter::from_device(
        &gpu.device,
        &gpu.queue,
        Some(gpu.adapter.clone()),
        &net,
        &options,
    )?;
    let renderer = Renderer::new(&gpu)?;
    let scene = Scene {
        rgb,
        raw,
        intrinsics,
    };
    let mut render_options = RenderOptions::for_frame(scene.raw.width, scene.raw.height);
    if let Some(size) = args.size {
        render_options.size = size;
    }
    let rendered = renderer.render(&gpu, &completer, &scene, &render_options)?;
    let inputs: [&Path; 3] = [&args.rgb, &args.depth, &args.weights];
    write_rgb_png(&args.output, &rendered.image, &inputs)?;
    Ok(Run {
        gpu,
        completer,
        scene,
        rendered,
    })
}
