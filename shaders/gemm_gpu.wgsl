// C[M,N] = epilogue(A[M,K] · B[K,N]) for real GPUs. A workgroup of 16x16 invocations computes a
// BM x BN tile of C (BM = 16·TM, BN = 16·TN); each invocation a TM x TN block held in registers
// as vec4s of four columns. K runs in slices of BK, each staged in workgroup memory, twice over
// (double buffer): while one slice is multiplied, the next is read from global memory into
// registers and stored into the other half, so a slice costs one barrier. Invocation (tx, ty)
// owns rows g·64 + 4·ty + (0..3) for g < TM/4 and columns h·64 + 4·tx + (0..3) for h < TN/4:
// its workgroup-memory reads are vec4s that neighbouring invocations take side by side.
// Defines: TM4 = TM/4 and TN4 = TN/4 (TM, TN 4 or 8: the tile is chosen per problem size,
// `GpuTile::for_problem` in src/ops/gemm.rs). Flag AVEC4: A read from global memory as vec4
// along K (K, or the conv's channels, strides and offsets, multiples of 4). Any M, N, K:
// loads outside the matrices read zero. B is read as vec4 (its row stride is a multiple of 16
// and its padding columns are zero). f16 storage (flag F16 with one or more of): B_F16, B stored
// as f16; A_F16 (plain matrices), A stored as f16; C_F16, C stored as f16 (rounded after the
// epilogue). Values are widened to f32 as they are read, and every sum is f32.
// IM2COL: A is read as an implicit-GEMM convolution (snippet im2col), K = ntaps · k;
// RESAMPLE (with IM2COL): through a bilinear resize of the input.
// Split-K (`p.split_slices` non-zero, for C too small to fill the GPU): workgroup z of the grid
// takes `split_slices` slices of K and stores its raw sums into part z of C, [splits, M, N];
// `gemm_split_k` adds the parts and applies the epilogue.
#import epilogue
#import operands
#ifdef IM2COL
#import im2col
#endif

const TM: u32 = ${TM4}u * 4u;
const TN: u32 = ${TN4}u * 4u;
const BM: u32 = 16u * TM;
const BN: u32 = 16u * TN;
const BK: u32 = 8u;
// One slice of A in workgroup memory: BK rows of BM values (A transposed), as vec4s of four rows.
const A4: u32 = BK * BM / 4u;
// One slice of B: BK rows of BN values, as vec4s of four columns.
const B4: u32 = BK * BN / 4u;
// A's slice in global reads (scalars, or vec4s along K with AVEC4), and how many of those and of
// B's vec4s each invocation moves per slice.
const A_READS: u32 = BK * BM / A_LANES;
const A_PER: u32 = (A_READS + 255u) / 256u;
const B_PER: u32 = (B4 + 255u) / 256u;

#import scalar_c

var<workgroup> a_tile: array<vec4<f32>, 2u * A4>;
var<workgroup> b_tile: array<vec4<f32>, 2u * B4>;
// The next slice, between its global read and its store into workgroup memory.
var<private> a_next: array<AV, A_PER>;
var<private> b_next: array<vec4<f32>, B_PER>;

// The depth of the GEMM: every tap's channels for a convolution.
fn k_total() -> u32 {
#ifdef IM2COL
    return p.ntaps * p.k;
#else
    return p.k;
#endif
}

// A[row, kk] for row < m and kk < k_total() (with AVEC4: A[row, kk..kk + 4], kk a multiple of
// 4, as are K and the conv's channel counts, strides and offsets, so the four share a tap).
fn load_a(row: u32, kk: u32) -> AV {
#ifdef IM2COL
    let tap = kk / p.k;
    let ci = kk - tap * p.k;
    let s = conv_source(conv_origin(row), tap_offset(tap));
    let i = s.base + ci / A_LANES;
#ifdef RESAMPLE
    let top = (1.0 - s.lx) * a_at(i) + s.lx * a_at(i + s.dx);
    let bottom = (1.0 - s.lx) * a_at(i + s.dy) + s.lx * a_at(i + s.dy + s.dx);
    let v = (1.0 - s.ly) * top + s.ly * bottom;
#else
    let v = a_at(i);
#endif
    return select(AV(0.0), v, s.on);
#else
    return a_at((row * p.k + kk) / A_LANES);
#endif
}

