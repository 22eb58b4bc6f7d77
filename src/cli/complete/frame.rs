//! What one frame and a batch share: a frame's files, what the output rule checks of them,
//! the depth format, and [`complete_frame`], which reads one frame, completes it and writes
//! its outputs (all or none).

use super::{CameraSpec, CompleteArgs};
use crate::cli::outputs::{Input, Output};
use crate::cli::runner::FrameRunner;
use dcirnet::io::depth::{DepthMap, DepthReadOptions};
use dcirnet::io::depth_out::{write_completed_depth, DepthOutFormat, DepthOutKind};
use dcirnet::io::frame::read_rgbd;
use dcirnet::io::pointcloud::{write_point_cloud, PlyFormat};
use dcirnet::io::preview::write_depth_preview;
use dcirnet::{Error, Result};
use std::path::{Path, PathBuf};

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

/// What [`complete_frame`] did.
#[derive(Debug)]
pub struct FrameDone {
    /// A summary line for stdout.
    pub summary: String,
    /// Warnings for stderr (a degenerate raw depth, depths a PNG could not hold), each one line
    /// naming its file.
    pub warnings: Vec<String>,
}

/// Reads one frame, completes it and writes its outputs (all or none), the depth in `format`.
pub fn complete_frame(
    runner: &mut FrameRunner,
    files: &FrameFiles,
    args: &CompleteArgs,
    format: &DepthOutFormat,
) -> Result<FrameDone> {
    let opts = DepthReadOptions {
        units_per_metre: args.depth_scale,
        ..Default::default()
    };
    let (rgb, raw) = read_rgbd(&files.rgb, &files.depth, &opts)?;
    let camera = match (&files.ply, &args.camera) {
        (Some(_), Some(c)) => Some(c.for_frame(rgb.width, rgb.height)?),
        _ => None,
    };
    let (h, w) = (raw.height as usize, raw.width as usize);
    let (depth, frame_warnings) = runner.complete(h, w, &rgb.data, &raw.metres)?;
    let completed = DepthMap::new(raw.width, raw.height, depth)?;
    let (nh, nw) = runner.net_size().unwrap_or((h, w));
    let mut summary = format!("{}: {w}x{h} completed at {nw}x{nh}", files.rgb.display());
    let inputs = [files.rgb.as_path(), files.depth.as_path()];
    let mut written: Vec<&Path> = Vec::new();
    let mut warnings: Vec<String> = frame_warnings
        .iter()
        .map(|w| format!("warning: {}: {w}", files.depth.display()))
        .collect();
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
