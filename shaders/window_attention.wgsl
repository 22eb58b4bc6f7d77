// Fused (shifted) window attention of a Swin block, on the token layout [h·w, ·]:
// - the zero padding of the token grid to (Hp, Wp), the cyclic shift and the window partition are
//   index arithmetic: no rolled or padded copy is made;
// - padded tokens are attended as keys with k = b_k and v = b_v (what a zero token gives after
//   the qkv Linear), and never stored as queries (their outputs would be cropped);
// - the relative position bias is read from the 169 x heads table, the shift mask (-100 between
//   regions of the rolled, padded grid) is computed from region ids, the softmax stays in registers;
// - outputs go straight back to each query's original token (window reverse, un-shift, crop).
// q must come pre-scaled by head_dim^-0.5 (folded into the qkv weights at load).
// Define HD: head dimension (a multiple of 4), HD4 = HD / 4.
// Without WORKGROUP_KV (the CPU profile) an invocation computes the seven queries of one row of
// a (window, head), reading each key and value once for all seven: on lavapipe every vec4 read
// costs about the same per invocation whatever its address, and by those costs the 16 vec4s a
// key were about two-thirds of the time when each query read them itself (notes/thin-layers.md).
// WORKGROUP_KV (the GPU profile): one workgroup per (window, head), invocation i < 49 computing
// query i, first copies the window's 49 keys and values (b_k, b_v for padded tokens) into
// workgroup memory, so that each is read from global memory once instead of once per query.
// Both compute each query with the same operations in the same order.
#import grid

