// CSPN++ propagation (BP-Net's form), fp32. Three kernel sizes k_j = 2·R_j + 1 each keep a
// state, stored together as one vec4 per pixel (D_0, D_1, D_2, 0). One step, per pixel:
//     D_j ← (1 − φ_j)·Σ_{|dy|,|dx| ≤ R_j} K_j[(dy + R_j)·k_j + dx + R_j]·D_j[y + dy, x + dx] + φ_j·raw
// with taps outside the image skipped (zero padding, no renormalisation). The kernels of a pixel
// are packed in one texture-held tensor (`shaders/affinity.wgsl`), four taps a layer: K_0 from
// tap 0, K_1 from KOFF1, K_2 from KOFF2 (KQ layers; a texel fetch costs lavapipe half a
// buffer read at a lane-varying address, notes/thin-layers.md). The texel ending kernel j
// (TAIL0, TAIL1, TAIL2) holds its last tap, then φ_j, the raw depth and 0. The 7x7
// window is unrolled; each invocation computes PX consecutive pixels of a row, loading the row
// segment their windows cover (PX + 2·RM states) once per window row.
// WORKGROUP_ROWS (the GPU profile): a 16×16 workgroup computes a 16×16 tile of pixels, one per
// invocation, from the tile's window rows (16 + 2·RM square, zero outside the image) staged once
// in workgroup memory, so that each state is read from global memory once per step instead of
// KW times; the arithmetic is the same, in the same order.
// INIT: state = (d0, d0, d0, 0). A step with `p.mix` set also writes Σ_j β_j·D_j (M after T/2
// steps, L after T): a parameter, not a variant, so that one compiled step serves all T (lavapipe
// compiles each step variant for about 13 s, notes/cold-start.md). Defines: R0, R1, R2,
// RM = max R, KW = 2·RM + 1, KOFF1, KOFF2, KQ, TAIL0..2; PX and SEG = PX + 2·RM without
// WORKGROUP_ROWS.
#import grid

struct Params {
    h: u32,
    w: u32,
    // Non-zero: the step writes the β mix too.
    mix: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
#ifdef INIT
@group(0) @binding(1) var<storage, read> d0: array<f32>;
#else
@group(0) @binding(1) var<storage, read> state: array<vec4<f32>>;
@group(0) @binding(2) var kern: texture_2d_array<f32>;
// Read and written only when p.mix is set (a step without it binds other tensors here).
@group(0) @binding(6) var<storage, read> beta: array<f32>;
@group(0) @binding(7) var<storage, read_write> mixed: array<f32>;
#endif
@group(0) @binding(5) var<storage, read_write> next: array<vec4<f32>>;

#ifdef WORKGROUP_ROWS
const TILE: u32 = 16u;
// The tile and its halo, rows of SPAN states.
const SPAN: u32 = TILE + 2u * ${RM}u;
var<workgroup> window_rows: array<vec4<f32>, SPAN * SPAN>;

@compute @workgroup_size(16, 16, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let y0 = i32(wid.y * TILE) - ${RM}i;
    let x0 = i32(wid.x * TILE) - ${RM}i;
    for (var e = lid.y * TILE + lid.x; e < SPAN * SPAN; e += TILE * TILE) {
        let yy = y0 + i32(e / SPAN);
        let xx = x0 + i32(e % SPAN);
        let on = yy >= 0 && yy < i32(p.h) && xx >= 0 && xx < i32(p.w);
        let i = u32(clamp(yy, 0i, i32(p.h) - 1i)) * p.w + u32(clamp(xx, 0i, i32(p.w) - 1i));
        window_rows[e] = select(vec4<f32>(0.0), state[i], on);
    }
    workgroupBarrier();
    let px = wid.x * TILE + lid.x;
    let py = wid.y * TILE + lid.y;
    if (px >= p.w || py >= p.h) {
        return;
    }
    let pix = py * p.w + px;
    var kv: array<vec4<f32>, ${KQ}>;
#for Q in 0..KQ
    kv[${Q}] = textureLoad(kern, vec2<u32>(px, py), ${Q}u, 0);
#endfor
    var acc = vec3<f32>(0.0);
#for DY in 0..KW
#for DX in 0..KW
    add_tap(&acc, &kv, ${DY}i - ${RM}i, ${DX}i - ${RM}i, window_rows[(lid.y + ${DY}u) * SPAN + lid.x + ${DX}u]);
#endfor
#endfor
    store(pix, acc, &kv);
}
#else
@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = linear_group(wid, nwg) * 256u + lid.x;
#ifdef INIT
    if (i >= p.h * p.w) {
        return;
    }
    let d = d0[i];
    next[i] = vec4<f32>(d, d, d, 0.0);
#else
    if (i >= p.h * ((p.w + ${PX}u - 1u) / ${PX}u)) {
        return;
    }
    let nxb = (p.w + ${PX}u - 1u) / ${PX}u;
    let py = i32(i / nxb);
    let x0 = i32((i % nxb) * ${PX}u);
    let base = u32(py) * p.w;
    // The PX pixels' kernels (a pixel past the row's end repeats the last one, never stored).
#for P in 0..PX
    let col${P} = u32(min(x0 + ${P}i, i32(p.w) - 1i));
    let pix${P} = base + col${P};
    var kv${P}: array<vec4<f32>, ${KQ}>;
#for Q in 0..KQ
    kv${P}[${Q}] = textureLoad(kern, vec2<u32>(col${P}, u32(py)), ${Q}u, 0);
#endfor
    var acc${P} = vec3<f32>(0.0);
#endfor
#for DY in 0..KW
    {
        let yy = py + ${DY}i - ${RM}i;
        let row_on = yy >= 0 && yy < i32(p.h);
        let row = u32(clamp(yy, 0i, i32(p.h) - 1i)) * p.w;
        // The row segment the PX pixels' windows cover, loaded once.
        var seg: array<vec4<f32>, ${SEG}>;
#for S in 0..SEG
        {
            let xx = x0 + ${S}i - ${RM}i;
            let on = row_on && xx >= 0 && xx < i32(p.w);
            seg[${S}] = select(vec4<f32>(0.0), state[row + u32(clamp(xx, 0i, i32(p.w) - 1i))], on);
        }
#endfor
#for P in 0..PX
#for DX in 0..KW
        add_tap(&acc${P}, &kv${P}, ${DY}i - ${RM}i, ${DX}i - ${RM}i, seg[${P}u + ${DX}u]);
#endfor
#endfor
    }
#endfor
#for P in 0..PX
    if (x0 + ${P}i < i32(p.w)) {
        store(pix${P}, acc${P}, &kv${P});
    }
#endfor
#endif
}
#endif

