//! `dcirnet complete`: RGB-D frames in, completed depth out (EXR, 16-bit PNG or .npy by the
//! output's extension, [`dcirnet::io::depth_out`]), with optional previews and point clouds.
//! `--rgb` and `--depth` name one frame's files, or both name directories or glob patterns for
//! a batch ([`crate::cli::batch`]). Every output path is checked by one rule before any work
//! ([`crate::cli::outputs`]), written atomically and never over an input; when one of a frame's
//! outputs cannot be written, the outputs already written for that frame are removed, so a
//! failed frame leaves nothing behind.

use crate::cli::outputs::{prepare_outputs, Input, Mode, Output};
use crate::cli::runner::FrameRunner;
use dcirnet::io::depth::{read_depth_with, DepthMap, DepthReadOptions};
use dcirnet::io::depth_out::{write_completed_depth, DepthOutFormat, DepthOutKind};
use dcirnet::io::image::read_rgb;
use dcirnet::io::intrinsics::{Intrinsics, TRANSCG_RESOLUTION};
use dcirnet::io::pointcloud::{write_point_cloud, PlyFormat};
use dcirnet::io::preview::write_depth_preview;
use dcirnet::model::default_weights::weights_path;
use dcirnet::model::input::DepthRange;
use dcirnet::{Error, Result};
use std::path::{Path, PathBuf};

/// Where a frame's camera comes from.
#[derive(Clone, Debug)]
pub enum CameraSpec {
    /// `--camera FX FY CX CY`, in pixels of each input frame.
    PerFrame([f64; 4]),
    /// `--intrinsics FILE`: a TransCG `.npy` (at 1280×720) or JSON file, scaled to each frame.
    File {
        /// The file (an input no output may replace).
        path: PathBuf,
        /// What it holds.
        intrinsics: Intrinsics,
    },
}

impl CameraSpec {
    /// From the command line's `--camera` values or `--intrinsics` file (`None` when neither).
    pub fn from_args(camera: Option<&[f64]>, file: Option<&Path>) -> Result<Option<Self>> {
        Ok(match (camera, file) {
            (Some(&[fx, fy, cx, cy]), _) => Some(CameraSpec::PerFrame([fx, fy, cx, cy])),
            (Some(v), _) => {
                return Err(Error::argument(
                    "--camera",
                    format!("takes 4 values (FX FY CX CY), got {}", v.len()),
                ))
            }
            (None, Some(p)) => Some(CameraSpec::File {
                path: p.to_path_buf(),
                intrinsics: Intrinsics::read(p, TRANSCG_RESOLUTION)?,
            }),
            (None, None) => None,
        })
    }

    /// The intrinsics of a `width × height` frame.
    pub fn for_frame(&self, width: u32, height: u32) -> Result<Intrinsics> {
        let k = match self {
            CameraSpec::PerFrame(k) => Intrinsics::from_pixels(*k, width, height),
            CameraSpec::File { intrinsics, .. } => intrinsics.scaled_to(width, height),
        };
        k.validate().map_err(|e| Error::argument("--camera", e))?;
        Ok(k)
    }
}

/// `--format`: the depth format of a batch's outputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    /// OpenEXR, one float32 channel (metres).
    Exr,
    /// 16-bit PNG, `--depth-scale` units per metre (millimetres by default).
    Png,
    /// NumPy float32 metres.
    Npy,
}

impl From<FormatArg> for DepthOutKind {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Exr => DepthOutKind::Exr,
            FormatArg::Png => DepthOutKind::Png,
            FormatArg::Npy => DepthOutKind::Npy,
        }
    }
}

/// `--exr-channel`: the name of the EXR output's one channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExrChannelArg {
    /// `Y`: what OpenCV reads (and writes) as a one-channel image; the default.
    #[value(name = "Y")]
    Y,
    /// `Z`: OpenEXR's depth channel, for tools that look for it (OpenCV reads it as zeros).
    #[value(name = "Z")]
    Z,
}

impl ExrChannelArg {
    /// The channel name.
    pub fn name(self) -> &'static str {
        match self {
            ExrChannelArg::Y => "Y",
            ExrChannelArg::Z => "Z",
        }
    }
}

/// What `complete` was asked to do.
pub struct CompleteArgs<'a> {
    /// An RGB image, or a directory or glob of them.
    pub rgb: &'a Path,
    /// A raw depth map, or a directory or glob of them.
    pub depth: &'a Path,
    /// The completed depth (its extension names the format), or the output directory of a
    /// batch.
    pub output: &'a Path,
    /// `--format`: the depth format of a batch's outputs (default EXR); for one frame it must
    /// match `output`'s extension.
    pub format: Option<DepthOutKind>,
    /// `--exr-channel`: the EXR output's channel name (default `Y`).
    pub exr_channel: Option<&'a str>,
    /// `--weights`.
    pub weights: Option<&'a Path>,
    /// `--size H W`: the network size.
    pub size: Option<(usize, usize)>,
    /// Units per metre of integer depth, read (16-bit PNG, uint16 .npy) and written (PNG).
    pub depth_scale: f32,
    /// Raw depths outside this range are missing.
    pub depth_range: DepthRange,
    /// A preview PNG (a directory in a batch).
    pub preview: Option<&'a Path>,
    /// A PLY point cloud (a directory in a batch).
    pub ply: Option<&'a Path>,
    /// The camera, for `--ply`.
    pub camera: Option<CameraSpec>,
    /// Replace existing outputs.
    pub overwrite: bool,
    /// `--shard K/N`: this worker's part of a batch.
    pub shard: Option<crate::cli::shard::Shard>,
}

