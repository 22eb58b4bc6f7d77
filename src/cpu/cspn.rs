//! Reference CSPN++ refinement ops (BP-Net's form) and the per-pixel head ops, in f64
//! (docs/design.md#cspn-refinement).

use super::conv::Map;

/// Affinity normalisation of one head (`k²−1` channels): `a / (Σ|a| + 1e-6)` with the centre
/// `1 − Σ` inserted at the middle; returns the `k²`-channel kernel map.
pub fn affinity(a: &Map) -> Map {
    let n = a.c;
    let half = n / 2;
    let mut out = Vec::with_capacity(a.h * a.w * (n + 1));
    for px in a.data.chunks(n) {
        let l1: f64 = px.iter().map(|&v| (v as f64).abs()).sum::<f64>() + 1e-6;
        let v: Vec<f64> = px.iter().map(|&x| x as f64 / l1).collect();
        let centre = 1.0 - v.iter().sum::<f64>();
        out.extend(v[..half].iter().map(|&x| x as f32));
        out.push(centre as f32);
        out.extend(v[half..].iter().map(|&x| x as f32));
    }
    Map::new(a.h, a.w, n + 1, out)
}

/// `LocalConv(D, K)`: taps outside the image skipped. `state` is `[h·w]`, `kern` the k²-channel
/// kernel map.
fn local_conv(state: &[f64], kern: &Map) -> Vec<f64> {
    let k = (kern.c as f64).sqrt() as usize;
    let r = (k / 2) as isize;
    let (h, w) = (kern.h as isize, kern.w as isize);
    let mut out = vec![0.0; state.len()];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0;
            for dy in -r..=r {
                for dx in -r..=r {
                    let (yy, xx) = (y + dy, x + dx);
                    if yy < 0 || xx < 0 || yy >= h || xx >= w {
                        continue;
                    }
                    let t = ((dy + r) * k as isize + dx + r) as usize;
                    acc +=
                        kern.at(y as usize, x as usize, t) as f64 * state[(yy * w + xx) as usize];
                }
            }
            out[(y * w + x) as usize] = acc;
        }
    }
    out
}

/// `steps` propagation steps of the three kernel sizes from D0 with re-embedding of raw depth
/// (`phi`, `beta`: 3 channels; `d0`, `raw`: 1). Returns `(M, L)`.
pub fn propagate(
    kernels: [&Map; 3],
    phi: &Map,
    beta: &Map,
    d0: &[f32],
    raw: &[f32],
    steps: usize,
) -> (Vec<f32>, Vec<f32>) {
    let n = d0.len();
    let mut states: Vec<Vec<f64>> = (0..3)
        .map(|_| d0.iter().map(|&v| v as f64).collect())
        .collect();
    let mix = |states: &[Vec<f64>]| -> Vec<f32> {
        (0..n)
            .map(|p| {
                (0..3)
                    .map(|j| beta.data[p * 3 + j] as f64 * states[j][p])
                    .sum::<f64>() as f32
            })
            .collect()
    };
    let mut mid = if steps / 2 == 0 {
        Some(d0.to_vec())
    } else {
        None
    };
    for t in 1..=steps {
        for j in 0..3 {
            let lc = local_conv(&states[j], kernels[j]);
            for p in 0..n {
                let f = phi.data[p * 3 + j] as f64;
                states[j][p] = (1.0 - f) * lc[p] + f * raw[p] as f64;
            }
        }
        if t == steps / 2 {
            mid = Some(mix(&states));
        }
    }
    (mid.expect("mid"), mix(&states))
}

/// Softmax over the first `c` channels of each pixel of `x` (pixel stride `x.c`).
pub fn softmax_channels(x: &Map, c: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(x.h * x.w * c);
    for px in x.data.chunks(x.c) {
        let m = px[..c]
            .iter()
            .fold(f64::NEG_INFINITY, |m, &v| m.max(v as f64));
        let s: f64 = px[..c].iter().map(|&v| (v as f64 - m).exp()).sum();
        out.extend(px[..c].iter().map(|&v| ((v as f64 - m).exp() / s) as f32));
    }
    out
}

/// `sigmoid(x[.., :c]) · (raw > threshold)`.
pub fn sigmoid_mask(x: &Map, c: usize, raw: &[f32], threshold: f32) -> Vec<f32> {
    let mut out = Vec::with_capacity(x.h * x.w * c);
    for (px, &r) in x.data.chunks(x.c).zip(raw) {
        let valid = if r > threshold { 1.0 } else { 0.0 };
        out.extend(
            px[..c]
                .iter()
                .map(|&v| (valid / (1.0 + (-(v as f64)).exp())) as f32),
        );
    }
    out
}

/// `(α, Σ α·[d0, m, l])` with α the softmax of the first 3 channels of `logits`.
pub fn blend(logits: &Map, d0: &[f32], m: &[f32], l: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let alpha = softmax_channels(logits, 3);
    let out = (0..d0.len())
        .map(|p| {
            let a = |j: usize| alpha[p * 3 + j] as f64;
            (a(0) * d0[p] as f64 + a(1) * m[p] as f64 + a(2) * l[p] as f64) as f32
        })
        .collect();
    (alpha, out)
}
