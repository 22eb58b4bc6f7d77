// LayerNorm over the last axis: y = (x - mean) / sqrt(var + eps) * gamma + beta, with the biased
// variance of the centred values (two passes, a fixed reduction order, so runs on one device are
// bit-identical). Default: one invocation per row (CPU adapters). COOPERATIVE: one 64-invocation
// workgroup per row with a tree reduction in workgroup memory (GPUs); with SUBGROUP (devices with
// subgroups) each subgroup reduces its lanes with subgroupAdd and one barrier joins the subgroups'
// sums (two barriers a sum instead of the tree's eight). VEC4: rows read as vec4 (C % 4 == 0).
// NOAFFINE: no γ and β (they are folded into the Linear that follows). Y_F16: y stored as f16.
#import grid

struct Params {
    rows: u32,
    c: u32,
    eps: f32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
#import lanes
@group(0) @binding(1) var<storage, read> x: array<V>;
// Y_F16 (the GPU profile's f16 storage, for a result only GEMMs read): y stored as f16.
#ifdef Y_F16
#ifdef VEC4
alias YT = vec4<f16>;
#else
alias YT = f16;
#endif
#else
alias YT = V;
#endif
@group(0) @binding(5) var<storage, read_write> y: array<YT>;
#ifndef NOAFFINE
@group(0) @binding(2) var<storage, read> gamma: array<V>;
@group(0) @binding(3) var<storage, read> beta: array<V>;
#endif

fn affine(v: V, i: u32) -> V {
#ifdef NOAFFINE
    return v;
#else
    return v * gamma[i] + beta[i];
#endif
}

#ifdef VEC4
fn hsum(v: vec4<f32>) -> f32 {
    return (v.x + v.y) + (v.z + v.w);
}
#else
fn hsum(v: f32) -> f32 {
    return v;
}
#endif

#ifndef COOPERATIVE
@compute @workgroup_size(64, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let row = linear_group(wid, nwg) * 64u + lid.x;
    if (row >= p.rows) {
        return;
    }
#ifdef VEC4
    let n = p.c / 4u;
#else
    let n = p.c;
#endif
    let base = row * n;
    var s = 0.0;
    for (var i = 0u; i < n; i++) {
        s += hsum(x[base + i]);
    }
    let mean = s / f32(p.c);
    var q = 0.0;
    for (var i = 0u; i < n; i++) {
        let d = x[base + i] - mean;
        q += hsum(d * d);
    }
    let rstd = 1.0 / sqrt(q / f32(p.c) + p.eps);
    for (var i = 0u; i < n; i++) {
        y[base + i] = YT(affine((x[base + i] - mean) * rstd, i));
    }
}
#else
var<workgroup> partial: array<f32, 64>;

#ifdef SUBGROUP
#import subgroup

// Sums `v` over the workgroup: each subgroup's sum, then those in subgroup order; every
// invocation gets the total.
fn workgroup_sum(v: f32, t: u32) -> f32 {
    let s = subgroupAdd(v);
    if (lanes_of.lane == 0u) {
        partial[lanes_of.subgroup] = s;
    }
    workgroupBarrier();
    var total = 0.0;
    for (var i = 0u; i < lanes_of.subgroups; i++) {
        total += partial[i];
    }
    workgroupBarrier();
    return total;
}
#else
// Sums `v` over the workgroup in a fixed tree order; every invocation gets the total.
fn workgroup_sum(v: f32, t: u32) -> f32 {
    partial[t] = v;
    workgroupBarrier();
    for (var stride = 32u; stride > 0u; stride /= 2u) {
        if (t < stride) {
            partial[t] += partial[t + stride];
        }
        workgroupBarrier();
    }
    let total = partial[0];
    workgroupBarrier();
    return total;
}
#endif

@compute @workgroup_size(64, 1, 1)
#ifdef SUBGROUP
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(subgroup_id) sg: u32, @builtin(subgroup_invocation_id) lane: u32, @builtin(num_subgroups) nsg: u32) {
    lanes_of = Lanes(sg, lane, nsg);
#else
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
#endif
    let row = linear_group(wid, nwg);
    // Uniform control flow: the whole workgroup leaves together.
    if (row >= p.rows) {
        return;
    }
    let t = lid.x;
#ifdef VEC4
    let n = p.c / 4u;
#else
    let n = p.c;
#endif
    let base = row * n;
    var s = 0.0;
    for (var i = t; i < n; i += 64u) {
        s += hsum(x[base + i]);
    }
    let mean = workgroup_sum(s, t) / f32(p.c);
    var q = 0.0;
    for (var i = t; i < n; i += 64u) {
        let d = x[base + i] - mean;
        q += hsum(d * d);
    }
    let rstd = 1.0 / sqrt(workgroup_sum(q, t) / f32(p.c) + p.eps);
    for (var i = t; i < n; i += 64u) {
        y[base + i] = YT(affine((x[base + i] - mean) * rstd, i));
    }
}
#endif
