//! Reference input stage: nearest resampling, RGB scaling, depth sanitisation.

use crate::io::input::{sanitize_depth, DepthRange};

/// The source index of `dst` when resampling `n_in` samples to `n_out` (cv2 INTER_NEAREST).
pub fn nearest_index(dst: usize, n_in: usize, n_out: usize) -> usize {
    ((dst * n_in) / n_out).min(n_in - 1)
}

/// Returns (rgb `[H·W·3]` in [0, 1], depth `[H·W]`).
pub fn prepare_input(
    rgb255: &[f32],
    depth: &[f32],
    (sh, sw): (usize, usize),
    (h, w): (usize, usize),
    range: DepthRange,
) -> (Vec<f32>, Vec<f32>) {
    let mut rgb = Vec::with_capacity(h * w * 3);
    let mut dep = Vec::with_capacity(h * w);
    for y in 0..h {
        for x in 0..w {
            let s = nearest_index(y, sh, h) * sw + nearest_index(x, sw, w);
            rgb.extend((0..3).map(|c| rgb255[s * 3 + c] * (1.0 / 255.0)));
            dep.push(depth[s]);
        }
    }
    sanitize_depth(&mut dep, range);
    (rgb, dep)
}
