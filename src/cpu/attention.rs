//! Reference (shifted) window attention, done the way PyTorch does it: materialise the padded
//! grid, roll it, partition it into windows, build the mask, attend, reverse, roll back, crop.

/// `qkv` `[h·w, 3C]` with q pre-scaled; `bias` `[3C]` is the qkv of a padded (zero) token;
/// `rpb` `[169, heads]`. Returns `[h·w, C]`.
pub fn window_attention(
    qkv: &[f32],
    bias: &[f32],
    rpb: &[f32],
    heads: usize,
    h: usize,
    w: usize,
    shift: usize,
) -> Vec<f32> {
    const WS: usize = 7;
    let c3 = bias.len();
    let c = c3 / 3;
    let hd = c / heads;
    let (hp, wp) = (h.div_ceil(WS) * WS, w.div_ceil(WS) * WS);
    // Padded grid of qkv rows: real tokens, then the bias for padding.
    let padded = |r: usize, col: usize| -> &[f32] {
        if r < h && col < w {
            &qkv[(r * w + col) * c3..(r * w + col + 1) * c3]
        } else {
            bias
        }
    };
    // roll(-shift): rolled[r][c] = padded[(r + s) % hp][(c + s) % wp].
    let src = |r: usize, col: usize| ((r + shift) % hp, (col + shift) % wp);
    let label = |r: usize, n: usize| {
        if r < n - WS {
            0
        } else if r < n - shift {
            1
        } else {
            2
        }
    };
    let mut rolled_out = vec![0.0f64; hp * wp * c];
    for wr in (0..hp).step_by(WS) {
        for wc in (0..wp).step_by(WS) {
            for head in 0..heads {
                for a in 0..WS * WS {
                    let (ay, ax) = (a / WS, a % WS);
                    let (qr, qc) = src(wr + ay, wc + ax);
                    let q = &padded(qr, qc)[head * hd..(head + 1) * hd];
                    let mut logits = [0.0f64; 49];
                    for (b, logit) in logits.iter_mut().enumerate() {
                        let (by, bx) = (b / WS, b % WS);
                        let (kr, kc) = src(wr + by, wc + bx);
                        let k = &padded(kr, kc)[c + head * hd..c + (head + 1) * hd];
                        let mut s: f64 = q.iter().zip(k).map(|(&x, &y)| x as f64 * y as f64).sum();
                        s += rpb[((ay + 6 - by) * 13 + (ax + 6 - bx)) * heads + head] as f64;
                        if shift > 0 {
                            let ra = label(wr + ay, hp) * 3 + label(wc + ax, wp);
                            let rb = label(wr + by, hp) * 3 + label(wc + bx, wp);
                            if ra != rb {
                                s -= 100.0;
                            }
                        }
                        *logit = s;
                    }
                    let mx = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                    let e: Vec<f64> = logits.iter().map(|&l| (l - mx).exp()).collect();
                    let sum: f64 = e.iter().sum();
                    let out = &mut rolled_out[((wr + ay) * wp + wc + ax) * c + head * hd..][..hd];
                    for (b, &eb) in e.iter().enumerate() {
                        let (kr, kc) = src(wr + b / WS, wc + b % WS);
                        let v = &padded(kr, kc)[2 * c + head * hd..2 * c + (head + 1) * hd];
                        for d in 0..hd {
                            out[d] += eb / sum * v[d] as f64;
                        }
                    }
                }
            }
        }
    }
    // roll(+shift) back and crop: original (r, c) sits at rolled ((r - s) mod hp, (c - s) mod wp).
    let mut result = vec![0.0f32; h * w * c];
    for r in 0..h {
        for col in 0..w {
            let (rr, rc) = ((r + hp - shift) % hp, (col + wp - shift) % wp);
            for ch in 0..c {
                result[(r * w + col) * c + ch] = rolled_out[(rr * wp + rc) * c + ch] as f32;
            }
        }
    }
    result
}
