//! The `dcirnet` binary on files the tests write: results, exit codes (0 within tolerance, 1
//! over, 2 errors), one-line errors naming the file, and no partial output. `complete`, `eval`
//! and `bench` run the tiny test weights on small frames and the small dataset trees of
//! `dcirnet::eval::fixtures`, and are checked against the library computing the same.

mod common;

use common::cli::*;
use dcirnet::io::depth::{write_depth_exr, write_png_u16, DepthMap};
use dcirnet::io::image::write_gray_png;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

fn two_maps(dir: &Path, delta: f32) -> (PathBuf, PathBuf) {
    let a = dir.join("a.exr");
    let b = dir.join("b.exr");
    let da = DepthMap::new(4, 3, (0..12).map(|i| 0.5 + 0.01 * i as f32).collect()).unwrap();
    let mut db = da.clone();
    db.metres[5] += delta;
    write_depth_exr(&a, &da, &[]).unwrap();
    write_depth_exr(&b, &db, &[]).unwrap();
    (a, b)
}

#[test]
fn identical_maps_exit_0() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = two_maps(dir.path(), 0.0);
    let o = compare(&a, &a, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("size: 4×3 (12 pixels)"), "{out}");
    assert!(out.contains("PSNR: inf dB"), "{out}");
    assert!(out.contains("result: within tolerance"), "{out}");
}

#[test]
fn over_tolerance_exits_1_and_tolerance_flag_works() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = two_maps(dir.path(), 0.01);
    let o = compare(&a, &b, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("over tolerance 0.001 m: 1 pixels"), "{out}");
    assert!(out.contains("result: OVER tolerance"), "{out}");
    let o = compare(&a, &b, &["--tol", "0.02"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
}

#[test]
fn heatmap_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = two_maps(dir.path(), 0.01);
    let h = dir.path().join("err.png");
    let o = compare(&a, &b, &["--heatmap", h.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let img = dcirnet::io::image::read_rgb(&h).unwrap();
    assert_eq!(img.size(), (4, 3));
    // The one differing pixel (index 5 = (1, 1)) is the hottest.
    assert_eq!(img.pixel(1, 1), dcirnet::io::preview::turbo(1.0));
    assert_eq!(img.pixel(0, 0), dcirnet::io::preview::turbo(0.0));
    assert_eq!(entries(dir.path()), ["a.exr", "b.exr", "err.png"]);
}

#[test]
fn png_and_npy_inputs_with_depth_scale() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.png");
    write_png_u16(&p, 2, 1, &[1000, 2000], &[]).unwrap();
    let e = dir.path().join("d.exr");
    write_depth_exr(&e, &DepthMap::new(2, 1, vec![0.25, 0.5]).unwrap(), &[]).unwrap();
    assert_eq!(compare(&p, &e, &[]).status.code(), Some(1));
    let o = compare(&p, &e, &["--depth-scale", "4000"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let n = dir.path().join("d.npy");
    dcirnet::io::npy::write_npy_f32(&n, &[1, 2], &[0.25, 0.5], &[]).unwrap();
    assert_eq!(compare(&n, &e, &[]).status.code(), Some(0));
}

#[test]
fn bad_file_is_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = two_maps(dir.path(), 0.0);
    let bad = dir.path().join("bad.exr");
    std::fs::write(
        &bad,
        b"\x76\x2f\x31\x01 then garbage, not a real EXR header",
    )
    .unwrap();
    let o = compare(&a, &bad, &[]);
    assert_one_line_error(&o, &["bad.exr", "not a readable OpenEXR file"]);
    let txt = dir.path().join("notes.exr");
    std::fs::write(&txt, b"just text").unwrap();
    assert_one_line_error(
        &compare(&txt, &a, &[]),
        &["notes.exr", "not a PNG, OpenEXR or .npy"],
    );
    let missing = dir.path().join("missing.exr");
    assert_one_line_error(&compare(&a, &missing, &[]), &["missing.exr: no such file"]);
    let empty = dir.path().join("empty.png");
    std::fs::write(&empty, b"").unwrap();
    assert_one_line_error(&compare(&empty, &a, &[]), &["empty.png: empty file"]);
}

#[test]
fn eight_bit_depth_png_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = two_maps(dir.path(), 0.0);
    let p = dir.path().join("depth8.png");
    image::GrayImage::from_raw(4, 3, vec![7; 12])
        .unwrap()
        .save(&p)
        .unwrap();
    assert_one_line_error(
        &compare(&p, &a, &[]),
        &["depth8.png", "8-bit PNG", "16-bit"],
    );
}

#[test]
fn mismatched_sizes_leave_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = two_maps(dir.path(), 0.0);
    let small = dir.path().join("small.exr");
    write_depth_exr(&small, &DepthMap::zeros(2, 2), &[]).unwrap();
    let h = dir.path().join("heat.png");
    let o = compare(&a, &small, &["--heatmap", h.to_str().unwrap()]);
    assert_one_line_error(&o, &["small.exr", "2×2 depth map", "a.exr is 4×3"]);
    assert!(!h.exists());
    assert_eq!(entries(dir.path()), ["a.exr", "b.exr", "small.exr"]);
}

