//! A classical baseline for depth completion: RGB-guided hole filling, the `fill` method of
//! `dcirnet eval`. No learning; deterministic (plain sequential float64 arithmetic).
//!
//! 1. **Diffusion at growing radii.** A pixel is valid when its depth is finite and positive.
//!    At radius `r` = 1, 2, 4, … each missing pixel looks at the 24 taps of a 5×5 grid with
//!    spacing `r` around it and takes the joint-bilateral average of the taps that are valid
//!    (measured, or filled earlier), weighted by
//!    `exp(−(i² + j²) / (2σs²)) · (exp(−|c_p − c_q|² / (2σc²)) + ε)` over the grid offsets
//!    `(i, j)` and the RGB colours `c`. Pass by pass (each pass reads the previous one's map),
//!    a pixel is filled only when its weight sum reaches `min_weight`, so a pixel waits for
//!    taps of its own colour rather than taking the depth of a differently coloured neighbour.
//!    The radii repeat until a round fills nothing (at most 64 rounds).
//! 2. **Fallback.** Pixels that never gather enough weight (a hole whose colour appears
//!    nowhere else, such as a whole transparent object) are then filled the same way with any
//!    weight: the most similarly coloured, nearest valid taps dominate.
//! 3. **Guided smoothing.** One joint-bilateral pass (5×5, spacing 1, the same weights) over
//!    the filled pixels only; measured depths are never changed.
//!
//! A frame with no valid pixel has nothing to fill from and comes back as zeros.
//!
//! ```
//! use dcirnet::eval::baseline::{fill_depth, FillOptions};
//! use dcirnet::io::{DepthMap, RgbImage};
//!
//! // A 3×1 row: 0.8 m, a hole, 0.8 m, all the same colour.
//! let rgb = RgbImage::new(3, 1, vec![9; 9]).unwrap();
//! let depth = DepthMap::new(3, 1, vec![0.8, 0.0, 0.8]).unwrap();
//! let filled = fill_depth(&rgb, &depth, &FillOptions::default()).unwrap();
//! assert!((filled.metres[1] - 0.8).abs() < 1e-6);
//! ```

use crate::error::{Error, Result};
use crate::io::{DepthMap, RgbImage};

/// The filter's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FillOptions {
    /// Spatial σ, in grid steps.
    pub sigma_space: f64,
    /// Colour σ, in 8-bit RGB units (Euclidean distance).
    pub sigma_color: f64,
    /// Added to every colour weight, so that a tap of any colour counts a little.
    pub epsilon: f64,
    /// The weight sum a missing pixel needs to be filled before the fallback.
    pub min_weight: f64,
}

impl Default for FillOptions {
    fn default() -> Self {
        FillOptions {
            sigma_space: 1.5,
            sigma_color: 12.0,
            epsilon: 1e-9,
            min_weight: 0.05,
        }
    }
}

/// Half the tap grid: offsets −2..=2 along each axis.
const HALF: i64 = 2;

/// At most this many rounds wait for same-coloured taps before the fallback takes over.
const CONFIDENT_ROUNDS: usize = 64;

struct Frame<'a> {
    rgb: &'a [u8],
    w: usize,
    h: usize,
    opts: &'a FillOptions,
}

