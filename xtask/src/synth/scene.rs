//! A random tabletop scene — a textured table, an optional back wall, 3–7 objects standing on
//! the table, lights and an environment — and the random camera poses that look at it.

use super::geometry::{Frame, Primitive, Ray, Solid, Vec3};
use super::texture::{random_colour, Texture};
use rand::Rng;

/// Refractive index of the transparent objects (glass, clear plastic).
pub const IOR: f32 = 1.45;

/// What an object is made of.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    /// Textured Lambert with a faint highlight.
    Diffuse(Texture),
    /// Glass: a tint per crossing and an absorption per metre inside (per channel).
    Transparent { tint: Vec3, absorb: Vec3 },
    /// Polished metal: mirror reflection filtered by `tint`.
    Specular { tint: Vec3 },
}

/// Material codes of `material1.png` (DREDS' numbering): 0 table, wall or nothing.
pub const CODE_BACKGROUND: u8 = 0;
/// Material code of diffuse objects.
pub const CODE_DIFFUSE: u8 = 1;
/// Material code of transparent objects (the TransCG mask).
pub const CODE_TRANSPARENT: u8 = 2;
/// Material code of specular objects.
pub const CODE_SPECULAR: u8 = 3;

/// The object shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    Table,
    Wall,
    Box,
    Cylinder,
    Sphere,
    Bottle,
    Cup,
}

/// One solid with its pose and material.
#[derive(Clone, Debug)]
pub struct Object {
    pub shape: Shape,
    pub frame: Frame,
    pub solid: Solid,
    pub material: Material,
    /// World-space bounding sphere.
    pub bound: (Vec3, f32),
}

impl Object {
    fn new(shape: Shape, frame: Frame, solid: Solid, material: Material) -> Object {
        let (c, r) = solid.bound();
        Object {
            shape,
            bound: (frame.point_to_world(c), r),
            frame,
            solid,
            material,
        }
    }

    /// Where `r` enters the bounding sphere (negative from inside); `None` if it misses it
    /// (or it lies wholly behind the ray's origin).
    pub fn bound_entry(&self, r: &Ray) -> Option<f32> {
        let oc = r.o - self.bound.0;
        let b = oc.dot(r.d);
        let c = oc.dot(oc) - self.bound.1 * self.bound.1;
        let disc = b * b - c;
        (disc >= 0.0 && (c <= 0.0 || b <= 0.0)).then(|| -b - disc.sqrt())
    }

    /// The `material1.png` code.
    pub fn code(&self) -> u8 {
        match (self.shape, self.material) {
            (Shape::Table | Shape::Wall, _) => CODE_BACKGROUND,
            (_, Material::Diffuse(_)) => CODE_DIFFUSE,
            (_, Material::Transparent { .. }) => CODE_TRANSPARENT,
            (_, Material::Specular { .. }) => CODE_SPECULAR,
        }
    }

    /// Texture coordinates of a world point on the surface with world normal `n`: the local
    /// plane most facing the normal.
    pub fn uv(&self, p: Vec3, n: Vec3) -> (f32, f32) {
        let (q, m) = (self.frame.point_to_local(p), self.frame.dir_to_local(n));
        let (ax, ay, az) = (m.x.abs(), m.y.abs(), m.z.abs());
        if ay >= ax && ay >= az {
            (q.x, q.z)
        } else if ax >= az {
            (q.z, q.y)
        } else {
            (q.x, q.y)
        }
    }
}

/// A point light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub pos: Vec3,
    pub colour: Vec3,
}

/// The surroundings seen where no geometry is: a vertical gradient with bright window patches
/// (which make the reflections on glass and metal structured).
#[derive(Clone, Debug, PartialEq)]
pub struct Environment {
    pub up: Vec3,
    pub down: Vec3,
    /// `(direction, cosine of the half-angle, colour)`.
    pub windows: Vec<(Vec3, f32, Vec3)>,
}

impl Environment {
    /// The colour seen along the unit direction `d`.
    pub fn colour(&self, d: Vec3) -> Vec3 {
        let mut c = self.down.lerp(self.up, 0.5 + 0.5 * d.y);
        for &(w, cos, col) in &self.windows {
            let k = d.dot(w);
            if k > cos {
                c += col * ((k - cos) / (1.0 - cos) * 4.0).min(1.0);
            }
        }
        c
    }
}

/// Where a ray meets the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    /// The solid's outward normal (world).
    pub n: Vec3,
    /// Whether the ray enters the solid there (else it leaves: it was inside).
    pub entering: bool,
    /// Index into [`Scene::objects`].
    pub object: usize,
}

/// A whole scene; `objects[0]` is the table, then the wall if any, then the objects on it.
#[derive(Clone, Debug)]
pub struct Scene {
    pub table: Frame,
    pub objects: Vec<Object>,
    pub lights: Vec<Light>,
    pub ambient: f32,
    pub env: Environment,
}