#[test]
fn heatmap_never_overwrites_an_input() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = two_maps(dir.path(), 0.01);
    let before = std::fs::read(&b).unwrap();
    let o = compare(&a, &b, &["--heatmap", b.to_str().unwrap()]);
    assert_one_line_error(&o, &["b.exr", "refusing to overwrite an input"]);
    assert_eq!(std::fs::read(&b).unwrap(), before);
    assert_eq!(entries(dir.path()), ["a.exr", "b.exr"]);
    // A heatmap in a directory that does not exist: error, nothing created.
    let o = compare(
        &a,
        &b,
        &[
            "--heatmap",
            dir.path().join("no/such/dir.png").to_str().unwrap(),
        ],
    );
    assert_one_line_error(&o, &["dir.png", "does not exist"]);
    assert_eq!(entries(dir.path()), ["a.exr", "b.exr"]);
}

#[test]
fn bad_arguments_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = two_maps(dir.path(), 0.0);
    assert_one_line_error(
        &compare(&a, &b, &["--tol=-1"]),
        &["invalid argument --tol: must be"],
    );
    // clap's own usage errors also exit 2 (several lines of usage, so only the code is checked).
    let o = compare(&a, &b, &["--tol", "abc"]);
    assert_eq!(o.status.code(), Some(2));
    let o = dcirnet(&["compare".as_ref(), a.as_os_str()]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn help_documents_exit_codes() {
    for args in [&["--help"][..], &["compare", "--help"][..]] {
        let args: Vec<&std::ffi::OsStr> = args.iter().map(std::ffi::OsStr::new).collect();
        let o = dcirnet(&args);
        assert_eq!(o.status.code(), Some(0));
        let out = stdout(&o);
        assert!(out.contains("Exit codes:"), "{out}");
        assert!(
            out.contains("1  compare: some pixel over the tolerance"),
            "{out}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// complete, eval, bench (GPU: tiny weights on small frames)

#[test]
fn complete_one_frame_writes_exr_preview_and_ply() {
    let dir = tempfile::tempdir().unwrap();
    let (rgb, depth) = (dir.path().join("rgb.png"), dir.path().join("depth.png"));
    let (img, raw) = write_frame(&rgb, &depth, 12, 10, 1);
    let out = dir.path().join("out.exr");
    let (prev, ply) = (dir.path().join("prev.png"), dir.path().join("cloud.ply"));
    let mut args = complete_args(&rgb, &depth, &out);
    let extra = [
        "--preview".as_ref(),
        prev.as_os_str(),
        "--ply".as_ref(),
        ply.as_os_str(),
        "--camera".as_ref(),
        "10".as_ref(),
        "10".as_ref(),
        "6".as_ref(),
        "5".as_ref(),
    ];
    args.extend(extra);
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("12x10 completed at 12x10"),
        "{}",
        stdout(&o)
    );
    // The EXR holds the library's result (invalid written as 0).
    let got = dcirnet::io::read_depth(&out).unwrap();
    assert_eq!(got.size(), (12, 10));
    let want: Vec<f32> = complete_in_process(&img, &raw)
        .into_iter()
        .map(|d| if d.is_finite() { d } else { 0.0 })
        .collect();
    assert_eq!(got.metres, want);
    let p = dcirnet::io::image::read_rgb(&prev).unwrap();
    assert_eq!(p.size(), (2 * 12 + dcirnet::io::preview::GAP, 10));
    let head = std::fs::read(&ply).unwrap();
    assert!(
        head.starts_with(b"ply\nformat binary_little_endian"),
        "{:?}",
        &head[..20]
    );
    // A second run refuses to replace the outputs, unless --overwrite.
    let o = run(&args);
    assert_one_line_error(&o, &["out.exr", "exists; pass --overwrite"]);
    args.push("--overwrite".as_ref());
    assert_eq!(run(&args).status.code(), Some(0));
    assert_eq!(
        entries(dir.path()),
        ["cloud.ply", "depth.png", "out.exr", "prev.png", "rgb.png"]
    );
}

#[test]
fn batch_directories_reuse_skip_and_continue_after_a_bad_frame() {
    let dir = tempfile::tempdir().unwrap();
    let (r, d) = (dir.path().join("rgb"), dir.path().join("depth"));
    let (a_img, a_raw) = write_frame(&r.join("a.png"), &d.join("a.png"), 12, 10, 1);
    write_frame(&r.join("b.png"), &d.join("b.png"), 12, 10, 2);
    write_frame(&r.join("c.png"), &d.join("c.png"), 8, 6, 3);
    // Frame d: an 8-bit depth PNG.
    write_frame(&r.join("d.png"), &d.join("d.png"), 12, 10, 4);
    write_gray_png(&d.join("d.png"), 12, 10, &[9; 120], &[]).unwrap();
    let (out, prev) = (dir.path().join("out"), dir.path().join("prev"));
    let mut args = complete_args(&r, &d, &out);
    args.extend(["--preview".as_ref(), prev.as_os_str()]);
    let o = run(&args);
    assert_eq!(o.status.code(), Some(2), "{}{}", stdout(&o), stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.starts_with("dcirnet: ") && err.contains("d.png: 8-bit PNG"),
        "{err}"
    );
    let s = stdout(&o);
    assert!(
        s.contains(
            "4 frames: 3 completed, 0 skipped (outputs exist; --overwrite replaces them), 1 failed"
        ),
        "{s}"
    );
    // a and b share one prepared network, c (another size) needs its own.
    assert!(s.contains("the network was prepared 2 time(s)"), "{s}");
    assert_eq!(entries(&out), ["a.exr", "b.exr", "c.exr"]);
    assert_eq!(entries(&prev), ["a.png", "b.png", "c.png"]);
    let a = dcirnet::io::read_depth(&out.join("a.exr")).unwrap();
    let want: Vec<f32> = complete_in_process(&a_img, &a_raw)
        .into_iter()
        .map(|v| if v.is_finite() { v } else { 0.0 })
        .collect();
    assert_eq!(a.metres, want);
    // Again: the three done frames are skipped, d still fails.
    let o = run(&args);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stdout(&o).contains("0 completed, 3 skipped"),
        "{}",
        stdout(&o)
    );
    // A missing preview is written for a frame whose EXR exists; d fixed: all succeed.
    std::fs::remove_file(prev.join("b.png")).unwrap();
    write_frame(&r.join("d.png"), &d.join("d.png"), 12, 10, 4);
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains(
            "4 frames: 2 completed, 2 skipped (outputs exist; --overwrite replaces them), 0 failed"
        ),
        "{}",
        stdout(&o)
    );
    assert_eq!(entries(&prev), ["a.png", "b.png", "c.png", "d.png"]);
    args.push("--overwrite".as_ref());
    let o = run(&args);
    assert!(
        stdout(&o).contains("4 completed, 0 skipped"),
        "{}",
        stdout(&o)
    );
    assert_eq!(entries(&out), ["a.exr", "b.exr", "c.exr", "d.exr"]);
}

#[test]
fn batch_globs_pair_transcg_style_names() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("scene1");
    for (p, seed) in [("0", 1), ("1", 2)] {
        write_frame(
            &s.join(p).join("rgb1.png"),
            &s.join(p).join("depth1.png"),
            8,
            6,
            seed,
        );
        write_png_u16(&s.join(p).join("depth1-gt.png"), 8, 6, &[700; 48], &[]).unwrap();
    }
    let out = dir.path().join("out");
    let (rgb, depth) = (s.join("*").join("rgb1.png"), s.join("*").join("depth1.png"));
    let o = run(&complete_args(&rgb, &depth, &out));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(entries(&out), ["0", "1"]);
    assert_eq!(entries(&out.join("1")), ["depth1.exr"]);
    // A pattern matching an extra depth map without a partner: an error, nothing written.
    let out2 = dir.path().join("out2");
    let all_depth = s.join("*").join("depth1*.png");
    let o = run(&complete_args(&rgb, &all_depth, &out2));
    assert_one_line_error(&o, &["depth1-gt.png", "no RGB image in", "pairs with it"]);
    assert!(!out2.exists());
    // One side a directory, the other a file.
    let o = run(&complete_args(&s.join("0"), &s.join("0/depth1.png"), &out2));
    assert_one_line_error(
        &o,
        &["depth1.png", "is one file but --rgb is a directory or glob"],
    );
}

