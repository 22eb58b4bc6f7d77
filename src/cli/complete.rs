//! `dcirnet complete`: one RGB-D frame in, completed depth out (EXR), with optional preview and
//! point cloud. Every output is written atomically and never over an input.

use dcirnet::io::depth::{read_depth_with, write_depth_exr, DepthMap, DepthReadOptions};
use dcirnet::io::image::read_rgb;
use dcirnet::io::intrinsics::Intrinsics;
use dcirnet::io::pointcloud::{write_point_cloud, PlyFormat};
use dcirnet::io::preview::write_depth_preview;
use dcirnet::model::input::DepthRange;
use dcirnet::{CompleterOptions, DcirNet, DepthCompleter, Error, GpuContext, Result};
use std::path::{Path, PathBuf};

/// The bundled default model, looked up next to the working directory, then the crate.
pub const DEFAULT_WEIGHTS: &str = "assets/dcirnet-tiny.safetensors";

/// What `complete` was asked to do.
pub struct CompleteArgs<'a> {
    pub rgb: &'a Path,
    pub depth: &'a Path,
    pub output: &'a Path,
    pub weights: Option<&'a Path>,
    pub size: Option<(usize, usize)>,
    pub depth_scale: f32,
    pub depth_range: DepthRange,
    pub preview: Option<&'a Path>,
    pub ply: Option<&'a Path>,
    pub intrinsics: Option<Intrinsics>,
    pub overwrite: bool,
}

/// The weights to use: the given file, `DCIRNET_WEIGHTS`, or the bundled default.
pub fn weights_path(given: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = given {
        return Ok(p.to_path_buf());
    }
    if let Some(p) = std::env::var_os("DCIRNET_WEIGHTS") {
        return Ok(PathBuf::from(p));
    }
    for base in [
        PathBuf::from("."),
        PathBuf::from(env!("CARGO_MANIFEST_DIR")),
    ] {
        let p = base.join(DEFAULT_WEIGHTS);
        if p.exists() {
            return Ok(p);
        }
    }
    Err(Error::File {
        path: DEFAULT_WEIGHTS.into(),
        reason: "no default model is bundled yet; pass --weights FILE (a dcirnet safetensors file)"
            .into(),
    })
}

/// Runs `complete`; returns a one-line summary.
pub fn complete(args: &CompleteArgs) -> Result<String> {
    for out in [Some(args.output), args.preview, args.ply]
        .into_iter()
        .flatten()
    {
        if out.exists() && !args.overwrite {
            return Err(Error::File {
                path: out.into(),
                reason: "exists; pass --overwrite to replace it".into(),
            });
        }
    }
    let rgb = read_rgb(args.rgb)?;
    let opts = DepthReadOptions {
        units_per_metre: args.depth_scale,
        ..Default::default()
    };
    let raw = read_depth_with(args.depth, &opts)?;
    if (rgb.width, rgb.height) != (raw.width, raw.height) {
        return Err(Error::File {
            path: args.depth.into(),
            reason: format!(
                "is {}x{} but the RGB image {} is {}x{}",
                raw.width,
                raw.height,
                args.rgb.display(),
                rgb.width,
                rgb.height
            ),
        });
    }
    let net = DcirNet::open(&weights_path(args.weights)?)?;
    let ctx = GpuContext::new()?;
    let (h, w) = (raw.height as usize, raw.width as usize);
    let mut options = CompleterOptions::new(h, w);
    options.net_size = args.size;
    options.depth_range = args.depth_range;
    let completer = DepthCompleter::new(&ctx, &net, &options)?;
    let out = completer.complete(&rgb.data, &raw.metres)?;
    let completed = DepthMap::new(raw.width, raw.height, out.depth)?;
    let inputs = [args.rgb, args.depth];
    write_depth_exr(args.output, &completed, &inputs)?;
    if let Some(p) = args.preview {
        write_depth_preview(p, &raw, &completed, None, &inputs)?;
    }
    let mut summary = format!(
        "{}: {}x{} completed at {}x{}",
        args.output.display(),
        w,
        h,
        options.net_size.unwrap_or((h, w)).1,
        options.net_size.unwrap_or((h, w)).0
    );
    if let Some(p) = args.ply {
        let k = args.intrinsics.as_ref().ok_or_else(|| {
            Error::Shape("--ply needs intrinsics (--fx --fy --cx --cy or --intrinsics FILE)".into())
        })?;
        let clamped = DepthMap::new(
            completed.width,
            completed.height,
            completed.metres.iter().map(|d| d.max(0.0)).collect(),
        )?;
        let n = write_point_cloud(
            p,
            &clamped,
            k,
            Some(&rgb),
            PlyFormat::BinaryLittleEndian,
            &inputs,
        )?;
        summary += &format!(", {n} points in {}", p.display());
    }
    Ok(summary)
}
