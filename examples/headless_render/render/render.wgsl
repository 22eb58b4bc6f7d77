// The headless renderer example's two draws, both reading dcirnet's completed depth (an R32Float
// texture, which is not filterable: every read is a textureLoad, no sampler).
// - vs_fullscreen + fs_colormap: one triangle covering the viewport; each pixel shows the depth
//   of its frame texel through a colour look-up table (Turbo), holes black.
// - vs_points + fs_points: one point per frame pixel (vertex_index = v * width + u), back-projected
//   with the pinhole intrinsics, seen from the `view_proj` camera, coloured by the RGB frame.

struct View {
    // World (x right, y up, z towards the viewer) to clip space.
    view_proj: mat4x4<f32>,
    // fx, fy, cx, cy in frame pixels.
    intrinsics: vec4<f32>,
    // Colour map: depth at the first LUT entry used, depth at the last, where on the LUT (0..1)
    // the nearest depth sits.
    range: vec4<f32>,
    // The colour map's viewport: x, y, width, height in target pixels.
    viewport: vec4<f32>,
    // Frame width, height.
    frame: vec4<u32>,
}

@group(0) @binding(0) var<uniform> view: View;
@group(0) @binding(1) var depth_tex: texture_2d<f32>;
@group(0) @binding(2) var rgb_tex: texture_2d<f32>;
@group(0) @binding(3) var lut: texture_2d<f32>;

// Finite and positive; NaN fails both comparisons.
fn valid_depth(d: f32) -> bool {
    return d > 0.0 && d <= 3.4e38;
}

@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // (-1, 1), (3, 1), (-1, -3): one triangle over the whole viewport.
    let x = f32((i << 1u) & 2u);
    let y = f32(i & 2u);
    return vec4<f32>(x * 2.0 - 1.0, 1.0 - y * 2.0, 0.0, 1.0);
}

@fragment
fn fs_colormap(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let size = vec2<i32>(view.frame.xy);
    let q = (pos.xy - view.viewport.xy) / view.viewport.zw * vec2<f32>(size);
    let texel = clamp(vec2<i32>(floor(q)), vec2<i32>(0), size - vec2<i32>(1));
    let d = textureLoad(depth_tex, texel, 0).r;
    if (!valid_depth(d)) {
        return vec4<f32>(0.0, 0.0, 0.0, 1.0);
    }
    let lo = view.range.x;
    let span = view.range.y - view.range.x;
    let t0 = view.range.z;
    var s = 0.5;
    if (span > 0.0) {
        s = clamp((d - lo) / span, 0.0, 1.0);
    }
    let t = t0 + (1.0 - t0) * s;
    let entries = i32(textureDimensions(lut).x);
    let k = clamp(i32(round(t * f32(entries - 1))), 0, entries - 1);
    return vec4<f32>(textureLoad(lut, vec2<i32>(k, 0), 0).rgb, 1.0);
}

struct PointOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) colour: vec3<f32>,
}

@vertex
fn vs_points(@builtin(vertex_index) i: u32) -> PointOut {
    let w = view.frame.x;
    let uv = vec2<u32>(i % w, i / w);
    let z = textureLoad(depth_tex, vec2<i32>(uv), 0).r;
    var out: PointOut;
    out.colour = textureLoad(rgb_tex, vec2<i32>(uv), 0).rgb;
    if (!valid_depth(z)) {
        // Outside the clip volume: the point is dropped.
        out.pos = vec4<f32>(2.0, 2.0, 2.0, 1.0);
        return out;
    }
    let k = view.intrinsics;
    let x = (f32(uv.x) - k.z) * z / k.x;
    let y = (f32(uv.y) - k.w) * z / k.y;
    // The camera frame (x right, y down, z forward) as a y-up, right-handed world.
    out.pos = view.view_proj * vec4<f32>(x, -y, -z, 1.0);
    return out;
}

@fragment
fn fs_points(in: PointOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.colour, 1.0);
}