/// What a `complete` run did: a summary for stdout and how many frames failed.
#[derive(Debug)]
pub struct Outcome {
    /// One or more lines for stdout.
    pub summary: String,
    /// Frames that failed (a batch reports each on stderr and goes on).
    pub failed: usize,
}

/// One frame's files: inputs, and the outputs to write (`None` for those not wanted).
#[derive(Clone, Debug)]
pub struct FrameFiles {
    /// The RGB image.
    pub rgb: PathBuf,
    /// The raw depth.
    pub depth: PathBuf,
    /// The completed depth.
    pub output: Option<PathBuf>,
    /// The preview PNG.
    pub preview: Option<PathBuf>,
    /// The point cloud.
    pub ply: Option<PathBuf>,
}

impl FrameFiles {
    /// The outputs this frame writes.
    pub fn outputs(&self) -> impl Iterator<Item = &PathBuf> {
        [&self.output, &self.preview, &self.ply]
            .into_iter()
            .flatten()
    }
}

/// Checks what can be checked before any work: `--ply` has a camera, the depth range, depth
/// scale and network size make sense.
pub fn check_args(args: &CompleteArgs) -> Result<()> {
    if args.ply.is_some() && args.camera.is_none() {
        return Err(Error::argument(
            "--ply",
            "needs intrinsics (--camera FX FY CX CY or --intrinsics FILE)",
        ));
    }
    let r = args.depth_range;
    if !(r.min.is_finite() && r.max.is_finite() && r.min >= 0.0 && r.min <= r.max) {
        return Err(Error::argument(
            "--depth-range",
            format!(
                "must be 0 ≤ MIN ≤ MAX (finite metres), got {} {}",
                r.min, r.max
            ),
        ));
    }
    if let Some(size) = args.size {
        crate::cli::check_size(size)?;
    }
    if !(args.depth_scale.is_finite() && args.depth_scale > 0.0) {
        return Err(Error::argument(
            "--depth-scale",
            format!(
                "must be a positive number of units per metre, got {}",
                args.depth_scale
            ),
        ));
    }
    Ok(())
}

/// The depth format of outputs of `kind`, with `--exr-channel` and `--depth-scale` applied.
pub fn depth_format(args: &CompleteArgs, kind: DepthOutKind) -> Result<DepthOutFormat> {
    match (args.exr_channel, kind) {
        (Some(channel), DepthOutKind::Exr) => Ok(DepthOutFormat::Exr {
            channel: channel.to_string(),
        }),
        (Some(_), other) => Err(Error::argument(
            "--exr-channel",
            format!(
                "applies to EXR output, but the depth output is .{}",
                other.extension()
            ),
        )),
        (None, kind) => Ok(DepthOutFormat::of_kind(kind, args.depth_scale)),
    }
}

/// The files every frame reads besides its RGB and depth: the weights and the intrinsics file.
pub fn shared_inputs<'a>(args: &'a CompleteArgs, weights: &'a Path) -> Vec<Input<'a>> {
    let mut inputs = vec![Input {
        what: "the weights",
        path: weights,
    }];
    if let Some(CameraSpec::File { path, .. }) = &args.camera {
        inputs.push(Input {
            what: "the intrinsics file",
            path,
        });
    }
    inputs
}

/// The outputs of `files` as the output rule sees them, `-o` allowed the extensions `depth`.
pub fn frame_outputs<'a>(files: &'a FrameFiles, depth: &'a [&'a str]) -> Vec<Output<'a>> {
    let mut outputs = Vec::new();
    if let Some(p) = &files.output {
        outputs.push(Output {
            flag: "-o",
            path: p,
            extensions: depth,
        });
    }
    if let Some(p) = &files.preview {
        outputs.push(Output {
            flag: "--preview",
            path: p,
            extensions: &["png"],
        });
    }
    if let Some(p) = &files.ply {
        outputs.push(Output {
            flag: "--ply",
            path: p,
            extensions: &["ply"],
        });
    }
    outputs
}

/// The RGB and depth inputs of `files`.
pub fn frame_inputs(files: &FrameFiles) -> [Input<'_>; 2] {
    [
        Input {
            what: "the RGB input",
            path: &files.rgb,
        },
        Input {
            what: "the depth input",
            path: &files.depth,
        },
    ]
}

