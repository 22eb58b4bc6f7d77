//! The raw depth of a RealSense D435-like active stereo sensor, made from a frame's true maps.
//!
//! - Glass: the pattern passes through, so most pixels read **what lies behind** (the surface
//!   the refracted ray reaches) or nothing — in connected blobs drawn from a smooth noise
//!   field, per object — with the true surface only on some grazing rims and in small patches.
//! - Metal: holes where a light's highlight saturates the IR image and in blobs (larger where
//!   it mirrors the surroundings); elsewhere mostly correct, with spiky readings of the mirror
//!   image's depth.
//! - Diffuse objects, the table and the wall: correct but for holes at grazing angles.
//! - Everywhere: Gaussian noise of σ = 0.001·z² + 0.0004 m, shadow holes a few pixels wide on
//!   the far side left of occluding edges, flying pixels on edges, a few random hole blobs,
//!   1 mm quantisation, and the valid window [0.3, 1.5] m (outside → 0).

use super::frame::{gauss, Frame, NO_OBJECT};
use super::scene::{CODE_SPECULAR, CODE_TRANSPARENT};
use super::texture::{fbm, hash01};
use dcirnet::io::input::DepthRange;
use rand::Rng;

/// Per-object blob thresholds on a noise value in `[0, 1)`.
#[derive(Clone, Copy, Debug)]
struct Blobs {
    /// Below: a hole.
    hole: f32,
    /// Below (and above `hole`): glass reads the background; metal reads its mirror image.
    other: f32,
    /// The noise field's seed.
    seed: u32,
}

/// Depth noise σ at depth `z` (metres).
pub fn sigma(z: f32) -> f32 {
    0.001 * z * z + 0.0004
}

/// Whether two neighbouring depths are on two sides of an occluding edge.
fn discontinuous(a: f32, b: f32) -> bool {
    (a - b).abs() > 0.02 + 0.03 * a.min(b)
}

/// The raw depth of frame `f` (metres, 0 = missing), quantised to 1 mm.
pub fn simulate(f: &Frame, rng: &mut impl Rng) -> Vec<f32> {
    let (w, h) = (f.width as usize, f.height as usize);
    let px = f.width as f32 / 320.0;
    let scale = px * rng.random_range(5.0..14.0f32);
    let field_seed: u32 = rng.random();
    let objects = f
        .object
        .iter()
        .filter(|&&o| o != NO_OBJECT)
        .max()
        .map_or(0, |&m| m as usize + 1);
    let mut draw = |hole: std::ops::Range<f32>, other: std::ops::Range<f32>| -> Vec<Blobs> {
        (0..objects)
            .map(|_| {
                let hole = rng.random_range(hole.clone());
                Blobs {
                    hole,
                    other: hole + rng.random_range(other.clone()),
                    seed: rng.random(),
                }
            })
            .collect()
    };
    let blobs = draw(0.3..0.55, 0.22..0.4);
    let spec_blobs = draw(0.12..0.32, 0.04..0.12);
    let field = |b: &Blobs, x: usize, y: usize| {
        let v = fbm(x as f32 / scale, y as f32 / scale, b.seed, 2);
        // Stretch the two-octave sum (which bunches around ½) to about [0, 1].
        ((v - 0.5) * 2.2 + 0.5).clamp(0.0, 1.0)
    };
    let mut raw = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let z = f.gt[i];
            if z <= 0.0 {
                continue;
            }
            let o = f.object[i] as usize;
            raw[i] = match f.material[i] {
                CODE_TRANSPARENT => {
                    let b = &blobs[o];
                    let v = field(b, x, y);
                    let rim = f.facing[i] < 0.3 && hash01(x as i32, y as i32, b.seed) < 0.6;
                    if rim {
                        z
                    } else if v < b.hole {
                        0.0
                    } else if v < b.other {
                        f.behind[i]
                    } else {
                        z + 2.0 * sigma(z) * gauss(rng)
                    }
                }
                CODE_SPECULAR => {
                    let b = &spec_blobs[o];
                    let v = field(b, x, y);
                    // A mirror of the bright surroundings saturates the IR image too.
                    let hole = if f.mirror[i] > 0.0 {
                        b.hole
                    } else {
                        b.hole + 0.25
                    };
                    if f.highlight[i] > 0.4 || v < hole {
                        0.0
                    } else if v < b.other && f.mirror[i] > 0.0 {
                        f.mirror[i]
                    } else {
                        z
                    }
                }
                _ if f.facing[i] < 0.08 => 0.0,
                _ => z,
            };
        }
    }
    edges(f, &mut raw, px, field_seed, rng);
    let hole_scale = 4.0 * px;
    let range = DepthRange::TRANSCG;
    for (i, d) in raw.iter_mut().enumerate() {
        let (x, y) = ((i % w) as f32, (i / w) as f32);
        let random_hole = fbm(x / hole_scale, y / hole_scale, field_seed ^ 0xa5a5, 2) > 0.9
            || rng.random::<f32>() < 0.001;
        if *d <= 0.0 || random_hole {
            *d = 0.0;
            continue;
        }
        let z = *d + sigma(*d) * gauss(rng);
        let q = (z * 1000.0).round() / 1000.0;
        *d = if range.contains(q) { q } else { 0.0 };
    }
    raw
}

