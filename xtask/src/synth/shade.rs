//! RGB rendering by recursive ray tracing: textured Lambert + Blinn-Phong with one shadow ray
//! per light for diffuse surfaces; mirror reflection for metal; for glass, Snell refraction at
//! every crossing (index [`IOR`]), absorption along the path inside, a Fresnel-weighted
//! reflection of the environment and sharp highlights, so the background shows through bent and
//! tinted, with bright or dark rims where the surface is grazing.

use super::geometry::{Ray, Vec3};
use super::scene::{Hit, Material, Scene, IOR, T_MIN};

/// The deepest recursion (glass crossings and mirror bounces together).
const MAX_DEPTH: u32 = 8;
/// Mirror bounces that see the scene (deeper ones see only the environment).
const MIRROR_DEPTH: u32 = 2;
/// Nothing is farther than this.
pub const FAR: f32 = 100.0;

/// What a traced ray saw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trace {
    /// Linear RGB.
    pub rgb: Vec3,
    /// The first opaque surface point reached through glass (`None`: the environment).
    pub end: Option<Vec3>,
    /// The length of the whole path to the first non-glass surface, mirror bounces included
    /// (the distance of the mirror image a stereo camera would see); `None`: the environment.
    pub path: Option<f32>,
}

/// Schlick's Fresnel reflectance for normal reflectance `f0` at incidence cosine `cos`.
pub fn schlick(f0: f32, cos: f32) -> f32 {
    f0 + (1.0 - f0) * (1.0 - cos.clamp(0.0, 1.0)).powi(5)
}

/// Blinn-Phong highlights of every light at `p` with normal `n`, seen along `view` (pointing
/// at the surface), without shadows.
pub fn highlights(scene: &Scene, p: Vec3, n: Vec3, view: Vec3, shininess: f32) -> Vec3 {
    let mut s = Vec3::default();
    for l in &scene.lights {
        let ld = (l.pos - p).normalized();
        if n.dot(ld) <= 0.0 {
            continue;
        }
        let h = (ld - view).normalized();
        s += l.colour * n.dot(h).max(0.0).powf(shininess);
    }
    s
}

/// The colour seen along `r`.
pub fn radiance(scene: &Scene, r: &Ray, depth: u32) -> Trace {
    match scene.intersect(r, FAR) {
        Some(h) if depth < MAX_DEPTH => shade_hit(scene, r, &h, depth),
        _ => Trace {
            rgb: scene.env.colour(r.d),
            end: None,
            path: None,
        },
    }
}

/// The colour of hit `h` of ray `r` (`depth` bounces deep).
pub fn shade_hit(scene: &Scene, r: &Ray, h: &Hit, depth: u32) -> Trace {
    let obj = &scene.objects[h.object];
    let p = r.at(h.t);
    match obj.material {
        Material::Diffuse(tex) => {
            let n = if h.n.dot(r.d) < 0.0 { h.n } else { -h.n };
            let (u, v) = obj.uv(p, n);
            let albedo = tex.albedo(u, v);
            let sky = scene.env.down.lerp(scene.env.up, 0.5 + 0.5 * n.y);
            let mut c = albedo.mul(sky) * scene.ambient;
            let q = p + n * T_MIN;
            for l in &scene.lights {
                let to = l.pos - q;
                let dist = to.length();
                let ld = to * (1.0 / dist);
                let ndl = n.dot(ld);
                if ndl <= 0.0 {
                    continue;
                }
                let vis = scene.transmittance(q, ld, dist);
                if vis <= 0.0 {
                    continue;
                }
                let hv = (ld - r.d).normalized();
                let spec = 0.08 * n.dot(hv).max(0.0).powf(24.0);
                c += (albedo * ndl + Vec3::splat(spec)).mul(l.colour) * vis;
            }
            Trace {
                rgb: c,
                end: Some(p),
                path: Some(h.t),
            }
        }
        Material::Specular { tint } => {
            let n = if h.n.dot(r.d) < 0.0 { h.n } else { -h.n };
            let cos = -n.dot(r.d);
            let refl = Ray {
                o: p + n * T_MIN,
                d: r.d.reflect(n),
            };
            let seen = if depth < MIRROR_DEPTH {
                radiance(scene, &refl, depth + 1)
            } else {
                Trace {
                    rgb: scene.env.colour(refl.d),
                    end: None,
                    path: None,
                }
            };
            let f = tint.map(|t| schlick(t, cos));
            let c = seen.rgb.mul(f) * 0.92
                + highlights(scene, p, n, r.d, 300.0).mul(tint) * 6.0
                + tint * (0.05 * scene.ambient);
            Trace {
                rgb: c,
                end: Some(p),
                path: seen.path.map(|t| t + h.t),
            }
        }
        Material::Transparent { tint, absorb } => {
            // The normal facing the ray; entering glass or leaving it into air.
            let (n, eta) = if h.entering {
                (h.n, 1.0 / IOR)
            } else {
                (-h.n, IOR)
            };
            let cos = (-n.dot(r.d)).max(0.0);
            let reflect_dir = r.d.reflect(n);
            let f0 = ((IOR - 1.0) / (IOR + 1.0)).powi(2);
            let (through, fresnel) = match r.d.refract(n, eta) {
                Some(t) => (t, schlick(f0, cos)),
                // Total internal reflection: the light stays inside.
                None => (reflect_dir, 1.0),
            };
            let tir = fresnel >= 1.0;
            let next = Ray {
                o: p + through * T_MIN,
                d: through,
            };
            let seen = radiance(scene, &next, depth + 1);
            let mut c = if h.entering {
                seen.rgb.mul(tint)
            } else {
                // Leaving: the path inside was this ray's length.
                let att = absorb.map(|a| (-a * h.t).exp());
                seen.rgb.mul(att)
            };
            if h.entering {
                // Grazing rims darken (light bent away) and mirror the surroundings.
                let rim = 1.0 - 0.55 * (1.0 - cos).powi(3);
                c = c * ((1.0 - fresnel) * rim)
                    + scene.env.colour(reflect_dir) * fresnel
                    + highlights(scene, p, n, r.d, 600.0) * 4.0;
            } else if !tir {
                c = c * (1.0 - 0.5 * fresnel);
            }
            Trace {
                rgb: c,
                end: seen.end,
                path: seen.path.map(|t| t + h.t),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresnel_grows_to_one_at_grazing() {
        let f0 = 0.04;
        assert!((schlick(f0, 1.0) - f0).abs() < 1e-7);
        assert!((schlick(f0, 0.0) - 1.0).abs() < 1e-7);
        assert!(schlick(f0, 0.2) > schlick(f0, 0.6));
    }
}
