//! The largest inputs the readers accept: every size a file claims (image dimensions, array
//! shapes, channel counts) is checked against these before anything of that size is allocated,
//! and text files (JSON, `_meta.txt`) are read only up to a size.
//!
//! The limits are far beyond the cameras dcirnet is made for (TransCG 1280×720, DREDS 640×360)
//! and take 8K UHD (7680×4320) frames, yet keep what one hostile file can make a reader
//! allocate to a few hundred MiB.

use crate::error::{Error, Result};
use std::path::Path;

/// The longest image side, pixels.
pub const MAX_IMAGE_SIDE: u64 = 32768;
/// The most pixels of one image (8K UHD is 33 177 600).
pub const MAX_IMAGE_PIXELS: u64 = 1 << 25;
/// The most channels of an EXR file read (depth has one, DREDS' files three).
pub const MAX_EXR_CHANNELS: usize = 16;
/// The most values of all an EXR file's channels together (4 full-size f32 channels: 512 MiB).
pub const MAX_EXR_SAMPLES: u64 = 4 * MAX_IMAGE_PIXELS;
/// The most elements of a `.npy` array.
pub const MAX_NPY_ELEMENTS: u64 = MAX_IMAGE_PIXELS;
/// The largest text file read (intrinsics JSON, dataset metadata): TransCG's largest metadata
/// file is some kilobytes.
pub const MAX_TEXT_BYTES: u64 = 16 << 20;

/// Checks a claimed image size against [`MAX_IMAGE_SIDE`] and [`MAX_IMAGE_PIXELS`]; the message
/// says the size and the limit (the caller names the file).
pub fn check_image_size(width: u64, height: u64) -> std::result::Result<(), String> {
    if width == 0 || height == 0 {
        return Err(format!("empty image ({width}×{height})"));
    }
    if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(format!(
            "claims a {width}×{height} image; dcirnet reads images up to {MAX_IMAGE_SIDE} pixels a side"
        ));
    }
    if width * height > MAX_IMAGE_PIXELS {
        return Err(format!(
            "claims a {width}×{height} image ({} pixels); dcirnet reads images up to {MAX_IMAGE_PIXELS} pixels",
            width * height
        ));
    }
    Ok(())
}

/// Reads a whole file of at most `max` bytes; a larger file is refused before it is read.
pub fn read_bounded(path: &Path, max: u64) -> Result<Vec<u8>> {
    use std::io::Read;
    let err = |e: &std::io::Error| Error::file(path, crate::io::npy::io_reason(e));
    let f = std::fs::File::open(path).map_err(|e| err(&e))?;
    let meta = f.metadata().map_err(|e| err(&e))?;
    if meta.is_dir() {
        return Err(Error::file(path, "is a directory"));
    }
    if meta.len() > max {
        return Err(Error::file(
            path,
            format!(
                "{} bytes, over the limit of {max} for this kind of file",
                meta.len()
            ),
        ));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // `take` also bounds a file that grows while it is read.
    f.take(max + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| err(&e))?;
    if bytes.len() as u64 > max {
        return Err(Error::file(path, format!("over the limit of {max} bytes")));
    }
    Ok(bytes)
}

/// Reads a UTF-8 text file of at most [`MAX_TEXT_BYTES`].
pub fn read_text(path: &Path) -> Result<String> {
    let bytes = read_bounded(path, MAX_TEXT_BYTES)?;
    String::from_utf8(bytes).map_err(|_| Error::file(path, "not UTF-8 text"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes() {
        assert!(check_image_size(7680, 4320).is_ok());
        assert!(check_image_size(1, 32768).is_ok());
        let e = check_image_size(100_000, 100_000).unwrap_err();
        assert!(e.contains("claims a 100000×100000 image"), "{e}");
        let e = check_image_size(20000, 20000).unwrap_err();
        assert!(e.contains("400000000 pixels"), "{e}");
        assert!(check_image_size(0, 5).unwrap_err().contains("empty"));
    }

    #[test]
    fn bounded_reads() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.json");
        std::fs::write(&p, vec![b' '; 100]).unwrap();
        assert_eq!(read_bounded(&p, 100).unwrap().len(), 100);
        let e = read_bounded(&p, 99).unwrap_err().to_string();
        assert!(
            e.contains("big.json: 100 bytes, over the limit of 99"),
            "{e}"
        );
        assert!(read_bounded(dir.path(), 99).is_err());
    }
}
