// Per-pixel channel ops of the refinement heads, over channels-last maps (npix pixels, logits of
// pixel stride x_stride, c ≤ x_stride channels used):
// - SOFTMAX: y[p, :c] = softmax(x[p, :c]) (stable: the max is subtracted);
// - SIGMOID_MASK: y[p, :c] = sigmoid(x[p, :c]) · (raw[p] > threshold), the CSPN confidence φ;
// - BLEND: α = softmax(x[p, :3]) into y, and out[p] = α0·d0[p] + α1·m[p] + α2·l[p] (eq. 8).
// y is [npix, c], dense.
#import grid

struct Params {
    npix: u32,
    c: u32,
    x_stride: u32,
    threshold: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
#ifdef SIGMOID_MASK
@group(0) @binding(2) var<storage, read> raw: array<f32>;
#endif
#ifdef BLEND
@group(0) @binding(2) var<storage, read> d0: array<f32>;
@group(0) @binding(3) var<storage, read> mid: array<f32>;
@group(0) @binding(4) var<storage, read> last: array<f32>;
@group(0) @binding(6) var<storage, read_write> out: array<f32>;
#endif
@group(0) @binding(5) var<storage, read_write> y: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    if (i >= p.npix) {
        return;
    }
    let xb = i * p.x_stride;
    let yb = i * p.c;
#ifdef SIGMOID_MASK
    let valid = select(0.0, 1.0, raw[i] > p.threshold);
    for (var j = 0u; j < p.c; j++) {
        y[yb + j] = valid / (1.0 + exp(-x[xb + j]));
    }
#else
    var m = x[xb];
    for (var j = 1u; j < p.c; j++) {
        m = max(m, x[xb + j]);
    }
    var s = 0.0;
    for (var j = 0u; j < p.c; j++) {
        s += exp(x[xb + j] - m);
    }
    for (var j = 0u; j < p.c; j++) {
        y[yb + j] = exp(x[xb + j] - m) / s;
    }
#ifdef BLEND
    let e0 = exp(x[xb] - m) / s;
    let e1 = exp(x[xb + 1u] - m) / s;
    let e2 = exp(x[xb + 2u] - m) / s;
    out[i] = e0 * d0[i] + e1 * mid[i] + e2 * last[i];
#endif
#endif
}
