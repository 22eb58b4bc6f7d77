//! Mutation fuzzing of every loader on stable Rust, in the normal suite: a fixed-seed run of
//! mutations of valid files per loader (`dcirnet::testing`), asserting that each case is an
//! error or a valid result, never a panic, an abort (a single allocation over
//! [`MAX_ALLOCATION`] is refused by the counting allocator, which aborts the test binary) or
//! a memory peak over [`MAX_PEAK`]. Longer runs: `cargo xtask fuzz LOADER --seconds N`.

use dcirnet::testing::{fuzz, Budget, CountingAlloc, Loader};
use std::sync::Mutex;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc::new();

/// Mutated cases per loader.
const CASES: u64 = 5000;
/// The largest single allocation a case may make: a 64 MiB allocation is already far more
/// than any of the seeds (kilobytes) can justify; only a claimed size can ask for it.
const MAX_ALLOCATION: usize = 256 << 20;
/// The most memory a case may have in use at once, above what was in use before it.
const MAX_PEAK: usize = 512 << 20;
/// The seed of the fixed run.
const SEED: u64 = 0x0dc1_2e7f_0220;

/// One loader at a time: the allocator's counters are process-wide.
static SERIAL: Mutex<()> = Mutex::new(());

fn run(loader: Loader) {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    ALLOC.set_limit(MAX_ALLOCATION);
    match fuzz(loader, SEED, Budget::Cases(CASES), Some(&ALLOC), MAX_PEAK) {
        Ok(s) => {
            eprintln!(
                "{}: {} cases, {} ok, {} errors, largest allocation {} B, peak {} B, slowest {:?}, {:?} in all",
                loader.name(),
                s.cases,
                s.ok,
                s.errors,
                s.largest_allocation,
                s.peak,
                s.slowest,
                s.elapsed
            );
            assert_eq!(s.cases, CASES);
            // The mutations reach both outcomes: some survive, most are refused.
            assert!(s.ok > 0 && s.errors > 0, "{}: {s:?}", loader.name());
        }
        Err(f) => {
            let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-failures");
            let _ = std::fs::create_dir_all(&dir);
            let file = dir.join(format!("{}.bin", loader.name()));
            let _ = std::fs::write(&file, &f.input);
            panic!("{}: {f} (input saved to {})", loader.name(), file.display());
        }
    }
}

macro_rules! fuzz_tests {
    ($($name:ident => $loader:expr,)*) => {
        $(#[test] fn $name() { run($loader); })*
    };
}

fuzz_tests! {
    weights => Loader::Weights,
    depth_png => Loader::DepthPng,
    depth_exr => Loader::DepthExr,
    depth_npy => Loader::DepthNpy,
    rgb_png => Loader::RgbPng,
    rgb_jpeg => Loader::RgbJpeg,
    mask_png => Loader::MaskPng,
    exr => Loader::Exr,
    npy => Loader::Npy,
    intrinsics_json => Loader::IntrinsicsJson,
    intrinsics_npy => Loader::IntrinsicsNpy,
    transcg_metadata => Loader::TransCgMetadata,
    transcg_scene_metadata => Loader::TransCgSceneMetadata,
    dreds_meta => Loader::DredsMeta,
}

#[test]
fn every_loader_has_a_test() {
    assert_eq!(Loader::ALL.len(), 14);
}
