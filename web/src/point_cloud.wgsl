// The page's point-cloud view: one vertex per completed pixel, placed in the camera frame
// (metres; x right, y down, z forward) and coloured by the RGB image.

struct View {
    view_proj: mat4x4<f32>,
}

@group(0) @binding(0) var<uniform> view: View;

struct Point {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
}

@vertex
fn vs(@location(0) position: vec3<f32>, @location(1) colour: vec4<f32>) -> Point {
    return Point(view.view_proj * vec4<f32>(position, 1.0), colour);
}

@fragment
fn fs(p: Point) -> @location(0) vec4<f32> {
    return vec4<f32>(p.colour.rgb, 1.0);
}
