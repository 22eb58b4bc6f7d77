// Bilinear sampling as PyTorch's F.interpolate computes it (mode 'bilinear',
// align_corners=False, an explicit output size): for output row o of a map resized from `n`
// rows, src = max((o + 0.5)·scale − 0.5, 0) with scale = n / out in f32, i0 = floor(src),
// i1 = min(i0 + 1, n − 1), weight src − i0 on i1; the same for columns. A kernel mixes the
// four values as (1 − ly)·((1 − lx)·v00 + lx·v01) + ly·((1 − lx)·v10 + lx·v11).
struct Bilinear {
    y0: u32,
    y1: u32,
    x0: u32,
    x1: u32,
    ly: f32,
    lx: f32,
}

fn bilinear(oy: u32, ox: u32, in_h: u32, in_w: u32, scale_y: f32, scale_x: f32) -> Bilinear {
    var b: Bilinear;
    let sy = max((f32(oy) + 0.5) * scale_y - 0.5, 0.0);
    let sx = max((f32(ox) + 0.5) * scale_x - 0.5, 0.0);
    b.y0 = min(u32(sy), in_h - 1u);
    b.x0 = min(u32(sx), in_w - 1u);
    b.y1 = min(b.y0 + 1u, in_h - 1u);
    b.x1 = min(b.x0 + 1u, in_w - 1u);
    b.ly = sy - f32(b.y0);
    b.lx = sx - f32(b.x0);
    return b;
}
