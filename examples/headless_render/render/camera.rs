//! The point-cloud half's camera (glam).

use super::Scene;
use dcirnet::io::pointcloud::back_project;
use dcirnet::{Error, Result};
use glam::camera::rh::{proj::directx::perspective, view::look_at_mat4};
use glam::{Mat4, Quat, Vec3};

/// The camera of the point-cloud half. The frame's own camera sits at the origin looking down
/// −z (the y-up world of `render.wgsl`); this one looks at the centre of the raw depth's points
/// from that camera's direction swung `degrees` about the vertical, with the frame camera's
/// vertical field of view, just far enough back for 98 % of the points to be in view (a few
/// stray readings do not shrink the picture).
pub fn orbit_camera(scene: &Scene, degrees: f32, aspect: f32) -> Result<Mat4> {
    let points: Vec<Vec3> = back_project(&scene.raw, &scene.intrinsics, None)?
        .iter()
        .map(|p| Vec3::new(p.xyz[0], -p.xyz[1], -p.xyz[2]))
        .collect();
    if points.is_empty() {
        return Err(Error::Shape(
            "the raw depth has no valid pixel to centre the point-cloud view on".into(),
        ));
    }
    let centre = points.iter().sum::<Vec3>() / points.len() as f32;
    let back = Quat::from_rotation_y(degrees.to_radians()) * (-centre).normalize_or(Vec3::Z);
    let right = (-back).cross(Vec3::Y).normalize_or(Vec3::X);
    let up = right.cross(-back);
    let k = &scene.intrinsics;
    let tan_y = k.height as f32 / (2.0 * k.fy as f32);
    let tan_x = aspect * tan_y;
    // The eye distance at which each point is just inside the view.
    let mut needed: Vec<f32> = points
        .iter()
        .map(|&p| {
            let q = p - centre;
            q.dot(back) + (q.dot(right).abs() / tan_x).max(q.dot(up).abs() / tan_y)
        })
        .collect();
    needed.sort_by(f32::total_cmp);
    let distance = (1.05 * needed[(needed.len() - 1) * 98 / 100]).max(1e-3);
    let eye = centre + back * distance;
    // wgpu's clip space is DirectX's: y up, depth 0..1 (what `Mat4::perspective_rh` gave before
    // glam 0.34 moved the camera constructors into `glam::camera`).
    let proj = perspective(
        2.0 * tan_y.atan(),
        aspect,
        0.01 * distance,
        100.0 * distance,
    );
    Ok(proj * look_at_mat4(eye, centre, Vec3::Y))
}
