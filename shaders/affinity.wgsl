// CSPN++ affinity normalisation (eq. 6, BP-Net GenKernel): for each pixel, the k²−1 raw
// neighbour weights a (channels x_off.. of pixel stride x_stride) become a / (Σ|a| + 1e-6), and
// the centre weight 1 − Σ(a / (Σ|a| + 1e-6)) is inserted at the middle index, giving the k²
// weights of the local kernel (tap (dy + r)·k + (dx + r)). They are stored four taps a texel in
// layers layer0.. of the packed kernels (a texture-held tensor, `Layout::Texture`). k² of an odd
// k is one more than a multiple of 4, so the last texel has three slots past the taps: they
// hold the pixel's φ of this kernel size (channel p.phi_channel of φ), its raw depth and 0, so
// that a propagation step finds them among the texels it fetches anyway instead of reading
// φ and the raw depth from buffers (notes/thin-layers.md). One invocation per pixel; sums in
// channel order. Unrolled for one kernel size, so that each raw weight is read once and kept in
// a register (a loop over a private array or a second pass of reads cost more on lavapipe).
// Defines: N = k² − 1, NQ = N / 4 (vec4s read), HALF = N / 2 (the centre tap), TAPS = k²,
// KQ = (k² + 3) / 4 (texels).
#import grid

struct Params {
    npix: u32,
    x_stride: u32,
    x_off: u32,
    // The map's width.
    w: u32,
    layer0: u32,
    // The kernel size's channel of φ (0, 1 or 2).
    phi_channel: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> phi: array<f32>;
@group(0) @binding(3) var<storage, read> raw: array<f32>;
@group(0) @binding(5) var kern: texture_storage_2d_array<rgba32float, write>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    if (i >= p.npix) {
        return;
    }
    // x_stride and x_off are channel quads here (checked where the op is built).
    let xb = (i * p.x_stride + p.x_off) / 4u;
#for Q in 0..NQ
    let q${Q} = a[xb + ${Q}u];
    let a${4*Q} = q${Q}.x;
    let a${4*Q+1} = q${Q}.y;
    let a${4*Q+2} = q${Q}.z;
    let a${4*Q+3} = q${Q}.w;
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
    let w${TAPS} = phi[i * 3u + p.phi_channel];
    let w${TAPS+1} = raw[i];
    let w${TAPS+2} = 0.0;
    let xy = vec2<u32>(i % p.w, i / p.w);
#for Q in 0..KQ
    textureStore(kern, xy, p.layer0 + ${Q}u, vec4<f32>(w${4*Q}, w${4*Q+1}, w${4*Q+2}, w${4*Q+3}));
#endfor
}
