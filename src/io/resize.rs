//! CPU resizes of the pre- and post-processing (docs/design.md#numerical-conventions).
//!
//! - [`resize_nearest`]: `src = min(floor(dst·in/out), in−1)` in exact integer arithmetic, the
//!   index cv2's `INTER_NEAREST` (what TransCG and imgaug use) computes. PyTorch's `'nearest'`
//!   computes the same product with a float32 scale and differs at some sizes (at
//!   720→224, output row 154 reads row 494 in PyTorch, 495 here); at the protocol sizes
//!   (224→126, 720×1280→240×320, →126×224, 360×640→224²) all three agree, which the tests
//!   check index by index.
//! - [`resize_bilinear`]: `F.interpolate(mode='bilinear', align_corners=False)`, used to bring a
//!   prediction made at the network's size back to the input's resolution. Not for raw depth:
//!   it blends holes (0) into their neighbours; raw depth and masks are resized with nearest.
//!
//! ```
//! use dcirnet::io::resize::{nearest_indices, resize_nearest};
//!
//! // DREDS' metric resample keeps 126 of 224 columns: 0, 1, 3, 5, 7, 8, ...
//! assert_eq!(nearest_indices(224, 126)[..6], [0, 1, 3, 5, 7, 8]);
//! // A 2×4 single-channel map to 2×2 keeps columns 0 and 2.
//! let m = [1, 2, 3, 4, 5, 6, 7, 8];
//! assert_eq!(resize_nearest(&m, 4, 2, 1, 2, 2), [1, 3, 5, 7]);
//! ```

/// The source index of output index `dst` when resizing `input` samples to `output` with
/// nearest neighbour: `min(floor(dst·input/output), input−1)`, computed exactly.
pub fn nearest_index(dst: usize, input: usize, output: usize) -> usize {
    debug_assert!(input > 0 && output > 0);
    let s = (dst as u128 * input as u128 / output as u128) as usize;
    s.min(input - 1)
}

/// [`nearest_index`] for every output index.
pub fn nearest_indices(input: usize, output: usize) -> Vec<usize> {
    (0..output)
        .map(|d| nearest_index(d, input, output))
        .collect()
}

/// Nearest-neighbour resize of an interleaved row-major image with `channels` values per pixel
/// (`w·h·channels` elements) to `out_w × out_h`. Any element type: depth (`f32`), masks
/// (`bool`, `u8`), RGB bytes (`channels = 3`).
///
/// # Panics
/// When `data.len() != w·h·channels` or a size is 0 (a programming error; the file readers
/// validate sizes before this is reached).
pub fn resize_nearest<T: Copy>(
    data: &[T],
    w: usize,
    h: usize,
    channels: usize,
    out_w: usize,
    out_h: usize,
) -> Vec<T> {
    assert!(
        w > 0 && h > 0 && channels > 0 && out_w > 0 && out_h > 0,
        "empty resize"
    );
    assert_eq!(
        data.len(),
        w * h * channels,
        "resize_nearest: data does not match {w}×{h}×{channels}"
    );
    let xs = nearest_indices(w, out_w);
    let ys = nearest_indices(h, out_h);
    let mut out = Vec::with_capacity(out_w * out_h * channels);
    for &sy in &ys {
        let row = &data[sy * w * channels..(sy + 1) * w * channels];
        for &sx in &xs {
            out.extend_from_slice(&row[sx * channels..(sx + 1) * channels]);
        }
    }
    out
}

/// Bilinear resize with half-pixel centres (`align_corners=False`) of a single-channel
/// row-major `w×h` map to `out_w × out_h`, computed as PyTorch's CPU kernel does for float32:
/// `src = max((dst+0.5)·(in/out) − 0.5, 0)` with a float32 scale, `i0 = floor(src)`,
/// `i1 = min(i0+1, in−1)`, `λ = src − i0`, and
/// `(1−λy)·((1−λx)·v00 + λx·v01) + λy·((1−λx)·v10 + λx·v11)` in float32.
///
/// # Panics
/// When `data.len() != w·h` or a size is 0.
pub fn resize_bilinear(data: &[f32], w: usize, h: usize, out_w: usize, out_h: usize) -> Vec<f32> {
    assert!(w > 0 && h > 0 && out_w > 0 && out_h > 0, "empty resize");
    assert_eq!(
        data.len(),
        w * h,
        "resize_bilinear: data does not match {w}×{h}"
    );
    let xs = bilinear_taps(w, out_w);
    let ys = bilinear_taps(h, out_h);
    let mut out = Vec::with_capacity(out_w * out_h);
    for &(y0, y1, ly) in &ys {
        let (r0, r1) = (&data[y0 * w..(y0 + 1) * w], &data[y1 * w..(y1 + 1) * w]);
        for &(x0, x1, lx) in &xs {
            let top = (1.0 - lx) * r0[x0] + lx * r0[x1];
            let bottom = (1.0 - lx) * r1[x0] + lx * r1[x1];
            out.push((1.0 - ly) * top + ly * bottom);
        }
    }
    out
}

