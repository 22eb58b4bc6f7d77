//! The README's main job: `dcirnet complete` with the bundled default model on the bundled sample
//! frame, against the PyTorch reference's output for the same model and frame
//! (`tests/golden/sample_completed.exr`, written by `xtask/reference/sample_golden.py`).

use dcirnet::io::depth::read_depth;
use std::path::Path;
use std::process::Command;

const SAMPLE: &str = "assets/sample";

/// RMSE over the pixels of `mask` with ground truth.
fn masked_rmse(pred: &[f32], gt: &[f32], mask: &[bool]) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for ((&p, &g), &m) in pred.iter().zip(gt).zip(mask) {
        if m && g > 0.0 {
            sum += (p as f64 - g as f64).powi(2);
            n += 1;
        }
    }
    assert!(
        n > 1000,
        "the sample has only {n} transparent pixels with ground truth"
    );
    (sum / n as f64).sqrt()
}

#[test]
fn main_job_on_the_bundled_sample_matches_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let (out, preview, ply) = (
        dir.path().join("out.exr"),
        dir.path().join("out.png"),
        dir.path().join("out.ply"),
    );
    let sample = Path::new(SAMPLE);
    // The README's command, with the default weights (no --weights, no DCIRNET_WEIGHTS).
    let o = Command::new(env!("CARGO_BIN_EXE_dcirnet"))
        .env_remove("DCIRNET_WEIGHTS")
        .args(["complete", "--rgb"])
        .arg(sample.join("rgb.png"))
        .arg("--depth")
        .arg(sample.join("depth.png"))
        .arg("--intrinsics")
        .arg(sample.join("intrinsics.json"))
        .arg("-o")
        .arg(&out)
        .arg("--preview")
        .arg(&preview)
        .arg("--ply")
        .arg(&ply)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(preview.is_file() && ply.is_file());

    let got = read_depth(&out).unwrap();
    let want = read_depth(Path::new("tests/golden/sample_completed.exr")).unwrap();
    assert_eq!(got.size(), want.size());
    let err = dcirnet::cpu::max_rel_error(&got.metres, &want.metres);
    assert!(
        err <= 1e-4,
        "max |gpu - ref| / max |ref| = {err:.3e} > 1e-4"
    );

    // The model is a trained one: on the transparent objects it is far closer to the ground
    // truth than the raw sensor depth is.
    let gt = read_depth(&sample.join("depth-gt.png")).unwrap();
    let raw = read_depth(&sample.join("depth.png")).unwrap();
    let (_, _, mask) =
        dcirnet::io::image::read_gray_png(&sample.join("depth-gt-mask.png")).unwrap();
    let mask: Vec<bool> = mask.iter().map(|&m| m != 0).collect();
    let ours = masked_rmse(&got.metres, &gt.metres, &mask);
    let sensor = masked_rmse(&raw.metres, &gt.metres, &mask);
    assert!(
        ours < 0.5 * sensor,
        "transparent-object RMSE {ours:.4} m is not well below the raw depth's {sensor:.4} m"
    );
}
