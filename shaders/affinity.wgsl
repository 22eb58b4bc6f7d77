// CSPN++ affinity normalisation (eq. 6, BP-Net GenKernel): for each pixel, the k²−1 raw
// neighbour weights a (channels x_off.. of pixel stride x_stride) become a / (Σ|a| + 1e-6), and
// the centre weight 1 − Σ(a / (Σ|a| + 1e-6)) is inserted at the middle index, giving the k²
// weights of the local kernel (tap (dy + r)·k + (dx + r)). They are stored four taps a texel in
// layers layer0.. of the packed kernels (a texture-held tensor, `Layout::Texture`), the last
// texel's taps past k² zero. One invocation per pixel; sums in channel order.
#import grid

struct Params {
    npix: u32,
    // k² − 1
    n: u32,
    x_stride: u32,
    x_off: u32,
    // The map's width.
    w: u32,
    layer0: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(5) var kern: texture_storage_2d_array<rgba32float, write>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    if (i >= p.npix) {
        return;
    }
    let xb = i * p.x_stride + p.x_off;
    var l1 = 0.0;
    for (var j = 0u; j < p.n; j++) {
        l1 += abs(a[xb + j]);
    }
    let d = l1 + 1e-6;
    // Taps in order, so Σ runs in channel order; the centre's texel waits for the whole Σ.
    let half = p.n / 2u;
    let xy = vec2<u32>(i % p.w, i / p.w);
    var sum = 0.0;
    var centre = vec4<f32>(0.0);
    for (var q = 0u; q * 4u < p.n + 1u; q++) {
        var texel = vec4<f32>(0.0);
        for (var c = 0u; c < 4u; c++) {
            let t = q * 4u + c;
            // Tap t: raw weight t before the centre, t − 1 after it.
            if (t != half && t <= p.n) {
                let v = a[xb + select(t, t - 1u, t > half)] / d;
                sum += v;
                texel[c] = v;
            }
        }
        if (q == half / 4u) {
            centre = texel;
        } else {
            textureStore(kern, xy, p.layer0 + q, texel);
        }
    }
    centre[half % 4u] = 1.0 - sum;
    textureStore(kern, xy, p.layer0 + half / 4u, centre);
}
