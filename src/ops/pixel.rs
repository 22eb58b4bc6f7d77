//! Per-pixel channel ops of the refinement heads: channel softmax (β), sigmoid × valid mask
//! (φ), and the final α softmax with the weighted sum of the CSPN outputs (eq. 8).

use crate::error::{Error, Result};
use crate::graph::{grid, groups, Dispatch, Graph, Layout, TensorId};
use crate::shader::{Defines, KernelKey};

/// BP-Net's threshold of valid raw depth: `valid = depth_raw > 1e-3`.
pub const VALID_THRESHOLD: f32 = 1e-3;

fn kernel(op: &str) -> KernelKey {
    let mut d = Defines::new();
    d.flag(op);
    KernelKey::new("pixel", d)
}

/// Every variant, for validation.
pub fn variants() -> Vec<KernelKey> {
    vec![kernel("SOFTMAX"), kernel("SIGMOID_MASK"), kernel("BLEND")]
}

/// (pixels, channels per pixel) of a `[H, W, C]` map, checking `c <= C`.
fn pixels(g: &Graph, x: TensorId, c: usize, label: &str) -> Result<(usize, usize, usize, usize)> {
    match *g.shape(x) {
        [h, w, stride] if c >= 1 && c <= stride => Ok((h, w, h * w, stride)),
        ref s => Err(Error::Shape(format!(
            "{label}: cannot take {c} channels of {s:?}"
        ))),
    }
}

fn params(npix: usize, c: usize, stride: usize, threshold: f32) -> Vec<u32> {
    vec![npix as u32, c as u32, stride as u32, threshold.to_bits()]
}

/// Softmax over the first `c` channels of each pixel of `x` (`[H, W, C]`, C ≥ c); returns
/// `[H, W, c]`.
pub fn softmax_channels(g: &mut Graph, x: TensorId, c: usize, label: &str) -> Result<TensorId> {
    let (h, w, n, stride) = pixels(g, x, c, label)?;
    let out = g.tensor(label, &[h, w, c], Layout::Hwc);
    let d = Dispatch::new(kernel("SOFTMAX"), grid(groups(n, 256)))
        .params_u32(&params(n, c, stride, 0.0))
        .read(1, x)
        .write(5, out);
    g.push(label, vec![d], (4 * n * c) as u64);
    Ok(out)
}

/// `sigmoid(x[.., :c]) · (raw > threshold)`; `raw` is `[H, W, 1]`. Returns `[H, W, c]`.
pub fn sigmoid_mask(
    g: &mut Graph,
    x: TensorId,
    c: usize,
    raw: TensorId,
    threshold: f32,
    label: &str,
) -> Result<TensorId> {
    let (h, w, n, stride) = pixels(g, x, c, label)?;
    if g.shape(raw) != [h, w, 1] {
        return Err(Error::Shape(format!(
            "{label}: mask {:?} does not match [{h}, {w}, 1]",
            g.shape(raw)
        )));
    }
    let out = g.tensor(label, &[h, w, c], Layout::Hwc);
    let d = Dispatch::new(kernel("SIGMOID_MASK"), grid(groups(n, 256)))
        .params_u32(&params(n, c, stride, threshold))
        .read(1, x)
        .read(2, raw)
        .write(5, out);
    g.push(label, vec![d], (4 * n * c) as u64);
    Ok(out)
}

/// `α = softmax(logits[.., :3])` and `α0·d0 + α1·m + α2·l`; `d0`, `m`, `l` are `[H, W, 1]`.
/// Returns `(α [H, W, 3], blended [H, W, 1])`.
pub fn blend(
    g: &mut Graph,
    logits: TensorId,
    [d0, m, l]: [TensorId; 3],
    label: &str,
) -> Result<(TensorId, TensorId)> {
    let (h, w, n, stride) = pixels(g, logits, 3, label)?;
    for t in [d0, m, l] {
        if g.shape(t) != [h, w, 1] {
            return Err(Error::Shape(format!(
                "{label}: '{}' {:?} does not match [{h}, {w}, 1]",
                g.info(t).name,
                g.shape(t)
            )));
        }
    }
    let alpha = g.tensor(&format!("{label}.alpha"), &[h, w, 3], Layout::Hwc);
    let out = g.tensor(label, &[h, w, 1], Layout::Hwc);
    let d = Dispatch::new(kernel("BLEND"), grid(groups(n, 256)))
        .params_u32(&params(n, 3, stride, 0.0))
        .read(1, logits)
        .read(2, d0)
        .read(3, m)
        .read(4, l)
        .write(5, alpha)
        .write(6, out);
    g.push(label, vec![d], (18 * n) as u64);
    Ok((alpha, out))
}
