//! OpenEXR files as named float channels: what the depth reader, the DREDS mask reader and the
//! depth writer share.
//!
//! Only flat (non-deep), single-part, full-resolution images are read: the largest resolution
//! level of a mip-mapped file, every channel converted to `f32` (half floats exactly, `u32`
//! by value). Channels come back in the file's order, which OpenEXR keeps sorted by name
//! (`B`, `G`, `R`).
//!
//! ```
//! use dcirnet::io::exr::{read_exr, write_exr};
//!
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("two.exr");
//! write_exr(&path, 2, 1, &[("Z", &[1.0, 2.5])], &[]).unwrap();
//! let img = read_exr(&path).unwrap();
//! assert_eq!((img.width, img.height), (2, 1));
//! assert_eq!(img.channel("Z").unwrap(), &[1.0, 2.5]);
//! ```

use crate::error::{Error, Result};
use crate::io::atomic::{write_atomic, WriteError};
use std::path::Path;

/// The sample type a channel is stored with in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleType {
    /// 16-bit float.
    F16,
    /// 32-bit float.
    F32,
    /// 32-bit unsigned integer.
    U32,
}

/// One channel, converted to `f32`, row-major (`y·width + x`).
#[derive(Clone, Debug)]
pub struct ExrChannel {
    /// The channel's full name (`R`, `Z`, `depth.Z`, ...).
    pub name: String,
    /// How the file stores it.
    pub stored_as: SampleType,
    /// `width·height` values.
    pub data: Vec<f32>,
}

/// A decoded single-part EXR image.
#[derive(Clone, Debug)]
pub struct ExrImage {
    /// Columns of the data window.
    pub width: u32,
    /// Rows of the data window.
    pub height: u32,
    /// The channels in file order (sorted by name).
    pub channels: Vec<ExrChannel>,
}

