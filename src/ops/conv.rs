//! Convolutions over channels-last maps `[H, W, C]` as implicit GEMMs: the GEMM kernels of
//! [`super::gemm`] with their A operand read through the `IM2COL` hook (and, in the GPU profile,
//! `RESAMPLE`, a bilinear resize inside the A-read), so that the bias, activation and residual epilogue are
//! shared with Linear layers.
//!
//! Weights are re-laid out once at load from PyTorch's `[Cout, Cin, kh, kw]` to B = `[kh·kw·Cin',
//! ldb]` with row `(ky·kw + kx)·Cin' + ci` (Cin' = Cin with each input's channels padded as
//! asked), BatchNorm folded in: `W' = W·γ/√(σ²+ε)`, `b' = (b−μ)·γ/√(σ²+ε) + β`.
//!
//! A conv may read several inputs whose channels are concatenated ([`conv2d_cat`]): it runs one
//! dispatch per input, each adding its share to the output (`accum`), the last with the
//! epilogue. Inputs of another spatial size than the conv's grid are resampled bilinearly
//! (`F.interpolate(..., align_corners=False)` of that input): in the A-read where the profile's
//! GEMM [fuses it](gemm::fuses_resample), else by a resize of that input's channels first. The
//! concatenation of resized maps is never materialised.

use super::gemm::{self, AMode, Act, GemmParams, Variant, B_ALIGN};
use super::resize;
use crate::context::KernelProfile;
use crate::error::{Error, Result};
use crate::graph::{Graph, Layout, TensorId};
use std::sync::Arc;

/// PyTorch's BatchNorm2d epsilon.
pub const BN_EPS: f32 = 1e-5;

/// A BatchNorm2d in inference form (running statistics).
#[derive(Clone, Debug)]
pub struct BatchNorm {
    /// `weight` (γ).
    pub gamma: Vec<f32>,
    /// `bias` (β).
    pub beta: Vec<f32>,
    /// `running_mean` (μ).
    pub mean: Vec<f32>,
    /// `running_var` (σ²).
    pub var: Vec<f32>,
    /// ε.
    pub eps: f32,
}

impl BatchNorm {
    /// A BatchNorm with PyTorch's default epsilon.
    pub fn new(gamma: Vec<f32>, beta: Vec<f32>, mean: Vec<f32>, var: Vec<f32>) -> Self {
        BatchNorm {
            gamma,
            beta,
            mean,
            var,
            eps: BN_EPS,
        }
    }

    /// Channels.
    pub fn len(&self) -> usize {
        self.gamma.len()
    }

    /// Whether it has no channels.
    pub fn is_empty(&self) -> bool {
        self.gamma.is_empty()
    }

    /// Per channel `(a, b)` with `bn(x) = a·x + b`, in f64.
    pub fn scale_shift(&self) -> (Vec<f64>, Vec<f64>) {
        let a: Vec<f64> = (0..self.len())
            .map(|c| self.gamma[c] as f64 / (self.var[c] as f64 + self.eps as f64).sqrt())
            .collect();
        let b = (0..self.len())
            .map(|c| self.beta[c] as f64 - self.mean[c] as f64 * a[c])
            .collect();
        (a, b)
    }

    /// `bn(x)` for channel `c`, in f64 (for the CPU oracles).
    pub fn apply(&self, c: usize, x: f64) -> f64 {
        let a = self.gamma[c] as f64 / (self.var[c] as f64 + self.eps as f64).sqrt();
        (x - self.mean[c] as f64) * a + self.beta[c] as f64
    }

    fn check(&self, name: &str, c: usize) -> Result<()> {
        for (what, v) in [
            ("weight", &self.gamma),
            ("bias", &self.beta),
            ("running_mean", &self.mean),
            ("running_var", &self.var),
        ] {
            if v.len() != c {
                return Err(Error::Tensor {
                    name: format!("{name}.bn.{what}"),
                    reason: format!("has {} values, the conv has {c} output channels", v.len()),
                });
            }
        }
        Ok(())
    }
}