/// Shadow holes and flying pixels along the depth discontinuities of the ground truth.
fn edges(f: &Frame, raw: &mut [f32], px: f32, seed: u32, rng: &mut impl Rng) {
    let (w, h) = (f.width as usize, f.height as usize);
    let gt = &f.gt;
    for y in 0..h {
        let row = y * w;
        for x in 1..w {
            let (a, b) = (gt[row + x - 1], gt[row + x]);
            if a <= 0.0 || b <= 0.0 || !discontinuous(a, b) {
                continue;
            }
            if a > b {
                // Foreground starts at x: the projector's shadow falls on the background to
                // its left, a few pixels wide (varying along the edge).
                let band = (px * (1.0 + 3.5 * hash01(x as i32, y as i32 / 3, seed))).round();
                for k in 1..=band.max(1.0) as usize {
                    if x < k || gt[row + x - k] < b + 0.01 {
                        break;
                    }
                    raw[row + x - k] = 0.0;
                }
                if rng.random::<f32>() < 0.3 && raw[row + x] > 0.0 {
                    raw[row + x] = b + (a - b) * rng.random_range(0.2..0.8);
                }
            } else if raw[row + x] > 0.0 {
                // Background starts at x: a flying pixel or a 1-pixel hole.
                let u: f32 = rng.random();
                if u < 0.25 {
                    raw[row + x] = a + (b - a) * rng.random_range(0.2..0.8);
                } else if u < 0.6 {
                    raw[row + x] = 0.0;
                }
            }
        }
    }
    for y in 1..h {
        for x in 0..w {
            let (i, j) = (y * w + x, (y - 1) * w + x);
            if gt[i] > 0.0 && gt[j] > 0.0 && discontinuous(gt[i], gt[j]) && rng.random_bool(0.35) {
                raw[if gt[i] > gt[j] { i } else { j }] = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::scene::{CODE_BACKGROUND, CODE_DIFFUSE};
    use rand::SeedableRng;

    /// A 160×120 frame: table at 1.0 m; a glass square (object 1) at 0.8 m in columns 40..80
    /// with the table behind at 1.0 m; a diffuse square (object 2) at 0.7 m in columns 100..140.
    fn frame() -> Frame {
        let (w, h) = (160usize, 120usize);
        let n = w * h;
        let mut f = Frame {
            width: w as u32,
            height: h as u32,
            rgb: vec![0; 3 * n],
            gt: vec![1.0; n],
            material: vec![CODE_BACKGROUND; n],
            object: vec![0; n],
            facing: vec![0.9; n],
            behind: vec![1.0; n],
            mirror: vec![0.0; n],
            highlight: vec![0.0; n],
            raw: Vec::new(),
        };
        for y in 30..90 {
            for x in 40..140 {
                let i = y * w + x;
                let glass = x < 80;
                if glass || x >= 100 {
                    f.gt[i] = if glass { 0.8 } else { 0.7 };
                    f.material[i] = if glass {
                        CODE_TRANSPARENT
                    } else {
                        CODE_DIFFUSE
                    };
                    f.object[i] = if glass { 1 } else { 2 };
                }
            }
        }
        f
    }

    #[test]
    fn glass_reads_the_background_or_nothing_and_the_rest_is_right() {
        let f = frame();
        let raw = simulate(&f, &mut rand::rngs::SmallRng::seed_from_u64(4));
        let w = 160;
        let (mut zero, mut behind, mut surface) = (0, 0, 0);
        for y in 31..89 {
            for x in 41..79 {
                let d = raw[y * w + x];
                if d == 0.0 {
                    zero += 1;
                } else if (d - 1.0).abs() < 0.01 {
                    behind += 1;
                } else if (d - 0.8).abs() < 0.01 {
                    surface += 1;
                }
            }
        }
        let total = (58 * 38) as f64;
        assert!(zero as f64 > 0.1 * total, "holes {zero}");
        assert!(behind as f64 > 0.1 * total, "background {behind}");
        assert!(
            ((zero + behind) as f64) > 0.5 * total,
            "{zero} {behind} {surface}"
        );
        // The diffuse square and the table: mostly within 5 mm (noise σ ≈ 1.4 mm at 1 m).
        let close = |x0: usize, x1: usize, z: f32| {
            let mut k = 0;
            for y in 35..85 {
                for x in x0..x1 {
                    k += ((raw[y * w + x] - z).abs() <= 0.005) as usize;
                }
            }
            k as f64 / (50 * (x1 - x0)) as f64
        };
        assert!(close(105, 135, 0.7) > 0.9, "{}", close(105, 135, 0.7));
        assert!(close(145, 158, 1.0) > 0.9, "{}", close(145, 158, 1.0));
        // Quantised to millimetres.
        assert!(raw
            .iter()
            .all(|&d| ((d * 1000.0).round() - d * 1000.0).abs() < 1e-3));
    }

    #[test]
    fn shadow_holes_lie_left_of_occluding_edges() {
        let f = frame();
        let mut holes_left = 0;
        let mut holes_right = 0;
        for seed in 0..4 {
            let raw = simulate(&f, &mut rand::rngs::SmallRng::seed_from_u64(seed));
            for y in 35..85 {
                // The diffuse square starts at column 100 (table to its left) and ends at 139.
                holes_left += (raw[y * 160 + 99] == 0.0) as usize;
                holes_right += (raw[y * 160 + 141] == 0.0) as usize;
            }
        }
        assert!(
            holes_left > 180,
            "{holes_left} of 200 left-edge pixels are holes"
        );
        assert!(
            holes_right < 40,
            "{holes_right} of 200 right-edge pixels are holes"
        );
    }
}