struct Params {
    h: u32,
    w: u32,
    hp: u32,
    wp: u32,
    c: u32,
    heads: u32,
    shift: u32,
    total: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
// IO_F16 (the GPU profile's f16 storage): qkv and out stored as f16, widened as they are read.
#ifdef IO_F16
alias IO4 = vec4<f16>;
#else
alias IO4 = vec4<f32>;
#endif
// [h·w, 3C]: q | k | v, head-major inside each.
@group(0) @binding(1) var<storage, read> qkv: array<IO4>;
// [169, heads]
@group(0) @binding(2) var<storage, read> rpb: array<f32>;
// [3C]: the qkv bias, for padded keys.
@group(0) @binding(3) var<storage, read> qkv_bias: array<vec4<f32>>;
// [h·w, C]
@group(0) @binding(5) var<storage, read_write> out: array<IO4>;

// qkv's vec4 i, in f32.
fn qkv_at(i: u32) -> vec4<f32> {
    return vec4<f32>(qkv[i]);
}

const WS: u32 = 7u;
const NONE: u32 = 0xffffffffu;

#ifdef WORKGROUP_KV
// The window's keys and values: token j of the window, vec4 d of the head at j·HD4 + d.
var<workgroup> k_win: array<vec4<f32>, 49u * ${HD4}u>;
var<workgroup> v_win: array<vec4<f32>, 49u * ${HD4}u>;
#endif

// Region label of a rolled-grid coordinate for the shift mask (docs/design.md#window-attention).
fn label(r: u32, n: u32) -> u32 {
    return select(select(2u, 1u, r < n - p.shift), 0u, r < n - WS);
}

// The original token under rolled-grid position (rr, cc), or NONE for padding.
fn token_at(rr: u32, cc: u32) -> u32 {
    let r = (rr + p.shift) % p.hp;
    let c = (cc + p.shift) % p.wp;
    return select(NONE, r * p.w + c, r < p.h && c < p.w);
}

#ifdef WORKGROUP_KV
@compute @workgroup_size(64, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let c4 = p.c / 4u;
    let row4 = 3u * c4;
    // Workgroup (window, head); invocations 0..48 are its queries. `total` counts workgroups.
    let group = linear_group(wid, nwg);
    if (group >= p.total) {
        return;
    }
    let qi = lid.x;
    let head = group % p.heads;
    let win = group / p.heads;
    let wcols = p.wp / WS;
    let wr = (win / wcols) * WS;
    let wc = (win % wcols) * WS;
    let hofs = head * ${HD4}u;
    for (var e = lid.x; e < 49u * ${HD4}u; e += 64u) {
        let j = e / ${HD4}u;
        let d = hofs + e % ${HD4}u;
        let ktok = token_at(wr + j / WS, wc + j % WS);
        if (ktok != NONE) {
            k_win[e] = qkv_at(ktok * row4 + c4 + d);
            v_win[e] = qkv_at(ktok * row4 + 2u * c4 + d);
        } else {
            k_win[e] = qkv_bias[c4 + d];
            v_win[e] = qkv_bias[2u * c4 + d];
        }
    }
    workgroupBarrier();
    if (qi >= 49u) {
        return;
    }
    let qy = qi / WS;
    let qx = qi % WS;
    let qtok = token_at(wr + qy, wc + qx);
    if (qtok == NONE) {
        return;
    }
    let qbase = qtok * row4 + hofs;
#for D in 0..HD4
    let q${D} = qkv_at(qbase + ${D}u);
#endfor
    let masked = p.shift > 0u;
    let qreg = label(wr + qy, p.hp) * 3u + label(wc + qx, p.wp);
    var s: array<f32, 49>;
    var mx = -3.0e38;
    for (var j = 0u; j < 49u; j++) {
        let ky = j / WS;
        let kx = j % WS;
        var score = 0.0;
#for D in 0..HD4
        score += dot(q${D}, k_win[j * ${HD4}u + ${D}u]);
#endfor
        score += rpb[((qy + 6u - ky) * 13u + (qx + 6u - kx)) * p.heads + head];
        if (masked && label(wr + ky, p.hp) * 3u + label(wc + kx, p.wp) != qreg) {
            score -= 100.0;
        }
        s[j] = score;
        mx = max(mx, score);
    }
    var sum = 0.0;
#for D in 0..HD4
    var o${D} = vec4<f32>(0.0);
#endfor
    for (var j = 0u; j < 49u; j++) {
        let e = exp(s[j] - mx);
        sum += e;
#for D in 0..HD4
        o${D} += e * v_win[j * ${HD4}u + ${D}u];
#endfor
    }
    let inv_sum = 1.0 / sum;
    let obase = qtok * c4 + hofs;
#for D in 0..HD4
    out[obase + ${D}u] = IO4(o${D} * inv_sum);
#endfor
}
#else
@compute @workgroup_size(64, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let c4 = p.c / 4u;
    let row4 = 3u * c4;
    // Invocation (window, head, query row); `total` counts invocations.
    let inv = linear_group(wid, nwg) * 64u + lid.x;
    if (inv >= p.total) {
        return;
    }
    let qy = inv % WS;
    let head = (inv / WS) % p.heads;
    let win = inv / (WS * p.heads);
    let wcols = p.wp / WS;
    let wr = (win / wcols) * WS;
    let wc = (win % wcols) * WS;
    let hofs = head * ${HD4}u;
    let masked = p.shift > 0u;
    let qrow = label(wr + qy, p.hp) * 3u;
    // The row's queries; a padded one (never stored) reads token 0.
#for X in 0..7
    let qtok${X} = token_at(wr + qy, wc + ${X}u);
    let qbase${X} = select(qtok${X}, 0u, qtok${X} == NONE) * row4 + hofs;
#for D in 0..HD4
    let q${X}_${D} = qkv_at(qbase${X} + ${D}u);
#endfor
    let qreg${X} = qrow + label(wc + ${X}u, p.wp);
    var s${X}: array<f32, 49>;
    var mx${X} = -3.0e38;
#endfor
    // b_k and b_v of the head, what padded keys and values are: read once, not per key.
#for D in 0..HD4
    let bk${D} = qkv_bias[c4 + hofs + ${D}u];
    let bv${D} = qkv_bias[2u * c4 + hofs + ${D}u];
#endfor
    for (var j = 0u; j < 49u; j++) {
        let ky = j / WS;
        let kx = j % WS;
        let ktok = token_at(wr + ky, wc + kx);
        // A padded key is b_k: the score is then q·b_k, summed in the same order.
        let kb = select(ktok * row4 + c4 + hofs, 0u, ktok == NONE);
#for D in 0..HD4
        let k${D} = select(qkv_at(kb + ${D}u), bk${D}, ktok == NONE);
#endfor
        let kreg = label(wr + ky, p.hp) * 3u + label(wc + kx, p.wp);
        let rpb_row = ((qy + 6u - ky) * 13u + 6u - kx) * p.heads + head;
#for X in 0..7
        {
            var score = 0.0;
#for D in 0..HD4
            score += dot(q${X}_${D}, k${D});
#endfor
            score += rpb[rpb_row + ${X}u * p.heads];
            if (masked && kreg != qreg${X}) {
                score -= 100.0;
            }
            s${X}[j] = score;
            mx${X} = max(mx${X}, score);
        }
#endfor
    }
#for X in 0..7
    var sum${X} = 0.0;
#for D in 0..HD4
    var acc${X}_${D} = vec4<f32>(0.0);
#endfor
#endfor
    for (var j = 0u; j < 49u; j++) {
        let ktok = token_at(wr + j / WS, wc + j % WS);
        let vb = select(ktok * row4 + 2u * c4 + hofs, 0u, ktok == NONE);
#for D in 0..HD4
        let v${D} = select(qkv_at(vb + ${D}u), bv${D}, ktok == NONE);
#endfor
#for X in 0..7
        {
            let e = exp(s${X}[j] - mx${X});
            sum${X} += e;
#for D in 0..HD4
            acc${X}_${D} += e * v${D};
#endfor
        }
#endfor
    }
#for X in 0..7
    if (qtok${X} != NONE) {
        let inv_sum = 1.0 / sum${X};
        let obase = qtok${X} * c4 + hofs;
#for D in 0..HD4
        out[obase + ${D}u] = IO4(acc${X}_${D} * inv_sum);
#endfor
    }
#endfor
}
#endif
