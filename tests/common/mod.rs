//! Shared test helpers: one GPU context per kernel profile per test process (the shader JIT of
//! lavapipe runs at the first dispatch of each pipeline, so pipelines are worth sharing), seeded
//! random data, and the error metric.
#![allow(dead_code)]

use dcirnet::{GpuContext, KernelProfile};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::sync::OnceLock;

static BASE: OnceLock<GpuContext> = OnceLock::new();
static CPU: OnceLock<GpuContext> = OnceLock::new();
static GPU: OnceLock<GpuContext> = OnceLock::new();

/// The test context for `profile` (lavapipe in CI), created once per process.
pub fn ctx(profile: KernelProfile) -> &'static GpuContext {
    let base = BASE.get_or_init(|| match GpuContext::new() {
        Ok(c) => {
            eprintln!("test adapter: {}", c.adapter_summary());
            c
        }
        Err(e) => panic!("GPU tests need an adapter (lavapipe in CI): {e}"),
    });
    let cell = match profile {
        KernelProfile::Cpu => &CPU,
        KernelProfile::Gpu => &GPU,
    };
    cell.get_or_init(|| base.with_profile(profile))
}

/// A seeded generator; `DCIRNET_TEST_SEED` overrides the seed to explore other shapes.
pub fn rng(salt: u64) -> SmallRng {
    let seed = std::env::var("DCIRNET_TEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5eed_d0c1);
    SmallRng::seed_from_u64(seed ^ salt.wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

/// `n` uniform values in `[-scale, scale]`.
pub fn values(rng: &mut SmallRng, n: usize, scale: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-scale..=scale)).collect()
}

/// A random size in `lo..=hi`.
pub fn size(rng: &mut SmallRng, lo: usize, hi: usize) -> usize {
    rng.random_range(lo..=hi)
}

/// Asserts `max |got − want| / max |want| <= tol`, naming the case.
pub fn assert_close(got: &[f32], want: &[f32], tol: f64, case: &str) {
    let err = dcirnet::cpu::max_rel_error(got, want);
    assert!(
        err <= tol,
        "{case}: max |gpu - ref| / max |ref| = {err:.3e} > {tol:.0e}"
    );
}
