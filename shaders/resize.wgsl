// Resampling of channels-last maps [h, w, C]: bilinear resize (snippet bilinear) or, with POOL,
// adaptive average pooling with PyTorch's bin edges [floor(o·in/out), ceil((o + 1)·in/out)).
// The input's channels x_off..x_off+nch of pixel stride x_stride are read; the output's channels
// y_off..y_off+nch of pixel stride y_stride are written (a slice of a concatenation); output
// channels at or past in_c (of the nch) are written as zero (channel padding).
// ADD: a tensor of the output's shape is added (the UPerNet top-down path L + resize(L')).
// VEC4: channels handled four at a time (nch, in_c, strides and offsets multiples of 4).
#import grid
#import bilinear

struct Params {
    in_h: u32,
    in_w: u32,
    out_h: u32,
    out_w: u32,
    nch: u32,
    in_c: u32,
    x_stride: u32,
    x_off: u32,
    y_stride: u32,
    y_off: u32,
    // in / out, as PyTorch computes them in f32.
    scale_y: f32,
    scale_x: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
#import lanes
@group(0) @binding(1) var<storage, read> x: array<V>;
#ifdef ADD
@group(0) @binding(2) var<storage, read> addend: array<V>;
#endif
@group(0) @binding(5) var<storage, read_write> y: array<V>;

fn at(yy: u32, xx: u32, q: u32) -> V {
    return x[((yy * p.in_w + xx) * p.x_stride + p.x_off) / LANES + q];
}

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    let nq = p.nch / LANES;
    if (i >= p.out_h * p.out_w * nq) {
        return;
    }
    let q = i % nq;
    let pix = i / nq;
    let oy = pix / p.out_w;
    let ox = pix - oy * p.out_w;
    var v = V(0.0);
    if (q * LANES < p.in_c) {
#ifdef POOL
        let y0 = (oy * p.in_h) / p.out_h;
        let y1 = ((oy + 1u) * p.in_h + p.out_h - 1u) / p.out_h;
        let x0 = (ox * p.in_w) / p.out_w;
        let x1 = ((ox + 1u) * p.in_w + p.out_w - 1u) / p.out_w;
        for (var yy = y0; yy < y1; yy++) {
            for (var xx = x0; xx < x1; xx++) {
                v += at(yy, xx, q);
            }
        }
        v = v / f32((y1 - y0) * (x1 - x0));
#else
        if (p.in_h == p.out_h && p.in_w == p.out_w) {
            // The same size: a copy (the concatenations' full-size maps), one read, not four.
            v = at(oy, ox, q);
        } else {
            let b = bilinear(oy, ox, p.in_h, p.in_w, p.scale_y, p.scale_x);
            let top = (1.0 - b.lx) * at(b.y0, b.x0, q) + b.lx * at(b.y0, b.x1, q);
            let bottom = (1.0 - b.lx) * at(b.y1, b.x0, q) + b.lx * at(b.y1, b.x1, q);
            v = (1.0 - b.ly) * top + b.ly * bottom;
        }
#endif
    }
    let o = (pix * p.y_stride + p.y_off) / LANES + q;
#ifdef ADD
    v += addend[o];
#endif
    y[o] = v;
}
