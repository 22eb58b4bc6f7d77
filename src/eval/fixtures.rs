//! Small synthetic dataset trees in the DREDS and TransCG layouts, written by the tests of the
//! dataset readers, of `dcirnet eval` and by anyone who wants to try the evaluation without
//! the real data sets. The values are simple patterns, documented per builder, so that tests
//! can state what the readers must return.
//!
//! ```
//! use dcirnet::eval::datasets::{DredsDataset, DredsOptions};
//! use dcirnet::eval::fixtures::write_dreds_tree;
//!
//! let dir = tempfile::tempdir().unwrap();
//! let root = write_dreds_tree(dir.path()).unwrap();
//! assert_eq!(DredsDataset::open(&root, &DredsOptions::default()).unwrap().len(), 2);
//! ```

use crate::error::{Error, Result};
use crate::io::depth::write_png_u16;
use crate::io::exr::write_exr;
use crate::io::image::{write_gray_png, write_rgb_png, RgbImage};
use crate::io::npy::{io_reason, write_npy_f32};
use std::path::{Path, PathBuf};

fn mkdir(p: &Path) -> Result<()> {
    std::fs::create_dir_all(p).map_err(|e| Error::file(p, io_reason(&e)))
}

fn write_text(p: &Path, text: &str) -> Result<()> {
    std::fs::write(p, text).map_err(|e| Error::file(p, io_reason(&e)))
}

/// A DREDS-like split with one scene (`00001`) of two 8×4 frames (`0000`, `0001`) under
/// `dir/DREDS-CatKnown/test`; returns that root.
///
/// Per frame: RGB byte `i` of the raster is `i mod 256`; raw depth (`_simDepthImage.exr`,
/// channel `B`; `R` and `G` are decoys at 9 m) is `0.1·x` m with −0.5 at pixel 1 and NaN at
/// pixel 2; GT (`_depth_120.exr`, `R = G = B`) is `1 + y` m; the instance mask gives columns
/// 0-1 id 1 (transparent), 2-3 id 2 (specular), 4-5 id 3 (diffuse), 6-7 background (255).
pub fn write_dreds_tree(dir: &Path) -> Result<PathBuf> {
    let root = dir.join("DREDS-CatKnown").join("test");
    let scene = root.join("00001");
    mkdir(&scene)?;
    let (w, h) = (8u32, 4u32);
    for frame in ["0000", "0001"] {
        let base = scene.join(frame);
        let p = |s: &str| PathBuf::from(format!("{}{s}", base.display()));
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| i as u8).collect();
        write_rgb_png(&p("_color.png"), &RgbImage::new(w, h, rgb)?, &[])?;
        let mut raw: Vec<f32> = (0..w * h).map(|i| 0.1 * (i % w) as f32).collect();
        raw[1] = -0.5;
        raw[2] = f32::NAN;
        // B is channel 0 for OpenCV; R and G are decoys here (DREDS files repeat depth).
        let decoy = vec![9.0f32; (w * h) as usize];
        write_exr(
            &p("_simDepthImage.exr"),
            w,
            h,
            &[("R", &decoy), ("G", &decoy), ("B", &raw)],
            &[],
        )?;
        let gt: Vec<f32> = (0..w * h).map(|i| 1.0 + (i / w) as f32).collect();
        write_exr(
            &p("_depth_120.exr"),
            w,
            h,
            &[("R", &gt), ("G", &gt), ("B", &gt)],
            &[],
        )?;
        let ids: Vec<f32> = (0..w * h)
            .map(|i| [1.0, 1.0, 2.0, 2.0, 3.0, 3.0, 255.0, 255.0][(i % w) as usize] / 255.0)
            .collect();
        write_exr(
            &p("_mask.exr"),
            w,
            h,
            &[("R", &ids), ("G", &ids), ("B", &ids)],
            &[],
        )?;
        write_text(
            &p("_meta.txt"),
            "1 3 obj_a bottle 1.0 2 1 0 0 0 0.1 0.2 0.3\n\
             2 4 obj_b mug 1.0 3 1 0 0 0 0 0 0\n\
             3 5 obj_c box 1.0 0 1 0 0 0 0 0 0\n",
        )?;
    }
    Ok(root)
}

/// A TransCG-like tree under `dir/transcg`; returns that root. Scene 1 is in the test split
/// with one D435 perspective (`0`) and one L515 perspective (`3`); scene 2 is in the train
/// split with one D435 perspective (`5`). The D435 intrinsics use the numbered file name
/// (`1-camIntrinsics-D435.npy`: fx 912, fy 911, cx 640, cy 360), the L515 ones the later
/// name (`camIntrinsics-L515.npy`: fx = fy = 600).
///
/// Frames are 12×8: RGB `(i mod 256, 0, 255)` for raster index `i`; depth units `200·x`;
/// GT units `1000 + 100·y`; the object mask is 255 on columns 0-5, else 0.
pub fn write_transcg_tree(dir: &Path) -> Result<PathBuf> {
    let root = dir.join("transcg");
    mkdir(&root.join("camera_intrinsics"))?;
    write_text(
        &root.join("metadata.json"),
        r#"{"total_scenes": 2, "perspective_num": 240, "train": [2], "test": [1],
            "train_samples": 1, "test_samples": 2}"#,
    )?;
    for (k, split, d435, l515) in [(1, "test", "[0]", "[3]"), (2, "train", "[5]", "[]")] {
        let s = root.join(format!("scene{k}"));
        mkdir(&s)?;
        write_text(
            &s.join("metadata.json"),
            &format!(
                r#"{{"type": "cluttered", "split": "{split}", "D435_valid_perspective_list": {d435},
                    "L515_valid_perspective_list": {l515}}}"#
            ),
        )?;
    }
    write_npy_f32(
        &root.join("camera_intrinsics/1-camIntrinsics-D435.npy"),
        &[3, 3],
        &[912.0, 0.0, 640.0, 0.0, 911.0, 360.0, 0.0, 0.0, 1.0],
        &[],
    )?;
    write_npy_f32(
        &root.join("camera_intrinsics/camIntrinsics-L515.npy"),
        &[3, 3],
        &[600.0, 0.0, 640.0, 0.0, 600.0, 360.0, 0.0, 0.0, 1.0],
        &[],
    )?;
    let (w, h) = (12u32, 8u32);
    for (p, c) in [("scene1/0", 1u32), ("scene1/3", 2), ("scene2/5", 1)] {
        let d = root.join(p);
        mkdir(&d)?;
        let rgb: Vec<u8> = (0..w * h).flat_map(|i| [i as u8, 0, 255]).collect();
        write_rgb_png(
            &d.join(format!("rgb{c}.png")),
            &RgbImage::new(w, h, rgb)?,
            &[],
        )?;
        let units: Vec<u16> = (0..w * h).map(|i| 200 * (i % w) as u16).collect();
        write_png_u16(&d.join(format!("depth{c}.png")), w, h, &units, &[])?;
        let gt: Vec<u16> = (0..w * h).map(|i| 1000 + 100 * (i / w) as u16).collect();
        write_png_u16(&d.join(format!("depth{c}-gt.png")), w, h, &gt, &[])?;
        let m: Vec<u8> = (0..w * h)
            .map(|i| if i % w < 6 { 255 } else { 0 })
            .collect();
        write_gray_png(&d.join(format!("depth{c}-gt-mask.png")), w, h, &m, &[])?;
    }
    Ok(root)
}
