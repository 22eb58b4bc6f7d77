// A channels-last map in a buffer to a texture-held one (`Layout::Texture`): channels
// x_off .. x_off + 4·layers of each pixel (pixel stride x_stride, both in vec4s) become layers
// 0 .. layers of its texel. A plain copy cannot do it: a buffer-to-texture copy keeps a pixel's
// channels together, where the layers hold them apart. One invocation per (pixel, layer), the
// pixel fastest, so that neighbouring lanes write neighbouring texels of one layer.
#import grid

struct Params {
    npix: u32,
    // The map's width.
    w: u32,
    x_stride: u32,
    x_off: u32,
    layers: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(5) var out: texture_storage_2d_array<rgba32float, write>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    if (i >= p.npix * p.layers) {
        return;
    }
    let pix = i % p.npix;
    let layer = i / p.npix;
    let xy = vec2<u32>(pix % p.w, pix / p.w);
    textureStore(out, xy, layer, x[pix * p.x_stride + p.x_off + layer]);
}
