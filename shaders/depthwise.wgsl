// Depthwise 3x3 convolution (groups = C, stride 1, zero padding 1) over a channels-last map
// [h, w, C]: y[p, c] = act(Σ_tap w[tap, c]·x[p + tap, c] + b[c]), the weight re-laid out to
// [9, C] (tap = ky·3 + kx) so that channels are contiguous. One invocation per (pixel, channel
// group). Flags: VEC4 (C a multiple of 4), RELU.
#import grid

struct Params {
    h: u32,
    w: u32,
    c: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
#import lanes
@group(0) @binding(1) var<storage, read> x: array<V>;
@group(0) @binding(2) var<storage, read> wt: array<V>;
@group(0) @binding(3) var<storage, read> bias: array<V>;
@group(0) @binding(5) var<storage, read_write> y: array<V>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    let nq = p.c / LANES;
    if (i >= p.h * p.w * nq) {
        return;
    }
    let q = i % nq;
    let pix = i / nq;
    let py = pix / p.w;
    let px = pix - py * p.w;
    var acc = bias[q];
#for KY in 0..3
    {
        let yy = i32(py) + ${KY}i - 1i;
        if (yy >= 0 && yy < i32(p.h)) {
#for KX in 0..3
            {
                let xx = i32(px) + ${KX}i - 1i;
                if (xx >= 0 && xx < i32(p.w)) {
                    acc += wt[${KY}u * 3u * nq + ${KX}u * nq + q] * x[(u32(yy) * p.w + u32(xx)) * nq + q];
                }
            }
#endfor
        }
    }
#endfor
#ifdef RELU
    acc = max(acc, V(0.0));
#endif
    y[i] = acc;
}
