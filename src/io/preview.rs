//! Colour-mapped previews: raw and completed depth side by side, and error heatmaps.
//!
//! Depth is mapped through Turbo (Google's perceptual rainbow, in its published degree-5
//! polynomial approximation): near is blue, far is dark red. The preview uses Turbo from
//! [`PREVIEW_T_MIN`] up, because Turbo's first tenth is nearly black and the nearest depth
//! must not look like a hole. Both panels of a preview share one range, so equal colours mean
//! equal depths; invalid pixels (0, negative, NaN, ±inf) are black. A 4-pixel gray bar
//! separates the panels. Error heatmaps use all of Turbo, from dark (no error) to red.
//!
//! ```
//! use dcirnet::io::depth::DepthMap;
//! use dcirnet::io::preview::{depth_preview, shared_range};
//!
//! let raw = DepthMap::new(2, 1, vec![0.0, 1.0]).unwrap();
//! let done = DepthMap::new(2, 1, vec![0.5, 1.0]).unwrap();
//! assert_eq!(shared_range(&[&raw, &done]), Some((0.5, 1.0)));
//! let img = depth_preview(&raw, &done, None).unwrap();
//! assert_eq!(img.size(), (2 + 4 + 2, 1));
//! assert_eq!(img.pixel(0, 0), [0, 0, 0]); // the hole in the raw depth
//! ```

use crate::error::{Error, Result};
use crate::io::depth::DepthMap;
use crate::io::image::{write_rgb_png, RgbImage};
use std::path::Path;

/// Width of the separator between panels, pixels.
pub const GAP: u32 = 4;
/// Colour of the separator.
pub const GAP_COLOUR: [u8; 3] = [128, 128, 128];
/// Where on Turbo a preview's nearest depth sits (its farthest is at 1).
pub const PREVIEW_T_MIN: f32 = 0.1;

/// Turbo at `t` in [0, 1] (clamped; NaN maps to 0) as 8-bit RGB.
pub fn turbo(t: f32) -> [u8; 3] {
    let x = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) } as f64;
    let poly = |c: [f64; 6]| {
        let v = c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * (c[4] + x * c[5]))));
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    };
    [
        poly([
            0.13572138,
            4.61539260,
            -42.66032258,
            132.13108234,
            -152.94239396,
            59.28637943,
        ]),
        poly([
            0.09140261,
            2.19418839,
            4.84296658,
            -14.18503333,
            4.27729857,
            2.82956604,
        ]),
        poly([
            0.10667330,
            12.64194608,
            -60.58204836,
            110.36276771,
            -89.90310912,
            27.34824973,
        ]),
    ]
}