/// A convolution's parameters on the host, in PyTorch layout, before packing.
#[derive(Clone, Debug)]
pub struct ConvParams {
    /// Output channels.
    pub cout: usize,
    /// Input channels.
    pub cin: usize,
    /// Kernel rows.
    pub kh: usize,
    /// Kernel columns.
    pub kw: usize,
    /// `[cout, cin, kh, kw]`.
    pub weight: Vec<f32>,
    /// `[cout]`.
    pub bias: Option<Vec<f32>>,
}

impl ConvParams {
    /// Checks the shapes: `shape` is PyTorch's `[cout, cin, kh, kw]`.
    pub fn new(
        name: &str,
        shape: &[usize],
        weight: Vec<f32>,
        bias: Option<Vec<f32>>,
    ) -> Result<Self> {
        let &[cout, cin, kh, kw] = shape else {
            return Err(Error::Tensor {
                name: format!("{name}.weight"),
                reason: format!("has shape {shape:?}, expected [cout, cin, kh, kw]"),
            });
        };
        if weight.len() != cout * cin * kh * kw || cout * cin * kh * kw == 0 {
            return Err(Error::Tensor {
                name: format!("{name}.weight"),
                reason: format!("has {} values for shape {shape:?}", weight.len()),
            });
        }
        if let Some(b) = &bias {
            if b.len() != cout {
                return Err(Error::Tensor {
                    name: format!("{name}.bias"),
                    reason: format!("has {} values, expected {cout}", b.len()),
                });
            }
        }
        Ok(ConvParams {
            cout,
            cin,
            kh,
            kw,
            weight,
            bias,
        })
    }

    /// Applies `y ↦ scale·y + shift` per output channel to the layer (in f64): folds an affine
    /// map that follows the conv (an inference BatchNorm) into its weight and bias.
    pub fn affine(mut self, scale: &[f64], shift: &[f64]) -> Self {
        let per_out = self.cin * self.kh * self.kw;
        for (ws, &s) in self.weight.chunks_mut(per_out).zip(scale) {
            for w in ws {
                *w = (*w as f64 * s) as f32;
            }
        }
        let bias = (0..self.cout)
            .map(|o| {
                let b = self.bias.as_ref().map_or(0.0, |b| b[o] as f64);
                (b * scale[o] + shift[o]) as f32
            })
            .collect();
        self.bias = Some(bias);
        self
    }

    /// Folds a following BatchNorm into the layer.
    pub fn fold_bn(self, name: &str, bn: &BatchNorm) -> Result<Self> {
        bn.check(name, self.cout)?;
        let (a, b) = bn.scale_shift();
        Ok(self.affine(&a, &b))
    }
}

/// The input channels of one input of a conv: `cin` real channels, read as `padded` (≥ cin;
/// the weight rows of the padding are zero, the input tensor has `padded` channels there).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Segment {
    /// Channels of the PyTorch weight.
    pub cin: usize,
    /// Channels read from the input.
    pub padded: usize,
}

/// A conv's weights packed for the implicit-GEMM kernels.
#[derive(Clone, Debug)]
pub struct ConvWeight {
    /// `[kh·kw·b_tap, ldb]`, row-major, zero-padded columns.
    pub w: TensorId,
    /// `[cout]`.
    pub bias: Option<TensorId>,
    /// Output channels of the layer.
    pub cout: usize,
    /// Channels of the output tensor: `cout` rounded up to the alignment asked for at packing;
    /// the extra channels are zero (their weights and bias are).
    pub n: usize,
    /// Kernel rows.
    pub kh: usize,
    /// Kernel columns.
    pub kw: usize,
    /// The inputs, in concatenation order.
    pub segments: Vec<Segment>,
    /// B rows per tap: the padded channels of all segments.
    pub b_tap: usize,
}

impl ConvWeight {
    /// Real input channels.
    pub fn cin(&self) -> usize {
        self.segments.iter().map(|s| s.cin).sum()
    }
}