#[test]
fn complete_refuses_unreadable_and_corrupt_files() {
    let (dir, rgb, depth) = frame_dir();
    let missing = dir.path().join("missing.png");
    assert_complete_fails(&missing, &depth, &[], &["missing.png: no such file"]);
    let corrupt = dir.path().join("corrupt.png");
    let mut bytes = std::fs::read(&rgb).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&corrupt, &bytes).unwrap();
    assert_complete_fails(
        &corrupt,
        &depth,
        &[],
        &["corrupt.png", "not a readable PNG file"],
    );
    let garbage = dir.path().join("garbage.exr");
    std::fs::write(&garbage, b"\x76\x2f\x31\x01 not really").unwrap();
    assert_complete_fails(
        &rgb,
        &garbage,
        &[],
        &["garbage.exr", "not a readable OpenEXR file"],
    );
}

#[test]
fn complete_refuses_rgb_and_depth_of_different_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let (rgb, depth) = (dir.path().join("rgb.png"), dir.path().join("depth.png"));
    write_frame(&rgb, &dir.path().join("d0.png"), 8, 6, 1);
    write_png_u16(&depth, 6, 8, &[800; 48], &[]).unwrap();
    assert_complete_fails(
        &rgb,
        &depth,
        &[],
        &["depth.png: is 6x8 but the RGB image", "rgb.png is 8x6"],
    );
}

