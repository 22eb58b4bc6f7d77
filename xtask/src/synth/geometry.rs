//! Vectors, rays, rigid frames and the ray–solid intersections of the synthetic scenes.
//!
//! Every solid is built from convex primitives (sphere, axis-aligned cuboid, capped cylinder
//! along `y`) in its own local frame. A ray gives each primitive one [`Span`] — the interval of
//! `t` where the ray is inside — with the outward normals at its two ends; unions (a bottle)
//! and differences (a cup: outer cylinder minus inner) are interval operations on those spans,
//! so the first crossing after any `t`, entering or leaving, comes out of the same code.

use std::ops::{Add, AddAssign, Mul, Neg, Sub};

/// A 3-vector of `f32` (positions, directions, and linear RGB colours).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Vec3 {
    pub x: f32,
    pub y: f32,
    pub z: f32,
}

impl Vec3 {
    /// `(x, y, z)`.
    pub const fn new(x: f32, y: f32, z: f32) -> Self {
        Vec3 { x, y, z }
    }

    /// `(v, v, v)`.
    pub const fn splat(v: f32) -> Self {
        Vec3 { x: v, y: v, z: v }
    }

    /// Dot product.
    pub fn dot(self, o: Vec3) -> f32 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// Cross product.
    pub fn cross(self, o: Vec3) -> Vec3 {
        Vec3::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }

    /// Euclidean length.
    pub fn length(self) -> f32 {
        self.dot(self).sqrt()
    }

    /// This vector scaled to unit length.
    pub fn normalized(self) -> Vec3 {
        self * (1.0 / self.length())
    }

    /// Component-wise product (colour filtering).
    pub fn mul(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }

    /// Component-wise `f`.
    pub fn map(self, f: impl Fn(f32) -> f32) -> Vec3 {
        Vec3::new(f(self.x), f(self.y), f(self.z))
    }

    /// `self + (o − self)·t`.
    pub fn lerp(self, o: Vec3, t: f32) -> Vec3 {
        self + (o - self) * t
    }

    /// The mirror direction of `self` (pointing at a surface) about the unit normal `n`.
    pub fn reflect(self, n: Vec3) -> Vec3 {
        self - n * (2.0 * self.dot(n))
    }

    /// Snell refraction of the unit direction `self` through a surface with unit normal `n`
    /// facing the incoming side, `eta` = n_from / n_to; `None` on total internal reflection.
    pub fn refract(self, n: Vec3, eta: f32) -> Option<Vec3> {
        let cos_i = -self.dot(n);
        let k = 1.0 - eta * eta * (1.0 - cos_i * cos_i);
        (k >= 0.0).then(|| (self * eta + n * (eta * cos_i - k.sqrt())).normalized())
    }
}

