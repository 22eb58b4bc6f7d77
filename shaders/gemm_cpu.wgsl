// C[M,N] = epilogue(A[M,K] · B[K,N]) for CPU adapters (lavapipe): each invocation owns a
// TM x 16 block of C in registers (unrolled by the preprocessor), loads A directly as vec4,
// fetches B as texels (B_TEXTURE, snippet operands) and never touches workgroup memory. A 4x4 workgroup covers 4·TM rows x 64 columns (lanes that
// share rows or columns measured faster here than a linear numbering of blocks); for narrow C
// (`p.col_blocks` < 4) it covers 16/col_blocks·TM rows x 16·col_blocks columns instead, so that
// no lane idles on columns past N.
// Flags: AVEC4 (K a multiple of 4: A read as vec4 along K), CVEC4 (N a multiple of 4). Defines:
// TM (rows per invocation). The epilogue is chosen by the parameters (snippet epilogue).
// A is always read as an implicit-GEMM convolution (snippet im2col): the K loop runs over the
// taps, and inside a tap over the input channels, so each row's source pixel is found once per
// tap; with AVEC4 the channels are read as vec4. A plain [M, K] matrix is a 1x1 conv over an
// M x 1 grid (`GemmParams::new` in src/ops/gemm.rs), so that Linear layers and convs share one
// compiled body: lavapipe takes tens of seconds to compile each (notes/cold-start.md). There is
// no RESAMPLE form here: on this profile a conv resizes such an input first (src/ops/conv.rs).
#import epilogue
#import operands
#import im2col
#import cpu_c

@compute @workgroup_size(4, 4, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let cbs = p.col_blocks;
    let lane = lid.y * 4u + lid.x;
    let col0 = (wid.x * cbs + lane % cbs) * 16u;
    let row0 = (wid.y * (16u / cbs) + lane / cbs) * ${TM}u;
    if (col0 >= p.n || row0 >= p.m) {
        return;
    }
    let cb = col0 / 4u;
    let kq = p.k / A_LANES;
    // Rows past M re-read the last row; their results are never stored.
#for I in 0..TM
    let o${I} = conv_origin(min(row0 + ${I}u, p.m - 1u));
#endfor
#for I in 0..TM
#for J in 0..4
    var acc${I}_${J} = vec4<f32>(0.0);
#endfor
#endfor
    for (var tap = 0u; tap < p.ntaps; tap++) {
        let t = tap_offset(tap);
#for I in 0..TM
        let s${I} = conv_source(o${I}, t);
#endfor
        let brow = tap * p.b_tap + p.b_off;
#ifdef AVEC4
        for (var kk = 0u; kk < kq; kk++) {
            let br = brow + kk * 4u;
#for R in 0..4
#for J in 0..4
            let b${R}_${J} = b4(br + ${R}u, cb + ${J}u);
#endfor
#endfor
#for I in 0..TM
            let a${I} = a_load(s${I}, kk);
#for J in 0..4
            acc${I}_${J} += a${I}.x * b0_${J} + a${I}.y * b1_${J} + a${I}.z * b2_${J} + a${I}.w * b3_${J};
#endfor
#endfor
        }
#else
        for (var kk = 0u; kk < kq; kk++) {
#for J in 0..4
            let b${J} = b4(brow + kk, cb + ${J}u);
#endfor
#for I in 0..TM
            let a${I} = a_load(s${I}, kk);
#for J in 0..4
            acc${I}_${J} += a${I} * b${J};
#endfor
#endfor
        }
#endif
    }
    // The raw sums are stored first and the epilogue then runs over the block in a loop: unrolled
    // TM·4 times it would multiply the body that the driver compiles (GELU's erf alone is a dozen
    // operations) for no speed, as it runs once per output.
#for I in 0..TM
    if (row0 + ${I}u < p.m) {
#for J in 0..4
        store4(row0 + ${I}u, col0 + ${J}u * 4u, acc${I}_${J});
#endfor
    }
#endfor
    if (has_epilogue()) {
        let rows = min(${TM}u, p.m - row0);
        // Column quads outside, so that each quad's bias is read once for the TM rows.
        for (var j = 0u; j < 16u; j += 4u) {
            let b = bias4(col0 + j);
            for (var i = 0u; i < rows; i++) {
                finish4(row0 + i, col0 + j, b);
            }
        }
    }
}
