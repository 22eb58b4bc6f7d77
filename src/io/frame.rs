//! One RGB-D frame from two files: the RGB image and the raw depth map, checked to be of one
//! size (the error names the depth file and both sizes).
//!
//! ```
//! use dcirnet::io::depth::{write_depth_exr, DepthMap, DepthReadOptions};
//! use dcirnet::io::frame::read_rgbd;
//! use dcirnet::io::image::{write_rgb_png, RgbImage};
//!
//! let dir = tempfile::tempdir().unwrap();
//! let (rgb, depth) = (dir.path().join("rgb.png"), dir.path().join("depth.exr"));
//! write_rgb_png(&rgb, &RgbImage::new(2, 1, vec![0; 6]).unwrap(), &[]).unwrap();
//! write_depth_exr(&depth, &DepthMap::new(2, 1, vec![0.5, 0.0]).unwrap(), &[]).unwrap();
//! let (img, raw) = read_rgbd(&rgb, &depth, &DepthReadOptions::default()).unwrap();
//! assert_eq!((img.size(), raw.metres), ((2, 1), vec![0.5, 0.0]));
//! ```

use crate::error::{Error, Result};
use crate::io::depth::{read_depth_bytes, read_depth_with, DepthMap, DepthReadOptions};
use crate::io::image::{read_rgb, read_rgb_bytes, RgbImage};
use std::path::Path;

/// Reads the RGB image at `rgb` and the raw depth at `depth` (see [`read_rgb`] and
/// [`read_depth_with`]); errors when their sizes differ.
pub fn read_rgbd(
    rgb: &Path,
    depth: &Path,
    options: &DepthReadOptions,
) -> Result<(RgbImage, DepthMap)> {
    let image = read_rgb(rgb)?;
    let raw = read_depth_with(depth, options)?;
    same_size(image, raw, rgb, depth)
}

/// [`read_rgbd`] on files in memory (a browser's uploads); the origins name them in errors.
pub fn read_rgbd_bytes(
    (rgb, rgb_origin): (&[u8], &Path),
    (depth, depth_origin): (&[u8], &Path),
    options: &DepthReadOptions,
) -> Result<(RgbImage, DepthMap)> {
    let image = read_rgb_bytes(rgb, rgb_origin)?;
    let raw = read_depth_bytes(depth, depth_origin, options)?;
    same_size(image, raw, rgb_origin, depth_origin)
}

/// The pair, or an error naming the depth file and both sizes.
fn same_size(
    image: RgbImage,
    raw: DepthMap,
    rgb: &Path,
    depth: &Path,
) -> Result<(RgbImage, DepthMap)> {
    if image.size() != raw.size() {
        return Err(Error::file(
            depth,
            format!(
                "is {}x{} but the RGB image {} is {}x{}",
                raw.width,
                raw.height,
                rgb.display(),
                image.width,
                image.height
            ),
        ));
    }
    Ok((image, raw))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::depth::write_depth_exr;
    use crate::io::image::write_rgb_png;

    #[test]
    fn mismatched_sizes_name_the_depth_file_and_both_sizes() {
        let dir = tempfile::tempdir().unwrap();
        let (rgb, depth) = (dir.path().join("rgb.png"), dir.path().join("depth.exr"));
        write_rgb_png(&rgb, &RgbImage::new(3, 2, vec![0; 18]).unwrap(), &[]).unwrap();
        write_depth_exr(&depth, &DepthMap::zeros(2, 2), &[]).unwrap();
        let e = read_rgbd(&rgb, &depth, &DepthReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("depth.exr: is 2x2 but the RGB image "), "{e}");
        assert!(e.ends_with("rgb.png is 3x2"), "{e}");
        let bytes = |p: &Path| std::fs::read(p).unwrap();
        let in_memory = read_rgbd_bytes(
            (&bytes(&rgb), &rgb),
            (&bytes(&depth), &depth),
            &DepthReadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert_eq!(in_memory, e);
    }
}
