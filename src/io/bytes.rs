//! Files that arrive as bytes (uploads to `dcirnet serve`) read and written by the same file
//! readers and writers as the command line, through a private temporary directory: every
//! format, conversion and error message is then the command line's own, and a message names
//! the file by the client's name for it (`depth.png: 8-bit PNG; ...`), not by the temporary path.
//!
//! Before a file is decoded, the size its header claims is checked against a pixel limit
//! ([`BytesDir::check_claimed_size`]), so a small upload that claims (or decompresses to) a
//! huge image is refused without allocating for it.
//!
//! ```
//! use dcirnet::io::bytes::BytesDir;
//!
//! let staging = BytesDir::new().unwrap();
//! let path = staging.put("d.exr", b"not an EXR file").unwrap();
//! let e = staging.read_depth(&path, &Default::default()).unwrap_err();
//! assert!(e.to_string().starts_with("d.exr: not a PNG, OpenEXR or .npy file"), "{e}");
//! ```

use crate::error::{Error, Result};
use crate::io::depth::{read_depth_with, sniff_format, DepthMap, DepthReadOptions, FileFormat};
use crate::io::frame::read_rgbd;
use crate::io::image::RgbImage;
use std::path::{Path, PathBuf};

/// A private temporary directory (removed on drop) holding one request's files.
pub struct BytesDir {
    dir: tempfile::TempDir,
}

impl BytesDir {
    /// A new, empty directory.
    pub fn new() -> Result<Self> {
        let dir = tempfile::Builder::new()
            .prefix("dcirnet-bytes-")
            .tempdir()
            .map_err(|e| {
                Error::file(
                    std::env::temp_dir(),
                    format!("cannot create a temporary directory: {e}"),
                )
            })?;
        Ok(BytesDir { dir })
    }

    /// Writes `bytes` under `name` (its last path component, with anything but letters,
    /// digits, `.`, `-` and `_` replaced by `_`; a name already used gets a numbered prefix)
    /// and returns the path.
    pub fn put(&self, name: &str, bytes: &[u8]) -> Result<PathBuf> {
        let path = self.unused_path(name);
        std::fs::write(&path, bytes).map_err(|e| Error::file(&path, e.to_string()))?;
        Ok(path)
    }

    /// A path in the directory for a file named `name` (sanitised as by [`BytesDir::put`]).
    pub fn unused_path(&self, name: &str) -> PathBuf {
        let base = Path::new(name)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut clean: String = base
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        if clean.is_empty() || clean.chars().all(|c| c == '.') {
            clean = "upload".into();
        }
        let mut path = self.dir.path().join(&clean);
        let mut n = 1;
        while path.exists() {
            path = self.dir.path().join(format!("{n}-{clean}"));
            n += 1;
        }
        path
    }

    /// `e` with this directory left out of its message, so that it names files as the client
    /// does.
    pub fn client_error(&self, e: Error) -> Error {
        let prefix = format!("{}{}", self.dir.path().display(), std::path::MAIN_SEPARATOR);
        match e {
            Error::File { path, reason } => Error::File {
                path: path
                    .strip_prefix(self.dir.path())
                    .map(Path::to_path_buf)
                    .unwrap_or(path),
                reason: reason.replace(&prefix, ""),
            },
            Error::Shape(s) => Error::Shape(s.replace(&prefix, "")),
            other => other,
        }
    }

    /// Refuses a file whose header claims more than `max_pixels` pixels (PNG, JPEG, EXR and
    /// `.npy` headers are read; nothing is decoded).
    pub fn check_claimed_size(&self, path: &Path, max_pixels: u64) -> Result<()> {
        let check = || -> Result<()> {
            let Some((w, h)) = claimed_size(path)? else {
                return Ok(());
            };
            if w.saturating_mul(h) > max_pixels {
                return Err(Error::file(
                    path,
                    format!("claims a {w}x{h} image, over the limit of {max_pixels} pixels"),
                ));
            }
            Ok(())
        };
        check().map_err(|e| self.client_error(e))
    }