impl Frame<'_> {
    fn color_weight(&self, p: usize, q: usize) -> f64 {
        let (a, b) = (&self.rgb[3 * p..3 * p + 3], &self.rgb[3 * q..3 * q + 3]);
        let d2: f64 = a
            .iter()
            .zip(b)
            .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
            .sum();
        let s = self.opts.sigma_color;
        (-d2 / (2.0 * s * s)).exp() + self.opts.epsilon
    }

    /// The weighted average of the valid taps around pixel `p` at spacing `step`, and the
    /// weight sum (0 when no tap is valid).
    fn average(&self, depth: &[f64], valid: &[bool], p: usize, step: i64) -> (f64, f64) {
        let (x, y) = ((p % self.w) as i64, (p / self.w) as i64);
        let s = self.opts.sigma_space;
        let (mut sum, mut wsum) = (0.0f64, 0.0f64);
        for j in -HALF..=HALF {
            for i in -HALF..=HALF {
                if i == 0 && j == 0 {
                    continue;
                }
                let (qx, qy) = (x + i * step, y + j * step);
                if qx < 0 || qy < 0 || qx >= self.w as i64 || qy >= self.h as i64 {
                    continue;
                }
                let q = qy as usize * self.w + qx as usize;
                if !valid[q] {
                    continue;
                }
                let wgt =
                    (-((i * i + j * j) as f64) / (2.0 * s * s)).exp() * self.color_weight(p, q);
                sum += wgt * depth[q];
                wsum += wgt;
            }
        }
        (sum, wsum)
    }

    /// One pass at spacing `step`: fills the missing pixels whose weight sum is at least
    /// `min_weight` (and positive); returns how many it filled.
    fn pass(&self, depth: &mut [f64], valid: &mut [bool], step: i64, min_weight: f64) -> usize {
        let mut filled = Vec::new();
        for p in 0..depth.len() {
            if valid[p] {
                continue;
            }
            let (sum, wsum) = self.average(depth, valid, p, step);
            if wsum > 0.0 && wsum >= min_weight {
                filled.push((p, sum / wsum));
            }
        }
        for &(p, d) in &filled {
            depth[p] = d;
            valid[p] = true;
        }
        filled.len()
    }

    /// Rounds of passes at spacings 1, 2, 4, … up to the frame's size, until a round fills
    /// nothing or `max_rounds` have run.
    fn diffuse(&self, depth: &mut [f64], valid: &mut [bool], min_weight: f64, max_rounds: usize) {
        let largest = self.w.max(self.h) as i64;
        for _ in 0..max_rounds {
            let mut filled = 0;
            let mut step = 1i64;
            while step <= largest {
                filled += self.pass(depth, valid, step, min_weight);
                step *= 2;
            }
            if filled == 0 || valid.iter().all(|&v| v) {
                return;
            }
        }
    }
}

