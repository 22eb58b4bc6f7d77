// The A-read of an implicit-GEMM convolution (IM2COL): C row r is output pixel
// (oy, ox) = (r / out_w, r % out_w), and the A value of (r, tap, ci) is channel ci of input pixel
// (oy·stride − pad + ky, ox·stride − pad + kx) with (ky, kx) = (tap / kw, tap % kw); taps outside
// the in_h × in_w grid read zero. The input is channels-last with pixel stride x_stride and the
// conv's channels starting at x_off. RESAMPLE: the input tensor is src_h × src_w and is read
// through a bilinear resize to in_h × in_w (align_corners=False, PyTorch's formula), so a conv
// can consume an upsampled map without it being materialised.
// Indices are in A elements: floats, or vec4s with AVEC4.
#import operands

struct ASrc {
    // First channel of the (top-left) source pixel; with A_TEXTURE the first layer.
    base: u32,
    // A_TEXTURE: the source texel.
    xy: vec2<u32>,
    // RESAMPLE: from the top-left corner to its right and lower neighbours.
    dx: u32,
    dy: u32,
    // RESAMPLE: bilinear weights of the right and lower neighbours.
    lx: f32,
    ly: f32,
    // Inside the conv's input grid (else the value is zero).
    on: bool,
}

// The input coordinate of the (0, 0) tap of C row `row`.
fn conv_origin(row: u32) -> vec2<i32> {
    let oy = row / p.out_w;
    let ox = row - oy * p.out_w;
    return vec2<i32>(i32(oy * p.stride) - i32(p.pad), i32(ox * p.stride) - i32(p.pad));
}

// (ky, kx) of a tap.
fn tap_offset(tap: u32) -> vec2<i32> {
    let ky = tap / p.kw;
    return vec2<i32>(i32(ky), i32(tap - ky * p.kw));
}

fn conv_source(origin: vec2<i32>, t: vec2<i32>) -> ASrc {
    let iy = origin.x + t.x;
    let ix = origin.y + t.y;
    var s: ASrc;
    s.on = iy >= 0 && ix >= 0 && iy < i32(p.in_h) && ix < i32(p.in_w);
    let y = min(u32(max(iy, 0)), p.in_h - 1u);
    let x = min(u32(max(ix, 0)), p.in_w - 1u);
#ifdef RESAMPLE
    let sy = max((f32(y) + 0.5) * p.scale_y - 0.5, 0.0);
    let sx = max((f32(x) + 0.5) * p.scale_x - 0.5, 0.0);
    let y0 = min(u32(sy), p.src_h - 1u);
    let x0 = min(u32(sx), p.src_w - 1u);
    let y1 = min(y0 + 1u, p.src_h - 1u);
    let x1 = min(x0 + 1u, p.src_w - 1u);
    s.ly = sy - f32(y0);
    s.lx = sx - f32(x0);
    s.base = ((y0 * p.src_w + x0) * p.x_stride + p.x_off) / A_LANES;
    s.dx = (x1 - x0) * p.x_stride / A_LANES;
    s.dy = (y1 - y0) * p.src_w * p.x_stride / A_LANES;
#else
#ifdef A_TEXTURE
    s.xy = vec2<u32>(x, y);
    s.base = p.x_off / 4u;
#else
    s.base = ((y * p.in_w + x) * p.x_stride + p.x_off) / A_LANES;
#endif
#endif
    return s;
}

// Element kk (channels, or channel quads with AVEC4) of a direct (not resampled) source: zero
// outside the grid.
fn a_load(s: ASrc, kk: u32) -> AV {
#ifdef A_TEXTURE
    // The coordinates are clamped into the grid above, so the fetch is in range.
    return select(AV(0.0), textureLoad(a_tex, s.xy, s.base + kk, 0), s.on);
#else
    return select(AV(0.0), a_at(s.base + kk), s.on);
#endif
}
