//! Shared test helpers: one GPU context per kernel profile per test process (the shader JIT of
//! lavapipe runs at the first dispatch of each pipeline, so pipelines are worth sharing), seeded
//! random data, the error metric, and the command-line helpers ([`cli`]).
#![allow(dead_code)]

pub mod cli;

use dcirnet::graph::{Graph, PreparedGraph, TensorId};
use dcirnet::{GpuContext, KernelProfile};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The bundled default model, `assets/dcirnet-tiny.safetensors`.
pub fn bundled_weights() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/dcirnet-tiny.safetensors")
}

/// A file of the bundled sample frame, `assets/sample/NAME`.
pub fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/sample")
        .join(name)
}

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

/// Prepares `g` on the test context of `profile`, fills all its memory with NaN (so that an
/// element a kernel forgets to write fails), runs it on `inputs` and reads back `outs`.
pub fn run_poisoned<D: AsRef<[f32]>>(
    profile: KernelProfile,
    g: &Graph,
    inputs: &[(TensorId, D)],
    outs: &[TensorId],
) -> Vec<Vec<f32>> {
    let c = ctx(profile);
    let prepared = PreparedGraph::new(c, g, "test").expect("prepare");
    prepared.poison(c.queue(), f32::NAN);
    let inputs: Vec<(TensorId, &[f32])> = inputs.iter().map(|(t, d)| (*t, d.as_ref())).collect();
    prepared.run(c, &inputs, outs).expect("run")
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

/// The committed goldens of the PyTorch reference (`xtask/reference/make_goldens.py`).
pub mod golden {
    use dcirnet::model::WeightStore;
    use std::path::PathBuf;

    /// The sizes the goldens cover: DREDS 224×224, TransCG 240×320, DREDS native 126×224.
    pub const SIZES: [(usize, usize); 3] = [(224, 224), (240, 320), (126, 224)];

    fn dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
    }

    /// The tiny configuration's seeded random weights.
    pub fn weights() -> WeightStore {
        WeightStore::open(&dir().join("tiny_weights.safetensors"))
            .expect("tests/golden/tiny_weights.safetensors")
    }

    /// Inputs and reference outputs at one size.
    pub fn at(h: usize, w: usize) -> WeightStore {
        WeightStore::open(&dir().join(format!("tiny_{h}x{w}.safetensors"))).expect("golden file")
    }

    /// The golden frame at one size as the completer takes it: RGB bytes and raw depth.
    pub fn frame(store: &WeightStore) -> (Vec<u8>, Vec<f32>) {
        dcirnet::testing::golden::frame(store).expect("golden frame")
    }

    /// A `[1, C, h, w]` tensor of the golden, as channels-last `[h·w, C]`.
    pub fn hwc(store: &WeightStore, name: &str) -> (Vec<f32>, usize) {
        dcirnet::testing::golden::hwc(store, name).expect("golden tensor")
    }
}