/// Packs a PyTorch conv weight `[Cout, Cin, kh, kw]` (with optional bias and a BatchNorm to
/// fold) for one input of `Cin` channels.
pub fn conv_weight(
    g: &mut Graph,
    name: &str,
    shape: &[usize],
    weight: &[f32],
    bias: Option<&[f32]>,
    bn: Option<&BatchNorm>,
) -> Result<ConvWeight> {
    let mut p = ConvParams::new(name, shape, weight.to_vec(), bias.map(<[f32]>::to_vec))?;
    if let Some(bn) = bn {
        p = p.fold_bn(name, bn)?;
    }
    let seg = [Segment {
        cin: p.cin,
        padded: p.cin,
    }];
    conv_weight_from(g, name, &p, &seg, 1)
}

/// Packs `p` for inputs of the given segments (their `cin` must add up to `p.cin`), with the
/// output channels padded with zero channels to a multiple of `out_align` (4 keeps narrow convs
/// on the kernels' vec4 store path).
pub fn conv_weight_from(
    g: &mut Graph,
    name: &str,
    p: &ConvParams,
    segments: &[Segment],
    out_align: usize,
) -> Result<ConvWeight> {
    let w = Arc::new(pack_conv(name, p, segments, out_align)?);
    let bias = pack_bias(p, out_align).map(Arc::new);
    conv_weight_packed(g, name, p.shape(), segments, out_align, w, bias)
}

impl ConvParams {
    /// `[cout, cin, kh, kw]`.
    pub fn shape(&self) -> [usize; 4] {
        [self.cout, self.cin, self.kh, self.kw]
    }
}

fn check_segments(name: &str, cin: usize, segments: &[Segment]) -> Result<usize> {
    let total: usize = segments.iter().map(|s| s.cin).sum();
    if total != cin || segments.iter().any(|s| s.padded < s.cin || s.cin == 0) {
        return Err(Error::Shape(format!(
            "{name}: input segments {segments:?} do not cover the weight's {cin} input channels"
        )));
    }
    Ok(segments.iter().map(|s| s.padded).sum())
}

fn padded_out(cout: usize, out_align: usize) -> usize {
    cout.div_ceil(out_align.max(1)) * out_align.max(1)
}

/// B of the implicit GEMM: `[kh·kw·b_tap, ldb]` with row `tap·b_tap + (padded offset of the
/// segment) + ci`, zero rows for padded input channels and zero columns past `cout`.
pub fn pack_conv(
    name: &str,
    p: &ConvParams,
    segments: &[Segment],
    out_align: usize,
) -> Result<Vec<f32>> {
    let b_tap = check_segments(name, p.cin, segments)?;
    let ntaps = p.kh * p.kw;
    let ldb = padded_out(p.cout, out_align).div_ceil(B_ALIGN) * B_ALIGN;
    let mut packed = vec![0.0f32; ntaps * b_tap * ldb];
    let (mut real, mut row) = (0, 0);
    for s in segments {
        for ci in 0..s.cin {
            for tap in 0..ntaps {
                let r = tap * b_tap + row + ci;
                for o in 0..p.cout {
                    packed[r * ldb + o] = p.weight[(o * p.cin + real + ci) * ntaps + tap];
                }
            }
        }
        real += s.cin;
        row += s.padded;
    }
    Ok(packed)
}

/// The bias padded with zeros to the packed output channels.
pub fn pack_bias(p: &ConvParams, out_align: usize) -> Option<Vec<f32>> {
    p.bias.as_ref().map(|b| {
        let mut b = b.clone();
        b.resize(padded_out(p.cout, out_align), 0.0);
        b
    })
}

