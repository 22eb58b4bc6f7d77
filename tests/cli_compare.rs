//! `dcirnet compare` on depth maps the tests write: exit codes (0 within the tolerance, 1 over,
//! 2 errors), one-line errors naming the file, the heatmap, and no partial output.

mod common;

use common::cli::*;
use dcirnet::io::depth::{write_depth_exr, write_png_u16, DepthMap};
use std::path::{Path, PathBuf};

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
