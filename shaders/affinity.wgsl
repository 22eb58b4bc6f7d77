// CSPN++ affinity normalisation (eq. 6, BP-Net GenKernel): for each pixel, the k²−1 raw
// neighbour weights a (channels x_off.. of pixel stride x_stride) become a / (Σ|a| + 1e-6), and
// the centre weight 1 − Σ(a / (Σ|a| + 1e-6)) is inserted at the middle index, giving the k²
// weights of the local kernel (tap (dy + r)·k + (dx + r)). They are stored four taps a texel in
// layers layer0.. of the packed kernels (a texture-held tensor, `Layout::Texture`), the last
// texel's taps past k² zero. One invocation per pixel; sums in channel order.
// Unrolled for one kernel size, so that each raw weight is read once and kept in a register
// (a loop over a private array or a second pass of reads cost more on lavapipe,
// notes/thin-layers.md). Defines: N = k² − 1, HALF = N / 2 (the centre tap), TAPS = k²,
// KQ = ceil(k² / 4) (texels), TAPS4 = 4·KQ.
#import grid

struct Params {
    npix: u32,
    x_stride: u32,
    x_off: u32,
    // The map's width.
    w: u32,
    layer0: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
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
#for J in 0..N
    let a${J} = a[xb + ${J}u];
#endfor
    var l1 = 0.0;
#for J in 0..N
    l1 += abs(a${J});
#endfor
    let d = l1 + 1e-6;
    var sum = 0.0;
#for J in 0..N
    let v${J} = a${J} / d;
    sum += v${J};
#endfor
    // Tap t: weight t before the centre, t − 1 after it.
#for T in 0..HALF
    let w${T} = v${T};
#endfor
    let w${HALF} = 1.0 - sum;
#for J in HALF..N
    let w${J+1} = v${J};
#endfor
#for T in TAPS..TAPS4
    let w${T} = 0.0;
#endfor
    let xy = vec2<u32>(i % p.w, i / p.w);
#for Q in 0..KQ
    textureStore(kern, xy, p.layer0 + ${Q}u, vec4<f32>(w${4*Q}, w${4*Q+1}, w${4*Q+2}, w${4*Q+3}));
#endfor
}
