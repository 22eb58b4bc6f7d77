// C[M,N] = epilogue(A[M,K] · B[K,N]) for CPU adapters (lavapipe): each invocation owns a
// TM x 16 block of C in registers (unrolled by the preprocessor), loads A and B directly as vec4
// and never touches workgroup memory. A 4x4 workgroup covers 4·TM rows x 64 columns (lanes that
// share rows or columns measured faster here than a linear numbering of blocks).
// Flags: AVEC4 (K a multiple of 4: A read as vec4 along K), CVEC4 (N a multiple of 4), and the
// epilogue flags. Defines: TM (rows per invocation).
#import epilogue

#ifdef AVEC4
@group(0) @binding(1) var<storage, read> a: array<vec4<f32>>;
#else
@group(0) @binding(1) var<storage, read> a: array<f32>;
#endif
@group(0) @binding(2) var<storage, read> b: array<vec4<f32>>;
#ifdef CVEC4
@group(0) @binding(5) var<storage, read_write> c: array<vec4<f32>>;
#else
@group(0) @binding(5) var<storage, read_write> c: array<f32>;
#endif

@compute @workgroup_size(4, 4, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let col0 = (wid.x * 4u + lid.x) * 16u;
    let row0 = (wid.y * 4u + lid.y) * ${TM}u;
    if (col0 >= p.n || row0 >= p.m) {
        return;
    }
    let ldb4 = p.ldb / 4u;
    let cb = col0 / 4u;
    // Rows past M re-read the last row; their results are never stored.
#ifdef AVEC4
    let kq = p.k / 4u;
#for I in 0..TM
    let ra${I} = min(row0 + ${I}u, p.m - 1u) * kq;
#endfor
#else
#for I in 0..TM
    let ra${I} = min(row0 + ${I}u, p.m - 1u) * p.k;
#endfor
#endif
#for I in 0..TM
#for J in 0..4
    var acc${I}_${J} = vec4<f32>(0.0);
#endfor
#endfor
#ifdef AVEC4
    for (var kk = 0u; kk < kq; kk++) {
        let bb = kk * 4u * ldb4 + cb;
#for R in 0..4
#for J in 0..4
        let b${R}_${J} = b[bb + ${R}u * ldb4 + ${J}u];
#endfor
#endfor
#for I in 0..TM
        let a${I} = a[ra${I} + kk];
#for J in 0..4
        acc${I}_${J} += a${I}.x * b0_${J} + a${I}.y * b1_${J} + a${I}.z * b2_${J} + a${I}.w * b3_${J};
#endfor
#endfor
    }
#else
    for (var kk = 0u; kk < p.k; kk++) {
        let bb = kk * ldb4 + cb;
#for J in 0..4
        let b${J} = b[bb + ${J}u];
#endfor
#for I in 0..TM
        let a${I} = a[ra${I} + kk];
#for J in 0..4
        acc${I}_${J} += a${I} * b${J};
#endfor
#endfor
    }
#endif
#for I in 0..TM
    if (row0 + ${I}u < p.m) {
        let row = row0 + ${I}u;
#for J in 0..4
        store4(row, col0 + ${J}u * 4u, acc${I}_${J});
#endfor
    }
#endfor
}

fn store4(row: u32, col: u32, v: vec4<f32>) {
    if (col >= p.n) {
        return;
    }
#ifdef CVEC4
    c[(row * p.n + col) / 4u] = epilogue4(v, row, col);
#else
    let base = row * p.n + col;
    for (var j = 0u; j < 4u; j++) {
        if (col + j < p.n) {
            c[base + j] = epilogue(v[j], row, col + j);
        }
    }
#endif
}
