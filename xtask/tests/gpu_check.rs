//! `cargo xtask gpu-check`: a CPU adapter is refused without `--dry-run`, and the dry run goes
//! through the whole flow on lavapipe (golden check in the GPU profile, benchmark, table).

use std::process::Command;

fn xtask(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .envs(env.iter().copied())
        // The paths it reads (tests/golden, xtask/reference) are relative to the repository root.
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("run xtask")
}

#[test]
fn a_cpu_adapter_is_refused_without_dry_run() {
    let dir = tempfile::tempdir().unwrap();
    // lavapipe by name, so that a machine that also has a GPU still tests the refusal.
    let out = xtask(
        &["gpu-check", "--out", dir.path().to_str().unwrap()],
        &[("WGPU_ADAPTER_NAME", "llvmpipe")],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("is a CPU adapter") && stderr.contains("--dry-run"),
        "{stderr}"
    );
}

#[test]
fn the_dry_run_checks_the_gpu_profile_and_prints_the_table_last() {
    let dir = tempfile::tempdir().unwrap();
    let out = xtask(
        &[
            "gpu-check",
            "--dry-run",
            "--no-cold-start",
            "--runs",
            "1",
            "--out",
            dir.path().to_str().unwrap(),
        ],
        &[],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = std::fs::read_to_string(dir.path().join("summary.md")).unwrap();
    assert!(stdout.trim_end().ends_with(summary.trim_end()), "{stdout}");
    assert!(summary.contains("gpu profile, dry run"), "{summary}");
    let golden = summary
        .lines()
        .find(|l| l.starts_with("| tiny 126x224 |"))
        .unwrap_or_else(|| panic!("no golden row: {summary}"));
    assert!(golden.ends_with("| ok |"), "{golden}");
    let bench = summary
        .lines()
        .find(|l| l.starts_with("| tiny | 126x224 |"))
        .unwrap_or_else(|| panic!("no benchmark row: {summary}"));
    let ms: f64 = bench
        .split('|')
        .nth(3)
        .unwrap()
        .trim()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(ms > 0.0, "{bench}");
    let log = std::fs::read_to_string(dir.path().join("gpu-check.log")).unwrap();
    assert!(log.starts_with("adapter: "), "{log}");
    assert!(log.contains("\nadapter features: SUBGROUP "), "{log}");
    // Where the device has f16 (lavapipe has), the f16-weight golden error is measured: above
    // what f32 weights give (so the weights really were f16) and far from broken.
    if log.contains("SHADER_F16 yes (in use: true)") {
        let row = summary
            .lines()
            .find(|l| l.starts_with("| tiny 126x224, f16 storage |"))
            .unwrap_or_else(|| panic!("no f16 golden row: {summary}"));
        let err: f64 = row.split('|').nth(2).unwrap().trim().parse().unwrap();
        assert!(err > 1e-4 && err < 5e-2, "{row}");
        assert!(
            summary.contains("| tiny, f16 storage | 126x224 |"),
            "{summary}"
        );
    }
    for npy in ["126x224_rgb.npy", "126x224_depth.npy", "126x224_engine.npy"] {
        assert!(dir.path().join("frames-tiny").join(npy).exists(), "{npy}");
    }
}
