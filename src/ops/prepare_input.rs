//! The network's input stage: nearest resampling to the network size, RGB to [0, 1], raw depth
//! sanitised (see `shaders/prepare_input.wgsl`).

use crate::error::{Error, Result};
use crate::graph::{grid, groups, Dispatch, Graph, Layout, TensorId};
use crate::io::input::DepthRange;
use crate::shader::{Defines, KernelKey};

fn kernel() -> KernelKey {
    KernelKey::new("prepare_input", Defines::new())
}

/// Every variant, for validation.
pub fn variants() -> Vec<KernelKey> {
    vec![kernel()]
}

/// The prepared inputs at the network size.
#[derive(Clone, Copy, Debug)]
pub struct Prepared {
    /// `[H·W, 3]` in [0, 1].
    pub rgb: TensorId,
    /// `[H·W, 1]` metres, invalid = 0.
    pub depth: TensorId,
}

/// `rgb255` `[Hs·Ws, 3]` (0..255) and `depth` `[Hs·Ws]` (metres) at `src` = (Hs, Ws), resampled
/// to `dst` = (H, W).
pub fn prepare_input(
    g: &mut Graph,
    rgb255: TensorId,
    depth: TensorId,
    src: (usize, usize),
    dst: (usize, usize),
    range: DepthRange,
) -> Result<Prepared> {
    let (sh, sw) = src;
    let (h, w) = dst;
    if g.shape(rgb255).iter().product::<usize>() != sh * sw * 3
        || g.shape(depth).iter().product::<usize>() != sh * sw
    {
        return Err(Error::Shape(format!(
            "input: RGB {:?} and depth {:?} are not a {sh}x{sw} frame",
            g.shape(rgb255),
            g.shape(depth)
        )));
    }
    if h == 0 || w == 0 || sh == 0 || sw == 0 {
        return Err(Error::Shape(format!(
            "input: empty size {sh}x{sw} -> {h}x{w}"
        )));
    }
    let rgb = g.tensor("input.rgb", &[h * w, 3], Layout::Hwc);
    let dep = g.tensor("input.depth_raw", &[h * w, 1], Layout::Hwc);
    let total = h * w;
    let d = Dispatch::new(kernel(), grid(groups(total, 64)))
        .params_u32(&[sh as u32, sw as u32, h as u32, w as u32])
        .params_f32(&[range.min, range.max])
        .params_u32(&[total as u32, 0])
        .read(1, rgb255)
        .read(2, depth)
        .write(5, rgb)
        .write(6, dep);
    g.push("input", vec![d], 0);
    Ok(Prepared { rgb, depth: dep })
}
