//! [`FrameRunner`]: one model on one GPU context, run on frames whose size may change. One
//! [`DepthCompleter`] is kept and reused while the frame size stays the same; a frame of
//! another size prepares a new one (the old one is dropped first).

use dcirnet::model::input::DepthRange;
use dcirnet::{CompleterOptions, DcirNet, DepthCompleter, GpuContext, Result};
use std::path::Path;

/// The model, its context, and the completer of the last frame size.
pub struct FrameRunner {
    ctx: GpuContext,
    net: DcirNet,
    net_size: Option<(usize, usize)>,
    depth_range: DepthRange,
    current: Option<DepthCompleter>,
    prepared: usize,
}

impl FrameRunner {
    /// Opens the weights at `weights` (checked against their configuration) and the GPU
    /// context. `net_size` is the network size (`None`: each frame's own), `depth_range` the
    /// raw depths kept valid.
    pub fn open(
        weights: &Path,
        net_size: Option<(usize, usize)>,
        depth_range: DepthRange,
    ) -> Result<Self> {
        let net = DcirNet::open(weights)?;
        for w in net.warnings() {
            warn(&format!("{}: {w}", weights.display()));
        }
        let ctx = GpuContext::new()?;
        Ok(FrameRunner {
            ctx,
            net,
            net_size,
            depth_range,
            current: None,
            prepared: 0,
        })
    }

    /// The completer for `height × width` frames: the last one when the size is the same,
    /// else a new one.
    pub fn completer(&mut self, height: usize, width: usize) -> Result<&DepthCompleter> {
        let reuse = self
            .current
            .as_ref()
            .is_some_and(|c| c.options().frame == (height, width));
        if !reuse {
            self.current = None;
            let mut options = CompleterOptions::new(height, width);
            options.net_size = self.net_size;
            options.depth_range = self.depth_range;
            let completer = DepthCompleter::new(&self.ctx, &self.net, &options)?;
            super::progress::warm_up_with_notice(&completer)?;
            self.current = Some(completer);
            self.prepared += 1;
        }
        Ok(self.current.as_ref().expect("just prepared"))
    }

    /// Completes one frame: RGB bytes `[H·W·3]` and raw depth in metres `[H·W]`; returns the
    /// completed depth at the frame size, after printing the frame's warnings on stderr.
    pub fn complete(
        &mut self,
        height: usize,
        width: usize,
        rgb: &[u8],
        depth: &[f32],
    ) -> Result<Vec<f32>> {
        let out = self.completer(height, width)?.complete(rgb, depth)?;
        for w in &out.warnings {
            warn(&w.to_string());
        }
        Ok(out.depth)
    }

    /// How many completers were prepared so far (one per change of frame size).
    pub fn prepared(&self) -> usize {
        self.prepared
    }

    /// The network size, `None` for each frame's own.
    pub fn net_size(&self) -> Option<(usize, usize)> {
        self.net_size
    }
}

/// Prints one warning line on stderr (`dcirnet: warning: ...`).
pub fn warn(message: &str) {
    eprintln!("dcirnet: warning: {}", message.replace(['\n', '\r'], " "));
}
