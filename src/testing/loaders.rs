//! Every loader of dcirnet on bytes in memory ([`Loader::load`]), with valid seed files for
//! each, made in memory ([`Loader::seeds`]).

use crate::error::{Error, Result};
use crate::eval::datasets::{
    parse_dreds_meta, parse_transcg_root_metadata, parse_transcg_scene_metadata, Split,
};
use crate::io::depth::{read_depth_bytes, DepthReadOptions};
use crate::io::exr::read_exr_bytes;
use crate::io::image::{read_gray_png_bytes, read_rgb_bytes};
use crate::io::intrinsics::{Intrinsics, TRANSCG_RESOLUTION};
use crate::io::npy::read_npy_bytes;
use crate::model::config::{CONFIG_KEY, FORMAT};
use crate::model::{schema, DcirConfig, DcirNet, WeightStore};
use crate::testing::craft::{fix_png_crcs, npy_bytes};
use std::path::Path;

/// A loader under test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Loader {
    /// A dcirnet safetensors weights file, parsed, its configuration checked and the network
    /// assembled ([`WeightStore::from_bytes`], [`DcirNet::from_store`]).
    Weights,
    /// A depth map from a 16-bit PNG ([`read_depth_bytes`]).
    DepthPng,
    /// A depth map from an OpenEXR file ([`read_depth_bytes`]).
    DepthExr,
    /// A depth map from a `.npy` array ([`read_depth_bytes`]).
    DepthNpy,
    /// An RGB image from a PNG ([`read_rgb_bytes`]).
    RgbPng,
    /// An RGB image from a JPEG ([`read_rgb_bytes`]).
    RgbJpeg,
    /// A mask or label PNG ([`read_gray_png_bytes`]).
    MaskPng,
    /// Every channel of an EXR file, as the DREDS readers use them ([`read_exr_bytes`]).
    Exr,
    /// Any `.npy` array ([`read_npy_bytes`]).
    Npy,
    /// Intrinsics JSON ([`Intrinsics::from_bytes`]).
    IntrinsicsJson,
    /// A TransCG camIntrinsics `.npy` ([`Intrinsics::from_bytes`]).
    IntrinsicsNpy,
    /// TransCG's root `metadata.json` ([`parse_transcg_root_metadata`]).
    TransCgMetadata,
    /// A TransCG scene's `metadata.json` ([`parse_transcg_scene_metadata`]).
    TransCgSceneMetadata,
    /// A DREDS `_meta.txt` ([`parse_dreds_meta`]).
    DredsMeta,
}

impl Loader {
    /// Every loader.
    pub const ALL: [Loader; 14] = [
        Loader::Weights,
        Loader::DepthPng,
        Loader::DepthExr,
        Loader::DepthNpy,
        Loader::RgbPng,
        Loader::RgbJpeg,
        Loader::MaskPng,
        Loader::Exr,
        Loader::Npy,
        Loader::IntrinsicsJson,
        Loader::IntrinsicsNpy,
        Loader::TransCgMetadata,
        Loader::TransCgSceneMetadata,
        Loader::DredsMeta,
    ];

