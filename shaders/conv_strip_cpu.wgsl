// A stride-1 convolution C = epilogue(conv(A, B)) for CPU adapters (lavapipe) whose invocation
// owns a strip of TM adjacent output pixels of one image row × 4·TN4 output channels. The KW
// taps of a kernel row read overlapping windows of the input row, so each input pixel of the
// strip's TM + KW − 1 wide window is loaded once per kernel row and feeds KW taps, where the
// implicit GEMM (gemm_cpu) loads it once per tap. The 16 invocations of a workgroup own the same
// columns of 16 consecutive image rows, so B's texels (B_TEXTURE, snippet operands) are fetched
// at the same address by every invocation and each feeds TM pixels.
// Geometry, the A-read (snippet im2col) and the epilogue are those of gemm_cpu (`GemmParams`:
// kw = KW, stride 1, the grid
// `in_h × in_w`, `m / out_w` output rows). Grid: x over strips of a row, y over groups of 16
// rows, z over blocks of 4·TN4 columns.
// Flags: AVEC4 (the channels read as vec4), CVEC4, C3 (with TN4 = 1: C's 4th column is padding
// whose weights are zero, so the accumulators are vec3 and it is stored as 0: lavapipe computes a
// vector one component at a time, so that is 3/4 of the arithmetic). Defines: TM, TN4, KW (the
// kernel width, 3 or 7), WIN (TM + KW − 1).
#import epilogue
#import operands
#import im2col
#import cpu_c

#ifdef C3
alias Acc = vec3<f32>;
fn cols(v: vec4<f32>) -> Acc {
    return v.xyz;
}
fn quad(v: Acc) -> vec4<f32> {
    return vec4<f32>(v, 0.0);
}
#else
alias Acc = vec4<f32>;
fn cols(v: vec4<f32>) -> Acc {
    return v;
}
fn quad(v: Acc) -> vec4<f32> {
    return v;
}
#endif

@compute @workgroup_size(16, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let out_h = p.m / p.out_w;
    let oy = wid.y * 16u + lid.x;
    let x0 = wid.x * ${TM}u;
    let col0 = wid.z * (4u * ${TN4}u);
    let cb = col0 / 4u;
    let kq = p.k / A_LANES;
    let kh = p.ntaps / ${KW}u;
    // Rows past the image return at once: where the image has fewer than 16 rows (the fusion
    // gates' deeper stages), whole SIMD batches of them then do no work.
    if (oy >= out_h) {
        return;
    }
    let y = i32(oy) - i32(p.pad);
    let wx = i32(x0) - i32(p.pad);
#for I in 0..TM
#for J in 0..TN4
    var acc${I}_${J} = Acc(0.0);
#endfor
#endfor
    for (var ky = 0u; ky < kh; ky++) {
#for W in 0..WIN
        let s${W} = conv_source(vec2<i32>(y, wx), vec2<i32>(i32(ky), ${W}i));
#endfor
        let brow = ky * ${KW}u * p.b_tap + p.b_off;
        for (var kk = 0u; kk < kq; kk++) {
#for W in 0..WIN
            let a${W} = a_load(s${W}, kk);
#endfor
#for X in 0..KW
#ifdef AVEC4
            let br${X} = brow + ${X}u * p.b_tap + kk * 4u;
#for R in 0..4
#for J in 0..TN4
            let b${X}_${R}_${J} = b4(br${X} + ${R}u, cb + ${J}u);
#endfor
#endfor
#for I in 0..TM
#for J in 0..TN4
            acc${I}_${J} += a${I+X}.x * cols(b${X}_0_${J}) + a${I+X}.y * cols(b${X}_1_${J}) + a${I+X}.z * cols(b${X}_2_${J}) + a${I+X}.w * cols(b${X}_3_${J});
#endfor
#endfor
#else
#for J in 0..TN4
            let b${X}_${J} = b4(brow + ${X}u * p.b_tap + kk, cb + ${J}u);
#endfor
#for I in 0..TM
#for J in 0..TN4
            acc${I}_${J} += a${I+X} * cols(b${X}_${J});
#endfor
#endfor
#endif
#endfor
        }
    }
    let r0 = oy * p.out_w + x0;
    let count = min(${TM}u, p.out_w - x0);
#for I in 0..TM
    if (${I}u < count) {
#for J in 0..TN4
        store4(r0 + ${I}u, col0 + ${J}u * 4u, quad(acc${I}_${J}));
#endfor
    }
#endfor
    if (has_epilogue()) {
        // Column quads outside, as in gemm_cpu.
        for (var j = 0u; j < 4u * ${TN4}u; j += 4u) {
            let b = bias4(col0 + j);
            for (var i = 0u; i < count; i++) {
                finish4(r0 + i, col0 + j, b);
            }
        }
    }
}
