//! `dcirnet complete` on camera-size frames and in shards:
//! - the network runs at the size the model was trained at (the bundled model: 240×320) and the
//!   result is resized back, so a RealSense D435's native 1280×720 frame (and 2000×2000)
//!   completes on lavapipe;
//! - weights that do not give their training size run at the frame's size, made smaller with a
//!   note on stderr where the device needs it; a size asked for is refused, naming `--size`;
//! - `--shard K/N`: N workers complete every frame of a batch exactly once.

mod common;

use common::cli::*;
use common::{bundled_weights, sample};
use dcirnet::cpu::conv::Map;
use dcirnet::cpu::prepare_input::nearest_index;
use dcirnet::cpu::resize::bilinear;
use dcirnet::io::depth::{read_depth, write_png_u16, DepthMap};
use dcirnet::io::image::{read_rgb, write_rgb_png, RgbImage};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

/// The sample frame (320×240) resampled to `w × h` by nearest neighbour (cv2's rule, the one
/// the network's input stage uses), written as `rgb.png` and a 16-bit `depth.png` in `dir`.
fn upscaled_sample(dir: &Path, w: u32, h: u32) -> (PathBuf, PathBuf) {
    let rgb = read_rgb(&sample("rgb.png")).unwrap();
    let raw = read_depth(&sample("depth.png")).unwrap();
    let (sw, sh) = (rgb.width as usize, rgb.height as usize);
    let src = |x: u32, y: u32| {
        nearest_index(y as usize, sh, h as usize) * sw + nearest_index(x as usize, sw, w as usize)
    };
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    let mut units = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let s = src(x, y);
            data.extend_from_slice(&rgb.data[3 * s..3 * s + 3]);
            units.push((raw.metres[s] * 1000.0).round() as u16);
        }
    }
    let (rgb_path, depth_path) = (dir.join("rgb.png"), dir.join("depth.png"));
    write_rgb_png(&rgb_path, &RgbImage::new(w, h, data).unwrap(), &[]).unwrap();
    write_png_u16(&depth_path, w, h, &units, &[]).unwrap();
    (rgb_path, depth_path)
}

/// The completed depth of a 1280×720 frame made from the 240×320 sample by repeating each
/// pixel 4×3 is the sample's own completion, bilinearly upsampled: the network sees the same
/// 240×320 input in both runs. Tolerance: 1e-5 m, the f32 rounding of the GPU's bilinear
/// resize against the f64 reference resize.
#[test]
fn a_d435_frame_runs_at_the_models_size_and_matches_the_sample_upsampled() {
    let dir = tempfile::tempdir().unwrap();
    let small = dir.path().join("small.exr");
    let said = complete_ok(
        &sample("rgb.png"),
        &sample("depth.png"),
        &small,
        &bundled_weights(),
        &[],
    );
    assert!(said.contains("320x240 completed at 320x240"), "{said}");
    let small = read_depth(&small).unwrap();

    let (rgb, depth) = upscaled_sample(dir.path(), 1280, 720);
    let big = dir.path().join("big.exr");
    let said = complete_ok(&rgb, &depth, &big, &bundled_weights(), &[]);
    assert!(said.contains("1280x720 completed at 320x240"), "{said}");
    let big = read_depth(&big).unwrap();
    assert_eq!((big.width, big.height), (1280, 720));
    assert!(big.metres.iter().all(|d| d.is_finite()));
    let want = bilinear(&Map::new(240, 320, 1, small.metres.clone()), 720, 1280).data;
    let err = big
        .metres
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    eprintln!("1280x720 vs the 240x320 result upsampled: max |diff| = {err:.3e} m");
    assert!(err <= 1e-5, "max |diff| {err} m");
}

#[test]
fn a_2000_by_2000_frame_completes_with_the_bundled_model() {
    let dir = tempfile::tempdir().unwrap();
    let (rgb, depth) = upscaled_sample(dir.path(), 2000, 2000);
    let out = dir.path().join("out.exr");
    let said = complete_ok(&rgb, &depth, &out, &bundled_weights(), &[]);
    assert!(said.contains("2000x2000 completed at 320x240"), "{said}");
    let out = read_depth(&out).unwrap();
    assert_eq!((out.width, out.height), (2000, 2000));
    assert!(out.metres.iter().all(|d| d.is_finite()));
}

