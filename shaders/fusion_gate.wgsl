// The spatial gating of the cross-modal fusion module (eqs. 1-4), after its single-output
// CBS convs. `s` holds, per pixel, the SiLU outputs (proj_rgb, ms_rgb_3, ms_rgb_7, proj_depth,
// ms_depth_3, ms_depth_7, 0, 0) of the two 3x3 and one 7x7 C→1 convs of each modality.
// - LOGITS: Wf = proj_rgb + proj_depth; Wr = SiLU(mix_rgb 5x5 over (ms_rgb_3, ms_rgb_7) + b);
//   Wd likewise; written as (Wf, Wr, Wd, 0). `mix` holds the BN-folded 5x5 weights
//   [rgb ch0 (25), rgb ch1 (25), depth ch0 (25), depth ch1 (25), b_rgb, b_depth].
// - REDUCE (SOFTMAX gate, one workgroup): softmax statistics over all h·w positions
//   (max, Σexp) of Wf, then of Wr + G and Wd + G with G = softmax(Wf); fixed order, no atomics.
// - APPLY: G = gate(Wf), Ar = gate(Wr + G), Ad = gate(Wd + G) with gate = sigmoid (default) or
//   the spatial softmax (SOFTMAX); X = cat[R·Ad, D·Ar] (2C channels), or with SUM X = R·Ad + D·Ar.
//   One invocation per (pixel, channel group); VEC4: C a multiple of 4.
#import grid

struct Params {
    h: u32,
    w: u32,
    c: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
#ifdef LOGITS
@group(0) @binding(1) var<storage, read> s: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> mix: array<f32>;
@group(0) @binding(5) var<storage, read_write> logits: array<vec4<f32>>;
#endif
#ifdef REDUCE
@group(0) @binding(1) var<storage, read> logits: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> stats: array<f32>;
#endif
#ifdef APPLY
#import lanes
@group(0) @binding(1) var<storage, read> r: array<V>;
@group(0) @binding(2) var<storage, read> d: array<V>;
@group(0) @binding(3) var<storage, read> logits: array<vec4<f32>>;
#ifdef SOFTMAX
@group(0) @binding(4) var<storage, read> stats: array<f32>;
#endif
@group(0) @binding(5) var<storage, read_write> x: array<V>;
#endif

fn silu(v: f32) -> f32 {
    return v / (1.0 + exp(-v));
}

fn sigmoid(v: f32) -> f32 {
    return 1.0 / (1.0 + exp(-v));
}

#ifdef LOGITS
@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    if (i >= p.h * p.w) {
        return;
    }
    let py = i32(i / p.w);
    let px = i32(i % p.w);
    var wr = mix[100];
    var wd = mix[101];
    for (var ky = 0i; ky < 5i; ky++) {
        let yy = py + ky - 2i;
        if (yy < 0 || yy >= i32(p.h)) {
            continue;
        }
        for (var kx = 0i; kx < 5i; kx++) {
            let xx = px + kx - 2i;
            if (xx < 0 || xx >= i32(p.w)) {
                continue;
            }
            let n = u32(yy) * p.w + u32(xx);
            let t = u32(ky * 5i + kx);
            let lo = s[2u * n];
            let hi = s[2u * n + 1u];
            wr += mix[t] * lo.y + mix[25u + t] * lo.z;
            wd += mix[50u + t] * hi.x + mix[75u + t] * hi.y;
        }
    }
    let own = s[2u * i];
    logits[i] = vec4<f32>(own.x + own.w, silu(wr), silu(wd), 0.0);
}
#endif

#ifdef REDUCE
// Default: 64 invocations, each over a contiguous chunk of the positions (what a CPU adapter's
// invocation walks fastest), then the 64 partial results in invocation order. SUBGROUP (the GPU
// profile, devices with subgroups): 256 invocations over interleaved positions (neighbouring
// invocations read neighbouring logits), each subgroup combined by subgroupMax / subgroupAdd,
// then the subgroups' results in subgroup order: two barriers a combination instead of 64 serial
// reads of workgroup memory by every invocation.
#ifdef SUBGROUP
const RT: u32 = 256u;
#else
const RT: u32 = 64u;
#endif
var<workgroup> part: array<vec3<f32>, RT>;
var<workgroup> shared_stats: array<f32, 6>;

