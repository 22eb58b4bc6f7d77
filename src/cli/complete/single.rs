//! `dcirnet complete` on one frame's files.

use super::frame::{
    complete_frame, depth_format, frame_inputs, frame_outputs, shared_inputs, FrameFiles,
};
use super::{CompleteArgs, Outcome};
use crate::cli::default_weights::weights_path;
use crate::cli::outputs::{prepare_outputs, Mode};
use crate::cli::runner::FrameRunner;
use dcirnet::io::depth_out::DepthOutKind;
use dcirnet::{Error, Result};
use std::path::Path;

/// One frame: the output rule with every output new unless `--overwrite`; the depth format
/// from `-o`'s extension (which `--format`, when given, must match).
pub fn complete_one(args: &CompleteArgs) -> Result<Outcome> {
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