/// The test weights give no training size: a 1280×720 frame runs at a smaller size of the same
/// aspect, said on stderr, and the output is still 1280×720. The same size asked for with
/// `--size` is refused, naming the tensor, the limit and `--size`.
#[test]
fn weights_without_a_training_size_run_a_frame_too_large_for_the_device_smaller() {
    let (dir, rgb, depth) = frame_dir_of(1280, 720, 1);
    let out = dir.path().join("out.exr");
    let mut args = complete_args(&rgb, &depth, &out);
    args.extend(["--size", "720", "1280"].map(OsStr::new));
    assert_one_line_error(
        &run(&args),
        &[
            "needs 294912000 bytes, over the device's max_storage_buffer_binding_size",
            "--size H W",
        ],
    );
    assert!(!out.exists());

    let o = run(&complete_args(&rgb, &depth, &out));
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let note = stderr(&o);
    assert_eq!(note.trim_end().lines().count(), 1, "{note}");
    assert!(
        note.starts_with("dcirnet: running the network at ")
            && note.contains("instead of 720x1280 (the frame's size): at 720x1280 tensor '")
            && note.contains("needs 294912000 bytes")
            && note.contains("--size H W sets the size"),
        "{note}"
    );
    let said = stdout(&o);
    let at = said
        .split("completed at ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .unwrap_or_else(|| panic!("{said}"));
    let (nw, nh) = at.split_once('x').unwrap();
    let (nw, nh): (usize, usize) = (nw.parse().unwrap(), nh.parse().unwrap());
    assert!(nw < 1280 && nh < 720 && nw >= 640, "{said}");
    assert!(
        (nw as f64 / nh as f64 - 1280.0 / 720.0).abs() < 0.01,
        "{said}"
    );
    assert!(
        note.contains(&format!("running the network at {nh}x{nw} (H×W) instead")),
        "{note}"
    );
    let got = read_depth(&out).unwrap();
    assert_eq!((got.width, got.height), (1280, 720));
    assert!(got.metres.iter().all(|d| d.is_finite()));
}

/// A batch of 7 frames in 3 shards: each worker writes exactly its own frames (positions
/// K-1, K-1+3, ... in name order), and together they write every frame once.
#[test]
fn shards_1_to_n_complete_every_frame_of_a_batch_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let (r, d) = (dir.path().join("rgb"), dir.path().join("depth"));
    let names: Vec<String> = (0..7).map(|i| format!("{i:04}")).collect();
    for (i, n) in names.iter().enumerate() {
        write_frame(
            &r.join(format!("{n}.png")),
            &d.join(format!("{n}.png")),
            8,
            6,
            i as u32,
        );
    }
    let out = dir.path().join("out");
    let mut written: Vec<String> = Vec::new();
    for k in 1..=3 {
        let shard = format!("{k}/3");
        let mut args = complete_args(&r, &d, &out);
        args.extend([OsStr::new("--shard"), OsStr::new(&shard)]);
        let o = run(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let mine: Vec<String> = (0..7)
            .filter(|i| i % 3 == k - 1)
            .map(|i| format!("{}.exr", names[i]))
            .collect();
        assert!(
            stdout(&o).contains(&format!(
                "shard {k}/3: {} of 7 frames: {} completed, 0 skipped",
                mine.len(),
                mine.len()
            )),
            "{}",
            stdout(&o)
        );
        let now = entries(&out);
        let new: Vec<String> = now
            .iter()
            .filter(|e| !written.contains(e))
            .cloned()
            .collect();
        assert_eq!(new, mine, "shard {shard} wrote other frames");
        written = now;
    }
    let all: Vec<String> = names.iter().map(|n| format!("{n}.exr")).collect();
    assert_eq!(written, all);
}

#[test]
fn bad_shards_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (r, d) = (dir.path().join("rgb"), dir.path().join("depth"));
    write_frame(&r.join("a.png"), &d.join("a.png"), 8, 6, 1);
    let out = dir.path().join("out");
    for bad in ["0/0", "3/2", "x", "0/2", "1/"] {
        let mut args = complete_args(&r, &d, &out);
        args.extend(["--shard", bad].map(OsStr::new));
        assert_one_line_error(
            &run(&args),
            &[&format!("--shard {bad:?}"), "expected K/N with 1 ≤ K ≤ N"],
        );
        assert!(!out.exists());
    }
    // One frame's files are not a batch.
    let one = dir.path().join("one.exr");
    let (rgb, depth) = (r.join("a.png"), d.join("a.png"));
    let mut args = complete_args(&rgb, &depth, &one);
    args.extend(["--shard", "1/2"].map(OsStr::new));
    assert_one_line_error(&run(&args), &["invalid argument --shard: splits a batch"]);
    assert!(!one.exists());
}

/// An empty `--size` is an argument error, caught before any work, not a shape error.
#[test]
fn an_empty_size_is_an_argument_error() {
    let dir = tempfile::tempdir().unwrap();
    let (rgb, depth, out) = (
        sample("rgb.png"),
        sample("depth.png"),
        dir.path().join("out.exr"),
    );
    let mut args = complete_args(&rgb, &depth, &out);
    args.extend(["--size", "0", "10"].map(OsStr::new));
    let o = run(&args);
    assert_one_line_error(&o, &["invalid argument --size: 0 10 is empty"]);
    assert!(!stderr(&o).contains("invalid shape"), "{}", stderr(&o));
    assert!(!out.exists());
}

/// A size asked for keeps the default out: the bundled model at `--size 120 160`.
#[test]
fn size_overrides_the_models_size() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.exr");
    let said = complete_ok(
        &sample("rgb.png"),
        &sample("depth.png"),
        &out,
        &bundled_weights(),
        &["--size", "120", "160"],
    );
    assert!(said.contains("320x240 completed at 160x120"), "{said}");
    let _: DepthMap = read_depth(&out).unwrap();
}
