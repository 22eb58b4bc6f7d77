//! What the test suite and the developer tasks share.
//!
//! [`golden`]: the whole network against a golden file of the PyTorch reference, at one
//! tolerance (`tests/model.rs` and `cargo xtask gpu-check`).
//!
//! Mutation fuzzing of every loader, shared by the test suite (`tests/fuzz_loaders.rs`, a fixed
//! number of cases) and `cargo xtask fuzz LOADER --seconds N` (long runs):
//! - [`mutate`](mod@mutate): the mutator (bit flips, truncations, grown and shrunk length fields, huge
//!   numbers written over binary and text fields) and its seeded generator;
//! - [`loaders`]: each loader on bytes in memory, with valid seed files made in memory;
//! - [`craft`]: hand-made hostile files (headers claiming huge sizes);
//! - [`alloc`]: a counting global allocator that bounds single allocations and measures peaks;
//! - [`fuzz`]: runs one loader on mutated seeds and reports what happened.
//!
//! The property checked: on any bytes a loader returns an error or a valid result, and never
//! panics, aborts or allocates more than a bounded amount of memory.

pub mod alloc;
pub mod craft;
pub mod golden;
pub mod loaders;
pub mod mutate;

pub use alloc::CountingAlloc;
pub use loaders::Loader;
pub use mutate::{mutate, Rng};

use std::time::{Duration, Instant};

/// How long a run goes on.
#[derive(Clone, Copy, Debug)]
pub enum Budget {
    /// This many mutated cases (the test suite's fixed runs).
    Cases(u64),
    /// Until this much time has passed (long runs).
    Time(Duration),
}

/// What a run saw.
#[derive(Clone, Debug, Default)]
pub struct Stats {
    /// Mutated cases loaded (the unmutated seeds are loaded first and not counted).
    pub cases: u64,
    /// Cases the loader accepted.
    pub ok: u64,
    /// Cases the loader refused with an error.
    pub errors: u64,
    /// The largest single allocation of any case, bytes (0 without a [`CountingAlloc`]).
    pub largest_allocation: usize,
    /// The highest memory in use during any case above what was in use before it, bytes.
    pub peak: usize,
    /// The slowest case.
    pub slowest: Duration,
    /// The whole run.
    pub elapsed: Duration,
}

/// A case that broke the property.
#[derive(Debug)]
pub struct Failure {
    /// The case number (`None`: an unmutated seed).
    pub case: Option<u64>,
    /// What went wrong.
    pub what: String,
    /// The bytes that did it.
    pub input: Vec<u8>,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.case {
            Some(c) => write!(f, "case {c} ({} bytes): {}", self.input.len(), self.what),
            None => write!(f, "a seed ({} bytes): {}", self.input.len(), self.what),
        }
    }
}

/// Runs `loader` on its seeds (which must load), then on mutations of them until `budget`
/// is spent (every odd case [`Loader::repair`]ed). Case `i` is a function of `(seed, i)` only, so a failure is reproducible. With
/// `alloc` (the binary's global allocator), a case whose memory peak exceeds `max_peak`
/// fails; single allocations are bounded by the allocator's own limit
/// ([`CountingAlloc::set_limit`]).
pub fn fuzz(
    loader: Loader,
    seed: u64,
    budget: Budget,
    alloc: Option<&CountingAlloc>,
    max_peak: usize,
) -> Result<Stats, Failure> {
    let seeds = loader.seeds();
    let start = Instant::now();
    let mut stats = Stats::default();
    let run_one = |case: Option<u64>, input: Vec<u8>, stats: &mut Stats| {
        let base = alloc.map(|a| a.reset());
        let t = Instant::now();
        let outcome =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| loader.load(&input)));
        stats.slowest = stats.slowest.max(t.elapsed());
        if let (Some(a), Some(base)) = (alloc, base) {
            let peak = a.peak().saturating_sub(base);
            stats.peak = stats.peak.max(peak);
            stats.largest_allocation = stats.largest_allocation.max(a.largest());
            if peak > max_peak {
                return Err(Failure {
                    case,
                    what: format!("{peak} bytes in use at the peak, over the limit of {max_peak}"),
                    input,
                });
            }
        }
        match outcome {
            Ok(Ok(())) => Ok(true),
            Ok(Err(_)) => Ok(false),
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                Err(Failure {
                    case,
                    what: format!("panic: {msg}"),
                    input,
                })
            }
        }
    };
    for s in &seeds {
        if !run_one(None, s.clone(), &mut stats)? {
            let e = loader
                .load(s)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            return Err(Failure {
                case: None,
                what: format!("the seed does not load: {e}"),
                input: s.clone(),
            });
        }
    }
    let mut case = 0u64;
    loop {
        match budget {
            Budget::Cases(n) if case >= n => break,
            Budget::Time(d) if start.elapsed() >= d => break,
            _ => {}
        }
        let mut rng = Rng::new(seed ^ case.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let pick = &seeds[rng.below(seeds.len() as u64) as usize];
        let mut input = mutate(pick, &mut rng);
        if case % 2 == 1 {
            loader.repair(&mut input);
        }
        if run_one(Some(case), input, &mut stats)? {
            stats.ok += 1;
        } else {
            stats.errors += 1;
        }
        stats.cases += 1;
        case += 1;
    }
    stats.elapsed = start.elapsed();
    Ok(stats)
}
