// Space-to-depth with zero padding: x [H, W, C] -> out [ceil(H/b), ceil(W/b), b·b·C], block
// element (dy, dx) at channel offset (dx·b + dy)·C. With b = 2 this is Swin's patch-merging gather
// (x0 = (0,0), x1 = (1,0), x2 = (0,1), x3 = (1,1)), odd grids padded; with b = 4 it lays the
// image out for the patch-embedding GEMM (the image padded to a multiple of 4).
#import grid

struct Params {
    h: u32,
    w: u32,
    c: u32,
    b: u32,
    ho: u32,
    wo: u32,
    total: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    if (i >= p.total) {
        return;
    }
    let depth = p.b * p.b * p.c;
    let token = i / depth;
    let k = i % depth;
    let blk = k / p.c;
    let ci = k % p.c;
    let dx = blk / p.b;
    let dy = blk % p.b;
    let y = (token / p.wo) * p.b + dy;
    let xx = (token % p.wo) * p.b + dx;
    var v = 0.0;
    if (y < p.h && xx < p.w) {
        v = x[(y * p.w + xx) * p.c + ci];
    }
    out[i] = v;
}
