// Elementwise binary ops over flat tensors of equal length: out = a + b (ADD).
// VEC4: length a multiple of 4, processed as vec4.
#import grid

struct Params {
    n: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
#ifdef VEC4
@group(0) @binding(1) var<storage, read> a: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> out: array<vec4<f32>>;
#else
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;
#endif

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
#ifdef VEC4
    let n = p.n / 4u;
#else
    let n = p.n;
#endif
    if (i >= n) {
        return;
    }
#ifdef ADD
    out[i] = a[i] + b[i];
#endif
}