/// A conv weight from [`pack_conv`] / [`pack_bias`] output (shared, not copied: weights packed
/// once per store serve every graph). `shape` is the PyTorch `[cout, cin, kh, kw]`.
pub fn conv_weight_packed(
    g: &mut Graph,
    name: &str,
    shape: [usize; 4],
    segments: &[Segment],
    out_align: usize,
    w: Arc<Vec<f32>>,
    bias: Option<Arc<Vec<f32>>>,
) -> Result<ConvWeight> {
    let [cout, cin, kh, kw] = shape;
    let b_tap = check_segments(name, cin, segments)?;
    let n = padded_out(cout, out_align);
    let ldb = n.div_ceil(B_ALIGN) * B_ALIGN;
    let w = g.weight_shared(
        &format!("{name}.weight"),
        &[kh * kw * b_tap, ldb],
        Layout::Packed,
        w,
    )?;
    gemm::store_b(g, w)?;
    let bias = match bias {
        Some(b) => Some(g.weight_shared(&format!("{name}.bias"), &[n], Layout::RowMajor, b)?),
        None => None,
    };
    Ok(ConvWeight {
        w,
        bias,
        cout,
        n,
        kh,
        kw,
        segments: segments.to_vec(),
        b_tap,
    })
}

/// Stride, padding and epilogue of a convolution.
#[derive(Clone, Copy, Debug)]
pub struct ConvSpec {
    /// Stride (both axes).
    pub stride: usize,
    /// Zero padding on each side (both axes).
    pub pad: usize,
    /// Activation after the (folded) bias.
    pub act: Act,
    /// `[oh, ow, cout]` tensor added last.
    pub residual: Option<TensorId>,
}

impl ConvSpec {
    /// Stride 1, "same" padding `k / 2` for an odd kernel `k`, activation `act`.
    pub fn same(k: usize, act: Act) -> Self {
        ConvSpec {
            stride: 1,
            pad: k / 2,
            act,
            residual: None,
        }
    }
}

/// One input of [`conv2d_cat`]: a tensor `[h, w, C]`, or `count` of its channels from `offset`.
#[derive(Clone, Copy, Debug)]
pub struct ConvInput {
    /// The map.
    pub tensor: TensorId,
    /// `(offset, count)` of the channels read; `None` for all.
    pub channels: Option<(usize, usize)>,
}

impl From<TensorId> for ConvInput {
    fn from(tensor: TensorId) -> Self {
        ConvInput {
            tensor,
            channels: None,
        }
    }
}

/// `act(conv(x) + bias) + residual` for `x` of shape `[H, W, Cin]`; returns `[oh, ow, n]`
/// (`n` = Cout unless the weight pads its outputs).
pub fn conv2d(
    g: &mut Graph,
    x: TensorId,
    w: &ConvWeight,
    spec: ConvSpec,
    label: &str,
) -> Result<TensorId> {
    conv2d_cat(g, &[x.into()], None, w, spec, label)
}