#ifdef SUBGROUP
#import subgroup
#endif

// The softmax input of position i in pass `which`: Wf (0), or Wr + G and Wd + G (1).
fn value(i: u32, which: u32) -> vec3<f32> {
    let l = logits[i];
    if (which == 0u) {
        return vec3<f32>(l.x, 0.0, 0.0);
    }
    let g = exp(l.x - shared_stats[0]) / shared_stats[1];
    return vec3<f32>(0.0, l.y + g, l.z + g);
}

// The maximum (is_max) or sum of every invocation's v, in a fixed order; every invocation gets it.
fn combine(v: vec3<f32>, t: u32, is_max: bool) -> vec3<f32> {
#ifdef SUBGROUP
    var s: vec3<f32>;
    if (is_max) {
        s = subgroupMax(v);
    } else {
        s = subgroupAdd(v);
    }
    if (lanes_of.lane == 0u) {
        part[lanes_of.subgroup] = s;
    }
    let n = lanes_of.subgroups;
#else
    part[t] = v;
    let n = RT;
#endif
    workgroupBarrier();
    var r = part[0];
    for (var j = 1u; j < n; j++) {
        r = select(r + part[j], max(r, part[j]), is_max);
    }
    workgroupBarrier();
    return r;
}

@compute @workgroup_size(RT, 1, 1)
#ifdef SUBGROUP
fn main(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(subgroup_id) sg: u32, @builtin(subgroup_invocation_id) lane: u32, @builtin(num_subgroups) nsg: u32) {
    lanes_of = Lanes(sg, lane, nsg);
#else
fn main(@builtin(local_invocation_id) lid: vec3<u32>) {
#endif
    let n = p.h * p.w;
    let t = lid.x;
#ifdef SUBGROUP
    let first = t;
    let step = RT;
    let end = n;
#else
    let first = t * n / RT;
    let step = 1u;
    let end = (t + 1u) * n / RT;
#endif
    for (var pass_ = 0u; pass_ < 2u; pass_++) {
        var m = vec3<f32>(-3.0e38);
        for (var i = first; i < end; i += step) {
            m = max(m, value(i, pass_));
        }
        let gm = combine(m, t, true);
        // Sum of exp(v − max).
        var e = vec3<f32>(0.0);
        for (var i = first; i < end; i += step) {
            e += exp(value(i, pass_) - gm);
        }
        let gs = combine(e, t, false);
        if (pass_ == 0u) {
            if (t == 0u) {
                shared_stats[0] = gm.x;
                shared_stats[1] = gs.x;
                stats[0] = gm.x;
                stats[1] = gs.x;
            }
        } else if (t == 0u) {
            stats[2] = gm.y;
            stats[3] = gs.y;
            stats[4] = gm.z;
            stats[5] = gs.z;
        }
        workgroupBarrier();
    }
}
#endif

#ifdef APPLY
@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    let nq = p.c / LANES;
    if (i >= p.h * p.w * nq) {
        return;
    }
    let pix = i / nq;
    let q = i - pix * nq;
    let l = logits[pix];
#ifdef SOFTMAX
    let g = exp(l.x - stats[0]) / stats[1];
    let ar = exp(l.y + g - stats[2]) / stats[3];
    let ad = exp(l.z + g - stats[4]) / stats[5];
#else
    let g = sigmoid(l.x);
    let ar = sigmoid(l.y + g);
    let ad = sigmoid(l.z + g);
#endif
#ifdef SUM
    x[i] = r[i] * ad + d[i] * ar;
#else
    x[pix * 2u * nq + q] = r[i] * ad;
    x[pix * 2u * nq + nq + q] = d[i] * ar;
#endif
}
#endif
