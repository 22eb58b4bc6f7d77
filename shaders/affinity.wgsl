// CSPN++ affinity normalisation (eq. 6, BP-Net GenKernel): for each pixel, the k²−1 raw
// neighbour weights a (channels x_off.. of pixel stride x_stride) become a / (Σ|a| + 1e-6), and
// the centre weight 1 − Σ(a / (Σ|a| + 1e-6)) is inserted at the middle index, giving the k²
// weights of the local kernel (tap (dy + r)·k + (dx + r)) at channels y_off.. of the packed
// kernel tensor (pixel stride y_stride), followed by y_pad zero channels. One invocation per
// pixel; sums in channel order.
#import grid

struct Params {
    npix: u32,
    // k² − 1
    n: u32,
    x_stride: u32,
    x_off: u32,
    y_stride: u32,
    y_off: u32,
    y_pad: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(5) var<storage, read_write> kern: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    if (i >= p.npix) {
        return;
    }
    let xb = i * p.x_stride + p.x_off;
    let yb = i * p.y_stride + p.y_off;
    var l1 = 0.0;
    for (var j = 0u; j < p.n; j++) {
        l1 += abs(a[xb + j]);
    }
    let d = l1 + 1e-6;
    var sum = 0.0;
    let half = p.n / 2u;
    for (var j = 0u; j < p.n; j++) {
        let v = a[xb + j] / d;
        sum += v;
        kern[yb + j + select(0u, 1u, j >= half)] = v;
    }
    kern[yb + half] = 1.0 - sum;
    for (var j = 0u; j < p.y_pad; j++) {
        kern[yb + p.n + 1u + j] = 0.0;
    }
}
