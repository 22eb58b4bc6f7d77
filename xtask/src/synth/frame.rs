//! One rendered perspective: every per-pixel map the writer and the sensor model need, from
//! one primary ray per pixel (ground truth, material, what lies behind glass, the mirror-image
//! distance on metal, highlight strength) plus the finished 8-bit RGB.

use super::geometry::Vec3;
use super::scene::{Camera, Material, Scene, CODE_BACKGROUND};
use super::sensor;
use super::shade::{highlights, radiance, shade_hit, FAR};
use rand::Rng;

/// No object under the pixel.
pub const NO_OBJECT: u8 = u8::MAX;

/// The maps of one frame, row-major `width×height`.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// 8-bit sRGB, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Ground-truth depth (camera z, metres) of the first surface; 0 where nothing is.
    pub gt: Vec<f32>,
    /// `material1.png` codes.
    pub material: Vec<u8>,
    /// Index of the scene object hit ([`NO_OBJECT`]: none).
    pub object: Vec<u8>,
    /// Cosine between the surface normal and the view ray (1 facing, 0 grazing).
    pub facing: Vec<f32>,
    /// Camera z of the first opaque surface seen through glass (the true depth elsewhere;
    /// 0: only the environment behind).
    pub behind: Vec<f32>,
    /// Camera z of the mirror image seen in metal (0 where the reflection sees nothing).
    pub mirror: Vec<f32>,
    /// Luminance of the light sources' highlight on glass and metal.
    pub highlight: Vec<f32>,
    /// The simulated raw sensor depth, metres (0 = missing).
    pub raw: Vec<f32>,
}

/// Sub-pixel offsets of the anti-aliased (glass and metal) pixels: a rotated grid.
const SUBPIXELS: [(f32, f32); 4] = [
    (-0.125, -0.375),
    (0.375, -0.125),
    (0.125, 0.375),
    (-0.375, 0.125),
];

/// Rec. 709 luminance of a linear colour.
fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// A standard normal sample (Box–Muller).
pub fn gauss(rng: &mut impl Rng) -> f32 {
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// Renders `scene` from `cam`, then simulates the sensor; `rng` drives the noise.
pub fn render(scene: &Scene, cam: &Camera, rng: &mut impl Rng) -> Frame {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let n = w * h;
    let mut f = Frame {
        width: cam.width,
        height: cam.height,
        rgb: vec![0; 3 * n],
        gt: vec![0.0; n],
        material: vec![CODE_BACKGROUND; n],
        object: vec![NO_OBJECT; n],
        facing: vec![0.0; n],
        behind: vec![0.0; n],
        mirror: vec![0.0; n],
        highlight: vec![0.0; n],
        raw: Vec::new(),
    };
    // Exposure and white balance of this shot.
    let exposure = rng.random_range(0.85..1.25f32);
    let balance = [
        rng.random_range(0.92..1.08f32),
        1.0,
        rng.random_range(0.92..1.08f32),
    ];
    let noise = rng.random_range(0.004..0.012f32);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let ray = cam.ray(x as f32, y as f32);
            let colour = match scene.intersect(&ray, FAR) {
                None => radiance(scene, &ray, 0).rgb,
                Some(hit) => {
                    let obj = &scene.objects[hit.object];
                    let p = ray.at(hit.t);
                    let z = cam.depth_of(p);
                    let t = shade_hit(scene, &ray, &hit, 0);
                    f.gt[i] = z;
                    f.material[i] = obj.code();
                    f.object[i] = hit.object as u8;
                    f.facing[i] = hit.n.dot(ray.d).abs();
                    match obj.material {
                        Material::Diffuse(_) => f.behind[i] = z,
                        Material::Transparent { .. } => {
                            f.behind[i] = t.end.map_or(0.0, |e| cam.depth_of(e).max(0.0));
                        }
                        Material::Specular { .. } => {
                            f.behind[i] = z;
                            let dz = ray.d.dot(cam.forward);
                            f.mirror[i] = t.path.map_or(0.0, |l| l * dz);
                        }
                    }
                    if matches!(obj.material, Material::Diffuse(_)) {
                        t.rgb
                    } else {
                        let s = highlights(scene, p, hit.n, ray.d, 300.0);
                        f.highlight[i] = luminance(s);
                        // Refraction and reflection squeeze textures: four sub-pixel rays.
                        let mut sum = Vec3::default();
                        for (dx, dy) in SUBPIXELS {
                            let r = cam.ray(x as f32 + dx, y as f32 + dy);
                            sum += radiance(scene, &r, 0).rgb;
                        }
                        sum * 0.25
                    }
                }
            };
            for (c, k) in [colour.x, colour.y, colour.z].into_iter().zip(0..3) {
                let lin = (c * exposure * balance[k]).max(0.0);
                let v = lin.powf(1.0 / 2.2) + noise * gauss(rng) * (0.5 + lin.min(1.0));
                f.rgb[3 * i + k] = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
    }
    f.raw = sensor::simulate(&f, rng);
    f
}