    /// [`read_rgbd`] on two files of this directory, errors naming them as the client does.
    pub fn read_rgbd(
        &self,
        rgb: &Path,
        depth: &Path,
        options: &DepthReadOptions,
    ) -> Result<(RgbImage, DepthMap)> {
        read_rgbd(rgb, depth, options).map_err(|e| self.client_error(e))
    }

    /// [`read_depth_with`] on a file of this directory, errors naming it as the client does.
    pub fn read_depth(&self, path: &Path, options: &DepthReadOptions) -> Result<DepthMap> {
        read_depth_with(path, options).map_err(|e| self.client_error(e))
    }

    /// Reads back a file written here (by one of the library's writers).
    pub fn take(&self, path: &Path) -> Result<Vec<u8>> {
        std::fs::read(path).map_err(|e| self.client_error(Error::file(path, e.to_string())))
    }
}

/// The (width, height) a file's header claims, `None` for a format without one here; the
/// format errors are those of [`sniff_format`].
fn claimed_size(path: &Path) -> Result<Option<(u64, u64)>> {
    let unreadable =
        |what: &str, e: String| Error::file(path, format!("not a readable {what} file: {e}"));
    match sniff_format(path)? {
        FileFormat::Png | FileFormat::Jpeg => {
            let (w, h) = image::ImageReader::open(path)
                .and_then(|r| r.with_guessed_format())
                .map_err(|e| Error::file(path, e.to_string()))?
                .into_dimensions()
                .map_err(|e| unreadable("image", e.to_string()))?;
            Ok(Some((w as u64, h as u64)))
        }
        FileFormat::Exr => {
            let meta = exr::meta::MetaData::read_from_file(path, false)
                .map_err(|e| unreadable("OpenEXR", e.to_string()))?;
            let largest = meta
                .headers
                .iter()
                .map(|h| (h.layer_size.width() as u64, h.layer_size.height() as u64))
                .max_by_key(|(w, h)| w.saturating_mul(*h));
            Ok(largest)
        }
        FileFormat::Npy => {
            let bytes = std::fs::read(path).map_err(|e| Error::file(path, e.to_string()))?;
            let npy =
                npyz::NpyFile::new(&bytes[..]).map_err(|e| unreadable(".npy", e.to_string()))?;
            let shape = npy.shape();
            let rows = shape.first().copied().unwrap_or(1);
            let cols = shape.iter().skip(1).fold(1u64, |a, &d| a.saturating_mul(d));
            Ok(Some((cols, rows)))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::depth::write_png_u16;

    #[test]
    fn names_are_sanitised_and_never_reused() {
        let d = BytesDir::new().unwrap();
        let a = d.put("../../etc/passwd", b"x").unwrap();
        let b = d.put("passwd", b"y").unwrap();
        assert_eq!(a.parent(), Some(d.dir.path()));
        assert_eq!(a.file_name().unwrap(), "passwd");
        assert_eq!(b.file_name().unwrap(), "1-passwd");
        assert_eq!(d.put("", b"z").unwrap().file_name().unwrap(), "upload");
        assert_eq!(
            d.put("a b?.png", b"z").unwrap().file_name().unwrap(),
            "a_b_.png"
        );
    }

    #[test]
    fn a_claimed_size_over_the_limit_is_refused_before_decoding() {
        let d = BytesDir::new().unwrap();
        let path = d.unused_path("big.png");
        write_png_u16(&path, 300, 200, &vec![0; 300 * 200], &[]).unwrap();
        d.check_claimed_size(&path, 60_000).unwrap();
        let e = d.check_claimed_size(&path, 59_999).unwrap_err().to_string();
        assert_eq!(
            e,
            "big.png: claims a 300x200 image, over the limit of 59999 pixels"
        );
    }
}
