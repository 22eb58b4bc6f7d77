//! Reference convolutions over channels-last maps `[h, w, c]`, with PyTorch weights
//! (`[cout, cin, kh, kw]`, cross-correlation, zero padding) and BatchNorm applied unfolded.

use crate::ops::conv::BatchNorm;
use crate::ops::gemm::Act;

/// `act` in f64.
pub fn activate(act: Act, x: f64) -> f64 {
    match act {
        Act::None => x,
        Act::Gelu => super::gelu(x),
        Act::Relu => x.max(0.0),
        Act::Silu => x / (1.0 + (-x).exp()),
    }
}

/// A channels-last feature map on the host.
#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    /// Rows.
    pub h: usize,
    /// Columns.
    pub w: usize,
    /// Channels.
    pub c: usize,
    /// `[h, w, c]` values.
    pub data: Vec<f32>,
}

impl Map {
    /// A map; panics when `data` has the wrong length (oracles are for tests).
    pub fn new(h: usize, w: usize, c: usize, data: Vec<f32>) -> Self {
        assert_eq!(data.len(), h * w * c, "map {h}x{w}x{c}");
        Map { h, w, c, data }
    }
    /// Value at (y, x, ch).
    pub fn at(&self, y: usize, x: usize, ch: usize) -> f32 {
        self.data[(y * self.w + x) * self.c + ch]
    }
}

/// A convolution layer in PyTorch form.
#[derive(Clone, Debug)]
pub struct Conv<'a> {
    /// `[cout, cin, kh, kw]`.
    pub weight: &'a [f32],
    /// `(cout, cin, kh, kw)`.
    pub shape: (usize, usize, usize, usize),
    /// `[cout]`.
    pub bias: Option<&'a [f32]>,
    /// BatchNorm after the conv (inference form).
    pub bn: Option<&'a BatchNorm>,
    /// Stride.
    pub stride: usize,
    /// Zero padding on each side.
    pub pad: usize,
    /// Activation after the BatchNorm.
    pub act: Act,
}

/// `act(bn(conv(x) + bias)) + residual`, accumulated in f64. `x` must have `cin` channels.
pub fn conv2d(x: &Map, conv: &Conv, residual: Option<&[f32]>) -> Map {
    let (cout, cin, kh, kw) = conv.shape;
    assert_eq!(x.c, cin, "conv input channels");
    let oh = (x.h + 2 * conv.pad - kh) / conv.stride + 1;
    let ow = (x.w + 2 * conv.pad - kw) / conv.stride + 1;
    let mut out = vec![0.0f32; oh * ow * cout];
    for oy in 0..oh {
        for ox in 0..ow {
            for o in 0..cout {
                let mut acc = 0.0f64;
                for ky in 0..kh {
                    let iy = (oy * conv.stride + ky) as isize - conv.pad as isize;
                    if iy < 0 || iy >= x.h as isize {
                        continue;
                    }
                    for kx in 0..kw {
                        let ix = (ox * conv.stride + kx) as isize - conv.pad as isize;
                        if ix < 0 || ix >= x.w as isize {
                            continue;
                        }
                        let base = (iy as usize * x.w + ix as usize) * cin;
                        for ci in 0..cin {
                            acc += x.data[base + ci] as f64
                                * conv.weight[((o * cin + ci) * kh + ky) * kw + kx] as f64;
                        }
                    }
                }
                if let Some(b) = conv.bias {
                    acc += b[o] as f64;
                }
                if let Some(bn) = conv.bn {
                    acc = bn.apply(o, acc);
                }
                acc = activate(conv.act, acc);
                let i = (oy * ow + ox) * cout + o;
                if let Some(r) = residual {
                    acc += r[i] as f64;
                }
                out[i] = acc as f32;
            }
        }
    }
    Map::new(oh, ow, cout, out)
}

/// Depthwise 3×3 conv (groups = channels, pad 1): `weight` is `[c, 1, 3, 3]`, then bias and `act`.
pub fn depthwise3x3(x: &Map, weight: &[f32], bias: Option<&[f32]>, act: Act) -> Map {
    let mut out = vec![0.0f32; x.data.len()];
    for y in 0..x.h {
        for xx in 0..x.w {
            for ch in 0..x.c {
                let mut acc = 0.0f64;
                for ky in 0..3 {
                    for kx in 0..3 {
                        let iy = y as isize + ky as isize - 1;
                        let ix = xx as isize + kx as isize - 1;
                        if iy < 0 || ix < 0 || iy >= x.h as isize || ix >= x.w as isize {
                            continue;
                        }
                        acc += x.at(iy as usize, ix as usize, ch) as f64
                            * weight[ch * 9 + ky * 3 + kx] as f64;
                    }
                }
                if let Some(b) = bias {
                    acc += b[ch] as f64;
                }
                out[(y * x.w + xx) * x.c + ch] = activate(act, acc) as f32;
            }
        }
    }
    Map::new(x.h, x.w, x.c, out)
}

/// Channel concatenation of maps of one size.
pub fn concat(maps: &[&Map]) -> Map {
    let (h, w) = (maps[0].h, maps[0].w);
    let c: usize = maps.iter().map(|m| m.c).sum();
    let mut data = Vec::with_capacity(h * w * c);
    for p in 0..h * w {
        for m in maps {
            assert_eq!((m.h, m.w), (h, w), "concat of maps of different sizes");
            data.extend_from_slice(&m.data[p * m.c..(p + 1) * m.c]);
        }
    }
    Map::new(h, w, c, data)
}
