// Workgroup counts past 65535 are folded into two dimensions by the host (`graph::grid`);
// this recovers the linear workgroup index.
fn linear_group(wid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wid.x + wid.y * nwg.x;
}
