//! Reference resampling: bilinear resize (PyTorch `align_corners=False`) and adaptive average
//! pooling (PyTorch bin edges), in f64.

use super::conv::Map;

/// Source index pair and weight of the upper one, for output index `dst` of a resize `inp → out`:
/// `src = max((dst + 0.5)·in/out − 0.5, 0)`, `i0 = floor(src)`, `i1 = min(i0 + 1, in − 1)`.
pub fn bilinear_taps(dst: usize, inp: usize, out: usize) -> (usize, usize, f64) {
    let src = ((dst as f64 + 0.5) * inp as f64 / out as f64 - 0.5).max(0.0);
    let i0 = (src.floor() as usize).min(inp - 1);
    let i1 = (i0 + 1).min(inp - 1);
    (i0, i1, src - i0 as f64)
}

/// Bilinear resize of `x` to `oh × ow`.
pub fn bilinear(x: &Map, oh: usize, ow: usize) -> Map {
    let mut out = vec![0.0f32; oh * ow * x.c];
    for y in 0..oh {
        let (y0, y1, ly) = bilinear_taps(y, x.h, oh);
        for xx in 0..ow {
            let (x0, x1, lx) = bilinear_taps(xx, x.w, ow);
            for c in 0..x.c {
                let v = |yy: usize, xi: usize| x.at(yy, xi, c) as f64;
                let top = (1.0 - lx) * v(y0, x0) + lx * v(y0, x1);
                let bottom = (1.0 - lx) * v(y1, x0) + lx * v(y1, x1);
                out[(y * ow + xx) * x.c + c] = ((1.0 - ly) * top + ly * bottom) as f32;
            }
        }
    }
    Map::new(oh, ow, x.c, out)
}

/// `[floor(o·in/s), ceil((o+1)·in/s))`, the input range of output bin `o` of an adaptive pool.
pub fn pool_bin(o: usize, inp: usize, s: usize) -> (usize, usize) {
    ((o * inp) / s, ((o + 1) * inp).div_ceil(s))
}

/// Adaptive average pool of `x` to `s × s`.
pub fn adaptive_avg_pool(x: &Map, sh: usize, sw: usize) -> Map {
    let mut out = vec![0.0f32; sh * sw * x.c];
    for oy in 0..sh {
        let (y0, y1) = pool_bin(oy, x.h, sh);
        for ox in 0..sw {
            let (x0, x1) = pool_bin(ox, x.w, sw);
            for c in 0..x.c {
                let mut acc = 0.0f64;
                for y in y0..y1 {
                    for xx in x0..x1 {
                        acc += x.at(y, xx, c) as f64;
                    }
                }
                out[(oy * sw + ox) * x.c + c] = (acc / ((y1 - y0) * (x1 - x0)) as f64) as f32;
            }
        }
    }
    Map::new(sh, sw, x.c, out)
}