/// Whether a depth reading is valid (finite and positive).
pub fn is_valid_depth(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

/// The smallest and largest valid depth over all `maps`, or `None` when none has one.
pub fn shared_range(maps: &[&DepthMap]) -> Option<(f32, f32)> {
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    for m in maps {
        for &d in m.metres.iter().filter(|d| is_valid_depth(**d)) {
            lo = lo.min(d);
            hi = hi.max(d);
        }
    }
    (lo <= hi).then_some((lo, hi))
}

/// `values` (row-major `width×height`) mapped through Turbo: `lo` to `turbo(t0)`, `hi` to
/// `turbo(1)`, linearly between; the values for which `valid` is false get `invalid`. A
/// degenerate range (`lo == hi`) maps to the middle of `[t0, 1]`.
#[allow(clippy::too_many_arguments)]
pub fn colorize(
    values: &[f32],
    width: u32,
    height: u32,
    lo: f32,
    hi: f32,
    t0: f32,
    valid: impl Fn(f32) -> bool,
    invalid: [u8; 3],
) -> RgbImage {
    let span = hi - lo;
    let mut data = Vec::with_capacity(values.len() * 3);
    for &v in values {
        let c = if !valid(v) {
            invalid
        } else if span > 0.0 && span.is_finite() {
            turbo(t0 + (1.0 - t0) * ((v - lo) / span))
        } else {
            turbo(t0 + (1.0 - t0) * 0.5)
        };
        data.extend_from_slice(&c);
    }
    RgbImage {
        width,
        height,
        data,
    }
}

/// Images of equal height placed left to right with [`GAP`]-pixel gray bars between them.
pub fn side_by_side(images: &[&RgbImage]) -> Result<RgbImage> {
    let Some(first) = images.first() else {
        return Err(Error::Shape("no images to place side by side".into()));
    };
    let h = first.height;
    if let Some(bad) = images.iter().find(|i| i.height != h) {
        return Err(Error::Shape(format!(
            "side-by-side panels must have equal heights: {} and {}",
            h, bad.height
        )));
    }
    let w: u32 = images.iter().map(|i| i.width).sum::<u32>() + GAP * (images.len() as u32 - 1);
    let mut data = Vec::with_capacity(3 * w as usize * h as usize);
    for y in 0..h as usize {
        for (k, img) in images.iter().enumerate() {
            if k > 0 {
                for _ in 0..GAP {
                    data.extend_from_slice(&GAP_COLOUR);
                }
            }
            let row = 3 * img.width as usize;
            data.extend_from_slice(&img.data[y * row..(y + 1) * row]);
        }
    }
    Ok(RgbImage {
        width: w,
        height: h,
        data,
    })
}

/// The preview image: `raw` and `completed` colour-mapped over a shared range (`range`, or
/// [`shared_range`] of both), invalid pixels black, side by side. The maps must have the same
/// size.
pub fn depth_preview(
    raw: &DepthMap,
    completed: &DepthMap,
    range: Option<(f32, f32)>,
) -> Result<RgbImage> {
    let (raw, completed, _) = depth_panels(raw, completed, range)?;
    side_by_side(&[&raw, &completed])
}

/// The two panels of [`depth_preview`], apart (a web page shows them in two canvases), and the
/// range in metres they were mapped over.
pub fn depth_panels(
    raw: &DepthMap,
    completed: &DepthMap,
    range: Option<(f32, f32)>,
) -> Result<(RgbImage, RgbImage, (f32, f32))> {
    if raw.size() != completed.size() {
        return Err(Error::Shape(format!(
            "preview: raw depth is {}×{} but the completed depth is {}×{}",
            raw.width, raw.height, completed.width, completed.height
        )));
    }
    let (lo, hi) = range
        .or_else(|| shared_range(&[raw, completed]))
        .unwrap_or((0.0, 1.0));
    let panel = |d: &DepthMap| {
        colorize(
            &d.metres,
            d.width,
            d.height,
            lo,
            hi,
            PREVIEW_T_MIN,
            is_valid_depth,
            [0, 0, 0],
        )
    };
    Ok((panel(raw), panel(completed), (lo, hi)))
}

/// Writes [`depth_preview`] as a PNG, atomically, refusing to replace any of `inputs`.
pub fn write_depth_preview(
    path: &Path,
    raw: &DepthMap,
    completed: &DepthMap,
    range: Option<(f32, f32)>,
    inputs: &[&Path],
) -> Result<()> {
    let img = depth_preview(raw, completed, range)?;
    write_rgb_png(path, &img, inputs)
}

/// An error heatmap: `errors` over `[0, max]` through Turbo; non-finite errors (a pixel valid
/// in one map and not the other) are white.
pub fn error_heatmap(errors: &[f32], width: u32, height: u32, max: f32) -> RgbImage {
    colorize(
        errors,
        width,
        height,
        0.0,
        max,
        0.0,
        f32::is_finite,
        [255, 255, 255],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turbo_ends_and_middle() {
        // Turbo runs from near black through blue, green and yellow to dark red.
        let lo = turbo(0.0);
        let blue = turbo(PREVIEW_T_MIN);
        let mid = turbo(0.5);
        let hi = turbo(1.0);
        assert!(lo.iter().all(|&c| c < 64), "{lo:?}");
        assert!(
            blue[2] > 200 && blue[2] > 2 * blue[0] && blue[2] > 2 * blue[1],
            "{blue:?}"
        );
        assert!(mid[1] > mid[0] && mid[1] > mid[2], "{mid:?}");
        assert!(hi[0] > hi[1] && hi[0] > hi[2], "{hi:?}");
        assert_eq!(turbo(-3.0), lo);
        assert_eq!(turbo(f32::NAN), lo);
        assert_eq!(turbo(7.0), hi);
    }

    #[test]
    fn shared_range_and_invalid_black() {
        let raw = DepthMap::new(3, 1, vec![f32::NAN, 0.8, -1.0]).unwrap();
        let done = DepthMap::new(3, 1, vec![0.4, 0.8, 1.6]).unwrap();
        assert_eq!(shared_range(&[&raw, &done]), Some((0.4, 1.6)));
        assert_eq!(shared_range(&[&DepthMap::zeros(2, 2)]), None);
        let img = depth_preview(&raw, &done, None).unwrap();
        assert_eq!(img.size(), (3 + GAP + 3, 1));
        assert_eq!(img.pixel(0, 0), [0, 0, 0]);
        assert_eq!(img.pixel(2, 0), [0, 0, 0]);
        assert_eq!(img.pixel(3, 0), GAP_COLOUR);
        // Equal depth, equal colour across panels (shared range): 0.8 is a third of the way,
        // t = 0.1 + 0.9/3 = 0.4.
        assert_eq!(img.pixel(1, 0), img.pixel(3 + GAP + 1, 0));
        assert_eq!(
            img.pixel(1, 0),
            turbo(PREVIEW_T_MIN + (1.0 - PREVIEW_T_MIN) / 3.0)
        );
        assert_eq!(img.pixel(3 + GAP, 0), turbo(PREVIEW_T_MIN));
        assert_eq!(img.pixel(3 + GAP + 2, 0), turbo(1.0));
        // A size mismatch is an error, not a panic.
        assert!(depth_preview(&raw, &DepthMap::zeros(2, 1), None).is_err());
    }

    #[test]
    fn writes_png() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("preview.png");
        let d = DepthMap::new(2, 2, vec![0.5, 0.6, 0.0, 0.9]).unwrap();
        write_depth_preview(&p, &d, &d, Some((0.0, 1.0)), &[]).unwrap();
        let img = crate::io::image::read_rgb(&p).unwrap();
        assert_eq!(img.size(), (2 + GAP + 2, 2));
        assert_eq!(img.pixel(0, 1), [0, 0, 0]);
        assert_eq!(
            img.pixel(0, 0),
            turbo(PREVIEW_T_MIN + (1.0 - PREVIEW_T_MIN) * 0.5)
        );
    }

    #[test]
    fn heatmap_marks_mismatches_white() {
        let img = error_heatmap(&[0.0, 1.0, f32::INFINITY], 3, 1, 1.0);
        assert_eq!(img.pixel(0, 0), turbo(0.0));
        assert_eq!(img.pixel(1, 0), turbo(1.0));
        assert_eq!(img.pixel(2, 0), [255, 255, 255]);
    }
}
