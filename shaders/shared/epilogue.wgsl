// The GEMM epilogue, applied to each output before it is stored: bias, exact GELU, then a
// residual add (out = act(a·b + bias) + residual). Flags: BIAS, GELU, RESIDUAL; with CVEC4 the
// residual is read as vec4 (n a multiple of 4).
//
// Bindings shared by every GEMM kernel: 0 params, 1 A, 2 B, 3 bias, 4 residual, 5 C.
#import gelu

struct GemmParams {
    m: u32,
    n: u32,
    k: u32,
    // Row stride of B in floats (a multiple of 16: weights are padded at load).
    ldb: u32,
}

@group(0) @binding(0) var<uniform> p: GemmParams;
#ifdef BIAS
@group(0) @binding(3) var<storage, read> bias: array<f32>;
#endif
#ifdef RESIDUAL
#ifdef CVEC4
@group(0) @binding(4) var<storage, read> residual: array<vec4<f32>>;
#else
@group(0) @binding(4) var<storage, read> residual: array<f32>;
#endif
#endif

fn epilogue(acc: f32, row: u32, col: u32) -> f32 {
    var x = acc;
#ifdef BIAS
    x += bias[col];
#endif
#ifdef GELU
    x = gelu(x);
#endif
#ifdef RESIDUAL
#ifdef CVEC4
    x += residual[(row * p.n + col) / 4u][col % 4u];
#else
    x += residual[row * p.n + col];
#endif
#endif
    return x;
}

fn epilogue4(acc: vec4<f32>, row: u32, col: u32) -> vec4<f32> {
    var x = acc;
#ifdef BIAS
    x += vec4<f32>(bias[col], bias[col + 1u], bias[col + 2u], bias[col + 3u]);
#endif
#ifdef GELU
    x = vec4<f32>(gelu(x.x), gelu(x.y), gelu(x.z), gelu(x.w));
#endif
#ifdef RESIDUAL
#ifdef CVEC4
    x += residual[(row * p.n + col) / 4u];
#else
    let r = row * p.n + col;
    x += vec4<f32>(residual[r], residual[r + 1u], residual[r + 2u], residual[r + 3u]);
#endif
#endif
    return x;
}
