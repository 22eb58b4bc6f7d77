//! Procedural noise and surface textures: a lattice value noise (also used by the sensor model
//! for its blob-shaped dropouts) and the table, wall and object patterns built on it — wood
//! stripes, checkers, mottled noise and tiles, each in two random colours.

use super::geometry::Vec3;
use rand::Rng;

/// A 32-bit integer hash of a lattice point and a seed (deterministic, platform-independent).
pub fn hash(ix: i32, iy: i32, seed: u32) -> u32 {
    let mut h = (ix as u32).wrapping_mul(0x8da6_b343)
        ^ (iy as u32).wrapping_mul(0xd816_3841)
        ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^ (h >> 15)
}

/// [`hash`] as a value in `[0, 1)`.
pub fn hash01(ix: i32, iy: i32, seed: u32) -> f32 {
    (hash(ix, iy, seed) >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Value noise in `[0, 1)`: random values on the integer lattice, smoothly interpolated.
pub fn value_noise(x: f32, y: f32, seed: u32) -> f32 {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i32, fy as i32);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (tx, ty) = (s(x - fx), s(y - fy));
    let v = |dx: i32, dy: i32| hash01(ix + dx, iy + dy, seed);
    let top = v(0, 0) + (v(1, 0) - v(0, 0)) * tx;
    let bottom = v(0, 1) + (v(1, 1) - v(0, 1)) * tx;
    top + (bottom - top) * ty
}

/// `octaves` of [`value_noise`], each twice the frequency and half the weight, normalised to
/// `[0, 1)`.
pub fn fbm(x: f32, y: f32, seed: u32, octaves: u32) -> f32 {
    let (mut sum, mut weight, mut total, mut f) = (0.0, 1.0, 0.0, 1.0);
    for o in 0..octaves {
        sum += weight * value_noise(x * f, y * f, seed.wrapping_add(o * 0x9e37));
        total += weight;
        weight *= 0.5;
        f *= 2.03;
    }
    sum / total
}

/// The kinds of pattern.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pattern {
    /// Wood-like stripes along `u`: `period` metres, bent by noise.
    Wood { period: f32, warp: f32 },
    /// Squares of `size` metres.
    Checker { size: f32 },
    /// Mottled noise of feature size `scale` metres.
    Noise { scale: f32 },
    /// Tiles of `size` metres with grout lines `grout` wide.
    Tiles { size: f32, grout: f32 },
}

/// A pattern in two colours (linear RGB albedo).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Texture {
    pub pattern: Pattern,
    pub a: Vec3,
    pub b: Vec3,
    pub seed: u32,
}

/// A random albedo: hue anywhere, saturation and brightness in the given ranges.
pub fn random_colour(rng: &mut impl Rng, sat: (f32, f32), value: (f32, f32)) -> Vec3 {
    let h = rng.random_range(0.0..6.0f32);
    let s = rng.random_range(sat.0..sat.1);
    let v = rng.random_range(value.0..value.1);
    let f = h - h.floor();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match h as u32 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    Vec3::new(r, g, b)
}

impl Texture {
    /// A random pattern at a scale suited to surfaces of about `extent` metres.
    pub fn random(rng: &mut impl Rng, extent: f32) -> Texture {
        let pattern = match rng.random_range(0..4u32) {
            0 => Pattern::Wood {
                period: extent * rng.random_range(0.03..0.12),
                warp: rng.random_range(0.5..2.5),
            },
            1 => Pattern::Checker {
                size: extent * rng.random_range(0.05..0.25),
            },
            2 => Pattern::Noise {
                scale: extent * rng.random_range(0.03..0.2),
            },
            _ => Pattern::Tiles {
                size: extent * rng.random_range(0.08..0.3),
                grout: rng.random_range(0.04..0.12),
            },
        };
        let a = random_colour(rng, (0.1, 0.8), (0.25, 0.9));
        let b = if rng.random_bool(0.5) {
            a * rng.random_range(0.35..0.75)
        } else {
            random_colour(rng, (0.0, 0.7), (0.1, 0.85))
        };
        Texture {
            pattern,
            a,
            b,
            seed: rng.random(),
        }
    }

    /// The albedo at surface coordinates `(u, v)` in metres.
    pub fn albedo(&self, u: f32, v: f32) -> Vec3 {
        let t = match self.pattern {
            Pattern::Wood { period, warp } => {
                let bend = fbm(u * 3.0, v * 12.0, self.seed, 3);
                let x = v / period + warp * bend;
                let ring = 0.5 + 0.5 * (x * std::f32::consts::TAU).sin();
                let grain = value_noise(u * 40.0, v * 400.0, self.seed ^ 0x55);
                0.75 * ring * ring + 0.25 * grain
            }
            Pattern::Checker { size } => {
                let c = (u / size).floor() as i64 + (v / size).floor() as i64;
                let fine = value_noise(u * 60.0, v * 60.0, self.seed);
                (c.rem_euclid(2) as f32) * 0.9 + 0.1 * fine
            }
            Pattern::Noise { scale } => fbm(u / scale, v / scale, self.seed, 4),
            Pattern::Tiles { size, grout } => {
                let (fu, fv) = ((u / size).fract().abs(), (v / size).fract().abs());
                let edge = fu.min(1.0 - fu).min(fv.min(1.0 - fv));
                if edge < grout * 0.5 {
                    1.0
                } else {
                    let cell = hash01(
                        (u / size).floor() as i32,
                        (v / size).floor() as i32,
                        self.seed,
                    );
                    0.15 * cell + 0.1 * value_noise(u * 30.0, v * 30.0, self.seed)
                }
            }
        };
        self.a.lerp(self.b, t.clamp(0.0, 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn noise_is_bounded_smooth_and_seeded() {
        let mut lo = f32::MAX;
        let mut hi = f32::MIN;
        for i in 0..2000 {
            let (x, y) = (i as f32 * 0.137, i as f32 * 0.071 - 40.0);
            let v = fbm(x, y, 7, 4);
            lo = lo.min(v);
            hi = hi.max(v);
            // Continuous: a small step moves the value a little.
            assert!((value_noise(x, y, 3) - value_noise(x + 1e-3, y, 3)).abs() < 0.01);
        }
        assert!(lo >= 0.0 && hi < 1.0 && hi - lo > 0.4, "{lo} {hi}");
        // On lattice points value noise is the hash; other seeds give other values.
        assert_eq!(value_noise(3.0, -2.0, 9), hash01(3, -2, 9));
        assert_ne!(hash(3, -2, 9), hash(3, -2, 10));
    }

    #[test]
    fn textures_vary_between_their_colours() {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(5);
        for _ in 0..16 {
            let t = Texture::random(&mut rng, 1.0);
            let mut seen = Vec::new();
            for i in 0..400 {
                let c = t.albedo(i as f32 * 0.013, (i % 37) as f32 * 0.021);
                let min = c.x.min(c.y).min(c.z);
                assert!(min >= 0.0 && c.x.max(c.y).max(c.z) <= 1.0, "{c:?}");
                seen.push(c);
            }
            let spread = seen
                .iter()
                .map(|c| (*c - seen[0]).length())
                .fold(0.0f32, f32::max);
            assert!(spread > 0.02, "{:?}: no structure", t.pattern);
        }
    }
}
