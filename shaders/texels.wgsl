// Channels-last maps in buffers to a texture-held one (`Layout::Texture`), whose layer q holds
// channels 4q .. 4q + 4 of each pixel's texel. A plain copy cannot do it: a buffer-to-texture
// copy keeps a pixel's channels together, where the layers hold them apart. One invocation per
// (pixel, layer), the pixel fastest, so that neighbouring lanes write neighbouring texels of one
// layer.
// Without CONCAT: channels x_off .. x_off + 4·layers of one map (pixel stride x_stride, both in
// vec4s) become layers 0 .. layers.
// CONCAT: the channel concatenation of up to four maps x0..x3, each resized to the texture's
// grid (snippet bilinear; a map of the grid's size is copied), zero channels after the last.
// A layer's four channels may come from several maps (the refinement's [rgb, D0] quad), which a
// texel store cannot write apart: one invocation per pixel gathers every layer in turn.
#import grid

#ifdef CONCAT
#import bilinear

// One map of the concatenation: its `c` channels are channels first .. first + c of the texel.
struct Source {
    c: u32,
    first: u32,
    // Pixel stride, in floats.
    x_stride: u32,
    in_h: u32,
    in_w: u32,
    _pad: u32,
    // in / out, as PyTorch computes them in f32.
    scale_y: f32,
    scale_x: f32,
}

struct Params {
    npix: u32,
    // The grid's width and height.
    w: u32,
    h: u32,
    layers: u32,
    // Unused entries have c = 0 and start where the last map ends (their binding is another
    // map's, never read).
    src: array<Source, 4>,
}

@group(0) @binding(0) var<uniform> p: Params;
#for I in 0..4
@group(0) @binding(${I+1}) var<storage, read> x${I}: array<f32>;
#endfor
#else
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
#endif
@group(0) @binding(5) var out: texture_storage_2d_array<rgba32float, write>;

#ifdef CONCAT
#for I in 0..4
// Channels of map I at output pixel (oy, ox) into the texels they belong to: `texel` holds the
// channels of the current layer gathered so far, stored once its four are complete. The loop
// bounds and the channel positions are the same for every invocation, so that lavapipe branches
// on them instead of running every map's code for every lane.
fn gather${I}(s: Source, oy: u32, ox: u32, texel: ptr<function, vec4<f32>>) {
    let exact = s.in_h == p.h && s.in_w == p.w;
    let b = bilinear(oy, ox, s.in_h, s.in_w, s.scale_y, s.scale_x);
    let p00 = select((b.y0 * s.in_w + b.x0) * s.x_stride, (oy * p.w + ox) * s.x_stride, exact);
    let p01 = (b.y0 * s.in_w + b.x1) * s.x_stride;
    let p10 = (b.y1 * s.in_w + b.x0) * s.x_stride;
    let p11 = (b.y1 * s.in_w + b.x1) * s.x_stride;
    for (var k = 0u; k < s.c; k++) {
        var v = x${I}[p00 + k];
        if (!exact) {
            let top = (1.0 - b.lx) * v + b.lx * x${I}[p01 + k];
            let bottom = (1.0 - b.lx) * x${I}[p10 + k] + b.lx * x${I}[p11 + k];
            v = (1.0 - b.ly) * top + b.ly * bottom;
        }
        let ch = s.first + k;
        (*texel)[ch % 4u] = v;
        if (ch % 4u == 3u) {
            textureStore(out, vec2<u32>(ox, oy), ch / 4u, *texel);
            *texel = vec4<f32>(0.0);
        }
    }
}
#endfor
#endif

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
#ifdef CONCAT
    if (i >= p.npix) {
        return;
    }
    let oy = i / p.w;
    let ox = i % p.w;
    var texel = vec4<f32>(0.0);
#for I in 0..4
    gather${I}(p.src[${I}], oy, ox, &texel);
#endfor
    // The zero channels after the last map complete the last texel.
    let real = p.src[3].first + p.src[3].c;
    if (real % 4u != 0u) {
        textureStore(out, vec2<u32>(ox, oy), real / 4u, texel);
    }
#else
    if (i >= p.npix * p.layers) {
        return;
    }
    let pix = i % p.npix;
    let layer = i / p.npix;
    let xy = vec2<u32>(pix % p.w, pix / p.w);
    textureStore(out, xy, layer, x[pix * p.x_stride + p.x_off + layer]);
#endif
}