    /// The name on the command line (`cargo xtask fuzz NAME`).
    pub fn name(self) -> &'static str {
        match self {
            Loader::Weights => "weights",
            Loader::DepthPng => "depth-png",
            Loader::DepthExr => "depth-exr",
            Loader::DepthNpy => "depth-npy",
            Loader::RgbPng => "rgb-png",
            Loader::RgbJpeg => "rgb-jpeg",
            Loader::MaskPng => "mask-png",
            Loader::Exr => "exr",
            Loader::Npy => "npy",
            Loader::IntrinsicsJson => "intrinsics-json",
            Loader::IntrinsicsNpy => "intrinsics-npy",
            Loader::TransCgMetadata => "transcg-metadata",
            Loader::TransCgSceneMetadata => "transcg-scene-metadata",
            Loader::DredsMeta => "dreds-meta",
        }
    }

    /// The loader called `name`.
    pub fn from_name(name: &str) -> Option<Loader> {
        Self::ALL.into_iter().find(|l| l.name() == name)
    }

    /// Loads `bytes`: `Ok` when the loader accepts them, the loader's error otherwise.
    pub fn load(self, bytes: &[u8]) -> Result<()> {
        let origin = Path::new(self.name());
        let depth = DepthReadOptions::default();
        match self {
            Loader::Weights => {
                DcirNet::from_store(WeightStore::from_bytes(bytes.to_vec(), origin)?).map(drop)
            }
            Loader::DepthPng | Loader::DepthExr | Loader::DepthNpy => {
                read_depth_bytes(bytes, origin, &depth).map(drop)
            }
            Loader::RgbPng | Loader::RgbJpeg => read_rgb_bytes(bytes, origin).map(drop),
            Loader::MaskPng => read_gray_png_bytes(bytes, origin).map(drop),
            Loader::Exr => read_exr_bytes(bytes, origin).map(drop),
            Loader::Npy => read_npy_bytes(bytes, origin).map(drop),
            Loader::IntrinsicsJson | Loader::IntrinsicsNpy => {
                Intrinsics::from_bytes(bytes, origin, TRANSCG_RESOLUTION).map(drop)
            }
            Loader::TransCgMetadata => {
                parse_transcg_root_metadata(bytes, origin, Split::Test).map(drop)
            }
            Loader::TransCgSceneMetadata => {
                parse_transcg_scene_metadata(bytes, origin, Split::Test).map(drop)
            }
            Loader::DredsMeta => {
                let text = std::str::from_utf8(bytes)
                    .map_err(|_| Error::file(origin, "not UTF-8 text"))?;
                parse_dreds_meta(text, origin).map(drop)
            }
        }
    }

    /// Makes a mutated file consistent where its format has checksums (PNG chunks' CRCs), so
    /// that the mutation reaches the decoder; the fuzzer does this for every other case.
    pub fn repair(self, bytes: &mut [u8]) {
        if matches!(self, Loader::DepthPng | Loader::RgbPng | Loader::MaskPng) {
            fix_png_crcs(bytes);
        }
    }

    /// Valid files for this loader, small enough for thousands of cases a second.
    pub fn seeds(self) -> Vec<Vec<u8>> {
        match self {
            Loader::Weights => vec![weights_seed(false), weights_seed(true)],
            Loader::DepthPng => vec![png(gray16(12, 9))],
            Loader::MaskPng => vec![png(gray16(12, 9)), png(gray8(7, 5))],
            Loader::RgbPng => vec![png(rgb8(12, 9)), png(gray8(7, 5))],
            Loader::RgbJpeg => vec![jpeg(rgb8(16, 8))],
            Loader::DepthExr | Loader::Exr => exr_seeds(),
            Loader::DepthNpy | Loader::Npy => vec![
                npy_bytes(
                    "{'descr': '<f4', 'fortran_order': False, 'shape': (3, 4), }",
                    &(0..12).flat_map(|i| (i as f32 * 0.1).to_le_bytes()).collect::<Vec<_>>(),
                ),
                npy_bytes(
                    "{'descr': '>u2', 'fortran_order': True, 'shape': (2, 3), }",
                    &(0..6u16).flat_map(|i| (i * 500).to_be_bytes()).collect::<Vec<_>>(),
                ),
                npy_bytes(
                    "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 2, 1), }",
                    &[0.5f64, 1.0, 1.5, 2.0]
                        .iter()
                        .flat_map(|v| v.to_le_bytes())
                        .collect::<Vec<_>>(),
                ),
            ],
            Loader::IntrinsicsJson => vec![br#"{"fx": 918.3, "fy": 917.5, "cx": 639.5, "cy": 359.5, "width": 1280, "height": 720}"#.to_vec()],
            Loader::IntrinsicsNpy => vec![npy_bytes(
                "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 3), }",
                &[910.0f64, 0.0, 640.5, 0.0, 908.0, 360.25, 0.0, 0.0, 1.0]
                    .iter()
                    .flat_map(|v| v.to_le_bytes())
                    .collect::<Vec<_>>(),
            )],
            Loader::TransCgMetadata => vec![br#"{"total_scenes": 3, "perspective_num": 240, "train": [2], "test": [1, 3], "train_samples": 1, "test_samples": 4}"#.to_vec()],
            Loader::TransCgSceneMetadata => vec![br#"{"type": "cluttered", "split": "test", "D435_valid_perspective_list": [0, 1, 2], "L515_valid_perspective_list": ["3", "17"]}"#.to_vec()],
            Loader::DredsMeta => vec![b"1 3 obj_a bottle 1.0 2 1 0 0 0 0.1 0.2 0.3\n2 4 obj_b mug 1.0 3 1 0 0 0 0 0 0\n3 5 obj_c box 1.0 0 1 0 0 0 0 0 0\n".to_vec()],
        }
    }
}

/// The smallest configuration the engine accepts: two stages of one block, one channel each
/// and one head, so a whole weights file is a few kilobytes.
pub fn smallest_config() -> DcirConfig {
    DcirConfig {
        embed_dim: 1,
        depths: vec![1, 1],
        num_heads: vec![1, 1],
        decoder_channels: 2,
        pool_scales: vec![1, 2],
        refine_channels: 2,
        cspn_steps: 2,
        ..DcirConfig::paper()
    }
}

/// A dcirnet weights file of [`smallest_config`], every tensor f32 (or f16).
fn weights_seed(f16: bool) -> Vec<u8> {
    use safetensors::{tensor::TensorView, Dtype};
    let cfg = smallest_config();
    let data: Vec<(String, Vec<usize>, Vec<u8>)> = schema::model(&cfg)
        .into_iter()
        .enumerate()
        .map(|(i, (name, shape))| {
            let n: usize = shape.iter().product();
            let values = (0..n).map(|j| ((i * 7 + j) % 13) as f32 * 0.05 - 0.3);
            let bytes = if f16 {
                values
                    .flat_map(|v| half::f16::from_f32(v).to_le_bytes())
                    .collect()
            } else {
                values.flat_map(|v| v.to_le_bytes()).collect()
            };
            (name, shape, bytes)
        })
        .collect();
    let dtype = if f16 { Dtype::F16 } else { Dtype::F32 };
    let views = data.iter().map(|(name, shape, bytes)| {
        (
            name.clone(),
            TensorView::new(dtype, shape.clone(), bytes).expect("consistent tensor"),
        )
    });
    let metadata = [
        ("format".to_string(), FORMAT.to_string()),
        (CONFIG_KEY.to_string(), cfg.to_json()),
    ];
    safetensors::serialize(views, Some(metadata.into_iter().collect())).expect("serialises")
}

fn gray16(w: u32, h: u32) -> image::DynamicImage {
    image::DynamicImage::ImageLuma16(image::ImageBuffer::from_fn(w, h, |x, y| {
        image::Luma([(300 + 40 * x + 7 * y) as u16])
    }))
}

fn gray8(w: u32, h: u32) -> image::DynamicImage {
    image::DynamicImage::ImageLuma8(image::GrayImage::from_fn(w, h, |x, y| {
        image::Luma([(x * 20 + y) as u8])
    }))
}

fn rgb8(w: u32, h: u32) -> image::DynamicImage {
    image::DynamicImage::ImageRgb8(image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x * 16) as u8, (y * 16) as u8, 128])
    }))
}