/// A conv over the channel concatenation of `inputs` on the grid `grid` (default: the first
/// input's size). Inputs of another size are resized to the grid (bilinear,
/// `align_corners=False`), inside the A-read where the profile [fuses it](gemm::fuses_resample).
/// One dispatch per input.
pub fn conv2d_cat(
    g: &mut Graph,
    inputs: &[ConvInput],
    grid: Option<(usize, usize)>,
    w: &ConvWeight,
    spec: ConvSpec,
    label: &str,
) -> Result<TensorId> {
    if inputs.len() != w.segments.len() || inputs.is_empty() {
        return Err(Error::Shape(format!(
            "{label}: {} inputs for a weight packed for {}",
            inputs.len(),
            w.segments.len()
        )));
    }
    let mut geo = Vec::with_capacity(inputs.len());
    for (inp, seg) in inputs.iter().zip(&w.segments) {
        let (h, wd, c) = g.hwc(inp.tensor, label)?;
        let (off, count) = inp.channels.unwrap_or((0, c));
        if off + count > c || count != seg.padded {
            return Err(Error::Shape(format!(
                "{label}: input '{}' gives channels {off}..{} of {c}, the weight expects {}",
                g.info(inp.tensor).name,
                off + count,
                seg.padded
            )));
        }
        geo.push((h, wd, c, off, count));
    }
    let (gh, gw) = grid.unwrap_or((geo[0].0, geo[0].1));
    if spec.stride == 0
        || gh + 2 * spec.pad < w.kh
        || gw + 2 * spec.pad < w.kw
        || gh == 0
        || gw == 0
    {
        return Err(Error::Shape(format!(
            "{label}: a {}x{} conv with stride {} and pad {} does not fit a {gh}x{gw} input",
            w.kh, w.kw, spec.stride, spec.pad
        )));
    }
    let oh = (gh + 2 * spec.pad - w.kh) / spec.stride + 1;
    let ow = (gw + 2 * spec.pad - w.kw) / spec.stride + 1;
    let (m, n) = (oh * ow, w.n);
    if let Some(r) = spec.residual {
        if g.shape(r) != [oh, ow, n] {
            return Err(Error::Shape(format!(
                "{label}: residual {:?} does not match output [{oh}, {ow}, {n}]",
                g.shape(r)
            )));
        }
    }
    let out = g.tensor(label, &[oh, ow, n], Layout::Hwc);
    let profile = g.profile();
    let ldb = g.shape(w.w)[1];
    // The epilogue goes on the last dispatch: make that one a direct (not resampled) input when
    // there is one, so that its pipeline is the one plain convs use.
    let mut order: Vec<usize> = (0..inputs.len()).collect();
    if let Some(d) = order.iter().position(|&i| (geo[i].0, geo[i].1) == (gh, gw)) {
        let i = order.remove(d);
        order.push(i);
    }
    let b_offs: Vec<usize> = w
        .segments
        .iter()
        .scan(0, |acc, s| {
            let o = *acc;
            *acc += s.padded;
            Some(o)
        })
        .collect();
    let mut dispatches = Vec::with_capacity(inputs.len());
    for (pos, &i) in order.iter().enumerate() {
        let (mut h, mut wd, mut c, mut off, count) = geo[i];
        let mut x = inputs[i].tensor;
        if g.info(x).in_texture()
            && (profile != KernelProfile::Cpu
                || (h, wd) != (gh, gw)
                || off % 4 != 0
                || count % 4 != 0)
        {
            return Err(Error::Shape(format!(
                "{label}: input '{}' is held in a texture, which only the CPU profile's GEMM reads, \
                 on the conv's own grid and in channel quads",
                g.info(x).name
            )));
        }
        if (h, wd) != (gh, gw) && !gemm::fuses_resample(profile) {
            let name = format!("{label}.resize{i}");
            x = resize::resize_channels(g, x, (off, count), (gh, gw), None, &name)?;
            (h, wd, c, off) = (gh, gw, count, 0);
        }
        let last = pos + 1 == order.len();
        let resample = (h, wd) != (gh, gw);
        let a = if resample {
            AMode::Resample
        } else {
            AMode::Im2col
        };
        let avec4 = count % 4 == 0 && c % 4 == 0 && off % 4 == 0;
        let variant = Variant {
            c3: w.cout == 3 && n == 4,
            ..Variant::reading(a, avec4, n % 4 == 0)
        };
        let (bias, residual) = if last {
            (w.bias, spec.residual)
        } else {
            (None, None)
        };
        let act = if last { spec.act } else { Act::None };
        let params = GemmParams {
            in_h: gh as u32,
            in_w: gw as u32,
            out_w: ow as u32,
            kw: w.kw as u32,
            ntaps: (w.kh * w.kw) as u32,
            stride: spec.stride as u32,
            pad: spec.pad as u32,
            b_tap: w.b_tap as u32,
            x_stride: c as u32,
            x_off: off as u32,
            accum: (pos > 0) as u32,
            src_h: h as u32,
            src_w: wd as u32,
            scale_y: h as f32 / gh as f32,
            scale_x: wd as f32 / gw as f32,
            b_off: b_offs[i] as u32,
            ..GemmParams::new(m, n, count, ldb)
        }
        .with_epilogue(bias.is_some(), act, residual.is_some());
        let ops = gemm::Operands {
            a: x,
            b: w.w,
            bias,
            residual,
            c: out,
        };
        let part = format!("{label}.input{i}");
        dispatches.extend(gemm::dispatches(g, variant, params, ops, &part));
    }
    let flops = 2 * (m * w.cout * w.kh * w.kw * w.cin()) as u64;
    g.push(label, dispatches, flops);
    Ok(out)
}
