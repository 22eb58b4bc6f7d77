// C of the CPU profile's GEMM kernels (gemm_cpu, conv_strip_cpu), binding 5: vec4s of four
// columns with CVEC4 (N a multiple of 4), else one value an entry; and the stores both kernels
// end with. Uses the parameters and the epilogue of snippet `epilogue`.
#ifdef CVEC4
@group(0) @binding(5) var<storage, read_write> c: array<vec4<f32>>;
#else
@group(0) @binding(5) var<storage, read_write> c: array<f32>;
#endif

// C[row, col..col + 4] = v (+ C's value when accumulating), for the columns inside C.
fn store4(row: u32, col: u32, v: vec4<f32>) {
    if (col >= p.n) {
        return;
    }
#ifdef CVEC4
    let i = (row * p.n + col) / 4u;
    var x = v;
    if (p.accum != 0u) {
        x += c[i];
    }
    c[i] = x;
#else
    let base = row * p.n + col;
    for (var j = 0u; j < 4u; j++) {
        if (col + j < p.n) {
            var x = v[j];
            if (p.accum != 0u) {
                x += c[base + j];
            }
            c[base + j] = x;
        }
    }
#endif
}

// Applies the epilogue to C[row, col..col + 4] in place, for the columns inside C; `b`: their
// bias (`bias4(col)`).
fn finish4(row: u32, col: u32, b: vec4<f32>) {
    if (col >= p.n) {
        return;
    }
#ifdef CVEC4
    let i = (row * p.n + col) / 4u;
    c[i] = epilogue4(c[i], b, row, col);
#else
    let base = row * p.n + col;
    for (var j = 0u; j < 4u; j++) {
        if (col + j < p.n) {
            c[base + j] = epilogue_b(c[base + j], b[j], row, col + j);
        }
    }
#endif
}