impl Add for Vec3 {
    type Output = Vec3;
    fn add(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl AddAssign for Vec3 {
    fn add_assign(&mut self, o: Vec3) {
        *self = *self + o;
    }
}

impl Sub for Vec3 {
    type Output = Vec3;
    fn sub(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl Mul<f32> for Vec3 {
    type Output = Vec3;
    fn mul(self, s: f32) -> Vec3 {
        Vec3::new(self.x * s, self.y * s, self.z * s)
    }
}

impl Neg for Vec3 {
    type Output = Vec3;
    fn neg(self) -> Vec3 {
        Vec3::new(-self.x, -self.y, -self.z)
    }
}

/// A ray `o + t·d` with a unit direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub o: Vec3,
    pub d: Vec3,
}

impl Ray {
    /// The point at distance `t`.
    pub fn at(&self, t: f32) -> Vec3 {
        self.o + self.d * t
    }
}

/// A rigid frame: origin and orthonormal axes in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub origin: Vec3,
    pub x: Vec3,
    pub y: Vec3,
    pub z: Vec3,
}

impl Frame {
    /// The frame at `origin` whose `y` axis is `up` (unit), turned by `yaw` radians about it.
    pub fn upright(origin: Vec3, up: Vec3, yaw: f32) -> Frame {
        let helper = if up.x.abs() < 0.9 {
            Vec3::new(1.0, 0.0, 0.0)
        } else {
            Vec3::new(0.0, 0.0, 1.0)
        };
        let x0 = (helper - up * helper.dot(up)).normalized();
        let z0 = x0.cross(up);
        let (s, c) = yaw.sin_cos();
        let x = x0 * c + z0 * s;
        Frame {
            origin,
            x,
            y: up,
            z: x.cross(up),
        }
    }

    /// A world point in local coordinates.
    pub fn point_to_local(&self, p: Vec3) -> Vec3 {
        self.dir_to_local(p - self.origin)
    }

    /// A world direction in local coordinates.
    pub fn dir_to_local(&self, d: Vec3) -> Vec3 {
        Vec3::new(d.dot(self.x), d.dot(self.y), d.dot(self.z))
    }

    /// A local direction in world coordinates.
    pub fn dir_to_world(&self, d: Vec3) -> Vec3 {
        self.x * d.x + self.y * d.y + self.z * d.z
    }

    /// A local point in world coordinates.
    pub fn point_to_world(&self, p: Vec3) -> Vec3 {
        self.origin + self.dir_to_world(p)
    }

    /// A world ray in local coordinates (distances are kept: the frame is rigid).
    pub fn ray_to_local(&self, r: &Ray) -> Ray {
        Ray {
            o: self.point_to_local(r.o),
            d: self.dir_to_local(r.d),
        }
    }
}

/// Where a ray crosses a surface: the distance along it and the solid's outward unit normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crossing {
    pub t: f32,
    pub n: Vec3,
}

/// The interval of a ray inside a solid, `enter.t < exit.t` (either may be negative).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Span {
    pub enter: Crossing,
    pub exit: Crossing,
}

/// A convex primitive in a solid's local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Primitive {
    /// Centre and radius.
    Sphere { c: Vec3, r: f32 },
    /// Centre and half extents along the local axes.
    Cuboid { c: Vec3, half: Vec3 },
    /// Axis along `y` through `c`, half height and radius (flat caps).
    Cylinder { c: Vec3, half_height: f32, r: f32 },
}

/// A line's slab interval `[lo, hi]` along one axis (`o`, `d` its coordinates), with the
/// outward normal signs at each end; `None` when the line misses the slab.
fn slab(o: f32, d: f32, lo: f32, hi: f32) -> Option<(f32, f32, f32, f32)> {
    if d.abs() < 1e-12 {
        return (o >= lo && o <= hi).then_some((f32::NEG_INFINITY, f32::INFINITY, 0.0, 0.0));
    }
    let (t0, t1) = ((lo - o) / d, (hi - o) / d);
    if t0 < t1 {
        Some((t0, t1, -1.0, 1.0))
    } else {
        Some((t1, t0, 1.0, -1.0))
    }
}

