//! The whole network against a golden file of the PyTorch reference (inputs and outputs at one
//! size, written by `xtask/reference/make_goldens.py` or `parity.py`), shared by the model tests
//! (`tests/model.rs`) and `cargo xtask gpu-check`, so that both hold the engine to one tolerance.

use crate::completer::{CompleterOptions, DepthCompleter};
use crate::context::{GpuContext, KernelProfile};
use crate::error::{Error, Result};
use crate::io::layout::chw_to_hwc;
use crate::model::{DcirNet, WeightStore};
use crate::Completion;

/// The largest max |engine − reference| / max |reference| allowed for every checked output.
pub const TOLERANCE: f64 = 1e-4;

/// The outputs checked, in the order [`GoldenRun::errors`] gives them.
pub const CHECKED: [&str; 5] = ["D_ref", "D0", "alpha", "beta", "phi"];

/// A `[1, C, h, w]` tensor of a golden file as channels-last `[h·w·C]`, with C.
pub fn hwc(gold: &WeightStore, name: &str) -> Result<(Vec<f32>, usize)> {
    let (shape, data) = gold.get_any(name)?;
    if shape.len() != 4 {
        return Err(Error::Shape(format!(
            "golden tensor {name} has shape {shape:?}, not [1, C, H, W]"
        )));
    }
    Ok((chw_to_hwc(&data, shape[1]), shape[1]))
}

/// A golden file's frame as the completer takes it: RGB bytes (its [0, 1] values times 255,
/// rounded) and raw depth in metres.
pub fn frame(gold: &WeightStore) -> Result<(Vec<u8>, Vec<f32>)> {
    let (rgb, _) = hwc(gold, "rgb")?;
    let (depth, _) = hwc(gold, "depth_raw")?;
    Ok((
        rgb.iter().map(|v| (v * 255.0).round() as u8).collect(),
        depth,
    ))
}

/// One run of the network on a golden file's inputs.
pub struct GoldenRun {
    /// The golden's RGB as bytes (its [0, 1] values times 255, rounded) and raw depth in metres.
    pub rgb: Vec<u8>,
    /// The raw depth the network was given.
    pub depth: Vec<f32>,
    /// What the completer returned, with α, β and φ.
    pub completion: Completion,
    /// The completer (to run again, or to time).
    pub completer: DepthCompleter,
}

impl GoldenRun {
    /// Runs `net` at the golden's size `(h, w)` in `profile`, with every intermediate poisoned
    /// with NaN first so that an output nothing wrote cannot pass.
    pub fn new(
        ctx: &GpuContext,
        net: &DcirNet,
        gold: &WeightStore,
        profile: KernelProfile,
        (h, w): (usize, usize),
    ) -> Result<GoldenRun> {
        let mut options = CompleterOptions::at_frame_size(h, w);
        options.profile = Some(profile);
        Self::with_options(ctx, net, gold, options)
    }

    /// The same with `options` (frame and network at the golden's size, a profile, perhaps
    /// f16 storage); the debug outputs are read back whatever `options` says.
    pub fn with_options(
        ctx: &GpuContext,
        net: &DcirNet,
        gold: &WeightStore,
        mut options: CompleterOptions,
    ) -> Result<GoldenRun> {
        let (rgb, depth) = frame(gold)?;
        options.debug_outputs = true;
        let completer = DepthCompleter::new(ctx, net, &options)?;
        completer
            .graph()
            .poison(completer.context().queue(), f32::NAN);
        let completion = completer.complete(&rgb, &depth)?;
        Ok(GoldenRun {
            rgb,
            depth,
            completion,
            completer,
        })
    }

    /// The engine's output `name` (one of [`CHECKED`]).
    pub fn output(&self, name: &str) -> Option<&[f32]> {
        let c = &self.completion;
        let debug = c.debug.as_ref();
        match name {
            "D_ref" => Some(&c.depth),
            "D0" => Some(&c.coarse),
            "alpha" => debug.map(|d| d[0].as_slice()),
            "beta" => debug.map(|d| d[1].as_slice()),
            "phi" => debug.map(|d| d[2].as_slice()),
            _ => None,
        }
    }

    /// max |engine − reference| / max |reference| of every output in [`CHECKED`].
    pub fn errors(&self, gold: &WeightStore) -> Result<Vec<(&'static str, f64)>> {
        CHECKED
            .iter()
            .map(|&name| {
                let (want, _) = hwc(gold, name)?;
                let got = self
                    .output(name)
                    .ok_or_else(|| Error::Shape(format!("the completer gave no {name}")))?;
                Ok((name, crate::cpu::max_rel_error(got, &want)))
            })
            .collect()
    }
}