#[test]
fn complete_refuses_an_eight_bit_depth_png() {
    let (_dir, rgb, depth) = frame_dir();
    write_gray_png(&depth, 8, 6, &[80; 48], &[]).unwrap();
    assert_complete_fails(&rgb, &depth, &[], &["depth.png: 8-bit PNG", "16-bit"]);
}

#[test]
fn complete_refuses_wrong_channel_counts() {
    let (dir, rgb, depth) = frame_dir();
    // A colour PNG as the depth map.
    assert_complete_fails(
        &rgb,
        &rgb,
        &[],
        &["rgb.png: 8-bit RGB PNG", "single-channel"],
    );
    // A two-channel EXR (no Z, Y or R, G, B).
    let two = dir.path().join("two.exr");
    let v = vec![1.0f32; 48];
    dcirnet::io::exr::write_exr(&two, 8, 6, &[("A", &v), ("W", &v)], &[]).unwrap();
    assert_complete_fails(
        &rgb,
        &two,
        &[],
        &["two.exr", "no depth channel among 2 channels"],
    );
    // A 3-D array.
    let cube = dir.path().join("cube.npy");
    dcirnet::io::npy::write_npy_f32(&cube, &[6, 8, 2], &[1.0; 96], &[]).unwrap();
    assert_complete_fails(&rgb, &cube, &[], &["cube.npy", "array of shape [6, 8, 2]"]);
    // A 16-bit PNG as the RGB image.
    assert_complete_fails(
        &depth,
        &depth,
        &[],
        &["depth.png", "the RGB input must be 8 bits"],
    );
}