impl Primitive {
    /// The interval of the (infinite) line of `r` inside this primitive.
    pub fn span(&self, r: &Ray) -> Option<Span> {
        match *self {
            Primitive::Sphere { c, r: radius } => {
                let oc = r.o - c;
                let b = oc.dot(r.d);
                let disc = b * b - (oc.dot(oc) - radius * radius);
                if disc <= 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                let (t0, t1) = (-b - s, -b + s);
                let n = |t: f32| (r.at(t) - c) * (1.0 / radius);
                Some(Span {
                    enter: Crossing { t: t0, n: n(t0) },
                    exit: Crossing { t: t1, n: n(t1) },
                })
            }
            Primitive::Cuboid { c, half } => {
                let o = r.o - c;
                let axes = [
                    (o.x, r.d.x, half.x, Vec3::new(1.0, 0.0, 0.0)),
                    (o.y, r.d.y, half.y, Vec3::new(0.0, 1.0, 0.0)),
                    (o.z, r.d.z, half.z, Vec3::new(0.0, 0.0, 1.0)),
                ];
                let mut enter = Crossing {
                    t: f32::NEG_INFINITY,
                    n: Vec3::default(),
                };
                let mut exit = Crossing {
                    t: f32::INFINITY,
                    n: Vec3::default(),
                };
                for (oa, da, h, axis) in axes {
                    let (t0, t1, s0, s1) = slab(oa, da, -h, h)?;
                    if t0 > enter.t {
                        enter = Crossing {
                            t: t0,
                            n: axis * s0,
                        };
                    }
                    if t1 < exit.t {
                        exit = Crossing {
                            t: t1,
                            n: axis * s1,
                        };
                    }
                }
                (enter.t < exit.t).then_some(Span { enter, exit })
            }
            Primitive::Cylinder {
                c,
                half_height,
                r: radius,
            } => {
                let o = r.o - c;
                let a = r.d.x * r.d.x + r.d.z * r.d.z;
                let side = |t: f32| {
                    let p = o + r.d * t;
                    Vec3::new(p.x / radius, 0.0, p.z / radius)
                };
                let (mut enter, mut exit) = if a < 1e-12 {
                    if o.x * o.x + o.z * o.z > radius * radius {
                        return None;
                    }
                    let none = Vec3::default();
                    (
                        Crossing {
                            t: f32::NEG_INFINITY,
                            n: none,
                        },
                        Crossing {
                            t: f32::INFINITY,
                            n: none,
                        },
                    )
                } else {
                    let b = o.x * r.d.x + o.z * r.d.z;
                    let cc = o.x * o.x + o.z * o.z - radius * radius;
                    let disc = b * b - a * cc;
                    if disc <= 0.0 {
                        return None;
                    }
                    let s = disc.sqrt();
                    let (t0, t1) = ((-b - s) / a, (-b + s) / a);
                    (
                        Crossing { t: t0, n: side(t0) },
                        Crossing { t: t1, n: side(t1) },
                    )
                };
                let (t0, t1, s0, s1) = slab(o.y, r.d.y, -half_height, half_height)?;
                let up = Vec3::new(0.0, 1.0, 0.0);
                if t0 > enter.t {
                    enter = Crossing { t: t0, n: up * s0 };
                }
                if t1 < exit.t {
                    exit = Crossing { t: t1, n: up * s1 };
                }
                (enter.t < exit.t).then_some(Span { enter, exit })
            }
        }
    }

    /// A sphere `(centre, radius)` containing the primitive.
    pub fn bound(&self) -> (Vec3, f32) {
        match *self {
            Primitive::Sphere { c, r } => (c, r),
            Primitive::Cuboid { c, half } => (c, half.length()),
            Primitive::Cylinder { c, half_height, r } => {
                (c, (half_height * half_height + r * r).sqrt())
            }
        }
    }
}

/// At most this many spans per solid (a union of three primitives, a cup seen edge-on).
pub const MAX_SPANS: usize = 4;

/// The spans of one ray through one solid, sorted, disjoint; no allocation.
#[derive(Clone, Copy, Debug)]
pub struct Spans {
    buf: [Span; MAX_SPANS],
    len: usize,
}

impl Spans {
    fn new() -> Self {
        let c = Crossing {
            t: 0.0,
            n: Vec3::default(),
        };
        Spans {
            buf: [Span { enter: c, exit: c }; MAX_SPANS],
            len: 0,
        }
    }

    fn push(&mut self, s: Span) {
        if self.len < MAX_SPANS {
            self.buf[self.len] = s;
            self.len += 1;
        }
    }

    /// The spans in order.
    pub fn as_slice(&self) -> &[Span] {
        &self.buf[..self.len]
    }
}

/// A solid: one primitive, a union, or a primitive with another carved out of it.
#[derive(Clone, Debug, PartialEq)]
pub enum Solid {
    Convex(Primitive),
    /// The union of up to [`MAX_SPANS`] primitives.
    Union(Vec<Primitive>),
    /// `outer` minus `inner`.
    Difference {
        outer: Primitive,
        inner: Primitive,
    },
}

