//! Space-to-depth with zero padding: Swin's patch-merging gather and the patch-embedding layout.

use crate::error::{Error, Result};
use crate::graph::{grid, groups, Dispatch, Graph, Layout, TensorId};
use crate::shader::{Defines, KernelKey};

fn kernel() -> KernelKey {
    KernelKey::new("space_to_depth", Defines::new())
}

/// Every variant, for validation.
pub fn variants() -> Vec<KernelKey> {
    vec![kernel()]
}

/// `x` `[h·w, C]` (a grid of `h × w`) to `[ceil(h/b)·ceil(w/b), b·b·C]`, block element (dy, dx)
/// at channel offset `(dx·b + dy)·C`, positions past the grid read as zero.
pub fn space_to_depth(
    g: &mut Graph,
    x: TensorId,
    (h, w): (usize, usize),
    b: usize,
    label: &str,
) -> Result<TensorId> {
    let shape = g.shape(x).to_vec();
    let c = *shape.last().unwrap_or(&0);
    if shape.iter().product::<usize>() != h * w * c || b == 0 {
        return Err(Error::Shape(format!(
            "{label}: {shape:?} is not a {h}x{w} grid"
        )));
    }
    let (ho, wo) = (h.div_ceil(b), w.div_ceil(b));
    let out = g.tensor(label, &[ho * wo, b * b * c], Layout::Hwc);
    let total = ho * wo * b * b * c;
    let d = Dispatch::new(kernel(), grid(groups(total, 256)))
        .params_u32(&[
            h as u32,
            w as u32,
            c as u32,
            b as u32,
            ho as u32,
            wo as u32,
            total as u32,
            0,
        ])
        .read(1, x)
        .write(5, out);
    g.push(label, vec![d], 0);
    Ok(out)
}
