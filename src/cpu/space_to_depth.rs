//! Reference space-to-depth with zero padding.

/// `x` `[h·w, c]` to `[ceil(h/b)·ceil(w/b), b·b·c]`, block element (dy, dx) at `(dx·b + dy)·c`.
pub fn space_to_depth(x: &[f32], h: usize, w: usize, c: usize, b: usize) -> Vec<f32> {
    let (ho, wo) = (h.div_ceil(b), w.div_ceil(b));
    let mut out = vec![0.0f32; ho * wo * b * b * c];
    for oy in 0..ho {
        for ox in 0..wo {
            for dx in 0..b {
                for dy in 0..b {
                    let (y, xx) = (oy * b + dy, ox * b + dx);
                    if y < h && xx < w {
                        let dst = ((oy * wo + ox) * b * b + dx * b + dy) * c;
                        out[dst..dst + c]
                            .copy_from_slice(&x[(y * w + xx) * c..(y * w + xx + 1) * c]);
                    }
                }
            }
        }
    }
    out
}