impl Solid {
    /// The ray's intervals inside the solid.
    pub fn spans(&self, r: &Ray) -> Spans {
        let mut out = Spans::new();
        match self {
            Solid::Convex(p) => {
                if let Some(s) = p.span(r) {
                    out.push(s);
                }
            }
            Solid::Union(parts) => {
                let mut parts_spans = Spans::new();
                for p in parts {
                    if let Some(s) = p.span(r) {
                        parts_spans.push(s);
                    }
                }
                let v = &mut parts_spans.buf[..parts_spans.len];
                v.sort_by(|a, b| a.enter.t.total_cmp(&b.enter.t));
                let mut cur: Option<Span> = None;
                for s in v.iter() {
                    cur = match cur {
                        Some(mut c) if s.enter.t <= c.exit.t => {
                            if s.exit.t > c.exit.t {
                                c.exit = s.exit;
                            }
                            Some(c)
                        }
                        Some(c) => {
                            out.push(c);
                            Some(*s)
                        }
                        None => Some(*s),
                    };
                }
                if let Some(c) = cur {
                    out.push(c);
                }
            }
            Solid::Difference { outer, inner } => {
                let Some(a) = outer.span(r) else {
                    return out;
                };
                let Some(b) = inner.span(r) else {
                    out.push(a);
                    return out;
                };
                if b.exit.t <= a.enter.t || b.enter.t >= a.exit.t {
                    out.push(a);
                    return out;
                }
                let flip = |c: Crossing| Crossing { t: c.t, n: -c.n };
                if a.enter.t < b.enter.t {
                    out.push(Span {
                        enter: a.enter,
                        exit: flip(b.enter),
                    });
                }
                if b.exit.t < a.exit.t {
                    out.push(Span {
                        enter: flip(b.exit),
                        exit: a.exit,
                    });
                }
            }
        }
        out
    }

    /// The first surface the ray crosses after `t_min`: the crossing and whether it enters the
    /// solid (`false`: it leaves, the ray started inside).
    pub fn first_crossing(&self, r: &Ray, t_min: f32) -> Option<(Crossing, bool)> {
        for s in self.spans(r).as_slice() {
            if s.enter.t > t_min {
                return Some((s.enter, true));
            }
            if s.exit.t > t_min {
                return Some((s.exit, false));
            }
        }
        None
    }