#ifndef INIT
// Adds tap (dy, dx) of each of the three kernels that contains it, times state s, to acc.
fn add_tap(acc: ptr<function, vec3<f32>>, kv: ptr<function, array<vec4<f32>, ${KQ}>>, dy: i32, dx: i32, s: vec4<f32>) {
    if (abs(dy) <= ${R0}i && abs(dx) <= ${R0}i) {
        let t = clamp((dy + ${R0}i) * (2i * ${R0}i + 1i) + dx + ${R0}i, 0i, 4i * ${KQ}i - 1i);
        (*acc).x += (*kv)[t / 4i][t % 4i] * s.x;
    }
    if (abs(dy) <= ${R1}i && abs(dx) <= ${R1}i) {
        let t = clamp(${KOFF1}i + (dy + ${R1}i) * (2i * ${R1}i + 1i) + dx + ${R1}i, 0i, 4i * ${KQ}i - 1i);
        (*acc).y += (*kv)[t / 4i][t % 4i] * s.y;
    }
    if (abs(dy) <= ${R2}i && abs(dx) <= ${R2}i) {
        let t = clamp(${KOFF2}i + (dy + ${R2}i) * (2i * ${R2}i + 1i) + dx + ${R2}i, 0i, 4i * ${KQ}i - 1i);
        (*acc).z += (*kv)[t / 4i][t % 4i] * s.z;
    }
}

// Writes pixel i's next states from its sums acc and the φ and raw depth in its kernels' texels.
fn store(i: u32, acc: vec3<f32>, kv: ptr<function, array<vec4<f32>, ${KQ}>>) {
    let f = vec3<f32>((*kv)[${TAIL0}].y, (*kv)[${TAIL1}].y, (*kv)[${TAIL2}].y);
    let raw = (*kv)[${TAIL0}].z;
    let d = (1.0 - f) * acc + f * raw;
    next[i] = vec4<f32>(d, 0.0);
    if (p.mix != 0u) {
        mixed[i] = beta[i * 3u] * d.x + beta[i * 3u + 1u] * d.y + beta[i * 3u + 2u] * d.z;
    }
}
#endif