/// `(i0, i1, λ)` of every output index of an `input → output` bilinear resize (align_corners
/// False), in float32 as PyTorch computes them.
pub fn bilinear_taps(input: usize, output: usize) -> Vec<(usize, usize, f32)> {
    let scale = input as f32 / output as f32;
    (0..output)
        .map(|d| {
            let src = (scale * (d as f32 + 0.5) - 0.5).max(0.0);
            let i0 = (src as usize).min(input - 1);
            let i1 = (i0 + 1).min(input - 1);
            let l = (src - i0 as f32).clamp(0.0, 1.0);
            (i0, i1, l)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// PyTorch's `nearest` source index: float32 scale, float32 product, floor.
    fn torch_nearest(dst: usize, input: usize, output: usize) -> usize {
        let scale = input as f32 / output as f32;
        ((dst as f32 * scale).floor() as usize).min(input - 1)
    }

    /// cv2 `INTER_NEAREST` (`resizeNN`): `ifx = 1/(out/in)` in double, `floor(dst·ifx)`.
    fn cv2_nearest(dst: usize, input: usize, output: usize) -> usize {
        let ifx = 1.0 / (output as f64 / input as f64);
        ((dst as f64 * ifx).floor() as usize).min(input - 1)
    }

    /// The (input, output) lengths of one axis at every protocol size.
    const PROTOCOL_AXES: [(usize, usize); 9] = [
        (224, 126),  // DREDS metric resample: columns of the 224×224 prediction
        (720, 240),  // TransCG 720×1280 → 240×320, rows
        (1280, 320), // ... columns
        (360, 126),  // DREDS native 360×640 → 126×224, rows
        (640, 224),  // ... columns
        (720, 126),  // 720×1280 → 126×224 (real DREDS-STD frames), rows
        (1280, 224), // ... columns
        (360, 224),  // DREDS 360×640 → 224×224, rows
        (640, 224),  // ... columns (repeated on purpose: both axes of 224²)
    ];

    #[test]
    fn protocol_sizes_agree_with_torch_and_cv2() {
        for (input, output) in PROTOCOL_AXES {
            let ours = nearest_indices(input, output);
            for (d, &s) in ours.iter().enumerate() {
                assert_eq!(
                    s,
                    torch_nearest(d, input, output),
                    "{input}->{output} at {d}"
                );
                assert_eq!(s, cv2_nearest(d, input, output), "{input}->{output} at {d}");
                // And the defining inequality: s·out ≤ d·in < (s+1)·out.
                assert!(s * output <= d * input && d * input < (s + 1) * output);
            }
        }
    }

    #[test]
    fn protocol_indices_by_hand() {
        // 224 → 126: floor(j·224/126) = floor(j·16/9).
        let c = nearest_indices(224, 126);
        assert_eq!(c[..10], [0, 1, 3, 5, 7, 8, 10, 12, 14, 16]);
        assert_eq!(c[63], 112); // 63·16/9 = 112 exactly
        assert_eq!(c[125], 222); // 2000/9 = 222.2
                                 // 720×1280 → 240×320: every 3rd row, every 4th column.
        assert_eq!(
            nearest_indices(720, 240),
            (0..240).map(|i| 3 * i).collect::<Vec<_>>()
        );
        assert_eq!(
            nearest_indices(1280, 320),
            (0..320).map(|i| 4 * i).collect::<Vec<_>>()
        );
        // 360 → 126: floor(i·20/7); 640 → 224: floor(j·20/7).
        let r = nearest_indices(360, 126);
        assert_eq!(r[..8], [0, 2, 5, 8, 11, 14, 17, 20]);
        assert_eq!(r[125], 357);
        assert_eq!(nearest_indices(640, 224)[223], 637);
        // 360 → 224: floor(i·45/28).
        let r = nearest_indices(360, 224);
        assert_eq!(r[..6], [0, 1, 3, 4, 6, 8]);
        assert_eq!(r[223], 358);
    }

    #[test]
    fn e4_torch_differs_at_720_to_224() {
        // 154·720/224 = 495 exactly; PyTorch's float32 product lands just below.
        assert_eq!(nearest_index(154, 720, 224), 495);
        assert_eq!(torch_nearest(154, 720, 224), 494);
        assert_eq!(cv2_nearest(154, 720, 224), 495);
    }

    #[test]
    fn nearest_multichannel_and_upsampling() {
        // 2×1 RGB → 4×1: pixels 0,0,1,1.
        let rgb = [1u8, 2, 3, 4, 5, 6];
        assert_eq!(
            resize_nearest(&rgb, 2, 1, 3, 4, 1),
            [1, 2, 3, 1, 2, 3, 4, 5, 6, 4, 5, 6]
        );
        // 3×3 → 2×2: floor(d·3/2) = 0, 1.
        let m: Vec<u32> = (0..9).collect();
        assert_eq!(resize_nearest(&m, 3, 3, 1, 2, 2), [0, 1, 3, 4]);
        // Identity.
        assert_eq!(resize_nearest(&m, 3, 3, 1, 3, 3), m);
    }

    #[test]
    fn bilinear_by_hand() {
        // 1-D 2 → 4 (one row): scale 0.5, src = 0.5·(d+0.5) − 0.5 = -0.25→0, 0.25, 0.75, 1.25.
        // d=0: v0; d=1: 0.75·v0 + 0.25·v1; d=2: 0.25·v0 + 0.75·v1; d=3: i0=1, i1=1 → v1.
        let out = resize_bilinear(&[0.0, 4.0], 2, 1, 4, 1);
        assert_eq!(out, [0.0, 1.0, 3.0, 4.0]);
        // 2×2 → 1×1: src = 1·0.5 − 0.5... scale 2: src = 2·0.5 − 0.5 = 0.5 → mean of all four.
        assert_eq!(resize_bilinear(&[1.0, 2.0, 3.0, 4.0], 2, 2, 1, 1), [2.5]);
        // Identity size is exact.
        let m: Vec<f32> = (0..12).map(|v| v as f32 * 0.1).collect();
        assert_eq!(resize_bilinear(&m, 4, 3, 4, 3), m);
        // 224 → 240 taps: first output clamps to 0, last tap pair saturates at 223.
        let t = bilinear_taps(224, 240);
        assert_eq!((t[0].0, t[0].1, t[0].2), (0, 1, 0.0));
        assert_eq!((t[239].0, t[239].1), (223, 223));
    }
}