    /// A sphere `(centre, radius)` containing the solid, in local coordinates.
    pub fn bound(&self) -> (Vec3, f32) {
        let merge = |(c0, r0): (Vec3, f32), (c1, r1): (Vec3, f32)| {
            let d = (c1 - c0).length();
            if d + r1 <= r0 {
                (c0, r0)
            } else if d + r0 <= r1 {
                (c1, r1)
            } else {
                let r = 0.5 * (d + r0 + r1);
                (c0 + (c1 - c0) * ((r - r0) / d), r)
            }
        };
        match self {
            Solid::Convex(p) | Solid::Difference { outer: p, .. } => p.bound(),
            Solid::Union(parts) => parts
                .iter()
                .map(Primitive::bound)
                .reduce(merge)
                .unwrap_or((Vec3::default(), 0.0)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f32 = 1e-5;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < EPS
    }

    fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
        Ray {
            o: Vec3::new(o[0], o[1], o[2]),
            d: Vec3::new(d[0], d[1], d[2]).normalized(),
        }
    }

    #[test]
    fn sphere_hit_distance_and_normal() {
        let s = Primitive::Sphere {
            c: Vec3::new(0.0, 0.0, 5.0),
            r: 1.0,
        };
        let sp = s.span(&ray([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])).unwrap();
        assert!((sp.enter.t - 4.0).abs() < EPS && (sp.exit.t - 6.0).abs() < EPS);
        assert!(close(sp.enter.n, Vec3::new(0.0, 0.0, -1.0)));
        assert!(close(sp.exit.n, Vec3::new(0.0, 0.0, 1.0)));
        // Offset by 0.6 in x: t = 5 − sqrt(1 − 0.36) = 4.2, normal (0.6, 0, −0.8).
        let sp = s.span(&ray([0.6, 0.0, 0.0], [0.0, 0.0, 1.0])).unwrap();
        assert!((sp.enter.t - 4.2).abs() < EPS);
        assert!(close(sp.enter.n, Vec3::new(0.6, 0.0, -0.8)));
        assert!(s.span(&ray([1.01, 0.0, 0.0], [0.0, 0.0, 1.0])).is_none());
    }

    #[test]
    fn cuboid_faces() {
        let b = Primitive::Cuboid {
            c: Vec3::new(0.0, 1.0, 0.0),
            half: Vec3::new(0.5, 1.0, 0.25),
        };
        // Straight down onto the top face (y = 2) from y = 3.
        let sp = b.span(&ray([0.1, 3.0, 0.1], [0.0, -1.0, 0.0])).unwrap();
        assert!((sp.enter.t - 1.0).abs() < EPS && (sp.exit.t - 3.0).abs() < EPS);
        assert!(close(sp.enter.n, Vec3::new(0.0, 1.0, 0.0)));
        assert!(close(sp.exit.n, Vec3::new(0.0, -1.0, 0.0)));
        // Diagonal in xz at y = 1: from (−2, 1, −2) along (1, 0, 1)/√2 the x slab is
        // t/√2 ∈ [1.5, 2.5] and the z slab [1.75, 2.25], so it enters and leaves by z faces.
        let sp = b.span(&ray([-2.0, 1.0, -2.0], [1.0, 0.0, 1.0])).unwrap();
        let r2 = std::f32::consts::SQRT_2;
        assert!((sp.enter.t - 1.75 * r2).abs() < 1e-4, "{sp:?}");
        assert!(close(sp.enter.n, Vec3::new(0.0, 0.0, -1.0)));
        assert!((sp.exit.t - 2.25 * r2).abs() < 1e-4, "{sp:?}");
        assert!(close(sp.exit.n, Vec3::new(0.0, 0.0, 1.0)));
        assert!(b.span(&ray([0.0, 3.0, 1.0], [0.0, -1.0, 0.0])).is_none());
    }

    #[test]
    fn cylinder_side_and_caps() {
        let c = Primitive::Cylinder {
            c: Vec3::new(0.0, 0.5, 0.0),
            half_height: 0.5,
            r: 0.2,
        };
        // Horizontal through the axis at y = 0.3: side at x = ±0.2.
        let sp = c.span(&ray([-1.0, 0.3, 0.0], [1.0, 0.0, 0.0])).unwrap();
        assert!((sp.enter.t - 0.8).abs() < EPS && (sp.exit.t - 1.2).abs() < EPS);
        assert!(close(sp.enter.n, Vec3::new(-1.0, 0.0, 0.0)));
        assert!(close(sp.exit.n, Vec3::new(1.0, 0.0, 0.0)));
        // Down the axis: top cap at y = 1, bottom at y = 0.
        let sp = c.span(&ray([0.05, 2.0, 0.0], [0.0, -1.0, 0.0])).unwrap();
        assert!((sp.enter.t - 1.0).abs() < EPS && (sp.exit.t - 2.0).abs() < EPS);
        assert!(close(sp.enter.n, Vec3::new(0.0, 1.0, 0.0)));
        // From (0, 1.1, 0) along (1, −1, 0)/√2: the top cap y = 1 at t = 0.1·√2 (x = 0.1,
        // inside the radius), then the side x = 0.2 at t = 0.2·√2.
        let sp = c.span(&ray([0.0, 1.1, 0.0], [1.0, -1.0, 0.0])).unwrap();
        let r2 = std::f32::consts::SQRT_2;
        assert!((sp.enter.t - 0.1 * r2).abs() < 1e-5, "{sp:?}");
        assert!(close(sp.enter.n, Vec3::new(0.0, 1.0, 0.0)));
        assert!((sp.exit.t - 0.2 * r2).abs() < 1e-5, "{sp:?}");
        assert!(close(sp.exit.n, Vec3::new(1.0, 0.0, 0.0)));
        assert!(c.span(&ray([0.0, 1.5, 0.0], [1.0, 0.0, 0.0])).is_none());
    }

    #[test]
    fn cup_is_a_difference_with_an_open_top() {
        // Outer radius 0.1, height 0.2 (y 0..0.2); inner radius 0.09 from y 0.01 up past the rim.
        let cup = Solid::Difference {
            outer: Primitive::Cylinder {
                c: Vec3::new(0.0, 0.1, 0.0),
                half_height: 0.1,
                r: 0.1,
            },
            inner: Primitive::Cylinder {
                c: Vec3::new(0.0, 0.2, 0.0),
                half_height: 0.19,
                r: 0.09,
            },
        };
        // Straight down into the cup: the first surface is the inner bottom at y = 0.01.
        let r = ray([0.0, 1.0, 0.0], [0.0, -1.0, 0.0]);
        let (c, entering) = cup.first_crossing(&r, 0.0).unwrap();
        assert!(entering && (c.t - 0.99).abs() < EPS, "{c:?}");
        assert!(close(c.n, Vec3::new(0.0, 1.0, 0.0)));
        // Horizontally through the wall at y = 0.1: two spans, 1 cm thick each.
        let r = ray([-1.0, 0.1, 0.0], [1.0, 0.0, 0.0]);
        let spans = cup.spans(&r);
        let s = spans.as_slice();
        assert_eq!(s.len(), 2);
        assert!((s[0].enter.t - 0.9).abs() < EPS && (s[0].exit.t - 0.91).abs() < EPS);
        // Leaving the glass into the cup: the normal points out of the glass, +x.
        assert!(close(s[0].exit.n, Vec3::new(1.0, 0.0, 0.0)));
        assert!(close(s[1].enter.n, Vec3::new(-1.0, 0.0, 0.0)));
        assert!((s[1].enter.t - 1.09).abs() < EPS && (s[1].exit.t - 1.1).abs() < EPS);
        // From inside the first wall, the next crossing is the wall's inner face, leaving.
        let (c, entering) = cup.first_crossing(&r, 0.905).unwrap();
        assert!(!entering && (c.t - 0.91).abs() < EPS);
    }

    #[test]
    fn bottle_union_merges_overlapping_parts() {
        // Body y 0..0.2 (r 0.05), shoulder sphere at y 0.2 (r 0.05), neck y 0.2..0.3 (r 0.015).
        let bottle = Solid::Union(vec![
            Primitive::Cylinder {
                c: Vec3::new(0.0, 0.1, 0.0),
                half_height: 0.1,
                r: 0.05,
            },
            Primitive::Sphere {
                c: Vec3::new(0.0, 0.2, 0.0),
                r: 0.05,
            },
            Primitive::Cylinder {
                c: Vec3::new(0.0, 0.25, 0.0),
                half_height: 0.05,
                r: 0.015,
            },
        ]);
        // Down the axis: one span from the neck top (y 0.3) to the bottom (y 0).
        let r = ray([0.0, 1.0, 0.0], [0.0, -1.0, 0.0]);
        let spans = bottle.spans(&r);
        let s = spans.as_slice();
        assert_eq!(s.len(), 1);
        assert!((s[0].enter.t - 0.7).abs() < EPS && (s[0].exit.t - 1.0).abs() < EPS);
        // Off axis by 0.03 (outside the neck): the shoulder at y = 0.2 + 0.04.
        let r = ray([0.03, 1.0, 0.0], [0.0, -1.0, 0.0]);
        let (c, entering) = bottle.first_crossing(&r, 0.0).unwrap();
        assert!(entering && (c.t - 0.76).abs() < EPS, "{c:?}");
        assert!(close(c.n, Vec3::new(0.6, 0.8, 0.0)));
        let (centre, radius) = bottle.bound();
        assert!(
            radius >= 0.15 && (centre.y - 0.15).abs() < 0.06,
            "{centre:?} {radius}"
        );
    }

    #[test]
    fn refraction_and_frames() {
        // Snell: 30° incidence from air into n = 1.5 gives sin θt = 1/3.
        let d = Vec3::new(0.5, -(0.75f32).sqrt(), 0.0);
        let t = d.refract(Vec3::new(0.0, 1.0, 0.0), 1.0 / 1.5).unwrap();
        assert!((t.x - 1.0 / 3.0).abs() < EPS && t.y < 0.0);
        // Leaving glass at 60° is total internal reflection (critical angle 41.8°).
        let d = Vec3::new((0.75f32).sqrt(), -0.5, 0.0);
        assert!(d.refract(Vec3::new(0.0, 1.0, 0.0), 1.5).is_none());
        let f = Frame::upright(Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.0, 1.0, 0.0), 0.7);
        let p = Vec3::new(0.3, -0.2, 0.9);
        assert!(close(f.point_to_local(f.point_to_world(p)), p));
        assert!(f.x.dot(f.z).abs() < EPS && close(f.x.cross(f.y), f.z));
        assert!(close(f.y, Vec3::new(0.0, 1.0, 0.0)));
    }
}