fn encode(img: &image::DynamicImage, format: image::ImageFormat) -> Vec<u8> {
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), format)
        .expect("encodes");
    out
}

fn png(img: image::DynamicImage) -> Vec<u8> {
    encode(&img, image::ImageFormat::Png)
}

fn jpeg(img: image::DynamicImage) -> Vec<u8> {
    encode(&img, image::ImageFormat::Jpeg)
}

/// EXR files as dcirnet meets them: one f32 `Z` channel (dcirnet's own output), and DREDS-like
/// half-float R, G, B, each with several compressions and block layouts.
fn exr_seeds() -> Vec<Vec<u8>> {
    use exr::prelude::{
        AnyChannel, AnyChannels, Blocks, Compression, Encoding, FlatSamples, Image, Layer,
        LayerAttributes, LineOrder, SmallVec, Vec2, WritableImage,
    };
    let (w, h) = (8usize, 6usize);
    let z: Vec<f32> = (0..w * h).map(|i| 0.3 + 0.01 * i as f32).collect();
    let half: Vec<half::f16> = z.iter().map(|&v| half::f16::from_f32(v)).collect();
    let layouts = [
        (Compression::Uncompressed, Blocks::ScanLines),
        (Compression::ZIP16, Blocks::ScanLines),
        (Compression::RLE, Blocks::ScanLines),
        (Compression::PIZ, Blocks::Tiles(Vec2(4, 4))),
    ];
    let mut out = Vec::new();
    for (compression, blocks) in layouts {
        for rgb in [false, true] {
            let list: SmallVec<[AnyChannel<FlatSamples>; 4]> = if rgb {
                ["R", "G", "B"]
                    .iter()
                    .map(|n| AnyChannel::new(*n, FlatSamples::F16(half.clone())))
                    .collect()
            } else {
                std::iter::once(AnyChannel::new("Z", FlatSamples::F32(z.clone()))).collect()
            };
            let encoding = Encoding {
                compression,
                blocks,
                line_order: LineOrder::Increasing,
            };
            let layer = Layer::new(
                (w, h),
                LayerAttributes::default(),
                encoding,
                AnyChannels::sort(list),
            );
            let mut bytes = Vec::new();
            Image::from_layer(layer)
                .write()
                .to_buffered(std::io::Cursor::new(&mut bytes))
                .expect("encodes");
            out.push(bytes);
        }
    }
    out
}