#[test]
fn complete_refuses_empty_images() {
    let (dir, rgb, depth) = frame_dir();
    let empty = dir.path().join("empty.png");
    std::fs::write(&empty, b"").unwrap();
    assert_complete_fails(&empty, &depth, &[], &["empty.png: empty file"]);
    let none = dir.path().join("none.npy");
    dcirnet::io::npy::write_npy_f32(&none, &[0, 8], &[], &[]).unwrap();
    assert_complete_fails(&rgb, &none, &[], &["none.npy", "empty image"]);
}

#[test]
fn sizes_beyond_the_device_limits_are_refused() {
    let (_dir, rgb, depth) = frame_dir();
    assert_complete_fails(
        &rgb,
        &depth,
        &["--size", "100000", "100000"],
        &[
            "needs",
            "bytes, over the device's",
            "run the network at a smaller size (--size H W",
        ],
    );
    let w = tiny_weights();
    let o = run(&[
        "bench".as_ref(),
        "--weights".as_ref(),
        w.as_os_str(),
        "--size".as_ref(),
        "100000".as_ref(),
        "100000".as_ref(),
    ]);
    assert_one_line_error(&o, &["over the device's", "smaller size (--size H W"]);
}

#[test]
fn weights_for_another_configuration_or_with_missing_tensors_are_refused() {
    let (_dir, rgb, depth) = frame_dir();
    let wdir = tempfile::tempdir().unwrap();
    let (tensors, meta) = tiny_tensors();
    // The same tensors declared as another configuration (wider refinement).
    let mut cfg: serde_json::Value = serde_json::from_str(&meta["dcirnet.config"]).unwrap();
    cfg["refine_channels"] = serde_json::json!(24);
    let mut other = meta.clone();
    other.insert("dcirnet.config".into(), cfg.to_string());
    let p = wdir.path().join("other.safetensors");
    write_weights(&p, &tensors, other);
    let arg = p.to_str().unwrap();
    assert_complete_fails(
        &rgb,
        &depth,
        &["--weights", arg],
        &[
            "other.safetensors",
            "weights do not match the configuration",
            "mis-shaped [",
            "refine.",
        ],
    );
    // One tensor missing.
    let mut fewer = tensors.clone();
    let gone = fewer
        .keys()
        .find(|k| k.starts_with("fusion_2."))
        .unwrap()
        .clone();
    fewer.remove(&gone);
    let p = wdir.path().join("fewer.safetensors");
    write_weights(&p, &fewer, meta);
    assert_complete_fails(
        &rgb,
        &depth,
        &["--weights", p.to_str().unwrap()],
        &["fewer.safetensors", "1 missing [", &gone],
    );
    // Not a weights file at all.
    assert_complete_fails(
        &rgb,
        &depth,
        &["--weights", depth.to_str().unwrap()],
        &["depth.png", "not a safetensors file"],
    );
}

