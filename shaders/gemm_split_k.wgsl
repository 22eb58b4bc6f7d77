// The second dispatch of a split-K GEMM (GPU profile; `gemm::SplitK` in src/ops/gemm.rs): the
// GEMM stored `splits` partial products of C, each over a part of K, as [splits, M, N]; this
// adds them in part order (a fixed order, so runs are reproducible), adds C's value when
// accumulating, and applies the epilogue. One invocation per entry of C.
#import grid
#import epilogue

@group(0) @binding(1) var<storage, read> partial: array<f32>;
#import scalar_c

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
    let mn = p.m * p.n;
    if (i >= mn) {
        return;
    }
    var x = 0.0;
    for (var z = 0u; z < p.splits; z++) {
        x += partial[z * mn + i];
    }
    if (p.accum != 0u) {
        x += f32(c[i]);
    }
    c[i] = CT(epilogue(x, i / p.n, i % p.n));
}