impl ExrImage {
    /// The channel called `name`, if there is one.
    pub fn channel(&self, name: &str) -> Option<&[f32]> {
        self.channels
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.data.as_slice())
    }

    /// The channel names, comma-separated, for error messages.
    pub fn channel_names(&self) -> String {
        self.channels
            .iter()
            .map(|c| c.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Reads every channel of a flat single-part EXR file. Errors (missing, corrupt, deep data,
/// several parts, an empty data window, subsampled channels, a size over [`crate::io::limits`])
/// name the file.
pub fn read_exr(path: &Path) -> Result<ExrImage> {
    let err = |reason: String| Error::file(path, reason);
    if !path.is_file() {
        return Err(err(if path.exists() {
            "not a regular file".into()
        } else {
            "no such file".into()
        }));
    }
    let bytes = std::fs::read(path).map_err(|e| err(crate::io::npy::io_reason(&e)))?;
    read_exr_bytes(&bytes, path)
}

/// [`read_exr`] on the bytes of a file in memory; `origin` names them in errors. The header is
/// read and checked (one flat part, its size and channels within [`crate::io::limits`]) before
/// any pixel is decoded.
pub fn read_exr_bytes(bytes: &[u8], origin: &Path) -> Result<ExrImage> {
    use crate::io::limits::{check_image_size, MAX_EXR_CHANNELS, MAX_EXR_SAMPLES};
    use exr::prelude::{read, FlatSamples, ReadChannels, ReadLayers};
    let path = origin;
    let err = |reason: String| Error::file(path, reason);
    let unreadable = |e: exr::error::Error| err(format!("not a readable OpenEXR file: {e}"));
    let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(bytes), false)
        .map_err(unreadable)?;
    if meta.headers.len() != 1 {
        return Err(err(format!(
            "has {} parts; dcirnet reads single-part EXR files",
            meta.headers.len()
        )));
    }
    let header = &meta.headers[0];
    if header.deep {
        return Err(err("holds deep data; dcirnet reads flat EXR images".into()));
    }
    let (w, h) = (header.layer_size.width(), header.layer_size.height());
    check_image_size(w as u64, h as u64).map_err(err)?;
    let channels = header.channels.list.len();
    if channels > MAX_EXR_CHANNELS {
        return Err(err(format!(
            "has {channels} channels; dcirnet reads up to {MAX_EXR_CHANNELS}"
        )));
    }
    if (w * h * channels) as u64 > MAX_EXR_SAMPLES {
        return Err(err(format!(
            "{channels} channels of {w}×{h} pixels, over the limit of {MAX_EXR_SAMPLES} values"
        )));
    }
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(unreadable)?;
    let layers = image.layer_data;
    if layers.len() != 1 {
        return Err(err(format!(
            "has {} parts; dcirnet reads single-part EXR files",
            layers.len()
        )));
    }
    let layer = layers.into_iter().next().expect("one layer");
    let (w, h) = (layer.size.width(), layer.size.height());
    if w == 0 || h == 0 {
        return Err(err(format!("empty image ({w}×{h})")));
    }
    let mut channels = Vec::new();
    for ch in layer.channel_data.list {
        let name = ch.name.to_string();
        let (stored_as, data): (SampleType, Vec<f32>) = match ch.sample_data {
            FlatSamples::F16(v) => (SampleType::F16, v.into_iter().map(|x| x.to_f32()).collect()),
            FlatSamples::F32(v) => (SampleType::F32, v),
            FlatSamples::U32(v) => (SampleType::U32, v.into_iter().map(|x| x as f32).collect()),
        };
        if data.len() != w * h {
            return Err(err(format!(
                "channel {name} has {} samples for a {w}×{h} image (subsampled channels are not supported)",
                data.len()
            )));
        }
        channels.push(ExrChannel {
            name,
            stored_as,
            data,
        });
    }
    if channels.is_empty() {
        return Err(err("has no channels".into()));
    }
    Ok(ExrImage {
        width: w as u32,
        height: h as u32,
        channels,
    })
}

/// Writes float32 channels (each `width·height` values, row-major) as a single-part scan-line
/// EXR with ZIP compression (lossless, read by every OpenEXR tool), atomically
/// ([`write_atomic`]), refusing to replace any of `inputs`.
pub fn write_exr(
    path: &Path,
    width: u32,
    height: u32,
    channels: &[(&str, &[f32])],
    inputs: &[&Path],
) -> Result<()> {
    let bytes = encode_exr(width, height, channels).map_err(|e| match e {
        Error::Shape(reason) => Error::file(path, reason),
        other => other,
    })?;
    write_atomic(path, inputs, |w| {
        std::io::Write::write_all(w, &bytes).map_err(WriteError::Io)
    })
}

/// The EXR file [`write_exr`] writes, in memory (for a download in the browser, say).
pub fn encode_exr(width: u32, height: u32, channels: &[(&str, &[f32])]) -> Result<Vec<u8>> {
    use exr::prelude::{
        AnyChannel, AnyChannels, Blocks, Compression, Encoding, FlatSamples, Image, Layer,
        LayerAttributes, LineOrder, SmallVec, WritableImage,
    };
    let n = width as usize * height as usize;
    if n == 0 {
        return Err(Error::Shape(format!(
            "refusing to write an empty image ({width}×{height})"
        )));
    }
    if channels.is_empty() {
        return Err(Error::Shape("no channels to write".into()));
    }
    for (name, data) in channels {
        if data.len() != n {
            return Err(Error::Shape(format!(
                "EXR channel {name}: {} values for a {width}×{height} image",
                data.len()
            )));
        }
    }
    let list: SmallVec<[AnyChannel<FlatSamples>; 4]> = channels
        .iter()
        .map(|(name, data)| AnyChannel::new(*name, FlatSamples::F32(data.to_vec())))
        .collect();
    let encoding = Encoding {
        compression: Compression::ZIP16,
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::default(),
        encoding,
        AnyChannels::sort(list),
    );
    let mut bytes = std::io::Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| Error::Shape(format!("encoding an EXR image: {e}")))?;
    Ok(bytes.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_order() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("rgb.exr");
        let r = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let g = [0.5; 6];
        let b = [-1.0, f32::NAN, f32::INFINITY, 0.0, 1e-30, 7.0];
        write_exr(&p, 3, 2, &[("R", &r), ("G", &g), ("B", &b)], &[]).unwrap();
        let img = read_exr(&p).unwrap();
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(img.channel_names(), "B, G, R");
        assert_eq!(img.channel("R").unwrap(), &r);
        let got_b = img.channel("B").unwrap();
        assert_eq!(
            got_b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert!(img.channels.iter().all(|c| c.stored_as == SampleType::F32));
    }

    #[test]
    fn errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("junk.exr");
        std::fs::write(&p, b"definitely not an exr").unwrap();
        let e = read_exr(&p).unwrap_err().to_string();
        assert!(e.starts_with(&p.display().to_string()), "{e}");
        assert!(e.contains("not a readable OpenEXR file"), "{e}");
        assert!(!e.contains('\n'), "{e}");
        let e = read_exr(&dir.path().join("missing.exr"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.exr: no such file"), "{e}");
        let e = write_exr(&dir.path().join("e.exr"), 0, 3, &[("Z", &[])], &[]).unwrap_err();
        assert!(e.to_string().contains("empty image"), "{e}");
    }

    #[test]
    fn truncated_file_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.exr");
        let z: Vec<f32> = (0..64 * 64).map(|i| i as f32).collect();
        write_exr(&p, 64, 64, &[("Z", &z)], &[]).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
        let e = read_exr(&p).unwrap_err().to_string();
        assert!(e.contains("t.exr"), "{e}");
    }

    #[test]
    fn a_header_claiming_a_huge_image_is_refused_before_decoding() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("z.exr");
        write_exr(&p, 4, 4, &[("Z", &[0.5; 16])], &[]).unwrap();
        let small = std::fs::read(&p).unwrap();
        // 100000×100000 in both windows: 40 GB of f32 if it were allocated.
        let huge = crate::testing::craft::exr_claiming(&small, 100_000, 100_000);
        let e = read_exr_bytes(&huge, Path::new("huge.exr"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(
                "huge.exr: claims a 100000×100000 image; dcirnet reads images up to 32768"
            ),
            "{e}"
        );
        // Within the side limit, over the pixel limit.
        let wide = crate::testing::craft::exr_claiming(&small, 20_000, 20_000);
        let e = read_exr_bytes(&wide, Path::new("wide.exr"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("400000000 pixels"), "{e}");
        // The unchanged bytes still read, from memory as from the file.
        let img = read_exr_bytes(&small, Path::new("mem.exr")).unwrap();
        assert_eq!(img.channel("Z").unwrap(), &[0.5; 16]);
    }
}