/// Runs `complete`: one frame, or a batch when `--rgb` and `--depth` are directories or globs.
pub fn complete(args: &CompleteArgs) -> Result<Outcome> {
    check_args(args)?;
    let (rgb_batch, depth_batch) = (
        crate::cli::pairing::is_batch_input(args.rgb),
        crate::cli::pairing::is_batch_input(args.depth),
    );
    match (rgb_batch, depth_batch) {
        (false, false) if args.shard.is_some() => Err(Error::argument(
            "--shard",
            "splits a batch; --rgb and --depth name one frame's files",
        )),
        (false, false) => complete_one(args),
        (true, true) => crate::cli::batch::complete_batch(args),
        (true, false) => Err(Error::file(
            args.depth,
            "is one file but --rgb is a directory or glob; give both as files, or both as directories or globs",
        )),
        (false, true) => Err(Error::file(
            args.rgb,
            "is one file but --depth is a directory or glob; give both as files, or both as directories or globs",
        )),
    }
}

/// One frame: the output rule with every output new unless `--overwrite`; the depth format
/// from `-o`'s extension (which `--format`, when given, must match).
fn complete_one(args: &CompleteArgs) -> Result<Outcome> {
    let files = FrameFiles {
        rgb: args.rgb.to_path_buf(),
        depth: args.depth.to_path_buf(),
        output: Some(args.output.to_path_buf()),
        preview: args.preview.map(Path::to_path_buf),
        ply: args.ply.map(Path::to_path_buf),
    };
    let all_depth = DepthOutKind::ALL.map(DepthOutKind::extension);
    let asked = args.format.map(|k| [k.extension()]);
    let depth_exts: &[&str] = match &asked {
        Some(one) => one,
        None => &all_depth,
    };
    let weights = weights_path(args.weights)?;
    let mut inputs = frame_inputs(&files).to_vec();
    inputs.extend(shared_inputs(args, &weights));
    prepare_outputs(
        &inputs,
        &frame_outputs(&files, depth_exts),
        Mode::OneFrame {
            overwrite: args.overwrite,
        },
    )?;
    let kind = DepthOutKind::from_path(args.output)
        .ok_or_else(|| Error::file(args.output, "-o must end in .exr, .png or .npy"))?;
    let format = depth_format(args, kind)?;
    let mut runner = FrameRunner::open(&weights, args.size, args.depth_range)?;
    let done = complete_frame(&mut runner, &files, args, &format)?;
    for w in &done.warnings {
        eprintln!("dcirnet: {w}");
    }
    Ok(Outcome {
        summary: done.summary,
        failed: 0,
    })
}

/// What [`complete_frame`] did.
#[derive(Debug)]
pub struct FrameDone {
    /// A summary line for stdout.
    pub summary: String,
    /// Warnings for stderr (depths a PNG could not hold), each one line naming its file.
    pub warnings: Vec<String>,
}

/// Reads one frame, completes it and writes its outputs (all or none), the depth in `format`.
pub fn complete_frame(
    runner: &mut FrameRunner,
    files: &FrameFiles,
    args: &CompleteArgs,
    format: &DepthOutFormat,
) -> Result<FrameDone> {
    let rgb = read_rgb(&files.rgb)?;
    let opts = DepthReadOptions {
        units_per_metre: args.depth_scale,
        ..Default::default()
    };
    let raw = read_depth_with(&files.depth, &opts)?;
    if rgb.size() != raw.size() {
        return Err(Error::file(
            &files.depth,
            format!(
                "is {}x{} but the RGB image {} is {}x{}",
                raw.width,
                raw.height,
                files.rgb.display(),
                rgb.width,
                rgb.height
            ),
        ));
    }
    let camera = match (&files.ply, &args.camera) {
        (Some(_), Some(c)) => Some(c.for_frame(rgb.width, rgb.height)?),
        _ => None,
    };
    let (h, w) = (raw.height as usize, raw.width as usize);
    let depth = runner.complete(h, w, &rgb.data, &raw.metres)?;
    let completed = DepthMap::new(raw.width, raw.height, depth)?;
    let (nh, nw) = runner.net_size().unwrap_or((h, w));
    let mut summary = format!("{}: {w}x{h} completed at {nw}x{nh}", files.rgb.display());
    let inputs = [files.rgb.as_path(), files.depth.as_path()];
    let mut written: Vec<&Path> = Vec::new();
    let mut warnings = Vec::new();
    let result = (|| -> Result<()> {
        if let Some(p) = &files.output {
            let notes = write_completed_depth(p, &completed, format, &inputs)?;
            warnings.extend(notes.warning(p));
            written.push(p);
            summary += &format!(" -> {}", p.display());
        }
        if let Some(p) = &files.preview {
            write_depth_preview(p, &raw, &completed, None, &inputs)?;
            written.push(p);
            summary += &format!(", preview {}", p.display());
        }
        if let (Some(p), Some(k)) = (&files.ply, &camera) {
            // Point clouds use the completed depth clamped at 0 (docs/design.md#camera-conventions).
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
            written.push(p);
            summary += &format!(", {n} points in {}", p.display());
        }
        Ok(())
    })();
    if let Err(e) = result {
        for p in &written {
            let _ = std::fs::remove_file(p);
        }
        return Err(e);
    }
    Ok(FrameDone { summary, warnings })
}
