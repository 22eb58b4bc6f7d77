// The GEMM kernels' operands (bindings 1 and 2 of the GEMM interface, snippet `epilogue`).
// A's element: a vec4 along K with AVEC4 (K, or a conv's channel counts, strides and offsets,
// multiples of 4), else one value.
#ifdef AVEC4
alias AV = vec4<f32>;
const A_LANES: u32 = 4u;
#else
alias AV = f32;
const A_LANES: u32 = 1u;
#endif
// A_TEXTURE (the CPU profile's GEMM, with AVEC4): A is a texture-held map, `[H, W, C]` as C/4
// layers of rgba32float texels (`Layout::Texture`), read by `a_load` in snippet im2col: on
// lavapipe a texel fetch costs less than half a storage-buffer vec4 at addresses that differ
// between lanes (notes/thin-layers.md).
#ifdef A_TEXTURE
@group(0) @binding(1) var a_tex: texture_2d_array<f32>;
#else
// A_F16 (a plain matrix the GPU profile stores as f16): A read as f16 and widened by `a_at`.
#ifdef A_F16
#ifdef AVEC4
@group(0) @binding(1) var<storage, read> a: array<vec4<f16>>;
#else
@group(0) @binding(1) var<storage, read> a: array<f16>;
#endif
#else
@group(0) @binding(1) var<storage, read> a: array<AV>;
#endif

// Element i of A, in f32.
fn a_at(i: u32) -> AV {
    return AV(a[i]);
}
#endif
// B, [K, ldb] with ldb a multiple of 16 (padding columns zero), read as vec4s of four columns.
// B_TEXTURE (the CPU profile's kernels): B is texture-held (`Layout::Texture`), row k's column
// quad q at texel (q, k mod B_LAYER_ROWS) of layer k / B_LAYER_ROWS (`graph::B_LAYER_ROWS`),
// read by `b4`: lavapipe fetches a texel for all lanes at once, where it reads a storage
// buffer one lane at a time (notes/thin-layers.md). Else a buffer, with B_F16 stored as f16
// (the GPU profile's f16 storage) and widened to f32 where it is read.
#ifdef B_TEXTURE
@group(0) @binding(2) var b_tex: texture_2d_array<f32>;
const B_LAYER_ROWS: u32 = 2048u;

// Columns 4·q .. 4·q + 4 of row k of B.
fn b4(k: u32, q: u32) -> vec4<f32> {
    return textureLoad(b_tex, vec2<u32>(q, k % B_LAYER_ROWS), k / B_LAYER_ROWS, 0);
}
#else
#ifdef B_F16
@group(0) @binding(2) var<storage, read> b: array<vec4<f16>>;
#else
@group(0) @binding(2) var<storage, read> b: array<vec4<f32>>;
#endif
#endif