// Value j of a global read of A.
fn a_lane(v: AV, j: u32) -> f32 {
#ifdef AVEC4
    return v[j];
#else
    return v;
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

// Reads the slice starting at depth k0 of the tile at (row0, col0) into a_next and b_next.
// Consecutive invocations read consecutive depths (or vec4s of depths) of one row of A and
// consecutive vec4s of one row of B.
fn read_slice(lin: u32, row0: u32, col0: u32, k0: u32, kt: u32) {
    for (var i = 0u; i < A_PER; i++) {
        let e = lin + 256u * i;
        let row = row0 + e / (BK / A_LANES);
        let kk = k0 + (e % (BK / A_LANES)) * A_LANES;
        var v = AV(0.0);
        if (e < A_READS && row < p.m && kk < kt) {
            v = load_a(row, kk);
        }
        a_next[i] = v;
    }
    let ldb4 = p.ldb / 4u;
    for (var i = 0u; i < B_PER; i++) {
        let e = lin + 256u * i;
        let kk = k0 + e / (BN / 4u);
        let c4 = col0 / 4u + e % (BN / 4u);
        var w = vec4<f32>(0.0);
        if (e < B4 && kk < kt && c4 < ldb4) {
            w = vec4<f32>(b[b_row(kk) * ldb4 + c4]);
        }
        b_next[i] = w;
    }
}

// Stores a_next and b_next into half `half` of the workgroup tiles.
fn store_slice(lin: u32, half: u32) {
    for (var i = 0u; i < A_PER; i++) {
        let e = lin + 256u * i;
        if (e < A_READS) {
            let r = e / (BK / A_LANES);
            let k = (e % (BK / A_LANES)) * A_LANES;
            for (var j = 0u; j < A_LANES; j++) {
                a_tile[half * A4 + (k + j) * (BM / 4u) + r / 4u][r % 4u] = a_lane(a_next[i], j);
            }
        }
    }
    for (var i = 0u; i < B_PER; i++) {
        let e = lin + 256u * i;
        if (e < B4) {
            b_tile[half * B4 + e] = b_next[i];
        }
    }
}

@compute @workgroup_size(16, 16, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let row0 = wid.y * BM;
    let col0 = wid.x * BN;
    let lin = lid.y * 16u + lid.x;
    let kt = k_total();
    var first = 0u;
    var slices = (kt + BK - 1u) / BK;
    if (p.split_slices != 0u) {
        first = wid.z * p.split_slices;
        slices = min(slices, first + p.split_slices);
    }
    // acc_G_I_H: row G·64 + 4·ty + I, columns H·64 + 4·tx + (0..3). Unrolled by the preprocessor,
    // so that no compiler has to keep an indexed array in registers.
#for G in 0..TM4
#for I in 0..4
#for H in 0..TN4
    var acc${G}_${I}_${H} = vec4<f32>(0.0);
#endfor
#endfor
#endfor
    read_slice(lin, row0, col0, first * BK, kt);
    store_slice(lin, 0u);
    workgroupBarrier();
    for (var s = first; s < slices; s++) {
        let half = (s - first) % 2u;
        let more = s + 1u < slices;
        if (more) {
            read_slice(lin, row0, col0, (s + 1u) * BK, kt);
        }
        for (var kk = 0u; kk < BK; kk++) {
            let ai = half * A4 + kk * (BM / 4u) + lid.y;
            let bi = half * B4 + kk * (BN / 4u) + lid.x;
#for G in 0..TM4
            let a${G} = a_tile[ai + ${G}u * 16u];
#endfor
#for H in 0..TN4
            let b${H} = b_tile[bi + ${H}u * 16u];
#endfor
#for G in 0..TM4
#for I in 0..4
#for H in 0..TN4
            acc${G}_${I}_${H} += a${G}[${I}] * b${H};
#endfor
#endfor
#endfor
        }
        if (more) {
            store_slice(lin, 1u - half);
        }
        workgroupBarrier();
    }
#for G in 0..TM4
#for I in 0..4
#for H in 0..TN4
    store4(row0 + ${G}u * 64u + lid.y * 4u + ${I}u, col0 + ${H}u * 64u + lid.x * 4u, wid.z, acc${G}_${I}_${H});
#endfor
#endfor
#endfor
}

// C[row, col..col + 4] = epilogue(v (+ C's value when accumulating)), for the entries inside C;
// with split-K, v itself into part `part` of C.
fn store4(row: u32, col: u32, part: u32, v: vec4<f32>) {
    if (row >= p.m) {
        return;
    }
    for (var j = 0u; j < 4u; j++) {
        if (col + j < p.n) {
            let i = row * p.n + col + j;
            if (p.split_slices != 0u) {
                // Parts are f32 (a split GEMM's variant has no C_F16).
                c[part * p.m * p.n + i] = CT(v[j]);
                continue;
            }
            var x = v[j];
            if (p.accum != 0u) {
                x += f32(c[i]);
            }
            c[i] = CT(epilogue(x, row, col + j));
        }
    }
}