/// Fills the holes of `depth` guided by `rgb` (same size); see the module docs. Measured depths
/// (finite, positive) are returned unchanged, every other pixel is filled, unless no pixel is
/// valid (then all zeros).
pub fn fill_depth(rgb: &RgbImage, depth: &DepthMap, opts: &FillOptions) -> Result<DepthMap> {
    if rgb.size() != depth.size() {
        return Err(Error::Shape(format!(
            "hole filling: the RGB image is {}×{} but the depth map is {}×{}",
            rgb.width, rgb.height, depth.width, depth.height
        )));
    }
    let (w, h) = (depth.width as usize, depth.height as usize);
    let measured: Vec<bool> = depth
        .metres
        .iter()
        .map(|d| d.is_finite() && *d > 0.0)
        .collect();
    if !measured.iter().any(|&v| v) {
        return Ok(DepthMap::zeros(depth.width, depth.height));
    }
    let frame = Frame {
        rgb: &rgb.data,
        w,
        h,
        opts,
    };
    let mut d: Vec<f64> = depth
        .metres
        .iter()
        .zip(&measured)
        .map(|(&v, &m)| if m { v as f64 } else { 0.0 })
        .collect();
    let mut valid = measured.clone();
    frame.diffuse(&mut d, &mut valid, opts.min_weight, CONFIDENT_ROUNDS);
    // Every round of the fallback fills at least the ring of missing pixels next to the valid
    // ones, so it ends within about half the frame's size in rounds.
    frame.diffuse(&mut d, &mut valid, 0.0, usize::MAX);
    // Guided smoothing of the filled pixels, reading the diffused map.
    let smoothed: Vec<f64> = (0..d.len())
        .map(|p| {
            if measured[p] {
                return d[p];
            }
            // The pixel itself counts with the centre tap's weight (1).
            let (sum, wsum) = frame.average(&d, &valid, p, 1);
            (sum + d[p]) / (wsum + 1.0)
        })
        .collect();
    let metres = smoothed
        .iter()
        .zip(&measured)
        .zip(&depth.metres)
        .map(|((&s, &m), &orig)| if m { orig } else { s as f32 })
        .collect();
    DepthMap::new(depth.width, depth.height, metres)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`fill_depth`] with the default options on a `w×h` map.
    fn fill(rgb: &RgbImage, w: u32, h: u32, d: Vec<f32>) -> DepthMap {
        fill_depth(
            rgb,
            &DepthMap::new(w, h, d).unwrap(),
            &FillOptions::default(),
        )
        .unwrap()
    }

    fn image(w: u32, h: u32, color: impl Fn(u32, u32) -> [u8; 3]) -> RgbImage {
        let data = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .flat_map(|(x, y)| color(x, y))
            .collect();
        RgbImage::new(w, h, data).unwrap()
    }

    #[test]
    fn a_hole_in_a_constant_plane_takes_the_plane_value() {
        // 16×12 at 0.75 m with a 6×4 hole (and a NaN and a negative reading in it).
        let (w, h) = (16u32, 12u32);
        let rgb = image(w, h, |_, _| [120, 80, 40]);
        let mut d = vec![0.75f32; (w * h) as usize];
        for y in 4..8 {
            for x in 5..11 {
                d[(y * w + x) as usize] = 0.0;
            }
        }
        d[(5 * w + 6) as usize] = f32::NAN;
        d[(6 * w + 7) as usize] = -1.0;
        let depth = DepthMap::new(w, h, d.clone()).unwrap();
        let out = fill_depth(&rgb, &depth, &FillOptions::default()).unwrap();
        for (i, (&o, &orig)) in out.metres.iter().zip(&d).enumerate() {
            if orig.is_finite() && orig > 0.0 {
                assert_eq!(o.to_bits(), orig.to_bits(), "measured pixel {i} changed");
            } else {
                assert!((o - 0.75).abs() < 1e-6, "pixel {i}: {o}");
            }
        }
        // Deterministic: the same bits again.
        let again = fill_depth(&rgb, &depth, &FillOptions::default()).unwrap();
        assert_eq!(out, again);
    }

    #[test]
    fn a_hole_between_two_colours_takes_its_own_colours_depth() {
        // Red columns 0..12 at 0.5 m, blue columns 12..20 at 1.0 m; the hole covers columns
        // 4..14 on every row, so its red pixels near the edge (columns 9-11) are closer to
        // measured blue pixels (column 14 on) than to measured red ones (column 3 and left):
        // they must wait for red taps instead of taking the blue depth.
        let (w, h) = (20u32, 6u32);
        let red = |x: u32| x < 12;
        let rgb = image(
            w,
            h,
            |x, _| if red(x) { [220, 20, 20] } else { [20, 20, 220] },
        );
        let d: Vec<f32> = (0..w * h)
            .map(|i| match i % w {
                4..14 => 0.0,
                x if red(x) => 0.5,
                _ => 1.0,
            })
            .collect();
        let out = fill(&rgb, w, h, d);
        for y in 0..h {
            for x in 4..14 {
                let want = if red(x) { 0.5 } else { 1.0 };
                let got = out.get(x, y);
                assert!((got - want).abs() < 1e-6, "({x}, {y}): {got}, want {want}");
            }
        }
    }

    #[test]
    fn a_hole_of_a_colour_seen_nowhere_else_is_still_filled() {
        // A green 3×3 object with no depth on a gray plane at 1.2 m: filled by the fallback,
        // from the plane (the only depth there is).
        let (w, h) = (9u32, 9u32);
        let obj = |x: u32, y: u32| (3..6).contains(&x) && (3..6).contains(&y);
        let rgb = image(
            w,
            h,
            |x, y| if obj(x, y) { [0, 255, 0] } else { [90, 90, 90] },
        );
        let d: Vec<f32> = (0..w * h)
            .map(|i| if obj(i % w, i / w) { 0.0 } else { 1.2 })
            .collect();
        let out = fill(&rgb, w, h, d);
        assert!(
            out.metres.iter().all(|&v| (v - 1.2).abs() < 1e-6),
            "{:?}",
            out.metres
        );
    }

    #[test]
    fn no_valid_pixel_gives_zeros_and_one_pixel_fills_everything() {
        let rgb = image(5, 4, |x, y| [(x * 40) as u8, (y * 60) as u8, 7]);
        let none = DepthMap::new(5, 4, vec![f32::NAN; 20]).unwrap();
        let out = fill_depth(&rgb, &none, &FillOptions::default()).unwrap();
        assert_eq!(out, DepthMap::zeros(5, 4));
        // One reading, different colours everywhere: every pixel gets its value.
        let mut one = vec![0.0f32; 20];
        one[13] = 0.9;
        let out = fill(&rgb, 5, 4, one);
        assert!(
            out.metres.iter().all(|&v| (v - 0.9).abs() < 1e-6),
            "{:?}",
            out.metres
        );
        // Sizes must agree.
        let e = fill_depth(&rgb, &DepthMap::zeros(4, 4), &FillOptions::default()).unwrap_err();
        assert!(
            e.to_string()
                .contains("the RGB image is 5×4 but the depth map is 4×4"),
            "{e}"
        );
    }
}