/// Rays start this far past a surface to avoid hitting it again.
pub const T_MIN: f32 = 1e-4;

impl Scene {
    /// The nearest crossing of `r` with any surface in `(T_MIN, t_max)`.
    pub fn intersect(&self, r: &Ray, t_max: f32) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut limit = t_max;
        for (i, o) in self.objects.iter().enumerate() {
            if o.bound_entry(r).is_none_or(|t| t > limit) {
                continue;
            }
            let local = o.frame.ray_to_local(r);
            if let Some((x, entering)) = o.solid.first_crossing(&local, T_MIN) {
                if x.t < limit {
                    limit = x.t;
                    best = Some(Hit {
                        t: x.t,
                        n: o.frame.dir_to_world(x.n),
                        entering,
                        object: i,
                    });
                }
            }
        }
        best
    }

    /// The light reaching `p` from a light `dist` away along `d`: 1 unblocked, 0 behind an
    /// opaque solid, a fraction behind glass.
    pub fn transmittance(&self, p: Vec3, d: Vec3, dist: f32) -> f32 {
        let r = Ray { o: p, d };
        let mut k = 1.0;
        for o in &self.objects {
            if o.bound_entry(&r).is_none() {
                continue;
            }
            let local = o.frame.ray_to_local(&r);
            let blocks = o
                .solid
                .spans(&local)
                .as_slice()
                .iter()
                .any(|s| s.exit.t > T_MIN && s.enter.t < dist);
            if blocks {
                match o.material {
                    Material::Transparent { .. } => k *= 0.6,
                    _ => return 0.0,
                }
            }
        }
        k
    }

    /// The objects standing on the table (not the table or wall).
    pub fn items(&self) -> impl Iterator<Item = &Object> {
        self.objects
            .iter()
            .filter(|o| !matches!(o.shape, Shape::Table | Shape::Wall))
    }
}

/// A random object shape on the table: the solid in its local frame (base at `y = 0`) and
/// the radius of its footprint.
fn random_solid(rng: &mut impl Rng) -> (Shape, Solid, f32) {
    let cyl = |y0: f32, y1: f32, r: f32| Primitive::Cylinder {
        c: Vec3::new(0.0, 0.5 * (y0 + y1), 0.0),
        half_height: 0.5 * (y1 - y0),
        r,
    };
    match rng.random_range(0..20u32) {
        0..=3 => {
            let half = Vec3::new(
                rng.random_range(0.015..0.07),
                0.5 * rng.random_range(0.03..0.18),
                rng.random_range(0.015..0.07),
            );
            let foot = (half.x * half.x + half.z * half.z).sqrt();
            let c = Vec3::new(0.0, half.y, 0.0);
            (
                Shape::Box,
                Solid::Convex(Primitive::Cuboid { c, half }),
                foot,
            )
        }
        4..=7 => {
            let r = rng.random_range(0.015..0.06);
            let h = rng.random_range(0.04..0.2);
            (Shape::Cylinder, Solid::Convex(cyl(0.0, h, r)), r)
        }
        8..=10 => {
            let r = rng.random_range(0.02..0.07);
            let c = Vec3::new(0.0, r, 0.0);
            (Shape::Sphere, Solid::Convex(Primitive::Sphere { c, r }), r)
        }
        11..=15 => {
            let r = rng.random_range(0.025..0.05);
            let body = rng.random_range(0.06..0.12f32).max(r + 0.01);
            let neck_r = r * rng.random_range(0.3..0.45);
            let top = (body + r + rng.random_range(0.02..0.06)).min(0.2);
            let shoulder = Primitive::Sphere {
                c: Vec3::new(0.0, body, 0.0),
                r,
            };
            let parts = vec![cyl(0.0, body, r), shoulder, cyl(body, top, neck_r)];
            (Shape::Bottle, Solid::Union(parts), r)
        }
        _ => {
            let r = rng.random_range(0.03..0.06);
            let h = rng.random_range(0.06..0.14);
            let wall = rng.random_range(0.003..0.006);
            let bottom = rng.random_range(0.006..0.012);
            let solid = Solid::Difference {
                outer: cyl(0.0, h, r),
                inner: cyl(bottom, h + 0.05, r - wall),
            };
            (Shape::Cup, solid, r)
        }
    }
}

fn random_material(rng: &mut impl Rng, transparent: bool) -> Material {
    let u: f32 = rng.random();
    if transparent || u < 0.5 {
        let tint = Vec3::splat(1.0).lerp(
            random_colour(rng, (0.3, 1.0), (0.6, 1.0)),
            rng.random_range(0.0..0.35),
        );
        let absorb = (Vec3::splat(1.0) - tint) * rng.random_range(4.0..20.0)
            + Vec3::splat(rng.random_range(0.5..3.0));
        Material::Transparent { tint, absorb }
    } else if u < 0.7 {
        let tint = if rng.random_bool(0.5) {
            Vec3::new(0.92, 0.92, 0.95)
        } else {
            random_colour(rng, (0.1, 0.5), (0.6, 0.95))
        };
        Material::Specular { tint }
    } else {
        Material::Diffuse(Texture::random(rng, 0.2))
    }
}

