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
// texel store cannot write apart: each invocation gathers its layer's channels from all maps.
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
    // Unused entries have c = 0 (their binding is another map's, never read).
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
// Channel k of map I at output pixel (oy, ox).
fn sample${I}(s: Source, oy: u32, ox: u32, k: u32) -> f32 {
    if (s.in_h == p.h && s.in_w == p.w) {
        return x${I}[(oy * p.w + ox) * s.x_stride + k];
    }
    let b = bilinear(oy, ox, s.in_h, s.in_w, s.scale_y, s.scale_x);
    let v00 = x${I}[(b.y0 * s.in_w + b.x0) * s.x_stride + k];
    let v01 = x${I}[(b.y0 * s.in_w + b.x1) * s.x_stride + k];
    let v10 = x${I}[(b.y1 * s.in_w + b.x0) * s.x_stride + k];
    let v11 = x${I}[(b.y1 * s.in_w + b.x1) * s.x_stride + k];
    let top = (1.0 - b.lx) * v00 + b.lx * v01;
    let bottom = (1.0 - b.lx) * v10 + b.lx * v11;
    return (1.0 - b.ly) * top + b.ly * bottom;
}
#endfor
#endif

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    if (i >= p.npix * p.layers) {
        return;
    }
    let pix = i % p.npix;
    let layer = i / p.npix;
    let xy = vec2<u32>(pix % p.w, pix / p.w);
#ifdef CONCAT
    var texel = vec4<f32>(0.0);
#for I in 0..4
    {
        let s = p.src[${I}];
#for C in 0..4
        {
            let ch = 4u * layer + ${C}u;
            if (ch >= s.first && ch < s.first + s.c) {
                texel[${C}] = sample${I}(s, xy.y, xy.x, ch - s.first);
            }
        }
#endfor
    }
#endfor
    textureStore(out, xy, layer, texel);
#else
    textureStore(out, xy, layer, x[pix * p.x_stride + p.x_off + layer]);
#endif
}