#[test]
fn the_default_weights_are_found_from_any_directory_or_the_error_says_how_to_pass_them() {
    let (dir, rgb, depth) = frame_dir();
    let out = dir.path().join("out.exr");
    let elsewhere = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_dcirnet"))
        .current_dir(elsewhere.path())
        .env_remove("DCIRNET_WEIGHTS")
        .args([
            "complete".as_ref(),
            "--rgb".as_ref(),
            rgb.as_os_str(),
            "--depth".as_ref(),
            depth.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
        ])
        .output()
        .unwrap();
    let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/dcirnet-tiny.safetensors");
    if bundled.is_file() {
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert!(out.is_file());
    } else {
        assert_one_line_error(
            &o,
            &[
                "assets/dcirnet-tiny.safetensors: no default model found",
                "pass --weights FILE",
            ],
        );
        assert!(!out.exists());
    }
    // $DCIRNET_WEIGHTS is the first default.
    let o = Command::new(env!("CARGO_BIN_EXE_dcirnet"))
        .current_dir(elsewhere.path())
        .env("DCIRNET_WEIGHTS", tiny_weights())
        .args([
            "complete".as_ref(),
            "--rgb".as_ref(),
            rgb.as_os_str(),
            "--depth".as_ref(),
            depth.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "--overwrite".as_ref(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(out.is_file());
}

#[test]
fn ply_without_intrinsics_fails_before_any_output() {
    let (dir, rgb, depth) = frame_dir();
    let ply = dir.path().join("c.ply");
    assert_complete_fails(
        &rgb,
        &depth,
        &["--ply", ply.to_str().unwrap()],
        &["invalid argument --ply: needs intrinsics"],
    );
    // A preview into a missing directory: refused before the network runs.
    let dir2 = dir.path().join("nowhere/p.png");
    let out = dir.path().join("out.exr");
    let mut args = complete_args(&rgb, &depth, &out);
    args.extend(["--preview".as_ref(), dir2.as_os_str()]);
    assert_one_line_error(&run(&args), &["p.png", "does not exist"]);
    assert!(!out.exists());
}

/// The lines of `report` (the library's table) must appear in `out`, in order.
fn assert_table(out: &str, report: &dcirnet::eval::Report) {
    let table = format!("{report:#}");
    assert!(
        out.contains(&table),
        "CLI output:\n{out}\nlibrary:\n{table}"
    );
}

/// The library's predictions for each sample: the model (tiny weights) at the sample size.
fn model_report(samples: Vec<dcirnet::eval::datasets::Sample>) -> dcirnet::eval::Report {
    let ctx = dcirnet::GpuContext::new().unwrap();
    let net = dcirnet::DcirNet::open(tiny_weights()).unwrap();
    let protocol = samples[0].protocol;
    let (w, h) = samples[0].gt.size();
    let c = dcirnet::DepthCompleter::new(
        &ctx,
        &net,
        &dcirnet::CompleterOptions::new(h as usize, w as usize),
    )
    .unwrap();
    let pairs = samples.into_iter().map(|s| {
        let d = c.complete(&s.rgb.data, &s.raw.metres)?.depth;
        Ok((DepthMap::new(w, h, d)?, s))
    });
    dcirnet::eval::evaluate(protocol, pairs).unwrap()
}

fn eval_cli(dataset: &str, root: &Path, extra: &[&str]) -> String {
    let w = tiny_weights();
    let mut args: Vec<&OsStr> = vec![
        "eval".as_ref(),
        "--dataset".as_ref(),
        dataset.as_ref(),
        root.as_os_str(),
        "--weights".as_ref(),
        w.as_os_str(),
        "--precise".as_ref(),
    ];
    args.extend(extra.iter().map(OsStr::new));
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    stdout(&o)
}

#[test]
fn eval_prints_the_library_tables_on_transcg_and_dreds_trees() {
    use dcirnet::eval::baseline::{fill_depth, FillOptions};
    use dcirnet::eval::datasets::{
        DredsDataset, DredsOptions, Split, TransCgDataset, TransCgOptions,
    };
    use dcirnet::eval::fixtures::{write_dreds_tree, write_transcg_tree};
    use dcirnet::eval::{evaluate, Protocol};
    let dir = tempfile::tempdir().unwrap();
    let tc_root = write_transcg_tree(dir.path()).unwrap();
    let dr_root = write_dreds_tree(dir.path()).unwrap();
    let tc: Vec<_> = TransCgDataset::open(&tc_root, Split::Test, &TransCgOptions::default())
        .unwrap()
        .iter()
        .map(|s| s.unwrap())
        .collect();
    let dr: Vec<_> = DredsDataset::open(&dr_root, &DredsOptions::default())
        .unwrap()
        .iter()
        .map(|s| s.unwrap())
        .collect();
    assert_eq!((tc.len(), dr.len()), (2, 2));
    assert_eq!(tc[0].gt.size(), (320, 240));
    assert_eq!(dr[0].gt.size(), (224, 224));
    for (name, root, samples, protocol) in [
        ("transcg", &tc_root, &tc, Protocol::TransCg),
        ("dreds", &dr_root, &dr, Protocol::Dreds),
    ] {
        // raw: the sensor depth scored as the prediction.
        let raw = evaluate(
            protocol,
            samples.iter().map(|s| Ok((s.raw.clone(), s.clone()))),
        )
        .unwrap();
        let out = eval_cli(name, root, &["--method", "raw"]);
        assert!(out.contains("2 samples, 2 evaluated"), "{out}");
        assert_table(&out, &raw);
        // fill: the classical baseline.
        let fill = evaluate(
            protocol,
            samples.iter().map(|s| {
                Ok((
                    fill_depth(&s.rgb, &s.raw, &FillOptions::default())?,
                    s.clone(),
                ))
            }),
        )
        .unwrap();
        assert_ne!(fill, raw);
        assert_table(&eval_cli(name, root, &["--method", "fill"]), &fill);
        // model: the tiny network at the protocol size.
        let model = model_report(samples.clone());
        assert_table(&eval_cli(name, root, &[]), &model);
        // --limit.
        let one = evaluate(
            protocol,
            samples[..1].iter().map(|s| Ok((s.raw.clone(), s.clone()))),
        )
        .unwrap();
        let out = eval_cli(name, root, &["--method", "raw", "--limit", "1"]);
        assert!(out.contains("2 samples, 1 evaluated"), "{out}");
        assert_table(&out, &one);
    }
    // The paper's precision without --precise; the train split; a missing root.
    let o = run(&[
        "eval",
        "--dataset",
        "transcg",
        tc_root.to_str().unwrap(),
        "--method",
        "raw",
        "--split",
        "train",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("TransCG train split"), "{}", stdout(&o));
    assert!(
        stdout(&o).contains("| official |      1 |"),
        "{}",
        stdout(&o)
    );
    let o = run(&[
        "eval",
        "--dataset",
        "dreds",
        dir.path().join("nowhere").to_str().unwrap(),
        "--method",
        "raw",
    ]);
    assert_one_line_error(&o, &["nowhere", "not a directory"]);
}

#[test]
fn bench_prints_its_rows() {
    let w = tiny_weights();
    let o = run(&[
        "bench".as_ref(),
        "--weights".as_ref(),
        w.as_os_str(),
        "--size".as_ref(),
        "32".as_ref(),
        "32".as_ref(),
        "--runs".as_ref(),
        "1".as_ref(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    for row in [
        "dcirnet bench: 32x32 frame and network (WxH), 1 warm runs",
        "cold start:",
        "  prepare ",
        "  first frame ",
        "warm frame (wall time over 1 runs):",
        "  end-to-end (upload, run, read back)    median ",
    ] {
        assert!(out.contains(row), "{row:?} missing in\n{out}");
    }
    let ctx = dcirnet::GpuContext::new().unwrap();
    let ts = dcirnet::wgpu::Features::TIMESTAMP_QUERY
        | dcirnet::wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS;
    if ctx.device().features().contains(ts) {
        for stage in [
            "per-stage GPU time (timestamp queries",
            "  input ",
            "  backbone rgb patch_embed ",
            "  backbone rgb stage3 ",
            "  backbone xyz stage0 ",
            "  fusion_0 ",
            "  fusion_3 ",
            "  decoder ",
            "  refine ",
            "  output ",
            "  sum of stages ",
        ] {
            assert!(out.contains(stage), "{stage:?} missing in\n{out}");
        }
    } else {
        assert!(out.contains("per-stage GPU time: unavailable"), "{out}");
    }
    assert_one_line_error(
        &run(&[
            "bench".as_ref(),
            "--weights".as_ref(),
            w.as_os_str(),
            "--runs".as_ref(),
            "0".as_ref(),
        ]),
        &["invalid argument --runs: must be at least 1"],
    );
}
