//! The first-run compile notice of `dcirnet complete`. Whether the driver's cache is cold is not
//! up to a test, so the notice threshold is set to 0 s here: every kernel then counts as slow,
//! and the notice and its progress are what a cold first run prints.

mod common;

use common::cli::*;

#[test]
fn a_first_run_says_that_kernels_compile_once_with_progress() {
    let (dir, rgb, depth) = frame_dir_of(12, 10, 1);
    let out = dir.path().join("out.exr");
    let o = command()
        .args(complete_args(&rgb, &depth, &out))
        .env("DCIRNET_COMPILE_NOTICE_SECS", "0")
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert!(
        lines[0].starts_with("dcirnet: the GPU driver is compiling dcirnet's ")
            && lines[0].contains("once per machine and driver version"),
        "{err}"
    );
    // One progress line per kernel, numbered 1..N of N, then the closing line.
    let progress: Vec<&&str> = lines
        .iter()
        .filter(|l| l.starts_with("compiling GPU kernels "))
        .collect();
    let n = progress.len();
    assert!(n >= 10, "{err}");
    for (i, l) in progress.iter().enumerate() {
        assert!(
            l.starts_with(&format!("compiling GPU kernels {}/{n} (", i + 1)),
            "{err}"
        );
    }
    assert_eq!(
        lines.last(),
        Some(&"dcirnet: GPU kernels compiled; later runs skip this"),
        "{err}"
    );
    assert!(out.exists());
}

#[test]
fn a_warm_run_says_nothing_about_compiling() {
    let (dir, rgb, depth) = frame_dir_of(12, 10, 2);
    let out = dir.path().join("out.exr");
    let args = complete_args(&rgb, &depth, &out);
    // Twice: the first run may compile (then the second finds the driver's cache warm).
    // The notice's own default threshold, not the tests' "off".
    let warm_run = || {
        command()
            .args(&args)
            .env_remove("DCIRNET_COMPILE_NOTICE_SECS")
            .output()
            .unwrap()
    };
    let _ = warm_run();
    std::fs::remove_file(&out).unwrap();
    let o = warm_run();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(!err.contains("compiling"), "{err}");
}
