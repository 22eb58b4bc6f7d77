//! `cargo xtask interop [--python PY]`: the depth files `dcirnet complete` writes, read back by
//! the readers robotics code uses.
//!
//! 1. A Python environment in `.venv-interop/` from PyPI (numpy, opencv-python-headless
//!    4.10.0.84, the last wheel line built with OpenEXR, and the OpenEXR bindings); made once,
//!    reused while it imports them.
//! 2. The CLI completes the bundled sample frame into each output format: the README's main
//!    job (`out.exr`, channel `Y`), `--exr-channel Z` (`out_z.exr`), `out.png` (16-bit
//!    millimetres) and `out.npy` (float32 metres).
//! 3. `xtask/interop/read_back.py` reads each file with OpenCV (`IMREAD_ANYDEPTH`,
//!    `IMREAD_UNCHANGED`), the OpenEXR bindings and numpy; `dcirnet compare` reads each against
//!    the `.npy` with dcirnet's own reader. Floats must be equal, the PNG within half a
//!    millimetre.
//!
//! Prints one row per format and reader and the times; exits non-zero on any mismatch.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const PACKAGES: [&str; 3] = ["numpy", "opencv-python-headless==4.10.0.84", "OpenEXR"];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask is inside the repository")
        .to_path_buf()
}

/// Runs `cmd`, failing with its stderr unless it exits 0; returns its stdout.
fn output(cmd: &mut Command, what: &str) -> Result<String, String> {
    let o = cmd
        .output()
        .map_err(|e| format!("{what}: cannot start: {e}"))?;
    if !o.status.success() {
        return Err(format!(
            "{what}: {}\n{}{}",
            o.status,
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    Ok(String::from_utf8_lossy(&o.stdout).into_owned())
}

/// The environment's Python, made from PyPI when it is missing or lacks a package.
fn venv(python: &str) -> Result<PathBuf, String> {
    let dir = root().join(".venv-interop");
    let py = dir.join("bin/python");
    let check = "import cv2, numpy, OpenEXR; assert cv2.__version__ == '4.10.0'";
    let ready = Command::new(&py)
        .args(["-c", check])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ready {
        eprintln!("interop: making {} from PyPI", dir.display());
        output(
            Command::new(python).args(["-m", "venv"]).arg(&dir),
            "python -m venv",
        )?;
        output(
            Command::new(&py)
                .args(["-m", "pip", "install", "--quiet", "--upgrade"])
                .args(PACKAGES),
            "pip install",
        )?;
        output(Command::new(&py).args(["-c", check]), "the new environment")?;
    }
    Ok(py)
}

/// The `dcirnet` binary next to this one, built first.
fn dcirnet_binary() -> Result<PathBuf, String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    output(
        Command::new(cargo).current_dir(root()).args([
            "build",
            "--release",
            "--quiet",
            "--bin",
            "dcirnet",
        ]),
        "cargo build --bin dcirnet",
    )?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find xtask itself: {e}"))?;
    let bin = exe.with_file_name(format!("dcirnet{}", std::env::consts::EXE_SUFFIX));
    if !bin.is_file() {
        return Err(format!("{} was not built", bin.display()));
    }
    Ok(bin)
}

/// Runs the interop check; see the module docs.
pub fn run(args: &[String]) -> Result<(), String> {
    let python = crate::flag(args, "--python").unwrap_or("python3");
    let start = Instant::now();
    let py = venv(python)?;
    let venv_s = start.elapsed().as_secs_f64();
    let bin = dcirnet_binary()?;
    let build_s = start.elapsed().as_secs_f64() - venv_s;
    let out = bin.with_file_name("interop");
    if out.exists() {
        std::fs::remove_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    }
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;

    let sample = root().join("assets/sample");
    let frame = |o: &str, extra: &[&str]| -> Result<(), String> {
        let mut cmd = Command::new(&bin);
        cmd.current_dir(root())
            .arg("complete")
            .arg("--rgb")
            .arg(sample.join("rgb.png"))
            .arg("--depth")
            .arg(sample.join("depth.png"))
            .arg("-o")
            .arg(out.join(o))
            .args(extra);
        output(&mut cmd, &format!("dcirnet complete -o {o}")).map(|_| ())
    };
    let cli_start = Instant::now();
    // The README's main job.
    let (preview, ply) = (out.join("out_preview.png"), out.join("out.ply"));
    let intrinsics = sample.join("intrinsics.json");
    frame(
        "out.exr",
        &[
            "--intrinsics",
            &intrinsics.to_string_lossy(),
            "--preview",
            &preview.to_string_lossy(),
            "--ply",
            &ply.to_string_lossy(),
        ],
    )?;
    frame("out_z.exr", &["--exr-channel", "Z"])?;
    frame("out.png", &[])?;
    frame("out.npy", &[])?;
    let cli_s = cli_start.elapsed().as_secs_f64();

    let read_start = Instant::now();
    println!("| format | reader                         | result        | detail |");
    println!("|--------|--------------------------------|---------------|--------|");
    let script = root().join("xtask/interop/read_back.py");
    let py_out = Command::new(&py)
        .arg(&script)
        .arg(&out)
        .output()
        .map_err(|e| format!("{}: {e}", py.display()))?;
    print!("{}", String::from_utf8_lossy(&py_out.stdout));
    eprint!("{}", String::from_utf8_lossy(&py_out.stderr));
    let mut ok = py_out.status.success();

    // dcirnet's own reader: each file against the .npy (which it reads too). The PNG within
    // half a millimetre, plus 1 µm for the reader's f32 division by 1000.
    let npy = out.join("out.npy");
    for (fmt, file, tol) in [
        ("exr Y", "out.exr", "0"),
        ("exr Z", "out_z.exr", "0"),
        ("png", "out.png", "0.000501"),
    ] {
        let o = Command::new(&bin)
            .arg("compare")
            .arg(&npy)
            .arg(out.join(file))
            .args(["--tol", tol])
            .output()
            .map_err(|e| format!("dcirnet compare: {e}"))?;
        let text = String::from_utf8_lossy(&o.stdout);
        let max = text
            .lines()
            .find_map(|l| l.strip_prefix("max abs error: "))
            .unwrap_or("?");
        let pass = o.status.code() == Some(0);
        ok &= pass;
        println!(
            "| {fmt:<6} | {:<30} | {:<13} | max abs error {max} vs out.npy, tolerance {tol} m |",
            "dcirnet compare",
            if pass { "ok" } else { "MISMATCH" }
        );
        if !pass {
            eprint!("{text}{}", String::from_utf8_lossy(&o.stderr));
        }
    }
    let read_s = read_start.elapsed().as_secs_f64();
    println!(
        "interop: {:.1} s in all: environment {venv_s:.1} s, build {build_s:.1} s, 4 CLI runs {cli_s:.1} s, read-back {read_s:.1} s",
        start.elapsed().as_secs_f64()
    );
    if ok {
        Ok(())
    } else {
        Err("some reader disagrees with the written depth (rows marked MISMATCH)".into())
    }
}