/// A random scene (see the module docs).
pub fn random_scene(rng: &mut impl Rng) -> Scene {
    let tilt = rng.random_range(0.0..0.14f32);
    let tilt_dir = rng.random_range(0.0..std::f32::consts::TAU);
    let up = Vec3::new(
        tilt.sin() * tilt_dir.cos(),
        tilt.cos(),
        tilt.sin() * tilt_dir.sin(),
    );
    let height = rng.random_range(-0.1..0.1);
    let table = Frame::upright(Vec3::new(0.0, height, 0.0), up, rng.random_range(-0.3..0.3));
    let board = Primitive::Cuboid {
        c: Vec3::new(0.0, -0.02, 0.0),
        half: Vec3::new(
            rng.random_range(0.45..0.9),
            0.02,
            rng.random_range(0.45..0.9),
        ),
    };
    let diffuse = |rng: &mut _, extent| Material::Diffuse(Texture::random(rng, extent));
    let mut objects = vec![Object::new(
        Shape::Table,
        table,
        Solid::Convex(board),
        diffuse(rng, 1.0),
    )];
    if rng.random_bool(0.6) {
        let behind = rng.random_range(0.25..0.45);
        let wall = Primitive::Cuboid {
            c: Vec3::new(0.0, 0.6, -behind - 0.02),
            half: Vec3::new(1.5, 0.6, 0.02),
        };
        let m = diffuse(rng, 1.5);
        objects.push(Object::new(Shape::Wall, table, Solid::Convex(wall), m));
    }
    let wanted = rng.random_range(3..=7usize);
    let mut placed: Vec<(f32, f32, f32)> = Vec::new();
    let mut items = Vec::new();
    for _ in 0..wanted {
        let (shape, solid, foot) = random_solid(rng);
        for _ in 0..60 {
            let (a, d) = (
                rng.random_range(0.0..std::f32::consts::TAU),
                0.16 * rng.random::<f32>().sqrt(),
            );
            let (x, z) = (d * a.cos(), d * a.sin());
            let free = placed.iter().all(|&(px, pz, pr)| {
                ((x - px).powi(2) + (z - pz).powi(2)).sqrt() > foot + pr + 0.01
            });
            if free {
                placed.push((x, z, foot));
                // 1 mm above the table: a glass base coplanar with the table top would let
                // rays leaving the glass start inside the table.
                let frame = Frame::upright(
                    table.point_to_world(Vec3::new(x, 0.001, z)),
                    up,
                    rng.random_range(0.0..std::f32::consts::TAU),
                );
                items.push((shape, frame, solid));
                break;
            }
        }
    }
    let forced = rng.random_range(0..items.len().max(1));
    for (i, (shape, frame, solid)) in items.into_iter().enumerate() {
        let m = random_material(rng, i == forced);
        objects.push(Object::new(shape, frame, solid, m));
    }
    let mut lights = Vec::new();
    for k in 0..rng.random_range(1..=2u32) {
        let p = Vec3::new(
            rng.random_range(-0.6..0.6),
            rng.random_range(0.6..1.4),
            rng.random_range(-0.3..0.8),
        );
        let warmth = rng.random_range(-0.15..0.15);
        let power = if k == 0 {
            rng.random_range(0.7..1.1)
        } else {
            rng.random_range(0.25..0.5)
        };
        lights.push(Light {
            pos: table.point_to_world(p),
            colour: Vec3::new(1.0 + warmth, 1.0, 1.0 - warmth) * power,
        });
    }
    let windows = (0..rng.random_range(1..=3u32))
        .map(|_| {
            let d = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(0.1..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalized();
            let cos = rng.random_range(0.9..0.985f32);
            (d, cos, Vec3::splat(rng.random_range(0.8..2.0)))
        })
        .collect();
    let env = Environment {
        up: random_colour(rng, (0.0, 0.3), (0.5, 0.9)),
        down: random_colour(rng, (0.0, 0.5), (0.1, 0.4)),
        windows,
    };
    Scene {
        table,
        objects,
        lights,
        ambient: rng.random_range(0.15..0.35),
        env,
    }
}

/// A pinhole camera (OpenCV axes: x right, y down, z forward) at `width×height` pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub pos: Vec3,
    pub right: Vec3,
    pub down: Vec3,
    pub forward: Vec3,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: u32,
    pub height: u32,
}

