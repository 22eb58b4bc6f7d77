// The GEMM epilogue, applied to each output before it is stored: bias, an activation (exact
// GELU, ReLU or SiLU), then a residual add (out = act(a·b + bias) + residual). Which of these a
// dispatch applies is in its parameters (`p.bias`, `p.act`, `p.residual`), not in the variant,
// so that one compiled GEMM body serves every epilogue: on drivers that compile each pipeline at
// first use (lavapipe: tens of seconds per unrolled GEMM body) that is the difference between a
// handful of heavy pipelines and one per epilogue. The bias and residual bindings are always
// declared; a dispatch without them binds another read-only tensor there, never read. With CVEC4
// the residual is read as vec4 (n a multiple of 4).
// When `p.accum` is set the kernel adds the value already in C before the epilogue (a conv over
// several inputs runs one dispatch per input, the last one with the epilogue).
//
// Bindings shared by every GEMM kernel: 0 params, 1 A, 2 B, 3 bias, 4 residual, 5 C; this snippet
// declares the parameters, the bias and the residual, snippet `operands` A and B, and each
// kernel C in its own element type (the split-K sum, which has no B, reads its partial sums at 1).
#import gelu

struct GemmParams {
    m: u32,
    n: u32,
    // Plain GEMM: the depth K. Convolutions (IM2COL): channels of this input per tap.
    k: u32,
    // Row stride of B in floats (a multiple of 16: weights are padded at load).
    ldb: u32,
    // Convolution geometry (IM2COL). Row r of C is output pixel (r / out_w, r % out_w); the A
    // value of (pixel, tap, ci) is input pixel (oy·stride − pad + ky, ox·stride − pad + kx) of the
    // conv's in_h × in_w grid, channel ci, zero outside the grid.
    in_h: u32,
    in_w: u32,
    out_w: u32,
    kw: u32,
    ntaps: u32,
    stride: u32,
    pad: u32,
    // B row of (tap, ci) is tap·b_tap + b_off + ci (b_tap: the weight's input channels per tap).
    b_tap: u32,
    // The input tensor: pixel stride and channel offset, in floats (multiples of 4 with AVEC4).
    x_stride: u32,
    x_off: u32,
    // Non-zero: add the value already in C (see above).
    accum: u32,
    // RESAMPLE: the input is src_h × src_w, read through a bilinear resize (align_corners=False)
    // to in_h × in_w; scale = src / in, as PyTorch computes it in f32.
    src_h: u32,
    src_w: u32,
    scale_y: f32,
    scale_x: f32,
    b_off: u32,
    // CPU profile: 16-column blocks of C per workgroup row (4, 2 or 1).
    col_blocks: u32,
    // The epilogue: add the bias (non-zero), the activation (ACT_* below), add the residual
    // (non-zero).
    bias: u32,
    act: u32,
    residual: u32,
    // Split-K (GPU profile): non-zero, workgroup z of the grid multiplies BK-deep slices
    // z·split_slices .. (z + 1)·split_slices of K and stores its raw sums into part z of C
    // (`splits` parts of m·n, summed by `gemm_split_k`, which applies the epilogue).
    split_slices: u32,
    splits: u32,
    _pad0: u32,
    _pad1: u32,
}

const ACT_NONE: u32 = 0u;
const ACT_GELU: u32 = 1u;
const ACT_RELU: u32 = 2u;
const ACT_SILU: u32 = 3u;

@group(0) @binding(0) var<uniform> p: GemmParams;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
#ifdef CVEC4
@group(0) @binding(4) var<storage, read> residual: array<vec4<f32>>;
#else
@group(0) @binding(4) var<storage, read> residual: array<f32>;
#endif

// Whether this dispatch applies anything after the product.
fn has_epilogue() -> bool {
    return p.bias != 0u || p.act != ACT_NONE || p.residual != 0u;
}

fn activate(x: f32) -> f32 {
    switch p.act {
        case ACT_GELU: {
            return gelu(x);
        }
        case ACT_RELU: {
            return max(x, 0.0);
        }
        case ACT_SILU: {
            return x / (1.0 + exp(-x));
        }
        default: {
            return x;
        }
    }
}

// The bias of columns col..col + 4 (zero without one; a column past N repeats the last), for
// `epilogue4` and `epilogue_b`: a kernel that finishes several rows of the same columns reads
// it once for all of them.
fn bias4(col: u32) -> vec4<f32> {
    if (p.bias == 0u) {
        return vec4<f32>(0.0);
    }
    let last = p.n - 1u;
    return vec4<f32>(bias[min(col, last)], bias[min(col + 1u, last)], bias[min(col + 2u, last)], bias[min(col + 3u, last)]);
}

// The epilogue of output (row, col) whose column's bias is `b`.
fn epilogue_b(acc: f32, b: f32, row: u32, col: u32) -> f32 {
    var x = acc;
    if (p.bias != 0u) {
        x += b;
    }
    x = activate(x);
    if (p.residual != 0u) {
#ifdef CVEC4
        x += residual[(row * p.n + col) / 4u][col % 4u];
#else
        x += residual[row * p.n + col];
#endif
    }
    return x;
}

fn epilogue(acc: f32, row: u32, col: u32) -> f32 {
    var b = 0.0;
    if (p.bias != 0u) {
        b = bias[col];
    }
    return epilogue_b(acc, b, row, col);
}

// The epilogue of outputs (row, col..col + 4), their columns' bias `b` (from `bias4`).
fn epilogue4(acc: vec4<f32>, b: vec4<f32>, row: u32, col: u32) -> vec4<f32> {
    var x = acc;
    if (p.bias != 0u) {
        x += b;
    }
    x = vec4<f32>(activate(x.x), activate(x.y), activate(x.z), activate(x.w));
    if (p.residual != 0u) {
#ifdef CVEC4
        x += residual[(row * p.n + col) / 4u];
#else
        let r = row * p.n + col;
        x += vec4<f32>(residual[r], residual[r + 1u], residual[r + 2u], residual[r + 3u]);
#endif
    }
    return x;
}
