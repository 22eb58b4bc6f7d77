// C[M,N] = epilogue(A[M,K] · B[K,N]) for real GPUs: 64x64 tiles of C per workgroup, 16-deep
// K slices staged in workgroup memory, each of the 256 invocations owning a 4x4 block.
// Any M, N, K: loads outside the matrices read zero.
// IM2COL: A is read as an implicit-GEMM convolution (snippet im2col), K = ntaps · k;
// RESAMPLE (with IM2COL): through a bilinear resize of the input.
#import epilogue
#ifdef IM2COL
#import im2col
#endif

@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(5) var<storage, read_write> c: array<f32>;

var<workgroup> a_tile: array<array<f32, 64>, 16>;
var<workgroup> b_tile: array<array<f32, 64>, 16>;

// The depth of the GEMM: every tap's channels for a convolution.
fn k_total() -> u32 {
#ifdef IM2COL
    return p.ntaps * p.k;
#else
    return p.k;
#endif
}

// A[row, kk] for row < m and kk < k_total().
fn load_a(row: u32, kk: u32) -> f32 {
#ifdef IM2COL
    let tap = kk / p.k;
    let ci = kk - tap * p.k;
    let s = conv_source(conv_origin(row), tap_offset(tap));
    let i = s.base + ci;
#ifdef RESAMPLE
    let top = (1.0 - s.lx) * a[i] + s.lx * a[i + s.dx];
    let bottom = (1.0 - s.lx) * a[i + s.dy] + s.lx * a[i + s.dy + s.dx];
    let v = (1.0 - s.ly) * top + s.ly * bottom;
#else
    let v = a[i];
#endif
    return select(0.0, v, s.on);
#else
    return a[row * p.k + kk];
#endif
}

// The row of B that multiplies A column kk.
fn b_row(kk: u32) -> u32 {
#ifdef IM2COL
    let tap = kk / p.k;
    return tap * p.b_tap + p.b_off + (kk - tap * p.k);
#else
    return kk;
#endif
}

@compute @workgroup_size(16, 16, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let row0 = wid.y * 64u;
    let col0 = wid.x * 64u;
    let lin = lid.y * 16u + lid.x;
    let kt = k_total();
    var acc: array<array<f32, 4>, 4>;
    for (var k0 = 0u; k0 < kt; k0 += 16u) {
        for (var i = 0u; i < 4u; i++) {
            let e = lin + 256u * i;
            let r = e / 16u;
            let kk = e % 16u;
            let gr = row0 + r;
            let gk = k0 + kk;
            var v = 0.0;
            if (gr < p.m && gk < kt) {
                v = load_a(gr, gk);
            }
            a_tile[kk][r] = v;
            let bk = e / 64u;
            let bc = e % 64u;
            let gbk = k0 + bk;
            let gc = col0 + bc;
            var w = 0.0;
            if (gbk < kt && gc < p.n) {
                w = b[b_row(gbk) * p.ldb + gc];
            }
            b_tile[bk][bc] = w;
        }
        workgroupBarrier();
        for (var kk = 0u; kk < 16u; kk++) {
            var av: array<f32, 4>;
            var bv: array<f32, 4>;
            for (var i = 0u; i < 4u; i++) {
                av[i] = a_tile[kk][lid.y * 4u + i];
                bv[i] = b_tile[kk][lid.x * 4u + i];
            }
            for (var i = 0u; i < 4u; i++) {
                for (var j = 0u; j < 4u; j++) {
                    acc[i][j] += av[i] * bv[j];
                }
            }
        }
        workgroupBarrier();
    }
    for (var i = 0u; i < 4u; i++) {
        let row = row0 + lid.y * 4u + i;
        for (var j = 0u; j < 4u; j++) {
            let col = col0 + lid.x * 4u + j;
            if (row < p.m && col < p.n) {
                var x = acc[i][j];
                if (p.accum != 0u) {
                    x += c[row * p.n + col];
                }
                c[row * p.n + col] = epilogue(x, row, col);
            }
        }
    }
}