/// Focal length over image width: ≈70° horizontal field of view, like a D435's colour camera.
pub const FOCAL_PER_WIDTH: f32 = 0.72;

impl Camera {
    /// The ray through pixel `(u, v)` (the pixel's own coordinates, as the back-projection
    /// `X = (u − cx)·Z/fx` uses them).
    pub fn ray(&self, u: f32, v: f32) -> Ray {
        let d = self.right * ((u - self.cx) / self.fx)
            + self.down * ((v - self.cy) / self.fy)
            + self.forward;
        Ray {
            o: self.pos,
            d: d.normalized(),
        }
    }

    /// The depth (camera z) of a world point.
    pub fn depth_of(&self, p: Vec3) -> f32 {
        (p - self.pos).dot(self.forward)
    }
}

/// The intrinsics `(fx, fy, cx, cy)` of every camera at `width×height`: square pixels,
/// `fx = 0.72·W`, the principal point at the image centre.
pub fn pinhole(width: u32, height: u32) -> (f32, f32, f32, f32) {
    let fx = FOCAL_PER_WIDTH * width as f32;
    (
        fx,
        fx,
        (width as f32 - 1.0) * 0.5,
        (height as f32 - 1.0) * 0.5,
    )
}

/// A random view of `scene`: looking at a point near the objects from 25–65° above the table,
/// 0.5–1.1 m away, from the front half (where the wall is behind the objects), with a little
/// roll; poses that would bring an object nearer than 0.35 m or farther than 1.45 m are drawn
/// again (up to 30 times).
pub fn random_camera(scene: &Scene, rng: &mut impl Rng, width: u32, height: u32) -> Camera {
    let mut cam = random_pose(scene, rng, width, height);
    for _ in 0..30 {
        let inside = scene.items().all(|o| {
            let z = cam.depth_of(o.bound.0);
            z - o.bound.1 >= 0.35 && z + o.bound.1 <= 1.45
        });
        if inside {
            break;
        }
        cam = random_pose(scene, rng, width, height);
    }
    cam
}

fn random_pose(scene: &Scene, rng: &mut impl Rng, width: u32, height: u32) -> Camera {
    let t = &scene.table;
    let target = t.point_to_world(Vec3::new(
        rng.random_range(-0.08..0.08),
        rng.random_range(0.0..0.05),
        rng.random_range(-0.08..0.08),
    ));
    let elevation = rng.random_range(25.0f32..65.0).to_radians();
    let azimuth = rng.random_range(-70.0f32..70.0).to_radians();
    // Nearer views more often (the range check below rejects some of them).
    let dist = 0.5 + 0.6 * rng.random::<f32>().powf(1.5);
    let offset = Vec3::new(
        azimuth.sin() * elevation.cos(),
        elevation.sin(),
        azimuth.cos() * elevation.cos(),
    );
    let pos = target + t.dir_to_world(offset) * dist;
    let forward = (target - pos).normalized();
    let right0 = forward.cross(t.y).normalized();
    let down0 = forward.cross(right0);
    let (s, c) = rng.random_range(-0.1f32..0.1).sin_cos();
    let (fx, fy, cx, cy) = pinhole(width, height);
    Camera {
        pos,
        right: right0 * c + down0 * s,
        down: down0 * c - right0 * s,
        forward,
        fx,
        fy,
        cx,
        cy,
        width,
        height,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn scenes_have_a_transparent_object_and_no_overlaps() {
        for seed in 0..40 {
            let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
            let s = random_scene(&mut rng);
            let items: Vec<&Object> = s.items().collect();
            assert!((1..=7).contains(&items.len()), "seed {seed}");
            assert!(
                items.iter().any(|o| o.code() == CODE_TRANSPARENT),
                "seed {seed}"
            );
            for (i, a) in items.iter().enumerate() {
                for b in &items[i + 1..] {
                    // Origins on the table: the footprints are disjoint, so are the bases.
                    let d = (a.frame.origin - b.frame.origin).length();
                    assert!(d > 0.02, "seed {seed}: objects {d} m apart");
                }
            }
        }
    }

    #[test]
    fn camera_looks_at_the_table_from_above() {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(3);
        let s = random_scene(&mut rng);
        for _ in 0..20 {
            let c = random_camera(&s, &mut rng, 64, 48);
            let centre = c.ray(c.cx, c.cy);
            let h = s
                .intersect(&centre, 10.0)
                .expect("the centre ray sees the scene");
            let z = c.depth_of(centre.at(h.t));
            assert!((0.3..1.2).contains(&z), "{z}");
            // Looking down: the forward axis points below the table's horizon.
            let down = -c.forward.dot(s.table.y);
            assert!(down > 0.35 && down < 0.95, "{down}");
            assert!(c.right.dot(c.down).abs() < 1e-5 && c.forward.dot(c.down).abs() < 1e-5);
        }
    }
}
